// What a reader must be able to trust, in headless Chromium against the real daemon: no pane shows
// another volume's (or an older request's) pixels under the current labels, a stalled daemon is
// reported as such, projection modes bring their own presets, overlays stay readable and inside
// their pane, and the smaller promises (fine Shift, wheel-up towards the head, per-volume view
// memory, the mesh panel, Save PNG of the whole layout).

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    SLICES, loadVolume, meanAbsDiff, openViewer, pngSize, pressKey, screenshotDir, settle, sleep, sliceCanvas,
    sliceDigest, stillDigest, viewState, waitFor,
} from './helpers.mjs';

const A_PATH = 'mricron/ch2better.nii.gz';
const B_PATH = 'mricron/inia19-t1-brain.nii.gz';
const PANES = ['3d', ...SLICES];

const shots = screenshotDir();
let viewer;
let page;
const ids = {};

async function shot(name) {
    if (shots) await page.screenshot({ path: path.join(shots, name) });
}

const key = (k) => pressKey(page, k);
const state = () => viewState(page);
const view = (pane) => page.evaluate((p) => window.__surlens.paneView(p), pane);

// Every pane shows a decoded frame answering the newest request of the shown volume.
const settled = () => settle(page, { timeout: 60000, sliceTimeout: 30000 });

// 32x32 RGB digests of what the four canvases show now (frame and overlays, as on screen).
function canvasDigests() {
    return page.evaluate(() => {
        const out = {};
        const c = new OffscreenCanvas(32, 32);
        const ctx = c.getContext('2d', { willReadFrequently: true });
        for (const el of document.querySelectorAll('.pane')) {
            const name = el.dataset.pane === '3d' ? '3d' : window.__surlens.state.panes[Number(el.dataset.slot)];
            ctx.drawImage(el.querySelector('canvas'), 0, 0, 32, 32);
            const d = ctx.getImageData(0, 0, 32, 32).data;
            const rgb = [];
            for (let i = 0; i < d.length; i += 4) rgb.push(d[i], d[i + 1], d[i + 2]);
            out[name] = rgb;
        }
        return out;
    });
}

// Clicks volume `to` in the list while sampling every animation frame: the title and what each
// canvas shows. Returns the samples taken until every pane has settled on the new volume.
async function switchSampled(to) {
    await page.evaluate(() => {
        const s = { samples: [], on: true };
        window.__sampler = s;
        const c = new OffscreenCanvas(32, 32);
        const ctx = c.getContext('2d', { willReadFrequently: true });
        const tick = () => {
            if (!s.on) return;
            const sample = { t: performance.now(), title: document.getElementById('volume-title').textContent, panes: {} };
            for (const el of document.querySelectorAll('.pane')) {
                const name = el.dataset.pane === '3d' ? '3d' : window.__surlens.state.panes[Number(el.dataset.slot)];
                ctx.drawImage(el.querySelector('canvas'), 0, 0, 32, 32);
                const d = ctx.getImageData(0, 0, 32, 32).data;
                const rgb = [];
                for (let i = 0; i < d.length; i += 4) rgb.push(d[i], d[i + 1], d[i + 2]);
                sample.panes[name] = rgb;
                sample[`view-${name}`] = window.__surlens.paneView?.(name)?.volumeId ?? 'n/a';
            }
            s.samples.push(sample);
            requestAnimationFrame(tick);
        };
        requestAnimationFrame(tick);
    });
    await page.click(`#volume-list [data-id="${to}"]`);
    await waitFor(page, (v) => window.__surlens.info?.id === v, to, 20000, 'the other volume');
    await settled();
    await sleep(150);
    return page.evaluate(() => {
        window.__sampler.on = false;
        return window.__sampler.samples;
    });
}

describe('What a reader can trust', { timeout: 300000 }, () => {
    before(async () => {
        viewer = await openViewer({ name: 'trust', demo: `data/${A_PATH}` });
        ({ page } = viewer);
        ids.a = (await state()).volumeId;
        await settled();
        ids.b = await loadVolume(page, B_PATH, { timeout: 60000, what: 'the second volume to show' });
        await settled();
    });

    after(async () => {
        viewer?.daemon.proc?.kill('SIGCONT');
        await viewer?.close();
    });

    it('never shows the previous volume under the new volume\'s labels', async (t) => {
        const names = await page.evaluate(() => {
            return Object.fromEntries([...document.querySelectorAll('#volume-list [data-id]')]
                .map((b) => [b.dataset.id, b.querySelector('.name').textContent]));
        });
        const check = async (from, to) => {
            const ref = await canvasDigests();   // `from` on screen, settled
            const samples = await switchSampled(to);
            const labelled = samples.filter((s) => s.title.includes(names[to]));
            assert.ok(labelled.length >= 3, `only ${labelled.length} samples under the new title`);
            let closest = Infinity;
            let where = '';
            for (const s of labelled) {
                for (const p of PANES) {
                    const d = meanAbsDiff(ref[p], s.panes[p]);
                    if (d < closest) {
                        closest = d;
                        where = `${p} at ${(s.t - samples[0].t).toFixed(0)} ms, title "${s.title}"`;
                    }
                    assert.notEqual(s[`view-${p}`], from, `pane ${p} reports a frame of the previous volume`);
                }
            }
            t.diagnostic(`${names[from]} -> ${names[to]}: ${samples.length} samples, ${labelled.length} under the new title; ` +
                `closest to the old image: diff ${closest.toFixed(2)} (${where})`);
            // The old image with new overlays differs by well under 3; a blank pane or the new
            // volume's image by far more.
            assert.ok(closest > 3, `a pane showed the previous volume's image under the new title (${where}, diff ${closest.toFixed(2)})`);
            const after = await canvasDigests();
            for (const p of PANES) {
                assert.ok(meanAbsDiff(ref[p], after[p]) > 3, `pane ${p} looks the same on both volumes`);
                const v = await view(p);
                assert.equal(v.volumeId, to, `pane ${p} does not show the new volume at the end`);
                assert.equal(v.loading, '', `pane ${p} still says loading`);
            }
        };
        await check(ids.b, ids.a);
        await check(ids.a, ids.b);
    });

    it('says so when the daemon stalls, and clears it when frames resume', async (t) => {
        await settled();
        const before = await view('axial');
        const z0 = (await state()).centre[2];
        assert.match(await page.textContent('#conn'), /^Connected/);
        // The daemon answers the page's heartbeat ({"ping": {}} -> {"pong": {}}).
        assert.equal(await page.evaluate(() => window.__surlens.heartbeat), 'yes');
        const axial = await page.locator(sliceCanvas('axial')).boundingBox();
        await page.mouse.move(axial.x + axial.width / 2, axial.y + axial.height / 2);
        viewer.daemon.proc.kill('SIGSTOP');
        const stoppedAt = Date.now();
        try {
            for (let i = 0; i < 5; ++i) {
                await page.mouse.wheel(0, -100);   // up: towards the head
                await sleep(30);
            }
            await waitFor(page, () => window.__surlens.paneView('axial').stale
                && document.querySelector('.pane-slice[data-slot="0"]').classList.contains('stale')
                && /waiting for the server/i.test(document.getElementById('conn').textContent),
            undefined, 8000, 'the page to say it waits for the server');
            t.diagnostic(`marked stale ${Date.now() - stoppedAt} ms after SIGSTOP: "${await page.textContent('#conn')}"`);
            // No pong either: the daemon itself is silent, not just one slow frame.
            assert.match(await page.textContent('#conn'), /no answer for \d+ s/);
            const s = await state();
            const dz = await page.evaluate(() => Number(window.__surlens.info.spacing.z));
            assert.ok(Math.abs(s.centre[2] - z0 - 5 * dz) < 1e-6, `the wheel moved the requested slice by ${s.centre[2] - z0}`);
            const stalled = await view('axial');
            // The label stays with the image: the frame on screen is still the old slice.
            assert.deepEqual(stalled.left, before.left, 'the position label moved on without its image');
            assert.match(await page.textContent('.pane-slice[data-slot="0"] .pane-state'), /waiting/i);
            await shot('stalled-daemon.png');
        } finally {
            viewer.daemon.proc.kill('SIGCONT');
        }
        await waitFor(page, () => !window.__surlens.paneView('axial').stale
            && !document.querySelector('.pane.stale')
            && /^Connected/.test(document.getElementById('conn').textContent),
        undefined, 15000, 'the stale marks to clear');
        await sliceDigest(page, 'axial');
        const resumed = await view('axial');
        assert.notDeepEqual(resumed.left, before.left, 'the label did not follow the new frame');
        assert.match(resumed.left[0], /^S \d/, 'the axial label should name the superior position');
        assert.equal(await page.textContent('.pane-slice[data-slot="0"] .pane-state'), '');
    });

    it('gives each projection mode its own preset and groups presets by modality', async () => {
        await settled();
        const s0 = await state();
        assert.equal(s0.mode, 'BLEND_MODE_DVR');
        assert.equal(s0.preset, 'MR-Default');
        await key('2');
        assert.equal((await state()).preset, 'MR-MIP', 'MIP should bring MR-MIP');
        assert.equal(await page.inputValue('#preset'), 'MR-MIP');
        await stillDigest(page);
        await shot('mip-mr-preset.png');
        await key('3');
        assert.equal((await state()).preset, 'MR-MIP', 'MinIP should keep the projection preset');
        assert.ok(await page.isVisible('#mode-hint'), 'MinIP gives no hint');
        assert.match(await page.textContent('#mode-hint'), /black/i);
        assert.match(await page.textContent('#mode-hint'), /crop/i);
        await key('1');
        assert.equal((await state()).preset, 'MR-Default', 'DVR should bring back its own preset');
        assert.equal(await page.isVisible('#mode-hint'), false);
        // A DVR preset chosen by hand comes back after a projection.
        await page.selectOption('#preset', 'MR-Angio');
        await key('2');
        assert.equal((await state()).preset, 'MR-MIP');
        await key('1');
        assert.equal((await state()).preset, 'MR-Angio');
        await page.selectOption('#preset', 'MR-Default');
        await stillDigest(page);
        // Grouped by modality: MR presets fit this MR volume, CT presets are marked as for CT.
        const groups = await page.evaluate(() => [...document.querySelectorAll('#preset optgroup')].map((g) => ({
            label: g.label, fits: g.dataset.fits,
            options: [...g.querySelectorAll('option')].map((o) => ({ value: o.value, text: o.textContent })),
        })));
        const fit = groups.find((g) => g.fits === 'true');
        const other = groups.find((g) => g.fits === 'false');
        assert.ok(fit && other, `presets are not grouped: ${JSON.stringify(groups)}`);
        assert.ok(fit.options.every((o) => o.value.startsWith('MR-')), 'a CT preset is offered as fitting MR');
        assert.ok(other.options.length > 0 && other.options.every((o) => o.value.startsWith('CT-') && /for CT/.test(o.text)),
            'the CT presets are not marked');
        assert.match(other.label, /CT/);
        assert.equal(groups[0].fits, 'true', 'the fitting presets should come first');
    });

    it('keeps the smaller promises: Shift, scrolling, mesh panel, view memory, Save PNG', async (t) => {
        await settled();
        const info = await page.evaluate(() => window.__surlens.info.histogram);
        const range = Number(info.hi) - Number(info.lo);
        // Shift: fine near the middle, exact in the field, reset by "Back to preset".
        await page.locator('#shift').fill('0.1');
        const fine = (await state()).shift;
        assert.ok(Math.abs(fine) > 0 && Math.abs(fine) <= 0.011 * range, `10 % of the half-travel moved the preset by ${fine}`);
        await page.fill('#shift-value', '12');
        await page.locator('#shift-value').dispatchEvent('change');
        assert.equal((await state()).shift, 12);
        assert.ok(Math.abs(Number(await page.inputValue('#shift')) - Math.sqrt(12 / range)) < 1e-3);
        await page.click('#tf-reset');
        assert.equal((await state()).shift, 0, '"Back to preset" kept the shift');
        assert.equal(Number(await page.inputValue('#shift-value')), 0);

        // Up goes towards the head: ↑ one slice, PageUp ten.
        const z0 = (await state()).centre[2];
        await page.focus('.pane-slice[data-slot="0"] canvas');
        await page.keyboard.press('ArrowUp');
        await page.keyboard.press('PageUp');
        const z1 = (await state()).centre[2];
        const step = await page.evaluate(() => Number(window.__surlens.info.spacing.z));
        assert.ok(Math.abs(z1 - z0 - 11 * step) < 1e-6, `↑ and PageUp moved z by ${z1 - z0}, not +${11 * step}`);
        await page.keyboard.press('PageDown');
        await page.keyboard.press('ArrowDown');
        await sliceDigest(page, 'axial');

        // The mesh panel: tidy numbers, and nothing of the previous volume after a switch.
        await page.click('#mesh-details > summary');
        const hint = await page.textContent('#mesh-hint');
        assert.doesNotMatch(hint, /\d\.\d{7,}/, `untidy range in "${hint}"`);
        const iso = await page.inputValue('#mesh-iso');
        assert.ok(iso.replace(/^-?\d*\.?/, '').length <= 3, `untidy iso-value ${iso}`);
        await page.fill('#mesh-iso', '-99999');
        await page.click('#mesh-go');
        await waitFor(page, () => /outside the data range/.test(document.getElementById('mesh-status').textContent),
            undefined, 5000, 'the mesh refusal');

        // Per-volume view memory: a rotated camera and a new W/L come back after a switch.
        const box = await page.locator('#view3d').boundingBox();
        await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
        await page.mouse.down();
        await page.mouse.move(box.x + box.width / 2 + 60, box.y + box.height / 2 + 20, { steps: 6 });
        await page.mouse.up();
        const axial = await page.locator(sliceCanvas('axial')).boundingBox();
        await page.mouse.move(axial.x + axial.width / 2, axial.y + axial.height / 2);
        await page.mouse.down({ button: 'right' });
        await page.mouse.move(axial.x + axial.width / 2 - 40, axial.y + axial.height / 2 + 30, { steps: 4 });
        await page.mouse.up({ button: 'right' });
        await settled();
        const mine = await state();
        const other = mine.volumeId === ids.a ? ids.b : ids.a;
        await page.click(`#volume-list [data-id="${other}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, other, 20000, 'the other volume');
        assert.equal(await page.textContent('#mesh-status'), '', 'the mesh panel kept the previous volume\'s result');
        assert.equal(await page.evaluate(() => window.__surlens.mesh), null);
        await settled();
        await page.click(`#volume-list [data-id="${mine.volumeId}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, mine.volumeId, 20000, 'the first volume again');
        await settled();
        const back = await state();
        assert.deepEqual(back.camera, mine.camera, 'the camera was not remembered');
        assert.equal(back.window, mine.window, 'the window was not remembered');
        assert.equal(back.level, mine.level, 'the level was not remembered');
        assert.deepEqual(back.centre, mine.centre, 'the crosshair was not remembered');

        // Save PNG: the whole layout with its labels, by default.
        assert.equal(await page.inputValue('#save-what'), 'layout');
        const [download] = await Promise.all([page.waitForEvent('download', { timeout: 10000 }), page.click('#save')]);
        assert.match(download.suggestedFilename(), /^surlens-.*-layout\.png$/);
        const buf = fs.readFileSync(await download.path());
        const size = pngSize(buf);
        const expect = await page.evaluate(() => {
            const r = document.getElementById('viewer').getBoundingClientRect();
            return { width: Math.round(r.width), height: Math.round(r.height) };
        });
        assert.equal(size.width, expect.width);
        assert.ok(size.height > expect.height, 'no title strip above the panes');
        // The axial pane in the saved picture is the axial canvas as shown, overlays included.
        const diff = await page.evaluate(async (b64) => {
            const bytes = Uint8Array.from(atob(b64), (ch) => ch.charCodeAt(0));
            const img = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
            const vr = document.getElementById('viewer').getBoundingClientRect();
            const canvas = document.querySelector('.pane-slice[data-slot="0"] canvas');
            const cr = canvas.getBoundingClientRect();
            const strip = img.height - Math.round(vr.height);
            const dig = (src, sx, sy, sw, sh) => {
                const c = new OffscreenCanvas(32, 32);
                const ctx = c.getContext('2d');
                ctx.drawImage(src, sx, sy, sw, sh, 0, 0, 32, 32);
                return ctx.getImageData(0, 0, 32, 32).data;
            };
            const a = dig(img, cr.left - vr.left, cr.top - vr.top + strip, cr.width, cr.height);
            const b = dig(canvas, 0, 0, canvas.width, canvas.height);
            let s = 0;
            for (let i = 0; i < a.length; ++i) if (i % 4 !== 3) s += Math.abs(a[i] - b[i]);
            return s / (a.length * 0.75);
        }, buf.toString('base64'));
        t.diagnostic(`layout PNG ${size.width}x${size.height}; axial region vs canvas: diff ${diff.toFixed(2)}`);
        assert.ok(diff < 2, `the saved layout's axial pane is not what the page shows (diff ${diff.toFixed(2)})`);
        if (shots) fs.copyFileSync(await download.path(), path.join(shots, 'saved-layout.png'));
    });

    it('keeps overlay labels readable over bright tissue and inside the pane at every size', async (t) => {
        // A window/level that paints every voxel white: labels without a backing would vanish.
        const axial = page.locator(sliceCanvas('axial'));
        for (let i = 0; i < 3; ++i) {
            const b = await axial.boundingBox();
            await page.mouse.move(b.x + b.width - 5, b.y + b.height - 5);
            await page.mouse.down({ button: 'right' });
            await page.mouse.move(b.x + 5, b.y + 5, { steps: 5 });
            await page.mouse.up({ button: 'right' });
        }
        const wl = await state();
        const lo = await page.evaluate(() => Number(window.__surlens.info.histogram.lo));
        assert.ok(wl.level + wl.window / 2 < lo, `W/L ${wl.window}/${wl.level} does not paint everything white`);
        for (const [width, height] of [[720, 520], [1200, 760], [1920, 1200]]) {
            await page.setViewportSize({ width, height });
            await waitFor(page, (w) => {
                const c = document.getElementById('view3d');
                return Math.abs(c.width - Math.round(c.getBoundingClientRect().width)) <= 1 && c.width > 0 && window.innerWidth === w;
            }, width, 5000, 'the canvases to follow the window');
            await sleep(300);
            await settled();
            for (const p of SLICES) {
                const res = await page.evaluate((name) => {
                    const v = window.__surlens.paneView(name);
                    const el = [...document.querySelectorAll('.pane-slice')].find((e) => window.__surlens.state.panes[Number(e.dataset.slot)] === name);
                    const c = el.querySelector('canvas');
                    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                    const lum = (x, y) => {
                        const i = 4 * (y * c.width + x);
                        return 0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2];
                    };
                    const boxes = v.boxes.map((b) => {
                        let ring = 0;
                        let n = 0;
                        let peak = 0;
                        for (let x = b.x + 1; x < b.x + b.w - 1; ++x) {
                            for (const y of [b.y + 1, b.y + b.h - 2]) { ring = Math.max(ring, lum(x, y)); n++; }
                        }
                        for (let y = b.y; y < b.y + b.h; ++y) for (let x = b.x; x < b.x + b.w; ++x) peak = Math.max(peak, lum(x, y));
                        return { ...b, ring, peak, n };
                    });
                    // The image under the labels: the middle of the pane.
                    return { boxes, w: c.width, h: c.height, centre: lum(c.width >> 1, c.height >> 1) + lum((c.width >> 1) + 12, c.height >> 1) };
                }, p);
                assert.ok(res.centre > 400, `the ${p} slice is not white under this W/L`);
                assert.ok(res.boxes.length >= 6, `${p}: only ${res.boxes.length} labels (letters, position, W/L)`);
                for (const b of res.boxes) {
                    const where = `${p} at ${width}x${height}: "${b.text}" ${b.x},${b.y} ${b.w}x${b.h} in ${res.w}x${res.h}`;
                    assert.ok(b.x >= 0 && b.y >= 0 && b.x + b.w <= res.w && b.y + b.h <= res.h, `outside the pane: ${where}`);
                    assert.ok(b.ring < 110, `no dark backing (ring luminance ${b.ring.toFixed(0)}): ${where}`);
                    assert.ok(b.peak > 180, `text not bright on its backing: ${where}`);
                }
                for (let i = 0; i < res.boxes.length; ++i) {
                    for (let j = i + 1; j < res.boxes.length; ++j) {
                        const a = res.boxes[i];
                        const b = res.boxes[j];
                        const hit = a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;
                        assert.ok(!hit, `${p} at ${width}x${height}: "${a.text}" overlaps "${b.text}" in ${res.w}x${res.h}: ${JSON.stringify(res.boxes.map(({ x, y, w, h, text }) => ({ x, y, w, h, text })))}`);
                    }
                }
            }
            if (width === 720) await shot('overlays-small.png');
            if (width === 1920) await shot('overlays-large.png');
            t.diagnostic(`${width}x${height}: labels inside, backed and apart in every slice pane`);
        }
        await page.setViewportSize({ width: 1200, height: 760 });
    });
});
