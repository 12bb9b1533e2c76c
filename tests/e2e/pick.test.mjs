// Linked 3-D picking and the presets the daemon sends, in headless Chromium against the real daemon
// on Colin27 (issue 16 and issue 15): a click on the 3-D view asks the daemon which point the
// clicked pixel shows (the same ray march that renders it), moves the slice panes' crosshair there
// and marks it in 3-D at the clicked pixel; moving the crosshair in a slice moves the mark; the
// preset editor starts from the points the daemon fitted to this volume.

import assert from 'node:assert/strict';
import { after, before, describe, it } from 'node:test';

import path from 'node:path';

import { openViewer, screenshotDir, sliceCanvas, sliceDigest, stillDigest, waitFor } from './helpers.mjs';

const shots = screenshotDir();

describe('Picking in the 3-D view', { timeout: 240000 }, () => {
    let viewer;
    let page;
    const hook = (fn, arg) => page.evaluate(fn, arg);

    before(async () => {
        viewer = await openViewer({ name: 'pick', readyTimeout: 120000 });
        ({ page } = viewer);
        await stillDigest(page, 60000);
    });

    after(async () => {
        await viewer?.close();
    });

    it('sends the presets fitted to the volume, and the editor starts from them', async () => {
        const got = await hook(() => {
            const s = window.__surlens;
            return {
                names: s.info.presets.map((p) => p.preset), listed: s.hello.presets,
                dflt: s.info.defaultPreset, proj: s.info.defaultProjectionPreset,
                preset: s.state.preset, source: document.querySelector('#tf-source')?.textContent,
                mr: s.info.presets.find((p) => p.preset === 'MR-Default'),
            };
        });
        assert.deepEqual(got.names, got.listed, 'one fitted preset per preset the daemon lists');
        assert.equal(got.dflt, 'MR-Default');
        assert.equal(got.proj, 'MR-MIP');
        assert.equal(got.preset, 'MR-Default', 'the viewer starts with the daemon\'s default');
        assert.match(got.source, /^preset MR-Default/, `the editor's source: ${got.source}`);
        // MR presets come fitted to this volume's histogram, not as Slicer's raw numbers.
        assert.ok(got.mr.opacity.length >= 4);
        assert.notEqual(Number(got.mr.opacity[1].x ?? 0), 20);
    });

    it('moves the crosshair to the point a click on the 3-D view shows, and marks it there', async () => {
        const canvas = page.locator('#view3d');
        const box = await canvas.boundingBox();
        const before = await hook(() => window.__surlens.state.centre.slice());
        // The middle of the head, a little off-centre so that the point is not the volume's centre.
        const cx = box.width * 0.45;
        const cy = box.height * 0.4;
        await canvas.click({ position: { x: cx, y: cy } });
        const pick = await waitFor(page, () => window.__surlens.debug.pick ?? null, undefined, 30000, 'the pick answer');
        assert.ok(pick.hit, `the click on the head hit nothing: ${JSON.stringify(pick)}`);
        assert.ok(pick.inside, 'the picked point lies in the volume');
        // What DVR shows there is tissue (the MR-Default preset is transparent below ~20).
        assert.ok(Number(pick.value) > 20, `picked value ${pick.value}`);
        const p = [pick.point.x, pick.point.y, pick.point.z].map(Number);
        const centre = await waitFor(page, (want) => {
            const c = window.__surlens.state.centre;
            return Math.hypot(c[0] - want[0], c[1] - want[1], c[2] - want[2]) < 1e-6 ? c : null;
        }, p, 10000, 'the crosshair at the picked point');
        assert.notDeepEqual(centre, before);
        // The camera looks along +P from the front (anterior): the visible point is on the
        // front of the head, ahead of the volume's centre.
        const info = await hook(() => window.__surlens.info);
        const originY = Number(info.origin.y ?? 0);
        const extentY = Number(info.spacing.y) * (Number(info.dims[1]) - 1);
        assert.ok(p[1] < originY + extentY / 2, `picked y ${p[1]} is behind the middle`);
        // The slice panes go there: the axial slice request passes through the point.
        await sliceDigest(page, 'axial', 60000);
        const axial = await hook(() => window.__surlens.lastSlice('axial'));
        assert.ok(Math.abs(Number(axial.centre.z) - p[2]) < 1e-6, `axial centre z ${axial.centre.z}, not ${p[2]}`);
        // The 3-D view marks the crosshair at the clicked pixel (the picked point projects back
        // onto the ray it was found on).
        const mark = await hook(() => window.__surlens.crossIn3d);
        const dims = await hook(() => {
            const c = document.querySelector('#view3d');
            return { w: c.width, h: c.height, cssW: c.getBoundingClientRect().width };
        });
        const scale = dims.w / dims.cssW;
        assert.ok(mark, 'no crosshair mark in the 3-D view');
        assert.ok(Math.hypot(mark.x - cx * scale, mark.y - cy * scale) < 2 * scale,
            `mark at ${mark.x},${mark.y}, click at ${cx * scale},${cy * scale}`);
        if (shots) {
            await sliceDigest(page, 'coronal', 60000);
            await page.locator('#viewer').screenshot({ path: path.join(shots, 'reading-pick.png') });
        }
    });

    it('moves the 3-D mark when the crosshair moves in a slice pane', async () => {
        const before = await hook(() => window.__surlens.crossIn3d);
        // Ten slices up in the axial pane: the crosshair rises 10 mm, its mark rises on screen.
        await page.locator(sliceCanvas('axial')).focus();
        for (let i = 0; i < 10; ++i) await page.keyboard.press('ArrowUp');
        const after = await waitFor(page, (y0) => {
            const m = window.__surlens.crossIn3d;
            return m && m.y < y0 - 3 ? m : null;
        }, before.y, 20000, 'the 3-D mark to rise');
        assert.ok(Math.abs(after.x - before.x) < 3, 'the mark moved sideways');
    });

    it('shows the value of the voxel under the cursor in a slice pane', async () => {
        const canvas = page.locator(sliceCanvas('axial'));
        const box = await canvas.boundingBox();
        await page.mouse.move(box.x + box.width * 0.5, box.y + box.height * 0.45);
        const probe = await waitFor(page, () => {
            const p = window.__surlens.debug.probe;
            return p && p.inside ? p : null;
        }, undefined, 15000, 'a probe under the cursor');
        const text = await waitFor(page, () => document.querySelector('.pane-slice[data-slot="0"] .pane-probe')
            ?.textContent || null, undefined, 5000, 'the value in the pane');
        // An MR volume: the value as stored in real units, no HU.
        assert.equal(Number(text), Number(probe.value), `readout "${text}" for value ${probe.value}`);
        assert.ok(Number(probe.value) > 0, 'the middle of the brain is not background');
        await page.mouse.move(box.x + box.width + 200, box.y - 50);
    });

    it('says when a click shows nothing, and keeps the crosshair', async () => {
        const centre = await hook(() => window.__surlens.state.centre.slice());
        const n0 = await hook(() => window.__surlens.debug.pick);
        await page.locator('#view3d').click({ position: { x: 3, y: 3 } });
        const pick = await waitFor(page, (old) => {
            const p = window.__surlens.debug.pick;
            return p && p.requestId !== old.requestId ? p : null;
        }, n0, 30000, 'the corner pick');
        assert.equal(pick.hit, false);
        assert.deepEqual(await hook(() => window.__surlens.state.centre.slice()), centre);
    });
});
