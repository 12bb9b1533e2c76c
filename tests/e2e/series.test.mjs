// A DICOM folder of several series and a damaged stored volume, as a reader meets them in the
// viewer: loading pydicom's test-file folder opens an image series (not the RT dose grid), says the
// folder holds others and offers each with its description, modality, size and image count; a
// click opens the chosen one. A stored volume whose catalogue entry was damaged while the daemon
// was down is reported on the page, not silently dropped.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import { openViewer, screenshotDir, waitFor } from './helpers.mjs';

const shots = screenshotDir();
let viewer;
let page;

describe('Several series in a folder, a damaged stored copy', { timeout: 240000 }, () => {
    before(async () => {
        viewer = await openViewer({ name: 'series' });
        ({ page } = viewer);
    });

    after(async () => {
        await viewer?.close();
    });

    it('offers every series of a mixed folder and opens the chosen one', async () => {
        const demoId = await page.evaluate(() => window.__surlens.state.volumeId);
        await page.fill('#load-path', 'pydicom');
        await page.click('#load-form button[type=submit]');
        const first = await waitFor(page, (d) => {
            const s = window.__surlens;
            return s.state.volumeId !== d && s.info?.id === s.state.volumeId ? s.info : null;
        }, demoId, 90000, 'the folder to open');
        assert.notEqual(first.modality, 'RTDOSE', 'the folder opened its dose grid');

        await page.waitForSelector('#series-chooser:not([hidden]) #series-list button', { timeout: 30000 });
        const offered = await page.$$eval('#series-list button', (bs) => bs.map((b) => ({
            uid: b.dataset.uid, modality: b.dataset.modality, text: b.textContent,
            current: b.getAttribute('aria-current') === 'true', disabled: b.disabled,
        })));
        assert.ok(offered.length > 5, `only ${offered.length} series offered`);
        assert.equal(offered.filter((s) => s.current).length, 1, 'exactly one series is marked open');
        assert.match(await page.textContent('#series-head'), /holds \d+ series/);
        const current = offered.find((s) => s.current);
        assert.equal(current.modality, first.modality);
        assert.match(current.text, /\d+ × \d+ × \d+/, 'the open series shows its size');
        assert.match(current.text, /\d+ images?/, 'the open series shows its image count');
        const dose = offered.find((s) => s.modality === 'RTDOSE' && !s.disabled);
        assert.ok(dose, 'the dose grid is offered');
        if (shots) await page.screenshot({ path: path.join(shots, 'series-chooser.png') });

        await page.click(`#series-list button[data-uid="${dose.uid}"]`);
        const grid = await waitFor(page, (id) => {
            const s = window.__surlens;
            return s.state.volumeId !== id && s.info?.id === s.state.volumeId ? s.info : null;
        }, first.id, 90000, 'the chosen series to open');
        assert.equal(grid.modality, 'RTDOSE');
        await waitFor(page, (uid) => document.querySelector(`#series-list button[data-uid="${uid}"]`)
            ?.getAttribute('aria-current') === 'true', dose.uid, 30000, 'the chosen series marked open');
    });

    it('says so when a stored volume was found damaged after a restart', async () => {
        await viewer.daemon.stop('SIGTERM');
        const volumes = path.join(viewer.stateDir, 'volumes');
        const ids = fs.readdirSync(volumes);
        assert.ok(ids.length >= 2, `stored: ${ids.join(', ')}`);
        const victim = ids[0];
        fs.writeFileSync(path.join(volumes, victim, 'meta.json'), '{"format": "damaged by the test"');
        await viewer.daemon.start();
        await page.reload();
        await page.waitForSelector('#error:not([hidden])', { timeout: 30000 });
        const text = await page.textContent('#error');
        assert.match(text, /integrity check/);
        assert.ok(text.includes(victim.slice(0, 12)), `the notice does not name ${victim}: ${text}`);
        assert.ok(fs.readdirSync(path.join(viewer.stateDir, 'quarantine')).some((d) => d.startsWith(victim)),
            'the damaged entry was not kept aside');
    });
});
