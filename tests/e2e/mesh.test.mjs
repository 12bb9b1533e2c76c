// "Download surface" in headless Chromium against the real daemon, which requires a token (the
// page gets it from ?token=): the iso-value follows the view's threshold, the keyboard starts the
// download, the file is a valid binary STL (or PLY) with the triangles the status line reports,
// and the daemon's refusals show in the status line.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import { openViewer, screenshotDir, waitFor } from './helpers.mjs';
import { roundIso } from '../../web-client/js/mesh.js';

const TOKEN = 'e2e-mesh-token';
const shots = screenshotDir();
let viewer;
let page;
let tmp;

// A download started by `action`, as {name, buf}.
async function downloadOf(action, timeout = 60000) {
    const [download] = await Promise.all([page.waitForEvent('download', { timeout }), action()]);
    return { name: download.suggestedFilename(), buf: fs.readFileSync(await download.path()) };
}

async function setField(id, value) {
    await page.fill(`#${id}`, String(value));
}

describe('Download surface', { timeout: 170000 }, () => {
    before(async () => {
        tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'surlens-e2e-mesh-'));
        const tokenFile = path.join(tmp, 'token');
        fs.writeFileSync(tokenFile, `${TOKEN}\n`);
        viewer = await openViewer({
            name: 'mesh', query: `?token=${TOKEN}`, readyTimeout: 30000,
            // ch2 at iso 60 has 5.3 M triangles: over this limit, for the refusal below.
            extra: ['--token-file', tokenFile, '--max-mesh-triangles', '3000000'],
        });
        ({ page } = viewer);
        // The section is folded away until opened (from the keyboard here).
        assert.equal(await page.isVisible('#mesh-go'), false);
        await page.focus('#mesh-details > summary');
        await page.keyboard.press('Enter');
        await page.waitForSelector('#mesh-go', { state: 'visible', timeout: 5000 });
    });

    after(async () => {
        try {
            await viewer?.close();
        } finally {
            if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
        }
    });

    it('starts from the view threshold and follows it until edited', async () => {
        const viewIso = await page.evaluate(() => window.__surlens.state.iso);
        assert.ok(Number.isFinite(viewIso), 'the view has no iso threshold');
        // Rounded to a thousandth of the data range (0..254: one decimal), not 79.4655.
        assert.equal(Number(await page.inputValue('#mesh-iso')), roundIso(viewIso, 0, 254));
        assert.ok(Math.abs(roundIso(viewIso, 0, 254) - viewIso) <= 0.05);
        assert.match(await page.textContent('#mesh-hint'), /Data range 0 to 254/);
        // The view's isosurface threshold moves: the field follows.
        await page.evaluate(() => {
            const s = document.getElementById('iso');
            s.value = '150';
            s.dispatchEvent(new Event('input', { bubbles: true }));
        });
        assert.equal(Number(await page.inputValue('#mesh-iso')), roundIso(Number(await page.inputValue('#iso')), 0, 254));
        // Typed values stay, until "From view".
        await setField('mesh-iso', '200');
        await page.evaluate(() => {
            const s = document.getElementById('iso');
            s.value = '120';
            s.dispatchEvent(new Event('input', { bubbles: true }));
        });
        assert.equal(await page.inputValue('#mesh-iso'), '200');
        // A sensible budget by default: a full-resolution skin is millions of triangles.
        assert.equal(await page.inputValue('#mesh-decimate'), '500000');
        await page.click('#mesh-use-view');
        assert.equal(Number(await page.inputValue('#mesh-iso')), roundIso(Number(await page.inputValue('#iso')), 0, 254));
    });

    it('downloads a binary STL from the keyboard, with its statistics in the status line', async () => {
        await setField('mesh-iso', '200');
        await page.selectOption('#mesh-format', 'MESH_FORMAT_STL');
        await setField('mesh-smooth', '5');
        await setField('mesh-decimate', '');
        await page.check('#mesh-largest');
        await page.focus('#mesh-go');
        const t0 = Date.now();
        const { name, buf } = await downloadOf(() => page.keyboard.press('Enter'));
        const ms = Date.now() - t0;
        assert.equal(name, 'ch2-iso200.stl');
        // 80-byte header, uint32 count, 50 bytes per triangle.
        assert.ok(buf.length >= 84, `STL of ${buf.length} bytes`);
        const n = buf.readUInt32LE(80);
        assert.ok(n > 0, 'the STL has no triangles');
        assert.equal(buf.length, 84 + 50 * n);
        // Every facet's vertices are finite numbers inside the head (LPS mm, within 300 mm).
        for (let t = 0; t < n; t += Math.max(1, Math.floor(n / 500))) {
            for (let k = 3; k < 12; ++k) {
                const x = buf.readFloatLE(84 + 50 * t + 4 * k);
                assert.ok(Number.isFinite(x) && Math.abs(x) < 300, `vertex coordinate ${x}`);
            }
        }
        const last = await page.evaluate(() => window.__surlens.mesh);
        assert.equal(last.ok, true);
        assert.equal(last.stats.triangles, n);
        assert.equal(last.bytes, buf.length);
        assert.equal(last.stats.watertight, true);
        assert.ok(last.stats.areaMm2 > 0 && last.stats.volumeMm3 > 0);
        const status = await page.textContent('#mesh-status');
        assert.match(status, /Saved ch2-iso200\.stl/);
        assert.match(status, new RegExp(`${n.toLocaleString('en-US').replace(/,/g, '\u202f')} triangles`));
        assert.match(status, /mm².*mm³.*watertight/);
        assert.match(await page.textContent('#st-mesh'), /triangles/);
        assert.equal(await page.isDisabled('#mesh-go'), false);
        console.log(`# ch2 iso 200, 5 passes: ${n} triangles, ${buf.length} bytes, click to file ${ms} ms`);
        if (shots) await page.locator('section[aria-labelledby="h-surface"]').screenshot({ path: path.join(shots, 'mesh-panel.png') });
    });

    it('downloads a decimated PLY', async () => {
        await setField('mesh-iso', '180');
        await page.selectOption('#mesh-format', 'MESH_FORMAT_PLY');
        await setField('mesh-smooth', '0');
        await setField('mesh-decimate', '2000');
        const { name, buf } = await downloadOf(() => page.click('#mesh-go'));
        assert.equal(name, 'ch2-iso180.ply');
        const text = buf.toString('latin1', 0, Math.min(buf.length, 512));
        assert.match(text, /^ply\nformat binary_little_endian 1\.0\n/);
        const faces = Number(/element face (\d+)/.exec(text)?.[1]);
        assert.ok(faces > 0 && faces <= 2000, `${faces} faces`);
        assert.equal((await page.evaluate(() => window.__surlens.mesh)).stats.triangles, faces);
    });

    it('shows refusals in the status line', async () => {
        // Checked in the page: nothing is sent.
        await setField('mesh-decimate', '');
        await setField('mesh-iso', '1000');
        await page.click('#mesh-go');
        assert.match(await page.textContent('#mesh-status'), /outside the data range 0 to 254/);
        assert.equal((await page.evaluate(() => window.__surlens.mesh)).status, 0);
        // Refused by the daemon: over --max-mesh-triangles (507).
        await setField('mesh-iso', '60');
        await page.selectOption('#mesh-format', 'MESH_FORMAT_STL');
        let downloaded = false;
        const onDownload = () => { downloaded = true; };
        page.on('download', onDownload);
        await page.click('#mesh-go');
        const last = await waitFor(page, () => {
            const m = window.__surlens.mesh;
            return m && m.status === 507 ? m : null;
        }, undefined, 60000, 'the 507 refusal');
        page.off('download', onDownload);
        assert.equal(last.code, 'RESOURCE_EXHAUSTED');
        const status = await page.textContent('#mesh-status');
        assert.match(status, /^Download failed: .*3000000 triangles/);
        assert.equal(await page.getAttribute('#mesh-status', 'role'), 'status');
        assert.match(await page.textContent('#st-mesh'), /failed/);
        assert.equal(downloaded, false);
    });
});
