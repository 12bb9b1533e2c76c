// Thick-slab slice panes in headless Chromium against the real daemon (issue 16): MIP, MinIP and
// average slabs on a small volume the test writes (MetaImage, 8-bit, 1.0 × 0.8 × 2.0 mm), whose
// values are constant over 6 × 6-voxel blocks in each axial slice and random from slice to slice,
// so that every pixel of the axial pane at a block's centre must show exactly the brute-force
// maximum, minimum or mean of the voxels the slab spans (window 255, level 127.5: grey = value).
// Screenshots go to $SURLENS_E2E_SCREENSHOTS when it is set.

import assert from 'node:assert/strict';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
    SLICES, loadVolume, openViewer, planePixel, pressKey, screenshotDir, seeded, settle, sliceCanvas, sliceDigest,
    stillDigest, viewState, voxelLps, waitFor, writeMetaImage,
} from './helpers.mjs';

const shots = screenshotDir();

const DIMS = [36, 30, 31];
const SPACING = [1.0, 0.8, 2.0];
const ORIGIN = [10, -12, -30];
const BLOCK = 6;
const rnd = seeded(16);
const TABLE = [];   // [bi][bj][k]
for (let bi = 0; bi < DIMS[0] / BLOCK; ++bi) {
    TABLE.push([]);
    for (let bj = 0; bj < DIMS[1] / BLOCK; ++bj) {
        TABLE[bi].push(Array.from({ length: DIMS[2] }, () => Math.floor(rnd() * 256)));
    }
}
const value = (i, j, k) => TABLE[Math.floor(i / BLOCK)][Math.floor(j / BLOCK)][k];
// The blocks whose centres are checked: corners, edges and the middle, clear of the crosshair.
const BLOCKS = [[0, 0], [1, 3], [2, 1], [4, 4], [5, 0], [5, 2], [3, 3], [0, 4]];

// The daemon's slab (renderer/slice.cpp SlabStepsFor): samples k0 + m, |m| <= floor(t / 2 / step),
// one voxel step (2 mm along the axial normal) apart, those outside the volume left out.
function slabExpect(mode, thicknessMm, k0, bi, bj) {
    const h = Math.floor(thicknessMm / 2 / SPACING[2] + 1e-9);
    const vals = [];
    for (let m = -h; m <= h; ++m) {
        const k = k0 + m;
        if (k >= 0 && k < DIMS[2]) vals.push(TABLE[bi][bj][k]);
    }
    if (mode === 'BLEND_MODE_MIP') return Math.max(...vals);
    if (mode === 'BLEND_MODE_MINIP') return Math.min(...vals);
    if (mode === 'BLEND_MODE_AVERAGE') return Math.round(vals.reduce((s, v) => s + v, 0) / vals.length);
    return TABLE[bi][bj][k0];
}

let viewer;
let page;
const ids = {};
const hook = (fn, arg) => page.evaluate(fn, arg);
const state = () => viewState(page);

const key = (k) => pressKey(page, k);
const settled = (timeout = 90000) => settle(page, { timeout });

// The axial pane's slice index (k) and, at the pixel holding each checked block's centre, the
// grey of the daemon's frame.
async function blockGreys() {
    await sliceDigest(page, 'axial', 60000);
    const info = await hook(() => window.__surlens.info);
    const plane = await hook(() => window.__surlens.slicePlane('axial'));
    const { width, height } = await hook(() => window.__surlens.paneView('axial'));
    const k0 = Math.round((plane.centre[2] - ORIGIN[2]) / SPACING[2]);
    assert.ok(Math.abs(ORIGIN[2] + k0 * SPACING[2] - plane.centre[2]) < 1e-9, `the axial plane is not on slice ${k0}`);
    const pts = BLOCKS.map(([bi, bj]) => {
        const P = voxelLps(info, bi * BLOCK + (BLOCK - 1) / 2, bj * BLOCK + (BLOCK - 1) / 2, k0);
        return planePixel(plane, P, width, height).map(Math.floor);
    });
    const px = await hook(([n, p]) => window.__surlens.slicePixels(n, p), ['axial', pts]);
    return { k0, greys: px.map((q) => q.frame[0]), inside: px.map((q) => q.inside) };
}

async function checkSlab(mode, thickness, what) {
    const { k0, greys, inside } = await blockGreys();
    const want = BLOCKS.map(([bi, bj]) => slabExpect(mode, thickness, k0, bi, bj));
    inside.forEach((v, n) => assert.ok(v, `block ${BLOCKS[n]} is off the volume`));
    greys.forEach((g, n) => assert.ok(Math.abs(g - want[n]) <= 1,
        `${what}, slice ${k0}: block ${BLOCKS[n]} shows ${g}, the brute force says ${want[n]} (all: ${greys} vs ${want})`));
    return { k0, greys, want, exact: greys.every((g, n) => g === want[n]) };
}

async function slabSent(name) {
    const req = await hook((n) => window.__surlens.lastSlice(n), name);
    return { thickness: req.slabThicknessMm, mode: req.slabMode };
}

describe('Slab slice panes', { timeout: 600000 }, () => {
    before(async () => {
        viewer = await openViewer({
            name: 'slab', readyTimeout: 120000,
            data: (dir) => writeMetaImage(path.join(dir, 'slab-blocks.mha'), {
                dims: DIMS, spacing: SPACING, origin: ORIGIN, type: 'u8', values: value,
            }),
        });
        ({ page } = viewer);
        ids.demo = await hook(() => window.__surlens.state.volumeId);
        await stillDigest(page, 90000);
        ids.blocks = await loadVolume(page, 'slab-blocks.mha');
        // Grey = value: window 255, level 127.5 (renderer/slice.cpp: (v - (L - W/2)) / W · 255).
        await page.fill('#wl-window', '255');
        await page.fill('#wl-level', '127.5');
        await page.press('#wl-level', 'Enter');
        await waitFor(page, () => window.__surlens.state.window === 255 && window.__surlens.state.level === 127.5,
            undefined, 5000, 'W 255 L 127.5');
        await settled();
    });

    after(async () => {
        await viewer?.close();
    });

    it('shows a thin slice without slab fields, then a MIP slab of 10 mm by default', async (t) => {
        for (const p of SLICES) assert.deepEqual(await slabSent(p), { thickness: undefined, mode: undefined }, `${p}: slab fields on a thin slice`);
        assert.equal(await page.isDisabled('#slab-mm'), true, 'the thickness is editable with the slab off');
        const thin = await checkSlab('', 0, 'thin slice');
        assert.equal(thin.k0, 15, 'the crosshair is not on the middle slice');
        await page.selectOption('#slab-mode', 'BLEND_MODE_MIP');
        await sliceDigest(page, 'axial', 60000);
        assert.deepEqual((await state()).slab, { mode: 'BLEND_MODE_MIP', thickness: 10 });
        for (const p of SLICES) {
            await sliceDigest(page, p, 60000);
            assert.deepEqual(await slabSent(p), { thickness: 10, mode: 'BLEND_MODE_MIP' }, `${p}: the slab request`);
            const left = (await hook((n) => window.__surlens.paneView(n), p)).left;
            assert.ok(left.includes('MIP slab 10 mm'), `${p}: labels ${left.join(' | ')}`);
        }
        assert.equal(await page.inputValue('#slab-mm'), '10');
        const mip = await checkSlab('BLEND_MODE_MIP', 10, 'MIP 10 mm');
        assert.ok(mip.greys.some((g, n) => g !== thin.greys[n]), 'the MIP slab looks like the thin slice');
        t.diagnostic(`thin slice ${thin.greys}; MIP 10 mm (slices 13–17) ${mip.greys} = brute force ${mip.want}` +
            `${mip.exact ? ' exactly' : ' (±1)'}`);
    });

    it('projects MinIP and average slabs of the thickness typed, and clips a slab at the volume\'s end', async (t) => {
        await page.selectOption('#slab-mode', 'BLEND_MODE_MINIP');
        await page.fill('#slab-mm', '7');
        await page.press('#slab-mm', 'Enter');
        await waitFor(page, () => window.__surlens.state.slab.thickness === 7, undefined, 5000, 'a 7 mm slab');
        await sliceDigest(page, 'axial', 60000);
        assert.deepEqual(await slabSent('axial'), { thickness: 7, mode: 'BLEND_MODE_MINIP' });
        assert.equal(await page.inputValue('#slab-thickness'), '7');
        const minip = await checkSlab('BLEND_MODE_MINIP', 7, 'MinIP 7 mm');
        await page.selectOption('#slab-mode', 'BLEND_MODE_AVERAGE');
        await page.fill('#slab-mm', '10');
        await page.press('#slab-mm', 'Enter');
        await waitFor(page, () => window.__surlens.state.slab.thickness === 10, undefined, 5000, 'a 10 mm slab');
        const avg = await checkSlab('BLEND_MODE_AVERAGE', 10, 'average 10 mm');
        const left = (await hook(() => window.__surlens.paneView('axial'))).left;
        assert.ok(left.includes('Average slab 10 mm'), `labels ${left.join(' | ')}`);
        // A thickness over the daemon's 300 mm is refused in the page.
        await page.fill('#slab-mm', '301');
        await page.press('#slab-mm', 'Enter');
        await waitFor(page, () => /300 mm/.test(document.getElementById('toast').textContent), undefined, 5000, 'the refusal');
        assert.equal((await state()).slab.thickness, 10);
        // Near the bottom of the stack (slice 1) a MIP slab of 10 mm spans slices 0–3 only.
        await page.selectOption('#slab-mode', 'BLEND_MODE_MIP');
        await page.focus(sliceCanvas('axial'));
        for (let i = 0; i < 14; ++i) await page.keyboard.press('ArrowDown');
        const edge = await checkSlab('BLEND_MODE_MIP', 10, 'MIP 10 mm at slice 1');
        assert.equal(edge.k0, 1);
        t.diagnostic(`MinIP 7 mm (slices 14–16) ${minip.greys}${minip.exact ? ' exact' : ''}; average 10 mm ${avg.greys}` +
            `${avg.exact ? ' exact' : ''}; MIP at slice 1 (0–3) ${edge.greys}${edge.exact ? ' exact' : ''}`);
    });

    it('keeps the slab in the view link, and b cycles it off', async (t) => {
        await settled();
        const mine = {};
        for (const p of SLICES) mine[p] = await hook((n) => window.__surlens.lastSlice(n), p);
        const greys = (await blockGreys()).greys;
        await new Promise((r) => setTimeout(r, 600));
        const link = await hook(() => window.__surlens.viewLink());
        const other = await viewer.browser.context.newPage();
        const sPage = page;
        try {
            await other.goto(link);
            page = other;
            await waitFor(page, (v) => window.__surlens.info?.id === v, ids.blocks, 60000, 'the linked volume');
            await settled();
            assert.deepEqual((await state()).slab, { mode: 'BLEND_MODE_MIP', thickness: 10 });
            assert.equal(await page.inputValue('#slab-mode'), 'BLEND_MODE_MIP');
            for (const p of SLICES) {
                const r = await hook((n) => window.__surlens.lastSlice(n), p);
                assert.equal(r.slabThicknessMm, mine[p].slabThicknessMm);
                assert.equal(r.slabMode, mine[p].slabMode);
            }
            assert.deepEqual((await blockGreys()).greys, greys, 'the linked pane shows other pixels');
        } finally {
            page = sPage;
            await other.close();
        }
        // b: MIP → MinIP → average → off.
        for (const want of ['BLEND_MODE_MINIP', 'BLEND_MODE_AVERAGE', '']) {
            await key('b');
            await waitFor(page, (w) => window.__surlens.state.slab.mode === w, want, 5000, `slab ${want || 'off'}`);
        }
        await sliceDigest(page, 'axial', 60000);
        assert.deepEqual(await slabSent('axial'), { thickness: undefined, mode: undefined });
        const left = (await hook(() => window.__surlens.paneView('axial'))).left;
        assert.ok(!left.some((l) => /slab/.test(l)), `a slab label on a thin slice: ${left}`);
        await checkSlab('', 0, 'thin slice again');
        t.diagnostic(`view link restores the MIP 10 mm slab (${link.length} characters); b cycled back to thin slices`);
    });

    it('shows a MIP slab on the demo head', async () => {
        await page.click(`#volume-list button[data-id="${ids.demo}"]`);
        await waitFor(page, (v) => window.__surlens.info?.id === v, ids.demo, 60000, 'the demo volume');
        assert.deepEqual((await state()).slab.mode, '', 'the slab followed to another volume');
        await page.selectOption('#slab-mode', 'BLEND_MODE_MIP');
        await page.fill('#slab-mm', '20');
        await page.press('#slab-mm', 'Enter');
        await settled();
        const d = await sliceDigest(page, 'axial', 60000);
        assert.ok(Math.max(...d) > 100, 'the MIP slab of the head is dark');
        if (shots) {
            await waitFor(page, () => document.getElementById('toast').hidden, undefined, 10000, 'the toast gone');
            await page.locator('#viewer').screenshot({ path: path.join(shots, 'slab-mip.png') });
        }
    });
});
