// The still accuracy a reader asks for (Rendering, "Still accuracy"): the view sends it as the
// scene's targetError, the daemon picks the step from its backend's calibration for the still and
// says in the frame whether the calibration can promise it, and the status line says so.

import assert from 'node:assert/strict';
import { after, before, describe, it } from 'node:test';

import { openViewer, stillDigest, viewState, waitFor } from './helpers.mjs';

let viewer;
let page;

// Chooses an accuracy and waits for the still that answers the update it caused.
async function stillFor(target) {
    const before = await page.evaluate(() => window.__surlens.debug.lastUpdateId);
    await page.selectOption('#still-target', String(target));
    await waitFor(page, (b) => window.__surlens.debug.lastUpdateId !== b, before, 20000,
        'an update for the new accuracy');
    const { frame } = await stillDigest(page, 90000);
    return { stats: frame.stats, status: await page.textContent('#st-quality') };
}

describe('still accuracy', () => {
    before(async () => {
        viewer = await openViewer({ name: 'target', readyTimeout: 60000 });  // ch2: 1 mm voxels
        ({ page } = viewer);
        await stillDigest(page, 90000);
    });
    after(async () => viewer?.close());

    it('sends the target, and each still says what the calibration promises', async () => {
        const level = (await stillDigest(page, 90000)).frame.stats;
        assert.equal(level.targetMet, false, 'no target asked: none is met');
        assert.equal(level.stepMm, 0.25, 'the still level: a quarter of the 1 mm voxel');

        const loose = await stillFor(30);
        assert.equal(loose.stats.targetMet, true);
        assert.ok(loose.stats.estimatedPsnrDb >= 30, `calibrated ${loose.stats.estimatedPsnrDb} dB`);
        assert.match(loose.status, /still, ≥ 30 dB \(calibrated ≥ \d+\.\d dB\)/);

        // Beyond what the CPU's DVR calibration can promise: the most accurate setting, said so.
        const tight = await stillFor(45);
        assert.equal(tight.stats.targetMet, false);
        assert.ok(tight.stats.stepMm < loose.stats.stepMm,
            `45 dB steps finer (${tight.stats.stepMm} mm) than 30 dB (${loose.stats.stepMm} mm)`);
        assert.ok(tight.stats.estimatedPsnrDb < 45);
        assert.match(tight.status, /45 dB not reachable: most accurate used/);

        // It is part of the view state (and so of the view link), and going back restores the level.
        assert.equal((await viewState(page)).stillTarget, 45);
        const back = await stillFor(0);
        assert.equal(back.stats.stepMm, 0.25);
        assert.equal(back.stats.targetMet, false);
        assert.doesNotMatch(back.status, /dB/);
    });
});
