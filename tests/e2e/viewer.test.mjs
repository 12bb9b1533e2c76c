// The web client in headless Chromium against the real daemon: frames, interaction, presets and
// modes, the transfer-function editor, slice panes, PNG export, view links, help, reconnection.
// Screenshots go to $SURLENS_E2E_SCREENSHOTS when it is set (docs/screenshots/ for the docs).

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    meanAbsDiff, openViewer, pngSize, pressKey, screenshotDir, sleep, sliceDigest, spread, stillDigest, viewState,
    waitFor,
} from './helpers.mjs';
import { histogramPercentile } from '../../web-client/js/presets.js';

// Mean RGB-digest differences (0..255): the daemon's frames are deterministic, so the same view
// gives 0 and any real change of the image gives well over 1.
const CHANGED = 1;
const SAME = 0.5;

const shots = screenshotDir();
let viewer;
let page;

async function shot(name, target = page) {
    if (shots) await target.screenshot({ path: path.join(shots, name) });
}

// A shortcut key with the focus on the page itself (not in a form control).
const key = (k) => pressKey(page, k);

// Screenshot of the 3-D view alone (1x1 layout), then back to 2x2; only when screenshots are on.
async function shotAlone(name) {
    if (!shots) return;
    const small = await page.evaluate(() => document.getElementById('view3d').width);
    await key('l');
    await waitFor(page, (w) => document.getElementById('view3d').width > w, small, 5000, 'the 1x1 layout');
    await stillDigest(page);
    await shot(name);
    await key('l');
    await waitFor(page, (w) => document.getElementById('view3d').width === w, small, 5000, 'the 2x2 layout');
    await stillDigest(page);
}

const frames3d = () => page.evaluate(() => window.__surlens.debug.counts['3d'] ?? 0);
const state = () => viewState(page);

// A left-drag across the 3-D view in `moves` steps, `pause` ms apart (about a user's pace).
async function drag3d(moves = 30, pause = 25, dx = 5, dy = 1.5) {
    const box = await page.locator('#view3d').boundingBox();
    const x = box.x + box.width / 2;
    const y = box.y + box.height / 2;
    await page.mouse.move(x - (moves * dx) / 2, y);
    await page.mouse.down();
    for (let i = 1; i <= moves; ++i) {
        await page.mouse.move(x - (moves * dx) / 2 + i * dx, y + i * dy);
        await sleep(pause);
    }
    await page.mouse.up();
}

describe('SurLens web client', { timeout: 170000 }, () => {
    before(async () => {
        // No wait here: the first test waits for the first frame.
        viewer = await openViewer({ name: 'viewer', ready: null });
        ({ page } = viewer);
    });

    after(async () => {
        await viewer?.close();
    });

    it('shows the first frame, then a still one', async () => {
        await waitFor(page, () => (window.__surlens.debug.counts['3d'] ?? 0) >= 1, undefined, 30000,
            'the first 3-D frame');
        const { frame, digest } = await stillDigest(page);
        assert.ok(spread(digest) > 40, `the first still frame looks blank (spread ${spread(digest)})`);
        const canvas = await page.evaluate(() => {
            const c = document.getElementById('view3d');
            return { w: c.width, h: c.height };
        });
        assert.equal(frame.width, canvas.w);
        assert.equal(frame.height, canvas.h);
        assert.ok(canvas.w <= 512 && canvas.h <= 512, `3-D canvas ${canvas.w}x${canvas.h} is larger than 512`);
        const info = await page.evaluate(() => window.__surlens.info);
        assert.deepEqual(info.dims.map(Number), [181, 217, 181]);
        assert.equal(info.histogram.counts.length, 256);
        const items = await page.locator('#volume-list [role=option]').count();
        assert.ok(items >= 1, 'the volume list is empty');
        assert.notEqual(await page.textContent('#st-backend'), '–');
        assert.match(await page.textContent('#st-latency'), /\d+ ms/);
    });

    it('rotates on drag with interactive frames and ends with a still frame', async (t) => {
        const start = await stillDigest(page);
        const cam0 = (await state()).camera;
        const n0 = await frames3d();
        const i0 = await page.evaluate(() => window.__surlens.debug.interactives ?? 0);
        await page.evaluate(() => window.__surlens.resetLatency());
        await drag3d(100, 25, 2.5, 0.6);
        const end = await stillDigest(page);
        const i1 = await page.evaluate(() => window.__surlens.debug.interactives ?? 0);
        assert.ok((await frames3d()) - n0 >= 3, 'a drag should bring several frames');
        assert.ok(i1 - i0 >= 2, `only ${i1 - i0} interactive frames during the drag`);
        assert.equal(end.frame.quality, 'QUALITY_STILL');
        const diff = meanAbsDiff(start.digest, end.digest);
        assert.ok(diff > CHANGED, `the image did not change after rotating (diff ${diff.toFixed(2)})`);
        const cam1 = (await state()).camera;
        assert.notDeepEqual(cam1.position, cam0.position);
        const lat = await page.evaluate(() => window.__surlens.latency());
        assert.ok(lat.count >= 2, 'no update-to-frame latencies were measured');
        assert.ok(lat.p50 > 0 && lat.p99 >= lat.p50);
        t.diagnostic(`update-to-frame latency over a 100-step drag: p50 ${lat.p50.toFixed(1)} ms, ` +
            `p99 ${lat.p99.toFixed(1)} ms, ${lat.count} frames`);
        if (process.env.SURLENS_E2E_REPORT) {
            fs.writeFileSync(process.env.SURLENS_E2E_REPORT, JSON.stringify({ latency: lat,
                canvas: [end.frame.width, end.frame.height], stats: end.frame.stats }, null, 2));
        }
        // Double-click resets the camera to the daemon's default framing.
        await page.locator('#view3d').dblclick();
        await waitFor(page, (p) => window.__surlens.state.camera.position[1] === p, cam0.position[1],
            5000, 'the camera reset');
        assert.deepEqual((await state()).camera, cam0);
    });

    it('follows touch: one finger rotates, a pinch zooms, two fingers pan', async () => {
        const cams = await page.evaluate(() => {
            const c = document.getElementById('view3d');
            const r = c.getBoundingClientRect();
            const x0 = r.left + r.width / 2;
            const y0 = r.top + r.height / 2;
            const ev = (type, id, x, y) => c.dispatchEvent(new PointerEvent(type, {
                pointerId: id, pointerType: 'touch', isPrimary: id === 1, clientX: x, clientY: y,
                bubbles: true, cancelable: true, button: type === 'pointermove' ? -1 : 0,
                buttons: type === 'pointerup' ? 0 : 1,
            }));
            const out = [window.__surlens.camera()];
            ev('pointerdown', 1, x0, y0);
            for (let i = 1; i <= 5; ++i) ev('pointermove', 1, x0 + i * 12, y0);
            ev('pointerup', 1, x0 + 60, y0);
            out.push(window.__surlens.camera());
            ev('pointerdown', 1, x0 - 20, y0);
            ev('pointerdown', 2, x0 + 20, y0);
            for (let i = 1; i <= 5; ++i) {
                ev('pointermove', 1, x0 - 20 - i * 12, y0);
                ev('pointermove', 2, x0 + 20 + i * 12, y0);
            }
            ev('pointerup', 1, x0 - 80, y0);
            ev('pointerup', 2, x0 + 80, y0);
            out.push(window.__surlens.camera());
            ev('pointerdown', 1, x0 - 20, y0);
            ev('pointerdown', 2, x0 + 20, y0);
            for (let i = 1; i <= 5; ++i) {
                ev('pointermove', 1, x0 - 20 + i * 10, y0 + i * 4);
                ev('pointermove', 2, x0 + 20 + i * 10, y0 + i * 4);
            }
            ev('pointerup', 1, x0 + 30, y0 + 20);
            ev('pointerup', 2, x0 + 70, y0 + 20);
            out.push(window.__surlens.camera());
            return out;
        });
        const dist = (c) => Math.hypot(...c.position.map((v, i) => v - c.focalPoint[i]));
        const [c0, rotated, pinched, panned] = cams;
        assert.ok(Math.abs(dist(rotated) - dist(c0)) < 1e-6 * dist(c0), 'rotation changed the distance');
        assert.notDeepEqual(rotated.position, c0.position, 'one finger did not rotate');
        assert.ok(Math.abs(dist(pinched) / dist(rotated) - 40 / 160) < 1e-6, 'a 4x pinch should bring the camera 4x closer');
        assert.deepEqual(pinched.focalPoint, rotated.focalPoint);
        assert.ok(Math.abs(dist(panned) - dist(pinched)) < 1e-6 * dist(pinched), 'panning changed the distance');
        assert.notDeepEqual(panned.focalPoint, pinched.focalPoint, 'two fingers did not pan');
        await key('r');
        await stillDigest(page);
    });

    it('changes the image with the preset and the blend mode', async (t) => {
        const base = await stillDigest(page);
        await shotAlone('3d-dvr.png');
        const presets = await page.evaluate(() => window.__surlens.hello.presets);
        const current = (await state()).preset;
        const other = presets.includes('MR-MIP') && current !== 'MR-MIP' ? 'MR-MIP'
            : presets.find((p) => p !== current);
        await page.selectOption('#preset', other);
        const withPreset = await stillDigest(page);
        assert.equal((await state()).preset, other);
        const d1 = meanAbsDiff(base.digest, withPreset.digest);
        assert.ok(d1 > CHANGED, `preset ${other} did not change the image (diff ${d1.toFixed(2)})`);

        await key('2');   // MIP
        const mip = await stillDigest(page);
        assert.equal((await state()).mode, 'BLEND_MODE_MIP');
        const d2 = meanAbsDiff(withPreset.digest, mip.digest);
        assert.ok(d2 > CHANGED, `MIP did not change the image (diff ${d2.toFixed(2)})`);
        await shotAlone('3d-mip.png');

        // Isosurface with its threshold slider.
        await key('5');
        const iso = await stillDigest(page);
        assert.ok(await page.isVisible('#iso'));
        const d3 = meanAbsDiff(mip.digest, iso.digest);
        assert.ok(d3 > CHANGED, 'isosurface looks like MIP');

        await page.selectOption('#preset', current);
        await key('1');
        const back = await stillDigest(page);
        const d4 = meanAbsDiff(base.digest, back.digest);
        t.diagnostic(`digest changes: preset ${d1.toFixed(2)}, MIP ${d2.toFixed(2)}, iso ${d3.toFixed(2)}, back ${d4.toFixed(2)}`);
        assert.ok(d4 < SAME, `DVR with the first preset is not the first image again (diff ${d4.toFixed(2)})`);
    });

    it('streams transfer-function edits from the editor', async (t) => {
        await page.selectOption('#preset', 'MR-Default');
        const base = await stillDigest(page);
        const handles = await page.evaluate(() => window.__surlens.tfHandles());
        assert.ok(handles.length >= 3, 'the editor shows no preset points');
        const box = await page.locator('#tf').boundingBox();
        // The interior point nearest the median tissue value, dragged to zero opacity.
        const hist = await page.evaluate(() => window.__surlens.info.histogram);
        const median = histogramPercentile(hist, 0.5);
        const inner = handles.slice(1, -1);
        const h = inner.reduce((a, b) => (Math.abs(b.value - median) < Math.abs(a.value - median) ? b : a));
        const sent0 = await page.evaluate(() => window.__surlens.debug.updatesSent);
        await page.mouse.move(h.x, h.y);
        await page.mouse.down();
        const bottom = box.y + box.height;   // below the plot: the opacity clamps at 0
        for (let i = 1; i <= 10; ++i) {
            await page.mouse.move(h.x, h.y + ((bottom - h.y) * i) / 10);
            await sleep(30);
        }
        await page.mouse.up();
        const sent1 = await page.evaluate(() => window.__surlens.debug.updatesSent);
        assert.ok(sent1 - sent0 >= 3, `the drag sent ${sent1 - sent0} updates; edits should stream`);
        const edited = await stillDigest(page);
        const tf = await page.evaluate(() => window.__surlens.debug.lastScene.transferFunction);
        assert.ok(Array.isArray(tf.opacity) && tf.opacity.length === handles.length);
        assert.ok(Array.isArray(tf.colour) && tf.colour.length === handles.length);
        assert.ok(tf.opacity.some((p) => p.a === 0 && Math.abs(p.x - h.value) < 2),
            'the dragged point did not reach zero opacity');
        const d = meanAbsDiff(base.digest, edited.digest);
        t.diagnostic(`opacity edit: mean digest change ${d.toFixed(2)}`);
        assert.ok(d > CHANGED, `editing the opacity did not change the image (diff ${d.toFixed(2)})`);

        // Click adds a point; right-click deletes it.
        const n = handles.length;
        const addX = box.x + box.width * 0.8;
        const addY = box.y + box.height * 0.3;
        await page.mouse.click(addX, addY);
        assert.equal((await page.evaluate(() => window.__surlens.tfHandles())).length, n + 1);
        assert.equal(await page.isDisabled('#tf-colour'), false, 'the new point is not selected');
        await page.locator('#tf-colour').fill('#00ff00');
        const green = await page.evaluate(() => window.__surlens.state.points.some((p) => p.g === 1 && p.r === 0));
        assert.ok(green, 'the colour input did not colour the selected point');
        await stillDigest(page);
        await shot('tf-editor.png');
        if (shots) await page.locator('section[aria-labelledby=h-tf]').screenshot({ path: path.join(shots, 'tf-editor-detail.png') });
        const added = (await page.evaluate(() => window.__surlens.tfHandles())).find((q) => Math.abs(q.x - addX) < 3);
        await page.mouse.click(added.x, added.y, { button: 'right' });
        assert.equal((await page.evaluate(() => window.__surlens.tfHandles())).length, n);
        await page.click('#tf-reset');
        assert.equal((await state()).points, null);
        await stillDigest(page);
    });

    it('shows slice panes; right-drag sets window/level, the wheel scrolls, a click moves the crosshair', async () => {
        for (const pane of ['axial', 'coronal', 'sagittal']) {
            const d = await sliceDigest(page, pane);
            assert.ok(spread(d) > 40, `the ${pane} slice looks blank`);
        }
        await shot('layout-2x2.png');
        const axial = page.locator('.pane-slice[data-slot="0"] canvas');
        const box = await axial.boundingBox();
        const cx = box.x + box.width / 2;
        const cy = box.y + box.height / 2;

        const before = { digest: await sliceDigest(page, 'axial'), s: await state() };
        await page.mouse.move(cx, cy);
        await page.mouse.down({ button: 'right' });
        for (let i = 1; i <= 8; ++i) {
            await page.mouse.move(cx - i * 15, cy + i * 8);
            await sleep(20);
        }
        await page.mouse.up({ button: 'right' });
        const s1 = await state();
        assert.ok(s1.window < before.s.window, 'dragging left should narrow the window');
        assert.ok(s1.level > before.s.level, 'dragging down should raise the level');
        const wl = await sliceDigest(page, 'axial');
        const dwl = meanAbsDiff(before.digest, wl);
        assert.ok(dwl > CHANGED, `window/level did not change the slice (diff ${dwl.toFixed(2)})`);
        const sent = await page.evaluate(() => window.__surlens.debug.frames.axial);
        assert.equal(sent.format, 'IMAGE_FORMAT_PNG');

        // The wheel moves the shared centre one voxel (1 mm) along the axial normal per notch;
        // wheel-up goes towards the head (superior, +z).
        const z0 = s1.centre[2];
        await page.mouse.move(cx, cy);
        for (let i = 0; i < 10; ++i) {
            await page.mouse.wheel(0, -100);
            await sleep(20);
        }
        await waitFor(page, (z) => Math.abs(window.__surlens.state.centre[2] - z - 10) < 1e-6, z0, 5000,
            'the axial slice to move 10 mm');
        const scrolled = await sliceDigest(page, 'axial');
        assert.ok(meanAbsDiff(wl, scrolled) > CHANGED, 'scrolling did not change the axial slice');

        // A click in the coronal pane moves the crosshair in x and z, not y.
        const cor = await page.locator('.pane-slice[data-slot="1"] canvas').boundingBox();
        const c0 = (await state()).centre;
        await page.mouse.click(cor.x + cor.width * 0.3, cor.y + cor.height * 0.3);
        const c1 = (await state()).centre;
        assert.ok(c1[0] !== c0[0] && c1[2] !== c0[2], 'the crosshair did not move');
        assert.ok(Math.abs(c1[1] - c0[1]) < 1e-6, 'a coronal click must keep the coronal plane');

        // The oblique pane follows the 3-D camera.
        await page.selectOption('.pane-slice[data-slot="2"] select', 'oblique');
        assert.ok(spread(await sliceDigest(page, 'oblique')) > 20, 'the oblique slice looks blank');
        await page.selectOption('.pane-slice[data-slot="2"] select', 'sagittal');
        await sliceDigest(page, 'sagittal');
    });

    it('saves the still frame as a PNG of the frame size', async () => {
        const { frame } = await stillDigest(page);
        await page.selectOption('#save-what', 'frame');
        const [download] = await Promise.all([
            page.waitForEvent('download', { timeout: 10000 }),
            page.click('#save'),
        ]);
        assert.match(download.suggestedFilename(), /^surlens-.*\.png$/);
        const buf = fs.readFileSync(await download.path());
        const size = pngSize(buf);
        assert.deepEqual(size, { width: frame.width, height: frame.height });
        const kept = await page.evaluate(() => window.__surlens.lastStill.image.length);
        assert.equal(buf.length, kept);
        // The keyboard shortcut does the same.
        const [again] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), key('p')]);
        assert.deepEqual(pngSize(fs.readFileSync(await again.path())), size);
        await page.selectOption('#save-what', 'layout');
    });

    it('applies the highlight range, crop box, clip plane and anaglyph', async (t) => {
        const base = await stillDigest(page);
        const settings = () => page.evaluate(() => window.__surlens.debug.lastScene.settings);
        const diffs = {};
        const check = async (name, expect) => {
            const d = meanAbsDiff(base.digest, (await stillDigest(page)).digest);
            diffs[name] = d.toFixed(2);
            assert.ok(d > CHANGED, `${name} did not change the image (diff ${d.toFixed(2)})`);
            expect(await settings());
        };

        await page.check('#hl-on');
        await page.locator('#hl-lo').fill('40');     // the skin and everything brighter
        await page.locator('#hl-hi').fill('254');
        await check('highlight', (s) => assert.ok(s.highlight && s.highlight.hi > s.highlight.lo));
        await page.uncheck('#hl-on');

        await page.locator('#crop input').nth(0).fill('0.5');   // i from 0.5
        await check('crop', (s) => assert.equal(s.crop[0], 0.5));
        await page.locator('#crop input').nth(0).fill('0');

        await page.check('#clip-on');
        await page.locator('#clip-offset').fill('0.2');
        await check('clip', (s) => assert.equal(s.clipPlanes.length, 1));
        await page.uncheck('#clip-on');

        await key('a');
        await check('anaglyph', (s) => assert.equal(s.stereoAnaglyph, true));
        await key('a');

        await key('s');   // shading off (MR-Default shades)
        await check('shading', () => {});
        assert.equal(await page.isChecked('#shade'), false);
        await key('s');

        await key('g');
        await check('gradient opacity', (s) => assert.equal(s.gradientOpacity, true));
        await key('g');

        const back = await stillDigest(page);
        t.diagnostic(`digest changes: ${JSON.stringify(diffs)}`);
        assert.ok(meanAbsDiff(base.digest, back.digest) < SAME, 'switching everything off should give the first image');
        assert.deepEqual(await page.evaluate(() => window.__surlens.debug.errors), []);
    });

    it('loads a volume with progress, and explains a failed load', async () => {
        await page.fill('#load-path', 'mricron/no-such-file.nii.gz');
        await page.click('#load-form button[type=submit]');
        await waitFor(page, () => !document.getElementById('error').hidden, undefined, 10000, 'the error banner');
        const message = await page.textContent('#error');
        assert.match(message, /no-such-file|not found|does not exist/i);
        await page.click('#error-close');
        assert.equal(await page.isVisible('#error'), false);

        const first = (await state()).volumeId;
        await page.fill('#load-path', 'mricron/ch2bet.nii.gz');
        await page.click('#load-form button[type=submit]');
        const id = await waitFor(page, (v) => {
            const s = window.__surlens;
            return s.state.volumeId !== v && s.info?.id === s.state.volumeId ? s.state.volumeId : null;
        }, first, 30000, 'the loaded volume to show');
        const progress = await page.evaluate(() => window.__surlens.debug.progress);
        assert.ok(progress.length >= 1, 'no progress messages');
        assert.equal(progress[progress.length - 1].stage, 'done');
        assert.equal(progress[progress.length - 1].volume, id);
        await stillDigest(page);
        await waitFor(page, () => document.querySelectorAll('#volume-list [role=option]').length === 2,
            undefined, 10000, 'two volumes in the list');
        assert.match(await page.textContent('#volume-list'), /ch2bet\.nii\.gz/);
        await page.click(`#volume-list [data-id="${first}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, first, 10000, 'the first volume again');
        await stillDigest(page);
    });

    it('reopens the same view from a copied link', async () => {
        await drag3d(10, 20, 6, 3);
        await page.fill('#shift-value', '12');
        await page.locator('#shift-value').dispatchEvent('change');
        await page.locator('#gradient').check();
        await stillDigest(page);
        const link = await page.evaluate(() => window.__surlens.viewLink());
        const s0 = await state();
        const other = await viewer.browser.context.newPage();
        other.on('pageerror', (e) => viewer.pageErrors.push(e.message));
        try {
            await other.goto(link);
            await waitFor(other, () => window.__surlens.debug.lastUpdateId !== undefined, undefined, 20000,
                'the linked page to send its view');
            const s1 = await other.evaluate(() => JSON.parse(JSON.stringify(window.__surlens.state)));
            for (const k of ['position', 'focalPoint', 'viewUp']) {
                s1.camera[k].forEach((v, i) => assert.ok(Math.abs(v - s0.camera[k][i]) < 1e-2, `camera ${k}`));
            }
            assert.equal(s1.preset, s0.preset);
            assert.equal(s1.mode, s0.mode);
            assert.ok(Math.abs(s1.shift - s0.shift) < 1e-3 && Math.abs(s0.shift - 12) < 1, 'shift');
            assert.equal(s1.gradientOpacity, true);
            assert.deepEqual(s1.panes, s0.panes);
        } finally {
            await other.close();
        }
        await page.fill('#shift-value', '0');
        await page.locator('#shift-value').dispatchEvent('change');
        await page.locator('#gradient').uncheck();
        await stillDigest(page);
    });

    it('lists the shortcuts in a help overlay', async () => {
        await key('?');
        assert.ok(await page.isVisible('#help'));
        const text = await page.textContent('#help');
        for (const k of ['Reset camera', 'Shading', 'Gradient opacity', 'Layout', 'Anaglyph', 'Save']) {
            assert.ok(text.includes(k), `help lacks "${k}"`);
        }
        await shot('help.png');
        await page.keyboard.press('Escape');
        assert.equal(await page.isVisible('#help'), false);
        // The layout switch: 1x1 shows the 3-D view alone, at a larger size.
        const small = await page.evaluate(() => document.getElementById('view3d').width);
        await key('l');
        await waitFor(page, (w) => document.getElementById('view3d').width > w, small, 5000, 'the 1x1 layout');
        assert.equal(await page.isVisible('.pane-slice[data-slot="0"]'), false);
        await stillDigest(page);
        await key('l');
        await waitFor(page, (w) => document.getElementById('view3d').width === w, small, 5000, 'the 2x2 layout');
        await stillDigest(page);
    });

    it('reconnects after the daemon restarts and resumes frames', async () => {
        const before = await stillDigest(page);
        const cam = (await state()).camera;
        await viewer.daemon.stop('SIGKILL');
        await waitFor(page, () => !window.__surlens.connected, undefined, 10000, 'the page to notice');
        assert.match(await page.textContent('#conn'), /reconnecting/i);
        await sleep(500);
        await viewer.daemon.start();
        await waitFor(page, () => window.__surlens.connected && window.__surlens.reconnects >= 1,
            undefined, 15000, 'the page to reconnect');
        const again = await stillDigest(page);
        assert.ok(Number(again.frame.updateId) > Number(before.frame.updateId), 'no frame from the restarted daemon');
        assert.deepEqual((await state()).camera, cam, 'the view changed across the reconnect');
        assert.match(await page.textContent('#conn'), /^Connected/);
        // "Connected again" is news for a few seconds, then the bar says "Connected".
        await waitFor(page, () => document.getElementById('conn').textContent === 'Connected', undefined, 8000,
            '"Connected again" to clear');
        const d = meanAbsDiff(before.digest, again.digest);
        assert.ok(d < SAME, `the same view should give the same image after the restart (diff ${d.toFixed(2)})`);
        for (const pane of ['axial', 'coronal', 'sagittal']) await sliceDigest(page, pane);
    });
});
