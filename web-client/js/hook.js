// The test hook: window.__surlens, what the browser tests (tests/e2e/) read of the page, and the
// `debug` record the modules write into as they send requests and receive answers.

import { cloneCamera } from './camera.js';
import { footprintPolygon } from './slices.js';

export const debug = {
    frames: {}, counts: {}, stills: 0, errors: [], hellos: 0, lastSliceId: {}, lastSlice: {}, progress: [],
};

// A 32x32 RGB digest of what draw(ctx, 32, 32) draws.
function digestOf(draw) {
    const c = new OffscreenCanvas(32, 32);
    const ctx = c.getContext('2d');
    draw(ctx, 32, 32);
    const d = ctx.getImageData(0, 0, 32, 32).data;
    const out = [];
    for (let i = 0; i < d.length; i += 4) out.push(d[i], d[i + 1], d[i + 2]);
    return out;
}

const bitmapDigest = (bmp) => (bmp ? digestOf((ctx, w, h) => ctx.drawImage(bmp, 0, 0, w, h)) : null);

// RGB at canvas pixels `points` ([[x, y], ...]) of a slice pane: on screen (frame and overlays, as
// drawn), the frame as the pane draws it (inverted or not, no overlays), and the daemon's frame
// itself; `inside`: whether the point lies where the frame shows the volume.
function slicePixels(pane, points) {
    const c = pane.canvas;
    const screen = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    const read = (draw) => {
        const o = new OffscreenCanvas(c.width, c.height);
        const octx = o.getContext('2d');
        draw(octx);
        return octx.getImageData(0, 0, c.width, c.height).data;
    };
    const frame = read((ctx) => ctx.drawImage(pane.bitmap, 0, 0, c.width, c.height));
    const shown = read((ctx) => pane.drawFrame(ctx, c.width, c.height));
    const poly = new Path2D();
    footprintPolygon(pane.shown.plane, c.width, c.height).forEach(([x, y], i) => (i ? poly.lineTo(x, y) : poly.moveTo(x, y)));
    const probe = new OffscreenCanvas(1, 1).getContext('2d');
    const at = (d, [x, y]) => {
        const i = 4 * (Math.round(y) * c.width + Math.round(x));
        return [d[i], d[i + 1], d[i + 2]];
    };
    return points.map((p) => ({
        at: p, screen: at(screen, p), shown: at(shown, p), frame: at(frame, p),
        inside: probe.isPointInPath(poly, Math.round(p[0]) + 0.5, Math.round(p[1]) + 0.5),
    }));
}

// What a pane shows now: the request its frame answers (volume, labels), its notice, whether it
// is stale, and the overlay boxes drawn (canvas px).
function paneView(pane) {
    const c = pane.canvas;
    return {
        volumeId: pane.bitmap ? pane.shown?.volumeId ?? null : null,
        left: pane.shown?.left ?? [], right: pane.shown?.right ?? [],
        loading: pane.loading, stale: pane.stale,
        boxes: pane.boxes.map((b) => ({ x: b.x, y: b.y, w: b.w, h: b.h, text: b.text })),
        width: c.width, height: c.height, invert: Boolean(pane.invert),
    };
}

// The slice panes' part of the hook; slice(name) -> the slice pane showing that orientation.
function sliceHooks(slice) {
    return {
        // A 32x32 RGB digest of a slice pane's frame as the pane draws it (inverted or not), no overlays.
        shownDigest: (name) => {
            const pane = slice(name);
            return pane?.bitmap ? digestOf((ctx, w, h) => pane.drawFrame(ctx, w, h)) : null;
        },
        slicePixels: (name, points) => {
            const pane = slice(name);
            return pane?.bitmap ? slicePixels(pane, points) : null;
        },
        // The shown slice's image number, scroll bar and scale bar (canvas px), and the pane's plane.
        sliceIndex: (name) => {
            const pane = slice(name);
            const i = pane?.bitmap ? pane.shown?.index : null;
            return i ? { n: i.n, N: i.N } : null;
        },
        scrollbar: (name) => slice(name)?.scrollbar ?? null,
        scaleBar: (name) => {
            const s = slice(name)?.scale;
            return s ? { mm: s.mm, px: s.px, mmPerPixel: s.mmPerPixel } : null;
        },
        slicePlane: (name) => {
            const p = slice(name)?.plane;
            return p ? { centre: p.centre, right: p.right, up: p.up, fov: p.fov, fitFov: p.fitFov, zoom: p.zoom, pan: p.pan } : null;
        },
    };
}

// parts: every module of the page, as main.js made them.
export function installHook(parts) {
    const { store, conn, layout, render, reading, frames, controls, measure, movie, mesh, exporter, patient, loader } = parts;
    window.__surlens = {
        state: store.state,
        debug,
        get info() { return store.info; },
        get hello() { return store.hello; },
        get connected() { return conn.connected; },
        get reconnects() { return conn.reconnects; },
        get heartbeat() { return conn.heartbeat; },
        get lastStill() { return render.lastStill; },
        get interacting() { return layout.interacting; },
        get mesh() { return mesh.last; },
        // Where the 3-D pane marks the slice panes' crosshair (canvas pixels), or null.
        get crossIn3d() { return layout.view3d.cross; },
        // True while a change waits to be sent (the next frame will not answer it yet).
        pending: () => render.scenePending(),
        slicesPending: () => render.slicesPending(),
        latency: () => conn.latencyStats(),
        resetLatency: () => conn.resetLatencies(),
        latencies: () => [...conn.latencies],
        // A 32x32 RGB digest of the last decoded frame of a pane (the frame only, no overlays).
        digest: async (name) => bitmapDigest(render.bitmaps[name]),
        ...sliceHooks((name) => layout.slicePane(name)),
        lastSlice: (name) => debug.lastSlice[name] ?? null,
        // Every measurement of the shown volume: type, pane, points (LPS mm), value and unit, the
        // label's lines, the daemon's statistics, and where it was drawn last (canvas px per pane).
        measurements: () => measure.hook(),
        get measureTool() { return measure.tool; },
        get roiRequest() { return measure.lastRequest ?? null; },
        measurementReport: () => measure.report(),
        // The last movie (header and byte count), the request, the job and the progress bar.
        get movie() { return movie.hook(); },
        get activeSlice() { return reading.activeSliceName(); },
        get cine() {
            const c = reading.cine;
            return { pane: c.pane, fps: c.fps, running: Boolean(c.timer), steps: c.steps };
        },
        // The frames of the shown 4-D volume (frames.js hook).
        frames: () => frames.hook(),
        // The 3-D pane's orientation marker as drawn: each letter's direction on screen (right, up).
        orientationMarker: () => layout.view3d.marker,
        // What the 3-D pane draws now (a frame, or a load's preview), without overlays.
        shown3dDigest: () => bitmapDigest(layout.view3d.bitmap),
        shown3dLabels: () => layout.view3d.shown?.left ?? [],
        decodedSeq: (name) => render.bitmapSeq[name] ?? -1,
        // As if the H.264 decoder had failed (video.js): the page recovers through one JPEG frame.
        breakVideoDecoder: () => render.video.failed(new Error('broken by the test hook')),
        // As if the daemon had reported a moving frame held back by the link (video.js).
        noteSlowLink: (mbit) => render.video.noteLink({ quality: 'QUALITY_INTERACTIVE', linkMbit: mbit }),
        paneView: (name) => {
            const pane = layout.pane(name);
            return pane ? paneView(pane) : null;
        },
        layoutCanvas: () => exporter.layoutCanvas(),
        viewLink: () => exporter.viewLink(),
        get patient() { return patient.text; },
        get launch() { return loader.launch; },
        // CSS-pixel centres of the editor's handles, relative to the page.
        tfHandles: () => {
            const { editor } = controls;
            const r = editor.canvas.getBoundingClientRect();
            return editor.points.map((p) => {
                const s = editor.toScreen(p);
                return { x: r.left + s.x, y: r.top + s.y, value: p.x, opacity: p.a };
            });
        },
        camera: () => (store.state.camera ? cloneCamera(store.state.camera) : null),
    };
}
