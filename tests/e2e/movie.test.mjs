// The rotation movie in headless Chromium against the real daemon (issue 16): the Movie controls
// send exportMovie with the 3-D view's scene, the progress bar follows movieProgress, and the MP4
// that arrives in the binary SLM1 message is saved; ffprobe (ffmpeg's) reads the saved file back:
// the frame count, the codec and the size. Screenshots go to $SURLENS_E2E_SCREENSHOTS when set.

import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';

import { meanAbsDiff, openViewer, screenshotDir, sleep, stillDigest, waitFor } from './helpers.mjs';

const shots = screenshotDir();

function ffprobe(file) {
    const out = execFileSync('ffprobe', ['-v', 'error', '-count_frames', '-select_streams', 'v:0', '-show_entries',
        'stream=nb_read_frames,width,height,codec_name,pix_fmt', '-of', 'json', file], { encoding: 'utf8' });
    const s = JSON.parse(out).streams[0];
    return { frames: Number(s.nb_read_frames), width: s.width, height: s.height, codec: s.codec_name, pixFmt: s.pix_fmt };
}

// Every frame of the file as 8-bit grey (ffmpeg), `w` × `h` each.
function greyFrames(file, w, h) {
    const raw = execFileSync('ffmpeg', ['-v', 'error', '-i', file, '-f', 'rawvideo', '-pix_fmt', 'gray', '-'], { maxBuffer: 1 << 28 });
    const n = raw.length / (w * h);
    return Array.from({ length: n }, (_, i) => [...raw.subarray(i * w * h, (i + 1) * w * h)]);
}

let viewer;
let page;
let outDir;
const hook = (fn, arg) => page.evaluate(fn, arg);

async function openMovie() {
    if (!(await page.evaluate(() => document.getElementById('movie-details').open))) await page.click('#movie-details summary');
}

// Sets the form, starts the export and resolves with the download and the hook once it is saved.
async function exportMovie({ frames, fps, size, axis = 'patient' }) {
    await openMovie();
    await page.fill('#movie-frames', String(frames));
    await page.fill('#movie-fps', String(fps));
    await page.selectOption('#movie-size', size);
    await page.selectOption('#movie-axis', axis);
    const t0 = Date.now();
    const [download] = await Promise.all([page.waitForEvent('download', { timeout: 240000 }), page.click('#movie-go')]);
    const file = path.join(outDir, download.suggestedFilename());
    await download.saveAs(file);
    const movie = await hook(() => window.__surlens.movie);
    return { file, movie, seconds: (Date.now() - t0) / 1000 };
}

describe('Rotation movie', { timeout: 600000 }, () => {
    before(async () => {
        outDir = fs.mkdtempSync(path.join(os.tmpdir(), 'surlens-e2e-movie-'));
        viewer = await openViewer({
            name: 'movie', demo: 'data/mricron/ch2better.nii.gz', readyTimeout: 120000,
        });
        ({ page } = viewer);
        await stillDigest(page, 90000);
    });

    after(async () => {
        await viewer?.close();
        if (outDir) fs.rmSync(outDir, { recursive: true, force: true });
    });

    it('exports 8 frames at 320 × 240, with progress, and saves an H.264 MP4 of that size', async (t) => {
        const seen = [];
        await page.exposeFunction('__movieBar', (v) => seen.push(v));
        await hook(() => {
            const bar = document.getElementById('movie-bar');
            let last = -1;
            const tick = () => {
                if (bar.value !== last) {
                    last = bar.value;
                    window.__movieBar(bar.value);
                }
                requestAnimationFrame(tick);
            };
            requestAnimationFrame(tick);
        });
        const { file, movie, seconds } = await exportMovie({ frames: 8, fps: 8, size: '320x240' });
        const req = movie.request;
        assert.equal(req.frames, 8);
        assert.equal(req.fps, 8);
        assert.equal(req.axis, undefined, 'the patient S–I axis is the daemon\'s default');
        assert.deepEqual([req.scene.width, req.scene.height], [320, 240]);
        assert.equal(req.scene.settings.quality, 'QUALITY_STILL');
        const cam = await hook(() => window.__surlens.state.camera);
        assert.deepEqual([req.scene.camera.position.x, req.scene.camera.position.y, req.scene.camera.position.z], cam.position,
            'the movie does not start from the view on screen');
        const h = movie.last.header;
        assert.equal(h.requestId, req.requestId);
        assert.deepEqual([h.frames, h.width, h.height, h.fps, h.format], [8, 320, 240, 8, 'mp4']);
        assert.equal(Number(h.bytes), fs.statSync(file).size, 'the saved file is not the size the header says');
        assert.equal(movie.last.bytes, fs.statSync(file).size);
        assert.equal(path.basename(file), h.fileName);
        assert.match(h.fileName, /^ch2better.*\.mp4$/);
        // The progress bar went up to 100 %: the daemon's progress reached 8 of 8.
        assert.equal(movie.last.maxFramesDone, 8, `progress reached ${movie.last.maxFramesDone} of 8`);
        assert.equal(movie.bar.value, 1);
        assert.ok(seen.some((v) => v > 0 && v < 1), `the bar never showed partial progress: ${seen}`);
        assert.match(movie.status, /^Saved ch2better.*8 frames, 320 × 240, 8 fps/);
        const probe = ffprobe(file);
        assert.deepEqual([probe.frames, probe.codec, probe.width, probe.height], [8, 'h264', 320, 240], JSON.stringify(probe));
        // A rotation about the vertical: every frame is another picture, and the head seen from
        // behind (frame 4, 180°) has the mirror image of its outline from the front (frame 0).
        const grey = greyFrames(file, 320, 240);
        assert.equal(grey.length, 8);
        assert.ok(Math.max(...grey[0]) - Math.min(...grey[0]) > 100, 'frame 0 is blank');
        for (let i = 0; i < 8; ++i) {
            for (let j = i + 1; j < 8; ++j) assert.ok(meanAbsDiff(grey[i], grey[j]) > 1, `frames ${i} and ${j} look the same`);
        }
        const mask = (f, mirror) => f.map((_, n) => {
            const x = n % 320;
            return f[n - x + (mirror ? 319 - x : x)] > 12 ? 1 : 0;
        });
        const iou = (a, b) => a.reduce((s, v, n) => s + (v & b[n]), 0) / a.reduce((s, v, n) => s + (v | b[n]), 0);
        const m0 = mask(grey[0], false);
        const behind = iou(m0, mask(grey[4], true));
        const side = iou(m0, mask(grey[2], false));
        assert.ok(behind > 0.8 && behind > side + 0.05, `outline from behind, mirrored: IoU ${behind.toFixed(3)} (side view ${side.toFixed(3)})`);
        t.diagnostic(`8 frames at 320×240: ${fs.statSync(file).size} bytes, ${probe.codec} ${probe.pixFmt}, daemon ${h.ms} ms, ` +
            `${seconds.toFixed(1)} s from the click to the saved file; bar values ${seen.map((v) => v.toFixed(3)).join(' ')}; ` +
            `outline IoU front / mirrored back ${behind.toFixed(3)}, front / side ${side.toFixed(3)}`);
        if (shots) {
            // The page with the View section's Movie form in sight: the saved movie's line under
            // the full progress bar.
            await page.locator('#movie-status').scrollIntoViewIfNeeded();
            await page.screenshot({ path: path.join(shots, 'movie-export.png') });
        }
    });

    it('exports at the 3-D view\'s size, rounded down to even numbers, about the view-up', async (t) => {
        const view = await hook(() => ({ w: document.getElementById('view3d').width, h: document.getElementById('view3d').height }));
        const { file, movie } = await exportMovie({ frames: 4, fps: 24, size: 'view', axis: 'view-up' });
        const up = await hook(() => window.__surlens.state.camera.viewUp);
        assert.deepEqual([movie.request.axis.x, movie.request.axis.y, movie.request.axis.z], up);
        assert.deepEqual([movie.request.scene.width, movie.request.scene.height], [view.w, view.h]);
        const even = [view.w - (view.w % 2), view.h - (view.h % 2)];
        assert.deepEqual([movie.last.header.width, movie.last.header.height], even);
        const probe = ffprobe(file);
        assert.deepEqual([probe.frames, probe.codec, probe.width, probe.height], [4, 'h264', ...even]);
        t.diagnostic(`view ${view.w}×${view.h} → movie ${probe.width}×${probe.height}, ${probe.frames} frames`);
    });

    it('refuses frame counts outside 2..720 in the page, and cancels a movie being made', async (t) => {
        await openMovie();
        const sent = await hook(() => window.__surlens.movie.request?.requestId);
        await page.fill('#movie-frames', '1');
        await page.click('#movie-go');
        assert.match(await page.textContent('#movie-status'), /Frames must be a whole number from 2 to 720/);
        assert.equal(await hook(() => window.__surlens.movie.request?.requestId), sent, 'a request went out');
        // A long one, cancelled after its first frames.
        await page.fill('#movie-frames', '720');
        await page.selectOption('#movie-size', '640x480');
        let downloads = 0;
        const count = () => { downloads += 1; };
        page.on('download', count);
        await page.click('#movie-go');
        await waitFor(page, () => (window.__surlens.movie.job?.framesDone ?? 0) >= 1, undefined, 60000, 'the first frames');
        assert.equal(await page.isVisible('#movie-cancel'), true);
        assert.equal(await page.isDisabled('#movie-go'), true);
        await page.click('#movie-cancel');
        assert.equal(await hook(() => window.__surlens.movie.job.state), 'cancelled');
        assert.equal(await page.textContent('#movie-status'), 'Cancelled.');
        assert.equal(await page.isDisabled('#movie-go'), false);
        const done = await hook(() => window.__surlens.movie.job.framesDone);
        await sleep(3000);
        assert.equal(downloads, 0, 'a cancelled movie was saved');
        page.off('download', count);
        // The daemon's slot is free again: the next movie is made.
        const { file } = await exportMovie({ frames: 2, fps: 2, size: '320x240' });
        assert.equal(ffprobe(file).frames, 2);
        const errors = await hook(() => window.__surlens.debug.errors);
        assert.equal(await page.isHidden('#error'), true, 'the cancelled movie\'s last word reached the banner');
        t.diagnostic(`cancelled after ${done} of 720 frames; then 2 frames made; errors seen: ${JSON.stringify(errors)}`);
    });
});
