// Measurements in headless Chromium against the real daemon (issue 16): length, angle and ellipse
// ROI on the slice panes of an anisotropic, oblique CT the test writes (MetaImage, 0.7 × 0.9 ×
// 1.25 mm, its grid turned 20° and 25° from the patient axes), with marker voxels at known voxel
// centres; a length and an angle from points picked on the 3-D view; the list, the view link and
// the JSON export. Screenshots go to $SURLENS_E2E_SCREENSHOTS when it is set.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    loadVolume, openViewer, planePixel, pressKey, screenshotDir, settle, sleep, sliceCanvas, stillDigest, vdot,
    viewLinkFor, voxelLps, waitFor, writeMetaImage,
} from './helpers.mjs';

const shots = screenshotDir();
const PANE = { axial: 0, coronal: 1, oblique: 2 };
const canvasOf = (name) => sliceCanvas(name, PANE);

// The phantom: air (-1000 HU) around a box of 40 HU (i 4..59, j 4..51, k 2..37), three marker
// voxels of 1000 HU: A and B on one row (index axis i, which has no superior component, so both
// lie in one axial plane), C on A's column; A, B and C lie in slice k = 20.
const DIMS = [64, 56, 40];
const SPACING = [0.7, 0.9, 1.25];
const ORIGIN = [-20, -25, 5];
const rad = (d) => (d * Math.PI) / 180;
const [c20, s20, c25, s25] = [Math.cos(rad(20)), Math.sin(rad(20)), Math.cos(rad(25)), Math.sin(rad(25))];
// Rz(25°) · Rx(20°): the directions of index axes i, j, k in LPS.
const AXES = [[c25, s25, 0], [-s25 * c20, c25 * c20, s20], [s25 * s20, -c25 * s20, c20]];
const A = [12, 14, 20];
const B = [44, 14, 20];
const C = [12, 38, 20];
const BODY = { lo: [4, 4, 2], hi: [59, 51, 37], hu: 40 };
const inBody = (i, j, k) => i >= BODY.lo[0] && i <= BODY.hi[0] && j >= BODY.lo[1] && j <= BODY.hi[1] &&
    k >= BODY.lo[2] && k <= BODY.hi[2];
const marker = (i, j, k) => [A, B, C].some((m) => m[0] === i && m[1] === j && m[2] === k);
const huAt = (i, j, k) => (marker(i, j, k) ? 1000 : inBody(i, j, k) ? BODY.hu : -1000);

const dist = (p, q) => Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
const add = (p, q) => p.map((x, a) => x + q[a]);
const mul = (p, s) => p.map((x) => x * s);

let viewer;
let page;
const ids = {};
const hook = (fn, arg) => page.evaluate(fn, arg);

const key = (k) => pressKey(page, k);
const settled = (timeout = 90000) => settle(page, { panes: Object.keys(PANE), timeout });

// Page coordinates (CSS px) of patient point P in a slice pane, through the pane's plane now.
async function screenOf(pane, P) {
    const plane = await hook((n) => window.__surlens.slicePlane(n), pane);
    const box = await page.locator(canvasOf(pane)).boundingBox();
    const [x, y] = planePixel(plane, P, box.width, box.height);
    return { x: box.x + x, y: box.y + y, local: [x, y] };
}

async function clickAt(pane, P) {
    const at = await screenOf(pane, P);
    await page.mouse.click(at.x, at.y);
    return at;
}

async function dragBetween(pane, P, Q) {
    const a = await screenOf(pane, P);
    const b = await screenOf(pane, Q);
    await page.mouse.move(a.x, a.y);
    await page.mouse.down();
    await page.mouse.move((a.x + b.x) / 2, (a.y + b.y) / 2, { steps: 3 });
    await page.mouse.move(b.x, b.y, { steps: 3 });
    await page.mouse.up();
}

const measurements = () => hook(() => window.__surlens.measurements());
const count = (n) => waitFor(page, (k) => window.__surlens.measurements().length === k, n, 15000, `${n} measurements`);
const statsOf = (index) => waitFor(page, (i) => {
    const m = window.__surlens.measurements()[i - 1];
    return m && (m.stats || m.statsError) ? m : null;
}, index, 30000, `the statistics of measurement ${index}`);

// What the daemon must answer for an ellipse in a plane along the voxel axes: the voxel centres
// of slice k inside it (grid on voxel centres), their count, mean, SD, min and max.
function bruteForceEllipse(info, m, k) {
    const c = m.points[0];
    const right = m.points[1].map((x, a) => x - c[a]);
    const up = m.points[2].map((x, a) => x - c[a]);
    const a = Math.hypot(...right);
    const b = Math.hypot(...up);
    const ur = mul(right, 1 / a);
    const uu = mul(up, 1 / b);
    const vals = [];
    let outside = false;
    for (let j = -20; j < DIMS[1] + 20; ++j) {
        for (let i = -20; i < DIMS[0] + 20; ++i) {
            const d = voxelLps(info, i, j, k).map((x, n) => x - c[n]);
            const x = vdot(d, ur);
            const y = vdot(d, uu);
            if ((x / a) ** 2 + (y / b) ** 2 > 1 + 1e-9) continue;
            if (i < 0 || j < 0 || i >= DIMS[0] || j >= DIMS[1]) {
                outside = true;
                continue;
            }
            vals.push(huAt(i, j, k));
        }
    }
    const n = vals.length;
    const mean = vals.reduce((s, v) => s + v, 0) / n;
    const sd = Math.sqrt(vals.reduce((s, v) => s + (v - mean) ** 2, 0) / n);
    return { samples: n, mean, sd, min: Math.min(...vals), max: Math.max(...vals), partial: outside };
}

describe('Measurements', { timeout: 900000 }, () => {
    before(async () => {
        viewer = await openViewer({
            name: 'measure', readyTimeout: 120000,
            data: (dir) => writeMetaImage(path.join(dir, 'measure-oblique.mha'), {
                dims: DIMS, spacing: SPACING, origin: ORIGIN, axes: AXES, type: 'i16', modality: 'CT', values: huAt,
            }),
        });
        ({ page } = viewer);
        ids.demo = await hook(() => window.__surlens.state.volumeId);
        await stillDigest(page, 90000);
        ids.ct = await loadVolume(page, 'measure-oblique.mha');
        const info = await hook(() => window.__surlens.info);
        // The view: crosshair on A, W 400 L 40, pane 3 oblique, perpendicular to index axis k (the
        // camera looks along it), centred on the three markers and zoomed 2×.
        const M = voxelLps(info, 28, 26, 20);
        const k = AXES[2];
        const cam = [add(M, mul(k, -250)), M, mul(AXES[1], -1), 30, 0, 100];
        const link = viewLinkFor(viewer.daemon.url, {
            v: ids.ct, ce: voxelLps(info, ...A), wl: [400, 40], pn: ['axial', 'coronal', 'oblique'], c: cam,
            zp: { oblique: [2, 0, 0] },
            l: '2x2', mx: '3d', m: 'BLEND_MODE_DVR', p: '', sh: 0,
        });
        await page.goto('about:blank');   // a new document, not a jump to the hash
        await page.goto(link);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.ct, 60000, 'the CT from the link');
        await settled();
    });

    after(async () => {
        await viewer?.close();
    });

    it('measures a length between two voxel centres clicked in the axial pane of an oblique volume', async (t) => {
        const info = await hook(() => window.__surlens.info);
        const [pa, pb] = [voxelLps(info, ...A), voxelLps(info, ...B)];
        assert.ok(Math.abs(pa[2] - pb[2]) < 1e-9, 'A and B are not in one axial plane');
        const centre0 = await hook(() => window.__surlens.state.centre.slice());
        // The markers are where the pane shows them (the daemon's frame, W 400 L 40: 1000 HU white,
        // the 40 HU body mid-grey).
        const at = [await screenOf('axial', pa), await screenOf('axial', pb), await screenOf('axial', mul(add(pa, pb), 0.5))];
        const px = await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', at.map((q) => q.local)]);
        assert.ok(px[0].frame[0] >= 250 && px[1].frame[0] >= 250, `markers not white: ${px[0].frame} ${px[1].frame}`);
        assert.ok(Math.abs(px[2].frame[0] - 127.5) <= 2, `the body between them is ${px[2].frame}`);

        await key('m');
        assert.equal(await hook(() => window.__surlens.measureTool), 'length');
        assert.equal(await page.getAttribute('#tool-length', 'aria-pressed'), 'true');
        await clickAt('axial', pa);
        await clickAt('axial', pb);
        await count(1);
        const [m] = await measurements();
        const want = dist(pa, pb);
        assert.equal(m.type, 'length');
        assert.equal(m.pane, 'axial');
        assert.equal(m.unit, 'mm');
        assert.ok(Math.abs(m.value - want) < 0.1, `length ${m.value} mm, the voxel centres are ${want} mm apart`);
        assert.ok(Math.abs(want - 32 * SPACING[0]) < 1e-9);
        assert.equal(m.lines[0], `${want.toFixed(1)} mm`);
        m.points.forEach((p, n) => assert.ok(dist(p, [pa, pb][n]) < 0.05, `point ${n} at ${p}, not ${[pa, pb][n]}`));
        // Clicks with a tool set no crosshair; the measurement is drawn where it was clicked.
        assert.deepEqual(await hook(() => window.__surlens.state.centre.slice()), centre0);
        assert.ok(m.drawnIn.axial, 'the length is not drawn in the axial pane');
        // Drawn in canvas px; on screen (the canvas scaled to its box) where it was clicked, within
        // the rounding of the canvas's size to whole pixels.
        const view = await hook(() => window.__surlens.paneView('axial'));
        const box = await page.locator(canvasOf('axial')).boundingBox();
        m.drawnIn.axial.forEach(([x, y], n) => {
            const css = [(x * box.width) / view.width, (y * box.height) / view.height];
            assert.ok(Math.hypot(css[0] - at[n].local[0], css[1] - at[n].local[1]) < 0.25,
                `drawn at ${css} (CSS px), clicked at ${at[n].local}`);
        });
        // A and B lie in slice k = 20, the oblique pane's plane: drawn there too; the coronal
        // plane through A misses B: not drawn there.
        assert.ok(m.drawnIn.oblique, 'the length is not drawn in the oblique pane (its plane holds both points)');
        assert.equal(m.drawnIn.coronal, undefined, 'the length is drawn in the coronal pane');
        t.diagnostic(`length A–B: ${m.value.toFixed(4)} mm (voxel centres ${want.toFixed(4)} mm apart, 32 × 0.7 mm), error ${Math.abs(m.value - want).toExponential(1)} mm`);
    });

    it('measures a right angle and an anisotropic diagonal in the oblique pane', async (t) => {
        const info = await hook(() => window.__surlens.info);
        const [pa, pb, pc] = [A, B, C].map((v) => voxelLps(info, ...v));
        await key('n');
        assert.equal(await hook(() => window.__surlens.measureTool), 'angle');
        await clickAt('oblique', pb);
        await clickAt('oblique', pa);    // the vertex
        await clickAt('oblique', pc);
        await count(2);
        const angle = (await measurements())[1];
        assert.equal(angle.type, 'angle');
        assert.equal(angle.pane, 'oblique');
        assert.ok(Math.abs(angle.value - 90) <= 0.5, `angle ${angle.value}°`);
        assert.equal(angle.lines[0], `${angle.value.toFixed(1)}°`);
        assert.ok(angle.drawnIn.oblique, 'the angle is not drawn');
        assert.equal(angle.drawnIn.axial, undefined, 'C is not in the axial plane, the angle is drawn there');
        // B to C with a drag: 32 × 0.7 mm along i and 24 × 0.9 mm along j.
        await key('m');
        await dragBetween('oblique', pb, pc);
        await count(3);
        const diag = (await measurements())[2];
        const want = Math.hypot(32 * SPACING[0], 24 * SPACING[1]);
        assert.ok(Math.abs(dist(pb, pc) - want) < 1e-9);
        assert.ok(Math.abs(diag.value - want) < 0.1, `B–C ${diag.value} mm, not ${want}`);
        t.diagnostic(`angle B–A–C ${angle.value.toFixed(4)}° (90); B–C dragged: ${diag.value.toFixed(4)} mm (${want.toFixed(4)})`);
        if (shots) {
            await key('Escape');
            await page.locator('#viewer').screenshot({ path: path.join(shots, 'measure-length.png') });
        }
    });

    it('gives an ellipse ROI in a region of one value exactly that value, SD 0, and counts the voxels', async (t) => {
        const info = await hook(() => window.__surlens.info);
        await key('o');
        assert.equal(await hook(() => window.__surlens.measureTool), 'ellipse');
        // Axial: in the body between A and B, 4 × 3 mm semi-axes.
        const q = voxelLps(info, 28, 14, 20);
        const ax = await hook(() => window.__surlens.slicePlane('axial'));
        await dragBetween('axial', add(q, add(mul(ax.right, -4), mul(ax.up, -3))), add(q, add(mul(ax.right, 4), mul(ax.up, 3))));
        await count(4);
        const req = await hook(() => window.__surlens.roiRequest);
        assert.deepEqual([req.right, req.up].map((v) => [v.x, v.y, v.z].map((x) => Math.round(x * 1e9) / 1e9 + 0)),
            [[1, 0, 0], [0, -1, 0]], 'the axial ROI is not along the pane\'s axes');
        assert.ok(Math.abs(req.radiusRightMm - 4) < 1e-3 && Math.abs(req.radiusUpMm - 3) < 1e-3, `radii ${req.radiusRightMm}, ${req.radiusUpMm}`);
        const r1 = await statsOf(4);
        assert.equal(r1.statsError, null, `the daemon refused the ROI: ${r1.statsError}`);
        assert.equal(r1.stats.mean, BODY.hu, `mean ${r1.stats.mean}`);
        assert.equal(r1.stats.sd, 0);
        assert.equal(r1.stats.min, BODY.hu);
        assert.equal(r1.stats.max, BODY.hu);
        assert.equal(r1.stats.partial, false);
        assert.ok(Math.abs(r1.stats.areaMm2 - Math.PI * 12) < 0.01, `area ${r1.stats.areaMm2}`);
        assert.ok(r1.stats.samples > 50, `${r1.stats.samples} samples`);
        assert.equal(r1.unit, 'HU');
        assert.deepEqual(r1.lines.slice(0, 3), ['40.0 ± 0.0 HU', 'min 40 · max 40', 'area 37.7 mm²']);

        // Oblique, along the voxel axes: the grid is on voxel centres, so the daemon counts exactly
        // the voxel centres inside the ellipse.
        const ob = await hook(() => window.__surlens.slicePlane('oblique'));
        const q2 = voxelLps(info, 28, 26, 20);
        await dragBetween('oblique', add(q2, add(mul(ob.right, -5), mul(ob.up, -4))), add(q2, add(mul(ob.right, 5), mul(ob.up, 4))));
        await count(5);
        const r2 = await statsOf(5);
        const want2 = bruteForceEllipse(info, r2, 20);
        assert.deepEqual([r2.stats.samples, r2.stats.mean, r2.stats.sd], [want2.samples, 40, 0], `oblique ROI ${JSON.stringify(r2.stats)}`);
        // Across the volume's edge (index i = 0) and the body's (i = 4): partial, and the mean, SD,
        // min and max of the voxels inside.
        const q3 = voxelLps(info, 1, 26, 20);
        await dragBetween('oblique', add(q3, add(mul(ob.right, -3), mul(ob.up, -3.2))), add(q3, add(mul(ob.right, 3), mul(ob.up, 3.2))));
        await count(6);
        const r3 = await statsOf(6);
        const want3 = bruteForceEllipse(info, r3, 20);
        assert.equal(want3.partial, true);
        assert.equal(r3.stats.partial, true, 'an ellipse across the edge is not partial');
        assert.equal(r3.stats.samples, want3.samples, `samples ${r3.stats.samples}, voxel centres inside ${want3.samples}`);
        assert.ok(Math.abs(r3.stats.mean - want3.mean) < 1e-9, `mean ${r3.stats.mean}, not ${want3.mean}`);
        assert.ok(Math.abs(r3.stats.sd - want3.sd) < 1e-9, `SD ${r3.stats.sd}, not ${want3.sd}`);
        assert.deepEqual([r3.stats.min, r3.stats.max], [-1000, 40]);
        assert.ok(r3.lines.includes('partly outside the volume'));
        t.diagnostic(`axial ROI: ${r1.stats.samples} samples, mean ${r1.stats.mean} SD ${r1.stats.sd}; oblique ROI: ` +
            `${r2.stats.samples} samples = voxel centres inside; edge ROI: ${r3.stats.samples} samples, mean ` +
            `${r3.stats.mean.toFixed(3)} ± ${r3.stats.sd.toFixed(3)} HU (brute force ${want3.mean.toFixed(3)} ± ${want3.sd.toFixed(3)})`);
        await key('Escape');
        if (shots) await page.locator('.pane-slice[data-slot="2"]').screenshot({ path: path.join(shots, 'measure-roi.png') });
    });

    it('measures a length between two points picked on the 3-D view', async (t) => {
        await key('r');
        await key('2');   // MIP: every ray through the body shows it
        await stillDigest(page, 90000);
        await key('m');
        const canvas = page.locator('#view3d');
        const box = await canvas.boundingBox();
        const picks = [];
        for (const [fx, fy] of [[0.42, 0.42], [0.6, 0.58]]) {
            const old = await hook(() => window.__surlens.debug.pick?.requestId ?? '');
            await canvas.click({ position: { x: box.width * fx, y: box.height * fy } });
            const p = await waitFor(page, (o) => {
                const r = window.__surlens.debug.pick;
                return r && r.requestId !== o ? r : null;
            }, old, 30000, 'the pick');
            assert.ok(p.hit, `the click at ${fx},${fy} hit nothing`);
            picks.push([p.point.x, p.point.y, p.point.z].map((v) => Number(v ?? 0)));
        }
        await count(7);
        const m = (await measurements())[6];
        assert.equal(m.pane, '3d');
        assert.ok(Math.abs(m.value - dist(picks[0], picks[1])) < 1e-9, `3-D length ${m.value}, picks ${dist(picks[0], picks[1])} apart`);
        await waitFor(page, () => window.__surlens.measurements()[6].drawnIn['3d'], undefined, 10000, 'the 3-D length drawn');
        t.diagnostic(`3-D length between picks: ${m.value.toFixed(3)} mm`);
        await key('m');
        assert.equal(await hook(() => window.__surlens.measureTool), '');
    });

    it('lists the measurements, keeps them per volume and in the view link, deletes and exports them', async (t) => {
        const items = await page.locator('#measure-list li').count();
        assert.equal(items, 7);
        const mine = await measurements();
        assert.match(await page.textContent('#measure-list li:nth-child(1)'), /1 Length · Axial.*22\.4 mm/);
        // Another volume has none; switching back brings them back.
        await page.click(`#volume-list button[data-id="${ids.demo}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.demo, 60000, 'the demo volume');
        assert.equal((await measurements()).length, 0);
        assert.match(await page.textContent('#measure-list'), /No measurements yet/);
        await page.click(`#volume-list button[data-id="${ids.ct}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.ct, 60000, 'the CT again');
        await count(7);
        // The view link, in a fresh page: the same measurements, the ellipses measured again.
        await sleep(600);   // the address bar follows after 400 ms
        const link = await hook(() => window.__surlens.viewLink());
        const other = await viewer.browser.context.newPage();
        try {
            await other.goto(link);
            await waitFor(other, (v) => window.__surlens.info?.id === v, ids.ct, 60000, 'the linked CT');
            await waitFor(other, () => window.__surlens.measurements().length === 7 &&
                window.__surlens.measurements().every((m) => m.type !== 'ellipse' || m.stats), undefined, 30000, 'the measurements from the link');
            const theirs = await other.evaluate(() => window.__surlens.measurements());
            theirs.forEach((m, i) => {
                assert.equal(m.type, mine[i].type);
                assert.equal(m.pane, mine[i].pane);
                m.points.forEach((p, n) => assert.ok(dist(p, mine[i].points[n]) < 1e-4, `measurement ${i + 1} point ${n} moved`));
                if (m.type === 'ellipse') {
                    assert.equal(m.stats.samples, mine[i].stats.samples, `ellipse ${i + 1} counts other voxels after the link`);
                    assert.ok(Math.abs(m.stats.mean - mine[i].stats.mean) < 1e-9);
                } else {
                    assert.ok(Math.abs(m.value - mine[i].value) < 1e-3, `measurement ${i + 1}: ${m.value} vs ${mine[i].value}`);
                }
            });
            t.diagnostic(`view link of ${link.length} characters brings back ${theirs.length} measurements`);
        } finally {
            await other.close();
        }
        // Delete the angle: the list, the state and the link lose it.
        await page.click('#measure-list li:nth-child(2) .measure-delete');
        await count(6);
        assert.deepEqual((await measurements()).map((m) => m.type), ['length', 'length', 'ellipse', 'ellipse', 'ellipse', 'length']);
        await sleep(600);
        const link2 = await hook(() => window.__surlens.viewLink());
        await page.goto('about:blank');
        await page.goto(link2);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.ct, 60000, 'the CT after a reload');
        await count(6);
        await settled();
        await waitFor(page, () => window.__surlens.measurements().every((m) => m.type !== 'ellipse' || m.stats),
            undefined, 30000, 'the ellipses measured again');
        // Export JSON: the points in LPS mm and the values.
        const shown = await measurements();
        const [download] = await Promise.all([page.waitForEvent('download'), page.click('#measure-export')]);
        assert.match(download.suggestedFilename(), /-measurements\.json$/);
        const report = JSON.parse(fs.readFileSync(await download.path(), 'utf8'));
        assert.equal(report.volume.id, ids.ct);
        assert.match(report.volume.name, /measure-oblique/);
        assert.equal(report.measurements.length, 6);
        report.measurements.forEach((m, i) => {
            assert.equal(m.type, shown[i].type);
            assert.deepEqual(m.points, shown[i].points.map(([x, y, z]) => ({ x, y, z })));
            if (m.type === 'ellipse') {
                assert.equal(m.unit, 'HU');
                assert.equal(m.stats.mean, shown[i].stats.mean);
                assert.equal(m.stats.samples, shown[i].stats.samples);
            } else {
                assert.equal(m.value, shown[i].value);
            }
        });
        assert.equal(report.measurements[0].unit, 'mm');
        t.diagnostic(`export: ${report.measurements.length} measurements, ${JSON.stringify(report).length} bytes`);
        // Clear all.
        await page.click('#measure-clear');
        await count(0);
        assert.equal(await page.isDisabled('#measure-export'), true);
    });
});
