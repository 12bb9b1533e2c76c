// H.264 moving frames (docs/PROTOCOL.md, "H.264 frames"). When the daemon offers "h264" in its
// hello and this browser's WebCodecs can decode it, the 3-D view's moving frames can come as one
// H.264 stream: about a quarter of JPEG's bytes, but encoded on the daemon's CPU where JPEG may
// be the GPU's (nvJPEG). So the page asks for it once the link is what limits the view, that is
// once the daemon reports a moving frame held back by the link (FrameStats.linkMbit > 0), and
// keeps it for the rest of the connection; on a link that keeps up it stays on JPEG. The still
// that ends a motion stays lossless PNG either way. Every H.264 frame must reach the decoder in
// order, drawn or not: each predicts from the one before. After a decoder error the next moving
// frames are asked for as JPEG once, which makes the daemon start its stream again at a key
// frame; after three errors the page keeps JPEG. `?video=jpeg` in the page's address turns H.264
// off, `?video=h264` asks for it from the first frame.

import { debug } from './hook.js';

const PROBE_CODEC = 'avc1.64001f';  // High profile, level 3.1: what the daemon's frames use
const MAX_ERRORS = 3;
const DECODE_SAMPLES = 200;
const MAX_WAITING = 16;     // chunks without a picture yet: more means the decoder is stuck

// Whether this browser decodes H.264 through WebCodecs.
export async function h264Decodable() {
    if (typeof VideoDecoder === 'undefined' || typeof EncodedVideoChunk === 'undefined') return false;
    try {
        const r = await VideoDecoder.isConfigSupported({ codec: PROBE_CODEC, optimizeForLatency: true });
        return Boolean(r.supported);
    } catch {
        return false;
    }
}

export class H264Frames {
    constructor(params = new URLSearchParams(location.search)) {
        const video = params.get('video');
        this.allowed = video !== 'jpeg';
        this.always = video === 'h264';
        this.linkLimited = false;  // the daemon reported the link holding this view's frames back
        this.offered = false;      // the daemon's hello lists "h264"
        this.decodable = false;    // this browser decodes it (checked once)
        this.checked = null;       // the pending h264Decodable()
        this.errors = 0;
        this.jpegOnce = false;     // the next update asks for JPEG (after a decoder error)
        this.decoder = null;
        this.config = '';          // codec and size the decoder is configured for
        this.needKey = true;       // nothing to decode until a key frame
        this.waiting = new Map();  // chunk timestamp (the frame's sequence) -> {resolve, at}
        // decodeMs: the last DECODE_SAMPLES chunk-to-bitmap times (decode and conversion).
        debug.video = { decoded: 0, keyFrames: 0, errors: 0, dropped: 0, codec: '', decodeMs: [] };
    }

    // The daemon's hello on a (new) connection: its stream starts again with a key frame, and the
    // link is measured anew.
    async hello(h) {
        this.reset();
        this.linkLimited = false;
        this.offered = (h.videoCodecs ?? []).includes('h264');
        if (!this.checked) this.checked = h264Decodable();
        this.decodable = await this.checked;
    }

    // The format the 3-D view's next moving frame is asked in ('' for the daemon's default, JPEG).
    formatForUpdate() {
        if (!this.allowed || !this.offered || !this.decodable || this.errors >= MAX_ERRORS) return '';
        if (!this.always && !this.linkLimited) return '';
        if (this.jpegOnce) {
            this.jpegOnce = false;
            return '';
        }
        return 'IMAGE_FORMAT_H264';
    }

    // A 3-D frame's stats: a moving frame the link held back turns H.264 on.
    noteLink(stats) {
        if (this.linkLimited || stats?.quality !== 'QUALITY_INTERACTIVE' || !(Number(stats.linkMbit) > 0)) return;
        this.linkLimited = true;
        debug.video.linkLimited = true;
    }

    reset() {
        for (const { resolve } of this.waiting.values()) resolve(null);
        this.waiting.clear();
        if (this.decoder && this.decoder.state !== 'closed') this.decoder.close();
        this.decoder = null;
        this.config = '';
        this.needKey = true;
    }

    // Decodes one H.264 frame ({header, image}); resolves with its ImageBitmap (the caller closes
    // it), or null when it cannot be shown (no key frame yet, a decoder error).
    decode({ header, image }) {
        const key = Boolean(header.keyFrame);
        if (key) {
            debug.video.keyFrames += 1;
            this.configure(header);
        }
        if (!this.decoder || (this.needKey && !key)) {
            debug.video.dropped += 1;
            return Promise.resolve(null);
        }
        this.needKey = false;
        if (this.waiting.size >= MAX_WAITING) {
            this.failed(new Error(`${this.waiting.size} H.264 frames sent to the decoder came back as no picture`));
            return Promise.resolve(null);
        }
        const timestamp = Number(header.sequence ?? 0);
        return new Promise((resolve) => {
            this.waiting.set(timestamp, { resolve, at: performance.now() });
            try {
                this.decoder.decode(new EncodedVideoChunk({ type: key ? 'key' : 'delta', timestamp, data: image }));
            } catch (e) {
                this.failed(e);
            }
        });
    }

    configure(header) {
        const config = `${header.codec}/${header.width}x${header.height}`;
        if (this.decoder && this.decoder.state !== 'closed' && config === this.config) return;
        if (!this.decoder || this.decoder.state === 'closed') {
            this.decoder = new VideoDecoder({
                output: (frame) => { void this.output(frame); },
                error: (e) => this.failed(e),
            });
        }
        this.decoder.configure({
            codec: header.codec || PROBE_CODEC, codedWidth: header.width, codedHeight: header.height,
            optimizeForLatency: true,
        });
        this.config = config;
        debug.video.codec = header.codec ?? '';
    }

    async output(frame) {
        const asked = this.waiting.get(frame.timestamp);
        this.waiting.delete(frame.timestamp);
        let bitmap = null;
        try {
            bitmap = await createImageBitmap(frame);
        } catch {
            bitmap = null;
        }
        frame.close();
        debug.video.decoded += 1;
        if (!asked) {
            bitmap?.close();
            return;
        }
        const ms = debug.video.decodeMs;
        ms.push(performance.now() - asked.at);
        if (ms.length > DECODE_SAMPLES) ms.shift();
        asked.resolve(bitmap);
    }

    failed(e) {
        this.errors += 1;
        debug.video.errors += 1;
        debug.video.lastError = String(e?.message ?? e);
        this.jpegOnce = true;
        this.reset();
    }
}
