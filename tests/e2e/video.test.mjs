// H.264 moving frames in Debian's headless Chromium against the real daemon (web-client/js/video.js,
// docs/PROTOCOL.md "H.264 frames"): the daemon offers them, the page (with ?video=h264) asks for
// them, WebCodecs decodes every one, what it shows is the scene the still then shows losslessly, a
// decoder error is recovered from; by default the page asks for them only once the daemon reports
// the link holding frames back, and `?video=jpeg` keeps it on JPEG.

import assert from 'node:assert/strict';
import { after, before, describe, it } from 'node:test';

import { meanAbsDiff, openViewer, pressKey, sleep, spread, stillDigest, waitFor } from './helpers.mjs';

let viewer;
let page;

// Records, on every animation frame, the format of the moving 3-D frame shown (previews of a
// progressive still aside) and, for the first H.264
// frame decoded and drawn after `since` (a sequence number), its digest.
function startSampling(target, since) {
    return target.evaluate((after) => {
        const s = { formats: {}, digest: null, seq: -1, on: true };
        window.__video = s;
        const tick = async () => {
            if (!s.on) return;
            const f = window.__surlens.debug.frames['3d'];
            const moving = f && f.quality === 'QUALITY_INTERACTIVE' && !f.stats?.preview;
            if (moving) s.formats[f.format || 'none'] = (s.formats[f.format || 'none'] ?? 0) + 1;
            if (f && !s.digest && f.format === 'IMAGE_FORMAT_H264' && f.sequence > after &&
                window.__surlens.decodedSeq('3d') === f.sequence) {
                s.seq = f.sequence;
                s.digest = await window.__surlens.digest('3d');
            }
            requestAnimationFrame(() => { void tick(); });
        };
        void tick();
    }, since);
}

const sampled = (target) => target.evaluate(() => {
    window.__video.on = false;
    return { formats: window.__video.formats, digest: window.__video.digest, seq: window.__video.seq };
});

async function drag(target, moves = 40) {
    const box = await target.locator('#view3d').boundingBox();
    const x = box.x + box.width / 2 - moves;
    const y = box.y + box.height / 2;
    await target.mouse.move(x, y);
    await target.mouse.down();
    for (let i = 1; i <= moves; ++i) {
        await target.mouse.move(x + i * 2, y + i * 0.5);
        await sleep(25);
    }
    await target.mouse.up();
}

describe('H.264 moving frames', { timeout: 150000 }, () => {
    before(async () => {
        viewer = await openViewer({ name: 'video', query: '?video=h264' });
        ({ page } = viewer);
    });

    after(async () => {
        await viewer?.close();
    });

    it('are offered by the daemon and decoded by WebCodecs, every one', async (t) => {
        const hello = await page.evaluate(() => window.__surlens.hello);
        assert.deepEqual(hello.videoCodecs, ['h264'], 'the daemon offers H.264');
        await waitFor(page, () => 'VideoDecoder' in window, undefined, 5000, 'WebCodecs in this Chromium');
        await stillDigest(page);
        await startSampling(page, 0);
        await drag(page);
        const still = await stillDigest(page);
        const s = await sampled(page);
        const v = await page.evaluate(() => window.__surlens.debug.video);
        const ms = [...v.decodeMs].sort((a, b) => a - b);
        const frame = await page.evaluate(() => window.__surlens.debug.frames['3d']);
        t.diagnostic(`formats shown: ${JSON.stringify(s.formats)}; decoded ${v.decoded}, key frames ` +
            `${v.keyFrames}, ${v.codec}; chunk to bitmap p50 ${ms[Math.floor(ms.length / 2)]?.toFixed(2)} ms, ` +
            `max ${ms.at(-1)?.toFixed(2)} ms; view ${frame.width}x${frame.height}`);
        assert.ok((s.formats.IMAGE_FORMAT_H264 ?? 0) > 0, 'moving frames were shown as H.264');
        assert.equal(s.formats.IMAGE_FORMAT_JPEG ?? 0, 0, 'no moving frame came as JPEG');
        assert.equal(v.errors, 0, `decoder errors: ${v.lastError}`);
        assert.ok(v.keyFrames >= 1 && v.decoded >= 3, `only ${v.decoded} frames decoded`);
        assert.equal(v.dropped, 0, 'every H.264 frame reached the decoder');
        assert.match(v.codec, /^avc1\.[0-9a-f]{6}$/);
        assert.equal(still.frame.format, 'IMAGE_FORMAT_PNG', 'the still is lossless PNG');
        const status = await page.textContent('#st-quality').catch(() => '');
        t.diagnostic(`status: ${status}`);
    });

    it('show the scene the lossless still then shows', async () => {
        const before = await stillDigest(page);
        // One camera change (reset): one moving frame, then the still of the same camera.
        await startSampling(page, before.frame.sequence);
        await pressKey(page, 'r');
        const still = await stillDigest(page);
        await waitFor(page, () => window.__video.digest !== null, undefined, 10000, 'an H.264 frame drawn');
        const s = await sampled(page);
        assert.ok(s.seq > before.frame.sequence && s.seq < still.frame.sequence);
        assert.ok(spread(s.digest) > 20, 'the decoded frame is not blank');
        const diff = meanAbsDiff(s.digest, still.digest);
        assert.ok(diff < 12, `the H.264 frame differs from the still by ${diff.toFixed(1)} levels on average`);
        assert.ok(meanAbsDiff(before.digest, still.digest) > 1, 'the reset changed the view');
    });

    it('recover from a decoder error through one JPEG frame and a new key frame', async () => {
        await stillDigest(page);
        const v0 = await page.evaluate(() => ({ ...window.__surlens.debug.video }));
        await page.evaluate(() => window.__surlens.breakVideoDecoder());
        await startSampling(page, 0);
        await drag(page, 30);
        const still = await stillDigest(page);
        const s = await sampled(page);
        const v1 = await page.evaluate(() => ({ ...window.__surlens.debug.video }));
        assert.equal(v1.errors, v0.errors + 1);
        assert.ok((s.formats.IMAGE_FORMAT_JPEG ?? 0) >= 1, `no JPEG frame to start over: ${JSON.stringify(s.formats)}`);
        assert.ok((s.formats.IMAGE_FORMAT_H264 ?? 0) > 0, `no H.264 after it: ${JSON.stringify(s.formats)}`);
        assert.equal(v1.keyFrames, v0.keyFrames + 1, 'the daemon started its stream again');
        assert.equal(v1.dropped, v0.dropped, 'nothing waited for a key frame');
        assert.equal(still.frame.format, 'IMAGE_FORMAT_PNG');
    });

    // A second page on the same daemon: drags, then is told the link is slow, then drags again.
    async function dragTwice(query) {
        const other = await viewer.browser.context.newPage();
        try {
            await other.goto(`${viewer.daemon.url}${query}`);
            await waitFor(other, () => window.__surlens.info?.histogram?.counts?.length > 0, undefined, 60000,
                'the demo volume');
            await stillDigest(other);
            await startSampling(other, 0);
            await drag(other, 20);
            const first = await stillDigest(other);
            const fast = await sampled(other);
            await other.evaluate(() => window.__surlens.noteSlowLink(3));
            await startSampling(other, first.frame.sequence);
            await drag(other, 20);
            await stillDigest(other);
            const slow = await sampled(other);
            return { fast: fast.formats, slow: slow.formats };
        } finally {
            await other.close();
        }
    }

    it('by default: JPEG while the link keeps up, H.264 once the daemon says it does not', async () => {
        const { fast, slow } = await dragTwice('');
        assert.ok((fast.IMAGE_FORMAT_JPEG ?? 0) > 0, JSON.stringify(fast));
        assert.equal(fast.IMAGE_FORMAT_H264 ?? 0, 0, JSON.stringify(fast));
        assert.ok((slow.IMAGE_FORMAT_H264 ?? 0) > 0, JSON.stringify(slow));
    });

    it('stay JPEG with ?video=jpeg, even on a slow link', async () => {
        const { fast, slow } = await dragTwice('?video=jpeg');
        assert.ok((fast.IMAGE_FORMAT_JPEG ?? 0) > 0, JSON.stringify(fast));
        assert.equal((fast.IMAGE_FORMAT_H264 ?? 0) + (slow.IMAGE_FORMAT_H264 ?? 0), 0);
        assert.ok((slow.IMAGE_FORMAT_JPEG ?? 0) > 0, JSON.stringify(slow));
    });
});
