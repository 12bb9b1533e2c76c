// A label map in headless Chromium against the real daemon: mricron's aal.nii.gz, whose colour
// table (aal.nii.lut) and names (aal.nii.txt) lie beside it. The slice panes and the 3-D view are
// coloured by label (not grey, not an intensity preset), and the label's name and value show under
// the cursor in a slice pane.

import assert from 'node:assert/strict';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import { openViewer, screenshotDir, sliceCanvas, sliceDigest, stillDigest, waitFor } from './helpers.mjs';

const shots = screenshotDir();
let viewer;
let page;

// Samples of an RGB digest that are clearly coloured (not grey), and their distinct colours.
function colours(digest) {
    const seen = new Set();
    let coloured = 0;
    for (let i = 0; i < digest.length; i += 3) {
        const [r, g, b] = [digest[i], digest[i + 1], digest[i + 2]];
        if (Math.max(r, g, b) - Math.min(r, g, b) > 40) {
            coloured += 1;
            seen.add(`${r >> 4},${g >> 4},${b >> 4}`);
        }
    }
    return { coloured, distinct: seen.size };
}

describe('Label maps', { timeout: 170000 }, () => {
    before(async () => {
        viewer = await openViewer({
            name: 'labels', demo: 'data/mricron/aal.nii.gz',
            ready: () => (window.__surlens.info?.labels?.length ?? 0) > 0, readyWhat: 'aal with its label table',
            readyTimeout: 30000,
        });
        ({ page } = viewer);
    });

    after(async () => {
        await viewer?.close();
    });

    it('knows the table: 116 named labels from aal.nii.lut + aal.nii.txt', async () => {
        const info = await page.evaluate(() => window.__surlens.info);
        assert.equal(info.labelMap, true);
        assert.equal(info.labelSource, 'aal.nii.lut + aal.nii.txt');
        assert.equal(info.labels.length, 116);
        assert.equal(info.labels[0].name, 'Precentral_L');
        assert.equal(Number(info.labels[0].value), 1);
    });

    it('colours the slice panes by label, not in grey', async () => {
        for (const pane of ['axial', 'coronal', 'sagittal']) {
            const c = colours(await sliceDigest(page, pane));
            assert.ok(c.coloured >= 60, `the ${pane} slice has only ${c.coloured} coloured samples of 1024`);
            assert.ok(c.distinct >= 8, `the ${pane} slice has only ${c.distinct} distinct label colours`);
        }
        // Labelled as labels: window/level means nothing for a label map.
        const view = await page.evaluate(() => window.__surlens.paneView('axial'));
        assert.deepEqual(view.right, ['labels']);
    });

    it('renders the 3-D view by label without an intensity preset', async () => {
        const { digest } = await stillDigest(page);
        const c = colours(digest);
        assert.ok(c.distinct >= 6, `the 3-D view has only ${c.distinct} distinct colours (one preset colour map?)`);
        const scene = await page.evaluate(() => window.__surlens.debug.lastScene);
        assert.equal(scene.transferFunction, undefined, 'a transfer function was sent for a label map');
    });

    it('shows the name and value of the label under the cursor in a slice pane', async () => {
        await sliceDigest(page, 'axial');
        const canvas = page.locator(sliceCanvas('axial'));
        const box = await canvas.boundingBox();
        // A spot inside one label, away from the crosshair: the middle of a uniform, coloured
        // 7x7 block of the frame, found in the canvas itself.
        const spot = await page.evaluate(() => {
            const c = document.querySelector('.pane-slice[data-slot="0"] canvas');
            const ctx = c.getContext('2d');
            const d = ctx.getImageData(0, 0, c.width, c.height).data;
            const at = (x, y) => { const i = (y * c.width + x) * 4; return [d[i], d[i + 1], d[i + 2]]; };
            const cx = c.width / 2;
            const cy = c.height / 2;
            for (let y = 10; y < c.height - 10; y += 3) {
                for (let x = 10; x < c.width - 10; x += 3) {
                    if (Math.abs(x - cx) < 15 || Math.abs(y - cy) < 15) continue;
                    const p = at(x, y);
                    if (Math.max(...p) - Math.min(...p) < 40) continue;
                    let same = true;
                    for (let dy = -3; dy <= 3 && same; ++dy) {
                        for (let dx = -3; dx <= 3 && same; ++dx) {
                            const q = at(x + dx, y + dy);
                            same = q[0] === p[0] && q[1] === p[1] && q[2] === p[2];
                        }
                    }
                    if (same) {
                        const r = c.getBoundingClientRect();
                        return { x: x * r.width / c.width, y: y * r.height / c.height, rgb: p };
                    }
                }
            }
            return null;
        });
        assert.ok(spot, 'no uniform coloured spot in the axial pane');
        await page.mouse.move(box.x + spot.x, box.y + spot.y);
        const probe = await waitFor(page, () => {
            const p = window.__surlens.debug.probe;
            return p && p.inside && p.labelled ? p : null;
        }, undefined, 10000, 'a probe of the label under the cursor');
        const info = await page.evaluate(() => window.__surlens.info);
        const label = info.labels.find((l) => Number(l.value) === Number(probe.value));
        assert.ok(label, `value ${probe.value} is not in the table`);
        assert.equal(probe.label, label.name);
        // The colour under the cursor is that label's table colour.
        assert.deepEqual(spot.rgb, [label.r ?? 0, label.g ?? 0, label.b ?? 0],
            `the pixel under the cursor is not ${label.name}'s colour`);
        // And the pane says so.
        const readout = page.locator('.pane-slice[data-slot="0"] .pane-probe');
        await waitFor(page, (name) => document.querySelector('.pane-slice[data-slot="0"] .pane-probe')
            ?.textContent.includes(name), label.name, 5000, 'the name in the pane');
        assert.match(await readout.textContent(), new RegExp(`${label.name}.*\\b${Number(label.value)}\\b`));
        if (shots) await page.screenshot({ path: path.join(shots, 'labels-aal.png') });
        // Leaving the pane clears it.
        await page.mouse.move(box.x + box.width + 200, box.y - 50);
        await waitFor(page, () => !document.querySelector('.pane-slice[data-slot="0"] .pane-probe')
            ?.textContent, undefined, 5000, 'the readout to clear');
    });
});
