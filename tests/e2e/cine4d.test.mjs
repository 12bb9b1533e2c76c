// Cine and 4-D volumes in headless Chromium against the real daemon (issue 16): a 4-D NIfTI the
// test writes (a sphere that grows from frame to frame) loaded through the page's Load form, which
// loads every frame; the list showing the frames as one entry; the Frames control stepping and
// playing them in the 3-D view and the slice panes with the view kept (camera, W/L, transfer
// function), no pane blanked and every label naming the frame its pixels are of; the view link and
// the per-volume memory bringing the frame back; a frame loaded alone offering no dead control.
// Screenshots go to $SURLENS_E2E_SCREENSHOTS when it is set (docs/screenshots/ for the docs).

import assert from 'node:assert/strict';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    SLICES, loadVolume, meanAbsDiff, openViewer, planePixel, pressKey, screenshotDir, settle, sleep, sliceCanvas,
    viewLinkFor, viewState, voxelLps, waitFor, writeNifti4d,
} from './helpers.mjs';

const shots = screenshotDir();

// beating.nii: 24 × 24 × 24 voxels of 1 mm, 5 frames. Frame t is a sphere of radius 4 + 1.5 t mm
// about the volume's centre (voxel 11.5, 11.5, 11.5), 250 at its centre falling to 120 at its
// surface, 0 outside: each frame's voxels differ.
const DIMS = [24, 24, 24];
const FRAMES = 5;
const MID = 11.5;
const radius = (t) => 4 + 1.5 * t;
function beat(i, j, k, t) {
    const d = Math.hypot(i - MID, j - MID, k - MID);
    const r = radius(t);
    return d <= r ? Math.round(120 + 130 * (1 - d / r)) : 0;
}
// alone.nii: 3 frames of a cube of 60 + 60 t with a half-side of 3 + 2 t voxels.
const cube = (i, j, k, t) => ([i, j, k].every((x) => Math.abs(x - MID) <= 3 + 2 * t) ? 60 + 60 * t : 0);

// The point the slice and probe checks look at: voxel column (17, 12), in the axial plane through
// the centre (k = 11.5, halfway between two layers that hold the same values). 5.5 mm from the
// centre: outside the spheres of frames 1 and 2 (radii 4, 5.5), inside those of frames 3 to 5.
const Q = [17, 12];
const qValue = (t) => beat(Q[0], Q[1], 11, t);

let viewer;
let page;
const ids = { frames: [] };
const hook = (fn, arg) => page.evaluate(fn, arg);
const state = () => viewState(page);
const frames = () => hook(() => window.__surlens.frames());

const key = (k) => pressKey(page, k);
const settled = (timeout = 90000) => settle(page, { timeout });

// Waits until the page shows frame t (0-based) of beating.nii and every pane has its frame.
async function atFrame(t) {
    await waitFor(page, (id) => window.__surlens.info?.id === id && window.__surlens.state.volumeId === id,
        ids.frames[t], 60000, `frame ${t + 1}`);
    await settled();
}

// Records, on every animation frame, what each pane shows: the frame its labels name, whether a
// pane is blank or says "Loading…", and (with `digests`) the pixels drawn.
async function startSampling(digests = false) {
    await hook((withDigests) => {
        const s = window.__surlens;
        const seen = { on: true, samples: [], blank: [] };
        window.__framesSeen = seen;
        const frameOf = (lines) => {
            const m = /frame (\d+)\/\d+/.exec(lines.join(' | '));
            return m ? Number(m[1]) : 0;
        };
        const tick = () => {
            const at = { shown: s.frames().frame };
            for (const n of ['3d', 'axial', 'coronal', 'sagittal']) {
                const v = s.paneView(n);
                if (v.loading || !v.volumeId) seen.blank.push(`${n}: ${v.loading || 'no frame'}`);
                at[n] = frameOf(v.left);
            }
            if (withDigests) {
                at.d3 = s.shown3dDigest();
                at.dAx = s.shownDigest('axial');
            }
            const last = seen.samples[seen.samples.length - 1];
            if (!last || ['shown', '3d', 'axial', 'coronal', 'sagittal'].some((k) => last[k] !== at[k])) seen.samples.push(at);
            if (seen.on) requestAnimationFrame(tick);
        };
        requestAnimationFrame(tick);
    }, digests);
}
async function stopSampling() {
    return hook(() => {
        window.__framesSeen.on = false;
        return window.__framesSeen;
    });
}

// The view state a view link holds (js/state.js encodeHash's fields).
const linkState = (link) => JSON.parse(Buffer.from(link.split('#s=')[1], 'base64url').toString('utf8'));

// A value as the pane's header writes it (js/tf_editor.js fmt).
const fmt = (x) => (Math.abs(x) >= 1000 ? x.toFixed(0) : Math.abs(x) >= 10 ? x.toFixed(1) : x.toFixed(2));

// The index of the reference digest nearest to `d`.
function nearest(d, refs) {
    let best = -1;
    let bestDiff = Infinity;
    refs.forEach((r, i) => {
        const diff = meanAbsDiff(d, r);
        if (diff < bestDiff) {
            best = i;
            bestDiff = diff;
        }
    });
    return best;
}

// What the steps test found per frame, for the later tests.
const refs = { d3: [], dAx: [], camera: null, wl: null };

describe('Cine and 4-D', { timeout: 900000 }, () => {
    before(async () => {
        viewer = await openViewer({
            name: 'cine4d', readyTimeout: 120000,
            data: (dir) => {
                writeNifti4d(path.join(dir, 'beating.nii'), { dims: [...DIMS, FRAMES], values: beat });
                writeNifti4d(path.join(dir, 'alone.nii'), { dims: [...DIMS, 3], values: cube });
            },
        });
        ({ page } = viewer);
        ids.demo = (await state()).volumeId;
        await settled();
    });

    after(async () => {
        await viewer?.close();
    });

    it('shows no Frames control for a 3-D volume', async () => {
        assert.equal(await page.isHidden('#frames'), true, 'a 3-D volume shows the Frames control');
        assert.equal(await page.isHidden('#frames-alone'), true);
        const f = await frames();
        assert.deepEqual([f.group, f.count, f.frames, f.playing], ['', 1, 1, false]);
        assert.equal((await state()).frame, null);
        const label = (await hook(() => window.__surlens.shown3dLabels()))[0];
        assert.doesNotMatch(label, /frame/, `the 3-D label of a 3-D volume names a frame: ${label}`);
        const link = await hook(() => window.__surlens.viewLink());
        assert.equal(linkState(link).fr, undefined, 'the view link of a 3-D volume has a frame');
    });

    it('loads every frame of a 4-D file with the Load form and lists them as one entry', async (t) => {
        const t0 = Date.now();
        const first = await loadVolume(page, 'beating.nii');
        assert.deepEqual(await hook(() => window.__surlens.debug.loadRequest), { path: 'beating.nii', frame: 0, allFrames: true });
        await waitFor(page, (n) => window.__surlens.frames().count === n, FRAMES, 30000, 'the five frames listed');
        const f = await frames();
        ids.frames = f.ids;
        ids.group = f.group;
        assert.equal(f.ids.length, FRAMES);
        assert.equal(new Set(f.ids).size, FRAMES, 'the frames are not five volumes');
        assert.equal(first, f.ids[0], 'the load did not open frame 1');
        assert.equal(f.group, f.ids[0], 'the group is not named by its frame 0');
        assert.deepEqual([f.index, f.frame, f.frames, f.playing], [0, 0, FRAMES, false]);
        // One entry for the five frames, beside the demo volume.
        const entries = await page.locator('#volume-list button').allTextContents();
        assert.equal(entries.length, 2, `the list: ${entries.join(' | ')}`);
        const entry = page.locator(`#volume-list button[data-group="${ids.group}"]`);
        assert.match(await entry.textContent(), /^beating\.nii · 5 frames/);
        assert.equal(await entry.getAttribute('aria-selected'), 'true');
        // The Frames control, and the frame in every label.
        assert.equal(await page.isVisible('#frames'), true);
        assert.equal(await page.textContent('#frames-out'), 'frame 1 / 5');
        assert.equal(await page.getAttribute('#frames-slider', 'max'), '5');
        assert.equal(await page.inputValue('#frames-fps'), '5');
        await settled();
        assert.deepEqual(await hook(() => window.__surlens.shown3dLabels()), ['DVR · MR-Default · frame 1/5']);
        for (const p of SLICES) {
            const left = (await hook((n) => window.__surlens.paneView(n), p)).left;
            assert.equal(left[0], 'frame 1/5', `${p}: ${left.join(' | ')}`);
        }
        assert.match(await page.textContent('#volume-title'), /^beating\.nii · frame 1\/5 — 24 × 24 × 24/);
        t.diagnostic(`beating.nii: 5 frames loaded and shown in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
    });

    it('steps the frames: the daemon renders each frame, the view stays as it is', async (t) => {
        // A view of our own: the camera turned and zoomed, W 255 L 127.5 (grey = value).
        const box3d = await page.locator('#view3d').boundingBox();
        await page.mouse.move(box3d.x + box3d.width / 2, box3d.y + box3d.height / 2);
        await page.mouse.down();
        await page.mouse.move(box3d.x + box3d.width / 2 + 40, box3d.y + box3d.height / 2 + 25, { steps: 5 });
        await page.mouse.up();
        await page.mouse.wheel(0, -300);
        await page.fill('#wl-window', '255');
        await page.fill('#wl-level', '127.5');
        await page.press('#wl-level', 'Enter');
        await settled();
        const info = await hook(() => window.__surlens.info);
        const P = voxelLps(info, Q[0], Q[1], 11.5);
        const plane = await hook(() => window.__surlens.slicePlane('axial'));
        assert.ok(Math.abs(plane.centre[2] - P[2]) < 1e-9, `the axial plane is at z ${plane.centre[2]}, not ${P[2]}`);
        const { width, height } = await hook(() => window.__surlens.paneView('axial'));
        const px = planePixel(plane, P, width, height).map(Math.round);
        // The cursor over that point: the pane's header shows the value under it (a probe).
        const box = await page.locator(sliceCanvas('axial')).boundingBox();
        const css = planePixel(plane, P, box.width, box.height);
        await page.mouse.move(box.x + css[0], box.y + css[1]);
        await startSampling(false);
        const got = [];
        // Frames 1 → 5 with `.`, from 5 round to 1, then back to 5 with `,`; then the buttons.
        const keys = ['', '.', '.', '.', '.'];
        for (let f = 0; f < FRAMES; ++f) {
            if (keys[f]) await key(keys[f]);
            await atFrame(f);
            const probe = await waitFor(page, (id) => {
                const r = window.__surlens.debug.probe;
                return r && r.volumeId === id ? r : null;
            }, ids.frames[f], 30000, `the value under the cursor on frame ${f + 1}`);
            const s = await hook(() => {
                const x = window.__surlens;
                return {
                    camera: x.camera(), wl: [x.state.window, x.state.level], scene: x.debug.lastScene,
                    slice: x.lastSlice('axial'), label3d: x.shown3dLabels(), views: ['axial', 'coronal', 'sagittal'].map((n) => x.paneView(n).left),
                    frames: x.frames(), readout: document.querySelector('.pane-slice[data-slot="0"] .pane-probe').textContent,
                    out: document.querySelector('#frames-out').textContent, slider: document.querySelector('#frames-slider').value,
                };
            });
            const pixel = (await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', [px]]))[0];
            got.push({ ...s, probe, pixel, d3: await hook(() => window.__surlens.digest('3d')), dAx: await hook(() => window.__surlens.digest('axial')) });
            if (shots && f === 2) {
                // Frame 3 of 5, the Frames control in sight, the load's toasts gone.
                await page.locator('section[aria-labelledby="h-volumes"]').scrollIntoViewIfNeeded();
                await waitFor(page, () => document.querySelector('#toast').hidden, undefined, 10000, 'the toast to go');
                await page.screenshot({ path: path.join(shots, 'cine-4d.png') });
            }
        }
        for (let f = 0; f < FRAMES; ++f) {
            const g = got[f];
            const label = `frame ${f + 1}/5`;
            assert.equal(g.frames.index, f);
            assert.equal(g.out, `frame ${f + 1} / 5`);
            assert.equal(g.slider, String(f + 1));
            assert.deepEqual(g.label3d, [`DVR · MR-Default · ${label}`]);
            g.views.forEach((left, n) => assert.equal(left[0], label, `${SLICES[n]} on frame ${f + 1}: ${left.join(' | ')}`));
            // The daemon was asked for this frame's voxels, and answered with them.
            assert.equal(g.scene.volumeId, ids.frames[f]);
            assert.equal(g.slice.volumeId, ids.frames[f]);
            assert.equal(Number(g.probe.value ?? 0), qValue(f), `the voxel under the cursor on frame ${f + 1}`);
            assert.equal(g.readout.trim(), `${fmt(qValue(f))} · ${label}`, `the readout on frame ${f + 1}`);
            // Grey = value (W 255 L 127.5): background on frames 1 and 2, the sphere from frame 3 on.
            const grey = g.pixel.frame[0];
            if (qValue(f) === 0) assert.ok(grey <= 10, `frame ${f + 1}: ${grey} at the point outside the sphere`);
            else assert.ok(Math.abs(grey - qValue(f)) <= 8, `frame ${f + 1}: ${grey} at the point, its voxel is ${qValue(f)}`);
            // Everything of the view stays.
            assert.deepEqual(g.camera, got[0].camera, `the camera moved on frame ${f + 1}`);
            assert.deepEqual(g.scene.camera, got[0].scene.camera);
            assert.deepEqual(g.wl, [255, 127.5], `W/L on frame ${f + 1}`);
            assert.deepEqual([g.slice.window, g.slice.level], [255, 127.5]);
            assert.deepEqual(g.scene.transferFunction, got[0].scene.transferFunction, `the transfer function changed on frame ${f + 1}`);
            if (f > 0) {
                const diff = meanAbsDiff(g.d3, got[f - 1].d3);
                assert.ok(diff > 0.5, `the 3-D frames ${f} and ${f + 1} look the same (${diff.toFixed(2)})`);
                assert.ok(meanAbsDiff(g.dAx, got[f - 1].dAx) > 0.5, `the axial frames ${f} and ${f + 1} look the same`);
            }
        }
        assert.ok(got[2].pixel.frame[0] < got[3].pixel.frame[0] && got[3].pixel.frame[0] < got[4].pixel.frame[0],
            'the point does not get brighter as the sphere grows');
        // Explicit points, the same for every frame (the group's frame 0 as the daemon fitted it).
        assert.ok(got[0].scene.transferFunction.opacity?.length >= 2, 'the preset is not sent as points');
        refs.d3 = got.map((g) => g.d3);
        refs.dAx = got.map((g) => g.dAx);
        refs.camera = got[0].camera;
        refs.wl = got[0].wl;

        // Round the loop: from 5 on to 1, back to 5, and with the buttons.
        await key('.');
        await atFrame(0);
        await key(',');
        await atFrame(4);
        await page.click('#frames-prev');
        await atFrame(3);
        await page.click('#frames-next');
        await atFrame(4);
        await page.$eval('#frames-slider', (el) => {
            el.value = '2';
            el.dispatchEvent(new Event('input', { bubbles: true }));
        });
        await atFrame(1);
        // Two steps faster than the daemon answers: whatever arrives for the frame in between is
        // dropped or shown with its own labels, and the panes end on the last frame asked for.
        const dropped0 = (await hook(() => window.__surlens.debug.dropped)) ?? 0;
        await key('.');
        await sleep(30);
        await key('.');
        await atFrame(3);
        const dropped = ((await hook(() => window.__surlens.debug.dropped)) ?? 0) - dropped0;
        const seen = await stopSampling();
        assert.deepEqual(seen.blank, [], 'a pane was blanked while the frame changed');
        // Every label named the frame shown or the one just before (its frame still on screen).
        for (const s of seen.samples) {
            for (const n of ['3d', ...SLICES]) assert.ok(s[n] >= 1 && s[n] <= FRAMES, `${n} without a frame label: ${JSON.stringify(s)}`);
        }
        t.diagnostic(`frames 1–5: the value under the cursor ${got.map((g) => Number(g.probe.value ?? 0)).join(', ')}, the axial pixel there ` +
            `${got.map((g) => g.pixel.frame[0]).join(', ')}; 3-D frames differ from the previous by ` +
            `${got.slice(1).map((g, f) => meanAbsDiff(g.d3, got[f].d3).toFixed(1)).join(', ')}; ${dropped} frames dropped by the quick steps`);
    });

    it('plays the frames in a loop, each shown in every pane before the next, and pauses', async (t) => {
        await page.mouse.move(5, 5);   // away from the panes
        await startSampling(true);
        const t0 = Date.now();
        await key('f');
        const p0 = await frames();
        assert.equal(p0.playing, true);
        assert.equal(p0.fps, 5);
        assert.equal(await page.getAttribute('#frames-play', 'aria-pressed'), 'true');
        assert.match(await page.textContent('#frames-play'), /^Pause/);
        // Round the loop: from frame 4 (index 3) through 5, 1, 2, 3, 4, 5 and on to 1 again.
        await waitFor(page, () => {
            const seq = window.__framesSeen.samples.map((s) => s.shown).filter((v, i, a) => i === 0 || v !== a[i - 1]);
            const five = seq.lastIndexOf(4);
            return five > 0 && seq.indexOf(4) < five && seq.slice(five).includes(0);
        }, undefined, 60000, 'play to loop twice past frame 5');
        const tLoop = Date.now();
        await key('f');
        const p1 = await frames();
        assert.equal(p1.playing, false);
        assert.equal(await page.getAttribute('#frames-play', 'aria-pressed'), 'false');
        assert.match(await page.textContent('#frames-play'), /^Play/);
        const seen = await stopSampling();
        await sleep(1000);
        assert.equal((await frames()).frame, p1.frame, 'the frames went on after Pause');
        assert.deepEqual(seen.blank, [], 'a pane was blanked while the frames played');
        // One frame at a time round the loop, and each pane drew each frame (its labels say which)
        // before the next step.
        for (const n of ['shown', '3d', ...SLICES]) {
            const seq = seen.samples.map((s) => s[n]).filter((v, i, a) => i === 0 || v !== a[i - 1]);
            const base = n === 'shown' ? 0 : 1;
            for (let i = 1; i < seq.length; ++i) {
                assert.equal(seq[i], base + ((seq[i - 1] - base + 1) % FRAMES), `${n}: frame ${seq[i - 1]} then ${seq[i]} (${seq.join(' ')})`);
            }
            assert.ok(new Set(seq).size === FRAMES, `${n} did not show all five frames: ${seq.join(' ')}`);
        }
        // The pixels of every sample are those of the frame its labels name.
        let checked = 0;
        let own = 0;           // the largest difference from the still of the frame the label names
        let other = Infinity;  // the smallest from another frame's
        for (const s of seen.samples) {
            if (s.d3 && s['3d']) {
                assert.equal(nearest(s.d3, refs.d3), s['3d'] - 1, `the 3-D pane says frame ${s['3d']} over another frame's pixels`);
                refs.d3.forEach((r, i) => {
                    if (i === s['3d'] - 1) own = Math.max(own, meanAbsDiff(s.d3, r));
                    else other = Math.min(other, meanAbsDiff(s.d3, r));
                });
                checked += 1;
            }
            if (s.dAx && s.axial) assert.equal(nearest(s.dAx, refs.dAx), s.axial - 1, `the axial pane says frame ${s.axial} over another frame's pixels`);
        }
        const steps = p1.steps;
        const rate = steps / ((tLoop - t0) / 1000);
        assert.ok(steps >= FRAMES + 2, `${steps} steps`);
        assert.ok(rate <= 5 * 1.25, `played ${rate.toFixed(1)} frames/s at a set 5`);
        assert.equal((await state()).camera.position.join(), refs.camera.position.join(), 'playing moved the camera');
        t.diagnostic(`${steps} steps in ${((tLoop - t0) / 1000).toFixed(1)} s (${rate.toFixed(1)} frames/s at a set 5), ` +
            `${seen.samples.length} samples, ${checked} 3-D pictures matched to their label's frame (at most ` +
            `${own.toFixed(2)} from its still, at least ${other.toFixed(2)} from another frame's)`);
    });

    it('brings the frame back from the view link, and from the link of another frame', async (t) => {
        // On to frame 4 of 5.
        const from = (await frames()).index;
        for (let i = 0; i < (3 - from + FRAMES) % FRAMES; ++i) await key('.');
        await atFrame(3);
        await sleep(600);   // the address bar follows after 400 ms
        const link = await hook(() => window.__surlens.viewLink());
        const compact = linkState(link);
        assert.equal(compact.fr, 3, 'the view link has no frame');
        assert.equal(compact.v, ids.frames[3]);
        const other = await viewer.browser.context.newPage();
        try {
            for (const [what, url] of [['the view link', link],
                ['a link naming frame 1 with fr 3', viewLinkFor(viewer.daemon.url, { ...compact, v: ids.frames[0] })]]) {
                await other.goto('about:blank');
                await other.goto(url);
                await waitFor(other, (id) => window.__surlens.info?.id === id, ids.frames[3], 60000, `frame 4 from ${what}`);
                const sPage = page;
                page = other;
                try {
                    await settled();
                    const f = await frames();
                    assert.deepEqual([f.index, f.frame, f.count, f.group], [3, 3, FRAMES, ids.group], what);
                    assert.deepEqual(await hook(() => window.__surlens.shown3dLabels()), ['DVR · MR-Default · frame 4/5']);
                    assert.equal(await page.textContent('#frames-out'), 'frame 4 / 5');
                    const s = await state();
                    assert.deepEqual([s.window, s.level], refs.wl, `W/L from ${what}`);
                    s.camera.position.forEach((v, a) => assert.ok(Math.abs(v - refs.camera.position[a]) < 1e-2, `camera from ${what}`));
                    const d3 = await hook(() => window.__surlens.digest('3d'));
                    assert.equal(nearest(d3, refs.d3), 3, `${what}: the 3-D pane shows another frame`);
                    t.diagnostic(`${what}: frame 4/5, 3-D picture within ${meanAbsDiff(d3, refs.d3[3]).toFixed(2)} of the first page's`);
                } finally {
                    page = sPage;
                }
            }
        } finally {
            await other.close();
        }
    });

    it('keeps the view of the frames under their group: another volume and back', async () => {
        const before = await state();
        await page.click(`#volume-list button[data-id="${ids.demo}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.demo, 60000, 'the demo volume');
        await settled();
        assert.equal(await page.isHidden('#frames'), true, 'a 3-D volume shows the Frames control');
        assert.equal((await state()).frame, null);
        assert.doesNotMatch((await hook(() => window.__surlens.shown3dLabels()))[0], /frame/);
        await page.click(`#volume-list button[data-group="${ids.group}"]`);
        await atFrame(3);
        const back = await state();
        assert.deepEqual(back.camera, before.camera, 'the camera of the frames is not back');
        assert.deepEqual([back.window, back.level], [before.window, before.level]);
        assert.equal((await frames()).index, 3);
        // A click on the entry of the frames shown changes nothing.
        await page.click(`#volume-list button[data-group="${ids.group}"]`);
        await sleep(300);
        assert.equal((await frames()).index, 3);
    });

    it('keeps a measurement across frames and measures an ellipse again on each', async (t) => {
        await atFrame(3);
        const info = await hook(() => window.__surlens.info);
        const plane = await hook(() => window.__surlens.slicePlane('axial'));
        const box = await page.locator(sliceCanvas('axial')).boundingBox();
        const at = (P) => {
            const [x, y] = planePixel(plane, P, box.width, box.height);
            return [box.x + x, box.y + y];
        };
        // A 3 × 3 mm ellipse about the centre of the spheres, in the axial pane.
        const c = voxelLps(info, MID, MID, MID);
        const corner = (s) => c.map((v, a) => v + s * 3 * (plane.right[a] + plane.up[a]));
        await key('o');
        const [x0, y0] = at(corner(-1));
        const [x1, y1] = at(corner(1));
        await page.mouse.move(x0, y0);
        await page.mouse.down();
        await page.mouse.move((x0 + x1) / 2, (y0 + y1) / 2, { steps: 3 });
        await page.mouse.move(x1, y1, { steps: 3 });
        await page.mouse.up();
        await key('Escape');
        const statsOn = (f) => waitFor(page, (id) => {
            const m = window.__surlens.measurements();
            return m.length === 1 && m[0].stats && window.__surlens.roiRequest?.volumeId === id ? m[0] : null;
        }, ids.frames[f], 30000, `the ellipse measured on frame ${f + 1}`);
        const on4 = await statsOn(3);
        await key('.');
        await atFrame(4);
        const on5 = await statsOn(4);
        assert.deepEqual(on5.points, on4.points, 'the ellipse moved with the frame');
        assert.equal(on5.stats.samples, on4.stats.samples);
        // The same voxels, brighter in the larger sphere of frame 5.
        assert.ok(on5.stats.mean > on4.stats.mean, `mean ${on5.stats.mean} on frame 5, ${on4.stats.mean} on frame 4`);
        assert.ok(on5.stats.min > 120 && on4.stats.min > 120, 'the ellipse is not inside both spheres');
        t.diagnostic(`ellipse of ${on4.stats.samples} samples: mean ${on4.stats.mean.toFixed(2)} on frame 4, ${on5.stats.mean.toFixed(2)} on frame 5`);
        await page.click('#measure-clear');
        await waitFor(page, () => window.__surlens.measurements().length === 0, undefined, 5000, 'no measurement');
        await key(',');
        await atFrame(3);
    });

    it('says what a frame loaded alone is and offers "Load all frames" only where it can', async (t) => {
        // Frame 2 of alone.nii, loaded by another client without allFrames: a volume of its own.
        const url = viewer.daemon.url.replace(/^http/, 'ws') + 'ws';
        const alone = await hook((u) => new Promise((resolve, reject) => {
            const ws = new WebSocket(u);
            ws.onopen = () => ws.send(JSON.stringify({ loadVolume: { path: 'alone.nii', frame: 1 } }));
            ws.onmessage = (e) => {
                if (typeof e.data !== 'string') return;
                const m = JSON.parse(e.data);
                if (m.volume || m.error) ws.close();
                if (m.volume) resolve(m.volume);
                if (m.error) reject(new Error(m.error.message));
            };
        }), url);
        assert.equal(Number(alone.frames), 3);
        assert.equal(Number(alone.frame), 1);
        assert.ok(!alone.frameGroup, 'a frame loaded alone has a group');
        await page.reload();
        await waitFor(page, () => document.querySelectorAll('#volume-list button').length === 3, undefined, 60000, 'three entries');
        const entry = page.locator(`#volume-list button[data-id="${alone.id}"]`);
        assert.match(await entry.textContent(), /^alone\.nii frame 1/);
        assert.equal(await entry.getAttribute('data-group'), null);
        await entry.click();
        await waitFor(page, (v) => window.__surlens.info?.id === v, alone.id, 60000, 'the frame loaded alone');
        await settled();
        assert.equal(await page.isHidden('#frames'), true, 'a frame loaded alone shows the Frames control');
        assert.equal(await page.isVisible('#frames-alone'), true);
        const text = await page.textContent('#frames-alone-text');
        assert.match(text, /frame 2 of the 3 in its file, loaded alone/);
        assert.match(text, /load it again with Load/);
        assert.equal(await page.isHidden('#frames-load-all'), true, 'a "Load all frames" without a path');
        assert.deepEqual(await hook(() => window.__surlens.shown3dLabels()), ['DVR · MR-Default · frame 2/3']);
        await key('f');
        assert.match(await page.textContent('#toast'), /loaded alone/);
        assert.equal((await frames()).playing, false);

        // Had this page's Load form loaded it (the form keeps the path of what it loads, in the
        // session), the page offers to load its other frames; they join it in one group.
        await hook(([id]) => sessionStorage.setItem('surlens-paths', JSON.stringify([[id, 'alone.nii']])), [alone.id]);
        await sleep(600);   // the address bar follows after 400 ms
        await page.reload();
        await waitFor(page, (v) => window.__surlens.info?.id === v, alone.id, 60000, 'the frame loaded alone again');
        await settled();
        assert.equal(await page.isVisible('#frames-load-all'), true);
        assert.match(await page.textContent('#frames-alone-text'), /Load all frames loads alone\.nii again/);
        const camera = (await state()).camera;
        await page.click('#frames-load-all');
        assert.deepEqual(await hook(() => window.__surlens.debug.loadRequest), { path: 'alone.nii', frame: 1, allFrames: true });
        await waitFor(page, () => window.__surlens.frames().count === 3, undefined, 60000, 'the three frames of alone.nii');
        const f = await frames();
        assert.deepEqual([f.index, f.frame, f.ids[1]], [1, 1, alone.id]);
        assert.equal(await page.isVisible('#frames'), true);
        assert.equal(await page.isHidden('#frames-alone'), true);
        assert.deepEqual((await state()).camera, camera, 'loading the other frames reset the view');
        assert.match(await page.locator(`#volume-list button[data-group="${f.group}"]`).textContent(), /^alone\.nii · 3 frames/);
        t.diagnostic(`alone.nii frame 2: said "${text}"; after Load all frames: a group of ${f.count}`);
    });
});
