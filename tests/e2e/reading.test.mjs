// A radiologist's reading tools in headless Chromium against the real daemon (issue 16, the parts
// that need no daemon change): CT window presets, typed W/L and invert on a CT phantom whose
// Hounsfield values are known, so every displayed grey is checked against the windowing formula;
// the standard patient views and the orientation marker; "image n / N", the scroll bar, zoom, pan
// and the scale bar of the slice panes; cine; the view link bringing all of it back.
// Screenshots go to $SURLENS_E2E_SCREENSHOTS when it is set (docs/screenshots/ for the docs).

import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    REPO, SLICES, loadVolume, meanAbsDiff, openViewer, planePixel, pressKey, screenshotDir, settle, sleep, sliceCanvas,
    sliceDigest, stillDigest, viewState, waitFor,
} from './helpers.mjs';
import { CT_WINDOWS } from '../../web-client/js/windows.js';

const shots = screenshotDir();

// The CT phantom (written with tests/fixtures/make_dicom_series.py's writer): air (-1000 HU), a
// water-like cylinder of 40 HU and radius 42 mm, eight rods of radius 7 mm on a 25 mm ring, and a
// sphere of 80 HU and radius 15 mm in the middle (it grows and shrinks through the stack: cine
// shows it). 128 columns × 100 rows × 40 slices at 0.7 × 0.9 × 1.25 mm.
const PHANTOM = {
    cols: 128, rows: 100, slices: 40, body: { hu: 40, r: 42 }, ring: 25, rodR: 7,
    rods: [-800, -100, 0, 20, 60, 150, 400, 1200], sphere: { hu: 80, r: 15 },
};
const PHANTOM_PY = `
import json, math, os, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import make_dicom_series as mds
out, p = sys.argv[2], json.loads(sys.argv[3])
cols, rows, n = p["cols"], p["rows"], p["slices"]
x = (np.arange(cols) * mds.COL_SPACING)[None, :]
y = (np.arange(rows) * mds.ROW_SPACING)[:, None]
cx, cy = (cols - 1) * mds.COL_SPACING / 2, (rows - 1) * mds.ROW_SPACING / 2
r2 = (x - cx) ** 2 + (y - cy) ** 2
plane = np.where(r2 <= p["body"]["r"] ** 2, float(p["body"]["hu"]), -1000.0)
for m, hu in enumerate(p["rods"]):
    a = 2 * math.pi * m / len(p["rods"])
    rx, ry = cx + p["ring"] * math.cos(a), cy + p["ring"] * math.sin(a)
    plane = np.where((x - rx) ** 2 + (y - ry) ** 2 <= p["rodR"] ** 2, float(hu), plane)
vol = np.repeat(plane[None, :, :], n, axis=0)
z = (np.arange(n) * mds.SLICE_SPACING)[:, None, None]
cz = (n - 1) * mds.SLICE_SPACING / 2
vol = np.where(r2[None] + (z - cz) ** 2 <= p["sphere"]["r"] ** 2, float(p["sphere"]["hu"]), vol)
stored = (vol + 1024).astype(np.int16)
w = mds.Writer("reading-phantom", modality="CT", description="CT PHANTOM", sop=mds.CT_STORAGE)
mds.simple_series(out, "phantom", stored, w, slope=1, intercept=-1024)
`;

// Patient position (LPS mm) of the phantom's point (dx, dy) mm from its first voxel, in slice k.
function phantomPoint(info, dx, dy, k) {
    const o = ['x', 'y', 'z'].map((a) => Number(info.origin[a]));
    const sz = Number(info.spacing.z);
    return [o[0] + dx, o[1] + dy, o[2] + sz * k];
}

// The rods' centres (mm from the first voxel) and values, as the generator places them.
function rods(info) {
    const cx = ((PHANTOM.cols - 1) * Number(info.spacing.x)) / 2;
    const cy = ((PHANTOM.rows - 1) * Number(info.spacing.y)) / 2;
    return PHANTOM.rods.map((hu, m) => {
        const a = (2 * Math.PI * m) / PHANTOM.rods.length;
        return { hu, dx: cx + PHANTOM.ring * Math.cos(a), dy: cy + PHANTOM.ring * Math.sin(a) };
    });
}

// Deep equality with numbers equal within `tol`.
function near(a, b, tol, what) {
    const walk = (x, y, at) => {
        if (typeof x === 'number' && typeof y === 'number') {
            assert.ok(Math.abs(x - y) <= tol, `${what}: ${at} is ${x}, not ${y}`);
        } else if (x && y && typeof x === 'object' && typeof y === 'object') {
            assert.deepEqual(Object.keys(x).sort(), Object.keys(y).sort(), `${what}: ${at} keys`);
            for (const k of Object.keys(x)) walk(x[k], y[k], `${at}.${k}`);
        } else {
            assert.equal(x, y, `${what}: ${at}`);
        }
    };
    walk(a, b, 'value');
}

// The grey the daemon's windowing gives a value (renderer/slice.cpp: clamp((v - lo) / W) · 255).
const grey = (hu, w, l) => Math.round(Math.min(1, Math.max(0, (hu - (l - w / 2)) / w)) * 255);

let viewer;
let page;
const ids = {};

const state = () => viewState(page);
const hook = (fn, arg) => page.evaluate(fn, arg);
const key = (k) => pressKey(page, k);

// A key pressed in a slice pane (focused without a click, which would move the crosshair).
async function paneKey(name, k) {
    await page.focus(sliceCanvas(name));
    await page.keyboard.press(k);
}

const settled = (timeout = 90000) => settle(page, { timeout });

// The image's first axis (LPS) along which `pane` scrolls, and the expected "n / N" at a point.
function expectedIndex(info, pane, P) {
    const dims = info.dims.map(Number);
    const sp = ['x', 'y', 'z'].map((a) => Number(info.spacing[a]));
    const o = ['x', 'y', 'z'].map((a) => Number(info.origin[a]));
    const axes = info.axes.map((v) => [Number(v.x ?? 0), Number(v.y ?? 0), Number(v.z ?? 0)]);
    // The scroll direction: superior (axial), anterior (coronal), left (sagittal).
    const dir = { axial: [0, 0, 1], coronal: [0, -1, 0], sagittal: [1, 0, 0] }[pane];
    const a = axes.findIndex((v) => Math.abs(v[0] * dir[0] + v[1] * dir[1] + v[2] * dir[2]) > 0.999);
    assert.ok(a >= 0, `no index axis along the ${pane} normal`);
    const along = (q) => q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
    const ends = [0, dims[a] - 1].map((i) => along(o) + i * sp[a] * along(axes[a]));
    const lo = Math.min(...ends);
    return { n: Math.round((along(P) - lo) / sp[a]) + 1, N: dims[a] };
}

describe('Reading tools', { timeout: 900000 }, () => {
    before(async () => {
        viewer = await openViewer({
            name: 'reading', readyTimeout: 120000,
            data: (dir) => {
                execFileSync('/usr/bin/python3', ['-c', PHANTOM_PY, path.join(REPO, 'tests/fixtures'), dir,
                    JSON.stringify(PHANTOM)], { stdio: 'pipe' });
                // An oblique MR series (rows and columns turned 20° and 25° from the patient axes).
                execFileSync('/usr/bin/python3', [path.join(REPO, 'tests/fixtures/make_dicom_series.py'),
                    path.join(REPO, 'data'), dir, 'oblique'], { stdio: 'pipe' });
            },
        });
        ({ page } = viewer);
        ids.demo = (await state()).volumeId;
        await settled();
    });

    after(async () => {
        await viewer?.close();
    });

    it('numbers the image in each slice pane ("image n / N") and shows it on a scroll bar', async (t) => {
        const info = await hook(() => window.__surlens.info);
        const s0 = await state();
        for (const p of SLICES) {
            const got = await hook((n) => window.__surlens.sliceIndex(n), p);
            assert.deepEqual(got, expectedIndex(info, p, s0.centre), `${p} at the start`);
            const labels = (await hook((n) => window.__surlens.paneView(n), p)).boxes.map((b) => b.text);
            assert.ok(labels.includes(`image ${got.n} / ${got.N}`), `${p}: no "image n / N" label in ${labels.join(' | ')}`);
        }
        // Three slices up in the axial pane, ten down (PageDown) in the coronal one.
        for (let i = 0; i < 3; ++i) await paneKey('axial', 'ArrowUp');
        await paneKey('coronal', 'PageDown');
        await sliceDigest(page, 'axial', 60000);
        await sliceDigest(page, 'coronal', 60000);
        const s1 = await state();
        const ax = await hook(() => window.__surlens.sliceIndex('axial'));
        const co = await hook(() => window.__surlens.sliceIndex('coronal'));
        const start = { axial: expectedIndex(info, 'axial', s0.centre), coronal: expectedIndex(info, 'coronal', s0.centre) };
        assert.deepEqual(ax, { n: start.axial.n + 3, N: Number(info.dims[2]) }, 'axial after 3 × ↑');
        assert.deepEqual(co, { n: start.coronal.n - 10, N: Number(info.dims[1]) }, 'coronal after PageDown');
        assert.deepEqual(ax, expectedIndex(info, 'axial', s1.centre));
        // The scroll bar's thumb: the top of the bar is the top of the stack.
        for (const [p, idx] of [['axial', ax], ['coronal', co]]) {
            const bar = await hook((n) => window.__surlens.scrollbar(n), p);
            const want = Math.round(((idx.N - idx.n) / (idx.N - 1)) * (bar.h - bar.thumbH));
            assert.equal(bar.thumbY, want, `${p} scroll bar thumb at ${bar.thumbY}, not ${want}`);
            assert.ok(bar.w <= 3 && bar.x + bar.w === (await hook((n) => window.__surlens.paneView(n).width, p)));
        }
        t.diagnostic(`axial image ${ax.n} / ${ax.N}, coronal ${co.n} / ${co.N} (demo ${info.dims.join('×')})`);
        // An MR volume has no CT window presets: the menu is hidden and the keys change nothing.
        assert.equal(await page.isHidden('#wl-preset-row'), true);
        const wl = [s1.window, s1.level];
        await paneKey('axial', '1');
        await waitFor(page, () => /Hounsfield/.test(document.getElementById('toast').textContent), undefined, 5000, 'the toast');
        const s2 = await state();
        assert.deepEqual([s2.window, s2.level], wl, 'a CT preset changed an MR volume\'s window');
        assert.equal(s2.mode, s1.mode, 'the digit in a slice pane changed the blend mode');
    });

    it('zooms and pans a slice pane, with a scale bar in round millimetres', async (t) => {
        await sliceDigest(page, 'axial', 60000);
        const p0 = await hook(() => window.__surlens.slicePlane('axial'));
        const r0 = await hook(() => window.__surlens.lastSlice('axial'));
        const sb0 = await hook(() => window.__surlens.scaleBar('axial'));
        const height = await hook(() => window.__surlens.paneView('axial').height);
        assert.equal(p0.zoom, 1);
        assert.ok(Math.abs(r0.fieldOfViewMm - p0.fitFov) < 1e-9);
        const nice = (mm) => [1, 2, 5].some((m) => {
            const k = Math.round(Math.log10(mm / m));
            return Math.abs(mm - m * 10 ** k) < 1e-9 * mm;
        });
        assert.ok(nice(sb0.mm), `scale bar of ${sb0.mm} mm is not 1, 2 or 5 × 10^k`);
        assert.ok(Math.abs(sb0.mmPerPixel - r0.fieldOfViewMm / height) < 1e-12, 'mm per pixel is not fov / height');
        assert.ok(Math.abs(sb0.px * sb0.mmPerPixel - sb0.mm) < 1e-9, 'the bar is not its length in pixels');

        // + twice (√2 each): the field of view halves, each pixel covers half as many mm.
        await paneKey('axial', '+');
        await paneKey('axial', '+');
        await sliceDigest(page, 'axial', 60000);
        const r1 = await hook(() => window.__surlens.lastSlice('axial'));
        const sb1 = await hook(() => window.__surlens.scaleBar('axial'));
        assert.ok(Math.abs(r1.fieldOfViewMm - r0.fieldOfViewMm / 2) < 1e-9, `fov ${r1.fieldOfViewMm} after 2 × +`);
        assert.ok(Math.abs(sb1.mmPerPixel - sb0.mmPerPixel / 2) < 1e-12, 'mm per pixel did not halve');
        assert.ok(Math.abs(sb1.px / sb1.mm - (2 * sb0.px) / sb0.mm) < 1e-9, 'pixels per mm did not double');
        assert.ok(nice(sb1.mm) && Math.abs(sb1.px * sb1.mmPerPixel - sb1.mm) < 1e-9);
        assert.deepEqual(r1.centre, r0.centre, 'zooming with + moved the view centre');
        t.diagnostic(`scale bar ${sb0.mm} mm = ${sb0.px.toFixed(1)} px at ${sb0.mmPerPixel.toFixed(4)} mm/px; ` +
            `zoomed: ${sb1.mm} mm = ${sb1.px.toFixed(1)} px at ${sb1.mmPerPixel.toFixed(4)} mm/px`);

        // Ctrl+wheel zooms by 2^¼ a notch; the plain wheel still scrolls slices.
        const box = await page.locator(sliceCanvas('axial')).boundingBox();
        const cx = Math.round(box.x + box.width / 2);
        const cy = Math.round(box.y + box.height / 2);
        await page.mouse.move(cx, cy);
        await page.keyboard.down('Control');
        await page.mouse.wheel(0, 100);   // towards the user: zoom out
        await page.keyboard.up('Control');
        await sliceDigest(page, 'axial', 60000);
        const r2 = await hook(() => window.__surlens.lastSlice('axial'));
        assert.ok(Math.abs(r2.fieldOfViewMm / r1.fieldOfViewMm - 2 ** 0.25) < 1e-9, `Ctrl+wheel: fov ×${r2.fieldOfViewMm / r1.fieldOfViewMm}`);
        const z2 = (await state()).centre[2];
        await page.mouse.wheel(0, -100);
        await sliceDigest(page, 'axial', 60000);
        const r3 = await hook(() => window.__surlens.lastSlice('axial'));
        assert.equal(r3.fieldOfViewMm, r2.fieldOfViewMm, 'the plain wheel zoomed');
        assert.ok(Math.abs((await state()).centre[2] - z2 - 1) < 1e-9, 'the plain wheel did not scroll one slice up');
        await page.keyboard.down('Control');
        await page.mouse.wheel(0, -100);   // away from the user: zoom in again
        await page.keyboard.up('Control');
        await sliceDigest(page, 'axial', 60000);

        // Pan: a middle-drag moves the view centre by the dragged pixels × mm per pixel (the image
        // follows the pointer), and so does a Shift+left-drag.
        const drag = async (dx, dy, how) => {
            await sliceDigest(page, 'axial', 60000);
            const before = await hook(() => window.__surlens.slicePlane('axial'));
            const css = (await page.locator(sliceCanvas('axial')).boundingBox()).height;
            await page.mouse.move(cx, cy);
            if (how === 'shift') await page.keyboard.down('Shift');
            await page.mouse.down({ button: how === 'shift' ? 'left' : 'middle' });
            await page.mouse.move(cx + dx / 2, cy + dy / 2, { steps: 3 });
            await page.mouse.move(cx + dx, cy + dy, { steps: 3 });
            await page.mouse.up({ button: how === 'shift' ? 'left' : 'middle' });
            if (how === 'shift') await page.keyboard.up('Shift');
            await sliceDigest(page, 'axial', 60000);
            const req = await hook(() => window.__surlens.lastSlice('axial'));
            const mm = before.fov / css;
            const want = before.centre.map((c, a) => c - dx * mm * before.right[a] + dy * mm * before.up[a]);
            const got = [req.centre.x, req.centre.y, req.centre.z];
            for (let a = 0; a < 3; ++a) {
                assert.ok(Math.abs(got[a] - want[a]) < 1e-6, `${how}-drag by ${dx},${dy} px: centre ${got} not ${want}`);
            }
            return { mm, moved: Math.hypot(...got.map((g, a) => g - before.centre[a])) };
        };
        const m1 = await drag(40, -24, 'middle');
        const m2 = await drag(-16, 30, 'shift');
        assert.ok(Math.abs((await state()).centre[2] - z2 - 1) < 1e-9, 'panning moved the crosshair');
        t.diagnostic(`pan: 46.6 px moved the centre ${m1.moved.toFixed(3)} mm at ${m1.mm.toFixed(4)} mm/px; ` +
            `34 px moved it ${m2.moved.toFixed(3)} mm`);
        const zoomed = await hook(() => window.__surlens.slicePlane('axial'));
        assert.ok(Math.abs(zoomed.zoom - 2) < 1e-9);
        if (shots) await page.locator('.pane-slice[data-slot="0"]').screenshot({ path: path.join(shots, 'reading-zoom-pan.png') });

        // 0 fits the pane again: the fitted field of view and centre.
        await paneKey('axial', '0');
        await sliceDigest(page, 'axial', 60000);
        const fit = await hook(() => window.__surlens.slicePlane('axial'));
        assert.equal(fit.zoom, 1);
        assert.deepEqual(fit.pan, [0, 0]);
        assert.ok(Math.abs(fit.fov - p0.fitFov) < 1e-9);
        assert.equal((await state()).sliceViews.axial, undefined);
    });

    it('turns the camera to the standard patient views, and the marker agrees', async (t) => {
        // LPS: +x the patient's left, +y posterior, +z superior. forward: eye to focal point.
        const views = {
            A: { forward: [0, 1, 0], up: [0, 0, 1], screenRight: 'L', screenUp: 'S', facing: 'A' },
            P: { forward: [0, -1, 0], up: [0, 0, 1], screenRight: 'R', screenUp: 'S', facing: 'P' },
            L: { forward: [-1, 0, 0], up: [0, 0, 1], screenRight: 'P', screenUp: 'S', facing: 'L' },
            R: { forward: [1, 0, 0], up: [0, 0, 1], screenRight: 'A', screenUp: 'S', facing: 'R' },
            S: { forward: [0, 0, -1], up: [0, -1, 0], screenRight: 'R', screenUp: 'A', facing: 'S' },
            I: { forward: [0, 0, 1], up: [0, -1, 0], screenRight: 'L', screenUp: 'A', facing: 'I' },
        };
        const tiles = [];
        const digests = [];
        const cam0 = (await state()).camera;
        const dist0 = Math.hypot(...cam0.position.map((v, a) => v - cam0.focalPoint[a]));
        for (const [k, want] of Object.entries(views)) {
            await key(`Shift+${k}`);
            const { digest } = await stillDigest(page, 90000);
            const cam = (await state()).camera;
            const d = cam.focalPoint.map((f, a) => f - cam.position[a]);
            const len = Math.hypot(...d);
            for (let a = 0; a < 3; ++a) {
                assert.ok(Math.abs(d[a] / len - want.forward[a]) < 1e-9, `Shift+${k}: view direction ${d.map((x) => (x / len).toFixed(3))}`);
                assert.ok(Math.abs(cam.viewUp[a] - want.up[a]) < 1e-9, `Shift+${k}: view-up ${cam.viewUp}`);
            }
            assert.ok(Math.abs(len - dist0) < 1e-6, 'the standard view changed the distance');
            assert.deepEqual(cam.focalPoint, cam0.focalPoint, 'the standard view moved the focal point');
            // The marker is drawn with the camera of the frame on screen: that frame's axes.
            const marker = await hook(() => window.__surlens.orientationMarker());
            assert.ok(marker, 'no orientation marker drawn');
            const ax = marker.axes;
            assert.ok(ax[want.screenRight].right > 0.999, `Shift+${k}: ${want.screenRight} does not point right: ${JSON.stringify(ax)}`);
            assert.ok(ax[want.screenUp].up > 0.999, `Shift+${k}: ${want.screenUp} does not point up`);
            assert.ok(ax[want.facing].depth < -0.999, `Shift+${k}: ${want.facing} does not face the viewer`);
            digests.push(digest);
            if (shots) tiles.push({ label: `Shift+${k}`, url: await hook(() => document.getElementById('view3d').toDataURL('image/png')) });
        }
        for (let i = 0; i < digests.length; ++i) {
            for (let j = i + 1; j < digests.length; ++j) {
                assert.ok(meanAbsDiff(digests[i], digests[j]) > 1, `views ${i} and ${j} look the same`);
            }
        }
        // Anterior: the patient's left on the screen's right, head up (radiological convention).
        await key('Shift+A');
        await stillDigest(page, 90000);
        const m = await hook(() => window.__surlens.orientationMarker().axes);
        t.diagnostic(`anterior view: L (${m.L.right.toFixed(2)}, ${m.L.up.toFixed(2)}), S (${m.S.right.toFixed(2)}, ${m.S.up.toFixed(2)})`);
        // The buttons do what the keys do.
        await page.click('#views button[data-view="left"]');
        await waitFor(page, () => window.__surlens.state.camera.viewUp[2] === 1
            && window.__surlens.state.camera.focalPoint[0] < window.__surlens.state.camera.position[0], undefined, 5000, 'the left view');
        await stillDigest(page, 90000);
        if (shots) {
            // One picture: the six views, each with its marker, in a 3 × 2 grid.
            const png = await hook(async (list) => {
                const imgs = await Promise.all(list.map(async (x) => createImageBitmap(await (await fetch(x.url)).blob())));
                const w = Math.round(imgs[0].width / 2);
                const h = Math.round(imgs[0].height / 2);
                const c = document.createElement('canvas');
                c.width = 3 * w;
                c.height = 2 * h;
                const ctx = c.getContext('2d');
                imgs.forEach((img, i) => {
                    const x = (i % 3) * w;
                    const y = Math.floor(i / 3) * h;
                    ctx.drawImage(img, x, y, w, h);
                    ctx.fillStyle = 'rgba(0,0,0,0.6)';
                    ctx.fillRect(x + 4, y + 4, 64, 20);
                    ctx.fillStyle = '#eee';
                    ctx.font = '600 13px system-ui, sans-serif';
                    ctx.fillText(list[i].label, x + 9, y + 19);
                    ctx.strokeStyle = '#333';
                    ctx.strokeRect(x + 0.5, y + 0.5, w - 1, h - 1);
                });
                return c.toDataURL('image/png').split(',')[1];
            }, tiles);
            fs.writeFileSync(path.join(shots, 'reading-standard-views.png'), Buffer.from(png, 'base64'));
        }
    });

    it('on a CT: window presets send exactly their W/L and show the greys they should', async (t) => {
        ids.ct = await loadVolume(page, 'phantom');
        const info = await hook(() => window.__surlens.info);
        assert.equal(info.modality, 'CT');
        await settled();
        assert.equal(await page.isHidden('#wl-preset-row'), false, 'no preset menu for a CT');
        const pixelsFor = async () => {
            const plane = await hook(() => window.__surlens.paneView('axial') && window.__surlens.slicePlane('axial'));
            const { width, height } = await hook(() => window.__surlens.paneView('axial'));
            const k = (await hook(() => window.__surlens.sliceIndex('axial'))).n - 1;
            const pts = rods(info).map((r) => ({ hu: r.hu, at: planePixel(plane, phantomPoint(info, r.dx, r.dy, k), width, height) }));
            // The body (40 HU) halfway between the centre and the ring, and air in a corner.
            const cxm = ((PHANTOM.cols - 1) * Number(info.spacing.x)) / 2;
            const cym = ((PHANTOM.rows - 1) * Number(info.spacing.y)) / 2;
            const a = Math.PI / PHANTOM.rods.length;   // between two rods
            const rb = PHANTOM.ring;
            pts.push({ hu: PHANTOM.body.hu, at: planePixel(plane, phantomPoint(info, cxm + rb * Math.cos(a), cym + rb * Math.sin(a), k), width, height) });
            pts.push({ hu: -1000, at: planePixel(plane, phantomPoint(info, 1, 1, k), width, height) });
            const got = await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', pts.map((q) => q.at)]);
            return pts.map((q, i) => ({ ...q, screen: got[i].screen, frame: got[i].frame }));
        };
        // The table (web-client/js/windows.js) holds the radiology references' values, in HU.
        assert.deepEqual(CT_WINDOWS.map((w) => [w.key, w.name, w.window, w.level]), [
            ['1', 'brain', 80, 40], ['2', 'subdural', 200, 80], ['3', 'stroke', 40, 40],
            ['4', 'lung', 1500, -600], ['5', 'mediastinum', 350, 50], ['6', 'abdomen', 400, 50],
            ['7', 'liver', 150, 30], ['8', 'bone', 1800, 400],
        ]);
        let previous = await sliceDigest(page, 'axial', 60000);
        const seen = [];
        for (let i = 1; i <= 8; ++i) {
            await paneKey('axial', String(i));
            const digest = await sliceDigest(page, 'axial', 60000);
            const req = await hook(() => window.__surlens.lastSlice('axial'));
            const preset = CT_WINDOWS.find((x) => x.key === String(i));
            const [w, l] = [String(preset.window), String(preset.level)];
            assert.equal(req.window, Number(w), `key ${i}: window ${req.window} sent`);
            assert.equal(req.level, Number(l), `key ${i}: level ${req.level} sent`);
            assert.equal(await page.inputValue('#wl-window'), w);
            assert.equal(await page.inputValue('#wl-level'), l);
            assert.equal(await page.inputValue('#wl-preset'), String(i));
            const right = (await hook(() => window.__surlens.paneView('axial'))).right[0];
            assert.equal(right, `W ${w}  L ${l} · ${preset.label}`, `key ${i}: label`);
            assert.ok(meanAbsDiff(previous, digest) > 0.2, `key ${i}: the slice did not change`);
            previous = digest;
            // Every rod, the body and the air: the grey the formula gives for its HU, ±1.
            for (const q of await pixelsFor()) {
                const g = grey(q.hu, Number(w), Number(l));
                assert.ok(Math.abs(q.frame[0] - g) <= 1, `key ${i} (W ${w} L ${l}): ${q.hu} HU drawn ${q.frame[0]}, expected ${g}`);
            }
            seen.push(`${i} ${preset.label} W ${w} L ${l}`);
            if (shots && i === 1) await page.locator('#viewer').screenshot({ path: path.join(shots, 'reading-ct-brain-window.png') });
            if (shots && i === 4) await page.locator('.pane-slice[data-slot="0"]').screenshot({ path: path.join(shots, 'reading-ct-lung-window.png') });
            if (shots && i === 8) await page.locator('.pane-slice[data-slot="0"]').screenshot({ path: path.join(shots, 'reading-ct-bone-window.png') });
        }
        t.diagnostic(`presets checked against the phantom's ${PHANTOM.rods.length + 2} values: ${seen.join('; ')}`);
        // Shift+digit works from anywhere (here: nothing focused).
        await key('Shift+Digit5');
        await sliceDigest(page, 'axial', 60000);
        const med = await hook(() => window.__surlens.lastSlice('axial'));
        assert.deepEqual([med.window, med.level], [350, 50]);
        for (const p of ['coronal', 'sagittal']) {
            await sliceDigest(page, p, 60000);
            const r = await hook((n) => window.__surlens.lastSlice(n), p);
            assert.deepEqual([r.window, r.level], [350, 50], `${p} did not get the preset`);
        }
    });

    it('on a CT: typed W/L values and invert', async (t) => {
        const before = await sliceDigest(page, 'axial', 60000);
        await page.fill('#wl-window', '500');
        await page.fill('#wl-level', '-150');
        await page.press('#wl-level', 'Enter');
        const typed = await sliceDigest(page, 'axial', 60000);
        const req = await hook(() => window.__surlens.lastSlice('axial'));
        assert.deepEqual([req.window, req.level], [500, -150]);
        assert.equal(await page.inputValue('#wl-preset'), '', 'typed values should show as custom');
        assert.ok(meanAbsDiff(before, typed) > 1, 'typed W/L did not change the image');
        const s = await state();
        assert.deepEqual([s.window, s.level], [500, -150]);
        // Right-drag still sets W/L, and the fields follow it.
        const box = await page.locator(sliceCanvas('axial')).boundingBox();
        await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
        await page.mouse.down({ button: 'right' });
        await page.mouse.move(box.x + box.width / 2 + 30, box.y + box.height / 2 - 10, { steps: 3 });
        await page.mouse.up({ button: 'right' });
        await sliceDigest(page, 'axial', 60000);
        const dragged = await state();
        assert.ok(dragged.window > 500, 'the right-drag did not widen the window');
        assert.equal(Number(await page.inputValue('#wl-window')), Number(dragged.window.toPrecision(6)));
        assert.equal(Number(await page.inputValue('#wl-level')), Number(dragged.level.toPrecision(6)));
        // An invalid window is refused and the field shows the window in force again.
        await page.fill('#wl-window', '-3');
        await page.press('#wl-window', 'Enter');
        assert.equal((await state()).window, dragged.window);
        assert.equal(Number(await page.inputValue('#wl-window')), Number(dragged.window.toPrecision(6)));
        await paneKey('axial', '1');   // brain
        const plain = await sliceDigest(page, 'axial', 60000);
        for (const p of SLICES) await sliceDigest(page, p, 60000);

        // Invert (i): a display setting, no new request. Where the frame shows the volume every
        // grey v is drawn as 255 - v; the black around the volume stays black.
        const sent = await hook(() => window.__surlens.debug.slicesSent);
        const { width, height } = await hook(() => window.__surlens.paneView('axial'));
        // Points clear of the crosshair, the letters and the corner labels, all on the phantom.
        const pts = [[0.3, 0.35], [0.62, 0.4], [0.4, 0.66], [0.7, 0.7], [0.25, 0.6], [0.58, 0.28]]
            .map(([fx, fy]) => [Math.round(fx * width), Math.round(fy * height)]);
        // The corners of the 32 × 32 digest's cells.
        const corners = [];
        for (let y = 0; y <= 32; ++y) for (let x = 0; x <= 32; ++x) corners.push([Math.min(width - 1, (x * width) / 32), Math.min(height - 1, (y * height) / 32)]);
        const normal = await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', pts]);
        await key('i');
        await waitFor(page, () => window.__surlens.paneView('axial').invert, undefined, 5000, 'the inverted pane');
        assert.equal((await state()).invert, true);
        assert.equal(await page.isChecked('#invert'), true);
        const inverted = await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', pts]);
        for (let i = 0; i < pts.length; ++i) {
            assert.ok(inverted[i].inside, `${pts[i]} is not on the volume`);
            for (let ch = 0; ch < 3; ++ch) {
                assert.ok(Math.abs(inverted[i].screen[ch] - (255 - normal[i].screen[ch])) <= 1,
                    `pixel ${pts[i]}: ${normal[i].screen} inverted to ${inverted[i].screen} on screen`);
                assert.equal(inverted[i].frame[ch], normal[i].frame[ch], 'the daemon\'s frame itself changed');
            }
        }
        // The digest, cell by cell: inside the volume 255 - v, outside it unchanged (black).
        const shownInv = await hook(() => window.__surlens.shownDigest('axial'));
        const raw = await hook(() => window.__surlens.digest('axial'));
        assert.deepEqual(raw, plain);
        const inside = (await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', corners])).map((q) => q.inside);
        let cellsIn = 0;
        let cellsOut = 0;
        let worst = 0;
        for (let y = 0; y < 32; ++y) {
            for (let x = 0; x < 32; ++x) {
                const c4 = [inside[y * 33 + x], inside[y * 33 + x + 1], inside[(y + 1) * 33 + x], inside[(y + 1) * 33 + x + 1]];
                const k = 3 * (y * 32 + x);
                if (c4.every(Boolean)) {
                    cellsIn += 1;
                    for (let ch = 0; ch < 3; ++ch) worst = Math.max(worst, Math.abs(shownInv[k + ch] - (255 - raw[k + ch])));
                } else if (!c4.some(Boolean)) {
                    cellsOut += 1;
                    for (let ch = 0; ch < 3; ++ch) {
                        assert.equal(shownInv[k + ch], raw[k + ch], `digest cell ${x},${y} outside the volume was inverted`);
                        assert.equal(raw[k + ch], 0, `digest cell ${x},${y} outside the volume is not black`);
                    }
                }
            }
        }
        assert.ok(cellsIn > 400 && cellsOut > 50, `${cellsIn} cells inside, ${cellsOut} outside`);
        assert.ok(worst <= 1, `an inverted digest cell is ${worst} from 255 - v`);
        assert.equal(await hook(() => window.__surlens.debug.slicesSent), sent, 'invert asked the daemon for new slices');
        for (const p of ['coronal', 'sagittal']) {
            assert.equal(await hook((n) => window.__surlens.paneView(n).invert, p), true, `${p} is not inverted`);
        }
        t.diagnostic(`invert: ${pts.length} pixels on screen v → 255 - v (±1); digest: ${cellsIn} cells on the volume ` +
            `within ${worst} of 255 - v, ${cellsOut} cells around it still black`);
        if (shots) await page.locator('.pane-slice[data-slot="0"]').screenshot({ path: path.join(shots, 'reading-ct-invert.png') });
        await key('i');
        await waitFor(page, () => !window.__surlens.paneView('axial').invert, undefined, 5000, 'the pane back to normal');
    });

    it('runs cine in the focused pane, through the last image back to the first', async (t) => {
        await page.fill('#cine-fps', '15');
        await page.locator('#cine-fps').dispatchEvent('change');
        await page.focus(sliceCanvas('axial'));
        const i0 = await hook(() => window.__surlens.sliceIndex('axial'));
        // Every image number the pane shows, sampled on each animation frame.
        await hook(() => {
            const seen = { n: [], on: true };
            window.__cineSeen = seen;
            const tick = () => {
                const i = window.__surlens.sliceIndex('axial');
                if (i && seen.n[seen.n.length - 1] !== i.n) seen.n.push(i.n);
                if (seen.on) requestAnimationFrame(tick);
            };
            requestAnimationFrame(tick);
        });
        const t0 = Date.now();
        await page.keyboard.press('c');
        const c0 = await hook(() => window.__surlens.cine);
        assert.deepEqual([c0.pane, c0.running, c0.fps], ['axial', true, 15]);
        assert.equal(await page.getAttribute('#cine', 'aria-pressed'), 'true');
        // Up to the last image, then back to image 1 (the stack has 40).
        const N = i0.N;
        await waitFor(page, (n) => window.__cineSeen.n.includes(n), N, 120000, 'cine to reach the last image');
        const tLast = Date.now();
        await waitFor(page, (n) => window.__cineSeen.n.indexOf(1) > window.__cineSeen.n.indexOf(n), N, 60000, 'cine to start over');
        if (shots) {
            await waitFor(page, () => window.__surlens.sliceIndex('axial')?.n >= 16, undefined, 60000, 'cine in the sphere');
            await page.locator('.pane-slice[data-slot="0"]').screenshot({ path: path.join(shots, 'reading-cine.png') });
        }
        await page.keyboard.press('c');
        const c1 = await hook(() => window.__surlens.cine);
        assert.equal(c1.running, false);
        const seq = await hook(() => {
            window.__cineSeen.on = false;
            return window.__cineSeen.n;
        });
        // One image at a time, up the stack, and from N straight back to 1.
        const top = seq.indexOf(N);
        assert.equal(seq[top + 1], 1, `after image ${N} came ${seq[top + 1]}`);
        for (let i = 1; i < seq.length; ++i) {
            if (i !== top + 1) assert.equal(seq[i], seq[i - 1] + 1, `cine skipped from ${seq[i - 1]} to ${seq[i]}`);
        }
        const n1 = (await hook(() => window.__surlens.sliceIndex('axial'))).n;
        await sleep(800);
        await sliceDigest(page, 'axial', 60000);
        const n2 = (await hook(() => window.__surlens.sliceIndex('axial'))).n;
        assert.ok(Math.abs(n2 - n1) <= 1, `cine went on after it was stopped (${n1} → ${n2})`);
        const rate = (i0.N - i0.n) / ((tLast - t0) / 1000);
        t.diagnostic(`cine from image ${i0.n} to ${i0.N} in ${((tLast - t0) / 1000).toFixed(1)} s ` +
            `(${rate.toFixed(1)} images/s at a set 15; a step waits for the previous image), ${c1.steps} steps in all`);
        assert.ok(rate <= 15 * 1.25, `cine ran faster (${rate.toFixed(1)}/s) than its rate`);
        assert.ok(c1.steps >= i0.N - i0.n + 1, `${c1.steps} steps`);
    });

    it('brings back W/L, invert, zoom, pan and the view from the view link', async (t) => {
        await paneKey('axial', '7');   // liver
        await key('i');
        await paneKey('axial', '+');
        await paneKey('axial', '+');
        await paneKey('coronal', '+');
        const box = await page.locator(sliceCanvas('axial')).boundingBox();
        const cx = Math.round(box.x + box.width / 2);
        const cy = Math.round(box.y + box.height / 2);
        await page.mouse.move(cx, cy);
        await page.mouse.down({ button: 'middle' });
        await page.mouse.move(cx + 25, cy + 15, { steps: 4 });
        await page.mouse.up({ button: 'middle' });
        await key('Shift+R');
        await settled();
        const mine = await state();
        const reqs = {};
        for (const p of SLICES) reqs[p] = await hook((n) => window.__surlens.lastSlice(n), p);
        const shown = await hook(() => window.__surlens.shownDigest('axial'));
        assert.equal(mine.invert, true);
        assert.deepEqual([mine.window, mine.level], [150, 30]);
        assert.ok(mine.sliceViews.axial.zoom > 1.99 && mine.sliceViews.axial.pan.some((v) => v !== 0));
        await new Promise((r) => setTimeout(r, 600));   // the address bar follows after 400 ms
        const link = await hook(() => window.__surlens.viewLink());
        const other = await viewer.browser.context.newPage();
        try {
            await other.goto(link);
            await waitFor(other, (v) => window.__surlens.info?.id === v, ids.ct, 60000, 'the linked volume');
            const sPage = page;
            page = other;
            try {
                await settled();
                const theirs = await state();
                assert.deepEqual([theirs.window, theirs.level], [mine.window, mine.level], 'W/L not restored');
                assert.equal(theirs.invert, true, 'invert not restored');
                // The link keeps millimetres to 3 decimals.
                near(theirs.sliceViews, mine.sliceViews, 1e-3, 'zoom/pan not restored');
                near(theirs.camera, mine.camera, 1e-3, 'the camera not restored');
                for (const p of SLICES) {
                    const r = await hook((n) => window.__surlens.lastSlice(n), p);
                    near(r, reqs[p], 2e-3, `${p}: another slice request from the link`);
                }
                assert.equal(await page.isChecked('#invert'), true);
                assert.equal(await page.inputValue('#wl-preset'), '7');
                const again = await hook(() => window.__surlens.shownDigest('axial'));
                assert.ok(meanAbsDiff(again, shown) < 0.5, 'the linked axial pane does not look the same');
                if (shots) await page.locator('#viewer').screenshot({ path: path.join(shots, 'reading-view-link.png') });
                t.diagnostic(`link ${link.length} characters: W ${theirs.window} L ${theirs.level}, invert, axial zoom ` +
                    `${theirs.sliceViews.axial.zoom} pan ${theirs.sliceViews.axial.pan.map((v) => v.toFixed(2))} mm, coronal zoom ${theirs.sliceViews.coronal.zoom.toFixed(3)}`);
            } finally {
                page = sPage;
            }
        } finally {
            await other.close();
        }
        if (shots) {
            // The sidebar's Slice panes section (with the Slab controls, the Measurements and View
            // sections below it no longer fit one screen with it).
            await page.locator('section[aria-labelledby="h-slices"]').scrollIntoViewIfNeeded();
            await page.locator('section[aria-labelledby="h-slices"]').screenshot({ path: path.join(shots, 'reading-controls.png') });
            await key('?');
            await page.locator('#help .help-box').screenshot({ path: path.join(shots, 'reading-help.png') });
            await key('Escape');
        }
    });

    it('gives an oblique volume the patient\'s views, not its grid\'s', async (t) => {
        ids.oblique = await loadVolume(page, 'oblique');
        await settled();
        const info = await hook(() => window.__surlens.info);
        const axes = info.axes.map((v) => [Number(v.x ?? 0), Number(v.y ?? 0), Number(v.z ?? 0)]);
        const deg = (u, v) => (Math.acos(Math.min(1, Math.abs(u[0] * v[0] + u[1] * v[1] + u[2] * v[2]))) * 180) / Math.PI;
        for (const [k, forward, screenRight] of [['A', [0, 1, 0], 'L'], ['L', [-1, 0, 0], 'P'], ['I', [0, 0, 1], 'L']]) {
            await key(`Shift+${k}`);
            await stillDigest(page, 90000);
            const cam = (await state()).camera;
            const d = cam.focalPoint.map((f, a) => f - cam.position[a]);
            const len = Math.hypot(...d);
            d.forEach((x, a) => assert.ok(Math.abs(x / len - forward[a]) < 1e-9, `Shift+${k}: ${d}`));
            // No axis of the volume's grid lies along the view: the view is the patient's.
            const off = Math.min(...axes.map((a) => deg(a, forward)));
            assert.ok(off > 10, `Shift+${k}: the view is within ${off.toFixed(1)}° of a grid axis`);
            const m = (await hook(() => window.__surlens.orientationMarker())).axes;
            assert.ok(m[screenRight].right > 0.999, `Shift+${k}: ${screenRight} does not point right`);
            t.diagnostic(`Shift+${k} on the oblique volume: view ${forward}, ${off.toFixed(1)}° from the nearest grid axis`);
        }
        // The focal point is the volume's centre in patient space (its bounds through its axes).
        const cam = (await state()).camera;
        const centre = await hook(() => {
            const i = window.__surlens.info;
            const d = i.dims.map(Number);
            const o = ['x', 'y', 'z'].map((a) => Number(i.origin[a]));
            const sp = ['x', 'y', 'z'].map((a) => Number(i.spacing[a]));
            const ax = i.axes.map((v) => [Number(v.x ?? 0), Number(v.y ?? 0), Number(v.z ?? 0)]);
            const lo = [Infinity, Infinity, Infinity];
            const hi = [-Infinity, -Infinity, -Infinity];
            for (let c = 0; c < 8; ++c) {
                const ijk = [c & 1 ? d[0] - 1 : 0, c & 2 ? d[1] - 1 : 0, c & 4 ? d[2] - 1 : 0];
                for (let a = 0; a < 3; ++a) {
                    const p = o[a] + ax[0][a] * sp[0] * ijk[0] + ax[1][a] * sp[1] * ijk[1] + ax[2][a] * sp[2] * ijk[2];
                    lo[a] = Math.min(lo[a], p);
                    hi[a] = Math.max(hi[a], p);
                }
            }
            return lo.map((l, a) => (l + hi[a]) / 2);
        });
        cam.focalPoint.forEach((f, a) => assert.ok(Math.abs(f - centre[a]) < 1e-6, `focal point ${cam.focalPoint} not ${centre}`));
        await key('Shift+A');
        await stillDigest(page, 90000);
        if (shots) await page.locator('.pane-3d').screenshot({ path: path.join(shots, 'reading-oblique-anterior.png') });
    });
});
