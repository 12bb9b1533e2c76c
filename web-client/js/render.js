// The render requests and the frames that answer them. Every change of the 3-D scene becomes one
// `update` (at most one per display frame, held while the socket is backed up), every changed
// slice pane a `slice` request. What each request shows is kept under its updateId, so a frame is
// drawn with the labels of the request it answers and dropped when that request was for another
// volume: no pane shows pixels its labels do not describe. A pane whose answer is overdue is
// marked stale.

import { cloneCamera } from './camera.js';
import { debug } from './hook.js';
import { isCt, presetFunctions } from './presets.js';
import { MODES, sceneMessage } from './state.js';
import { slabLabel, slicePosition, sliceRequest } from './slices.js';
import { showError } from './status.js';
import { fmt } from './tf_editor.js';
import { frameLabel } from './volume_info.js';
import { H264Frames } from './video.js';
import { windowPresetOf } from './windows.js';

const UPDATE_INTERVAL_MS = 16;     // at most one scene update per display frame
const MAX_BUFFERED = 256 * 1024;   // hold interactive updates while the socket is backed up
const OVERDUE_MS = 2000;           // an unanswered request older than this marks its pane stale

export function mimeOf(image) {
    if (image[0] === 0x89 && image[1] === 0x50) return 'image/png';
    if (image[0] === 0xff && image[1] === 0xd8) return 'image/jpeg';
    return '';
}

// W/L numbers as typed: whole numbers without decimals (W 80, L -600), others as fmt does.
function wlText(x) {
    return Number.isInteger(x) ? String(x) : fmt(x);
}

// "S 12.0 mm": where a standard pane's slice lies along its normal.
function sliceLabel(name, p) {
    const v = name === 'axial' ? p[2] : name === 'coronal' ? p[1] : p[0];
    const l = name === 'axial' ? (v >= 0 ? 'S' : 'I') : name === 'coronal' ? (v >= 0 ? 'P' : 'A') : (v >= 0 ? 'L' : 'R');
    return `${l} ${Math.abs(v).toFixed(1)} mm`;
}

export class Renderer {
    // cb: {sliceSent(name): a slice request of pane `name` went out}
    constructor(store, conn, layout, status, cb) {
        Object.assign(this, { store, conn, layout, status, cb });
        this.sceneTimer = null;
        this.sceneDirty = false;
        this.lastSceneSent = 0;
        this.slicesTimer = null;
        this.sentSlices = new Map();   // pane -> JSON of the last request sent
        // updateId -> {pane, volumeId, plane?, left: [lines], right: [lines], at}: what it shows.
        this.answers = new Map();
        this.waiting = {};             // pane -> {id: newest request sent, since: ms it has waited, 0 if none}
        this.lastSeq = new Map();      // pane -> newest sequence drawn or being decoded
        this.bitmaps = {};             // pane -> last decoded frame
        this.bitmapSeq = {};           // pane -> sequence of that frame
        this.lastStill = null;         // {image, width, height, sequence} of the last still 3-D frame
        this.video = new H264Frames(); // the 3-D view's moving frames as H.264 (video.js)
        store.onSceneChanged(() => this.sceneChanged());
        store.onSlicesChanged((force) => this.slicesChanged(force));
        conn.on('frame', (f) => { void this.frameArrived(f); });
        setInterval(() => this.checkOverdue(), 250);
    }

    // ---- the 3-D scene ----------------------------------------------------------------------------

    // The 3-D view's scene for the shown volume. The frames of a 4-D study share one transfer
    // function: the histogram and fitted presets of the group's first frame (the store's viewBase),
    // its preset's points sent as explicit points, so every frame is classified alike.
    sceneOf(width, height, quality) {
        const { state, info } = this.store;
        const grouped = Boolean(info?.frameGroup) && !state.points;
        return sceneMessage(state, info, this.store.viewHist(), width, height, quality,
            grouped ? presetFunctions(state.preset) : null);
    }

    sceneChanged() {
        this.sceneDirty = true;
        if (!this.sceneTimer) {
            const wait = Math.max(0, UPDATE_INTERVAL_MS - (performance.now() - this.lastSceneSent));
            this.sceneTimer = setTimeout(() => this.flushScene(), wait);
        }
    }

    // True while a change waits to be sent (the next frame will not answer it yet).
    scenePending() {
        return this.sceneDirty || this.sceneTimer !== null;
    }

    flushScene() {
        this.sceneTimer = null;
        const { state, info } = this.store;
        if (!this.sceneDirty || !info || !state.camera || !this.conn.connected || !this.store.visible('3d')) return;
        if (this.conn.buffered > MAX_BUFFERED) {
            this.sceneTimer = setTimeout(() => this.flushScene(), UPDATE_INTERVAL_MS);
            return;
        }
        this.sceneDirty = false;
        this.lastSceneSent = performance.now();
        const c = this.layout.view3d.canvas;
        const scene = this.sceneOf(c.width, c.height, 'QUALITY_INTERACTIVE');
        const format = this.video.formatForUpdate();
        if (format) scene.settings.format = format;
        const id = this.conn.sendUpdate(scene);
        if (id) {
            // The camera goes with the request: the orientation marker turns with the frame shown.
            this.noteRequest('3d', id, {
                volumeId: scene.volumeId, left: [this.sceneLabel()], right: [], camera: cloneCamera(state.camera),
            });
            debug.lastUpdateId = id;
            debug.lastScene = scene;
            debug.updatesSent = (debug.updatesSent ?? 0) + 1;
        }
    }

    // The 3-D pane shows the view again (after a load's preview): a new update now.
    redraw3d() {
        this.layout.view3d.clear('');
        this.sceneDirty = true;
        this.flushScene();
    }

    // The 3-D pane's label: what the frame shows (mode, and the preset or the iso-value; the frame
    // of a 4-D volume).
    sceneLabel() {
        const { state, info } = this.store;
        const mode = MODES.find((m) => m.value === state.mode)?.label ?? '';
        const frame = frameLabel(info) ? ` · ${frameLabel(info)}` : '';
        if (state.mode === 'BLEND_MODE_ISO') return `${mode} ${fmt(state.iso)}${frame}`;
        if (info?.labelMap) return `${mode} · labels${frame}`;
        return `${mode} · ${state.preset}${state.points ? ' (edited)' : ''}${frame}`;
    }

    // ---- the slices ---------------------------------------------------------------------------

    slicesChanged(force) {
        if (force) this.sentSlices.clear();
        if (this.store.state.layout === '2x2') this.layout.view3d.paint();   // the crosshair's mark in 3-D
        if (!this.slicesTimer) this.slicesTimer = setTimeout(() => this.flushSlices(), UPDATE_INTERVAL_MS);
    }

    slicesPending() {
        return this.slicesTimer !== null;
    }

    // The slab every slice pane projects, or null for thin slices (a label map has none: the daemon
    // draws it by label).
    slab() {
        const { state, info } = this.store;
        if (!state.slab?.mode || info?.labelMap) return null;
        return { mode: state.slab.mode, thickness: state.slab.thickness };
    }

    windowLevel() {
        const { state, info } = this.store;
        // A label map's slices are drawn by label: window/level means nothing there.
        if (info?.labelMap) return null;
        return state.window !== null ? { window: state.window, level: state.level } : null;
    }

    // The labels a slice pane's frame is drawn with: frame, slab and position; W/L and its preset.
    sliceLabels(pane) {
        const { state, info } = this.store;
        const wl = this.windowLevel();
        const preset = wl && isCt(info) ? windowPresetOf(wl.window, wl.level) : null;
        const slab = this.slab();
        const slabLine = slab ? [slabLabel(slab)] : [];
        const frameLine = frameLabel(info) ? [frameLabel(info)] : [];
        return {
            left: [...frameLine, ...slabLine, ...(pane.name === 'oblique' ? [] : [sliceLabel(pane.name, state.centre)])],
            right: wl ? [`W ${wlText(wl.window)}  L ${wlText(wl.level)}${preset ? ` · ${preset.label}` : ''}`]
                : info?.labelMap ? ['labels'] : [],
        };
    }

    flushSlices() {
        this.slicesTimer = null;
        const { state, info } = this.store;
        if (!info || !state.centre || !this.conn.connected) return;
        this.layout.updatePlanes();
        for (const pane of this.layout.slicePanes) {
            pane.paint();
            if (!this.store.visible(pane.name) || !pane.plane) continue;
            const c = pane.canvas;
            const req = sliceRequest(pane.name, pane.plane, state.volumeId, this.windowLevel(), c.width, c.height, this.slab());
            const text = JSON.stringify(req);
            if (this.sentSlices.get(pane.name) === text) continue;
            const id = this.conn.sendSlice(req);
            if (id) {
                this.sentSlices.set(pane.name, text);
                this.noteRequest(pane.name, id, {
                    volumeId: req.volumeId, plane: pane.plane, index: slicePosition(info, pane.plane),
                    ...this.sliceLabels(pane),
                });
                debug.slicesSent = (debug.slicesSent ?? 0) + 1;
                debug.lastSliceId[pane.name] = id;
                debug.lastSlice[pane.name] = req;
                this.cb.sliceSent(pane.name);
            }
        }
    }

    // ---- requests and their answers -------------------------------------------------------------

    // A request went out: remember what its frame will show; the pane waits for it from now on.
    noteRequest(pane, id, what) {
        const now = performance.now();
        this.answers.set(id, { ...what, pane, at: now });
        const w = this.waiting[pane] ?? (this.waiting[pane] = { id: '', since: 0 });
        w.id = id;
        if (!w.since) w.since = now;
    }

    // A frame answers request `id` of `pane`: older requests of the pane are answered or superseded.
    noteAnswer(pane, id) {
        const w = this.waiting[pane];
        if (w) w.since = BigInt(id) >= BigInt(w.id || '0') ? 0 : performance.now();
        for (const [k, a] of this.answers) {
            if (a.pane === pane && BigInt(k) < BigInt(id)) this.answers.delete(k);
        }
    }

    // An error answers its request too: the pane no longer waits for a frame of it.
    errorArrived(e) {
        const asked = this.answers.get(String(e.updateId ?? ''));
        if (asked && this.waiting[asked.pane]?.id === String(e.updateId)) this.waiting[asked.pane].since = 0;
    }

    // Whether pane `name` waits for the answer to its newest request, for less than OVERDUE_MS.
    awaiting(name) {
        const w = this.waiting[name];
        return Boolean(w?.since) && performance.now() - w.since < OVERDUE_MS;
    }

    // Whether every visible pane shows a frame of the shown volume, or has waited for one longer
    // than OVERDUE_MS; a pane whose request was refused holds this up until OVERDUE_MS after `since`.
    onScreen(since) {
        const { state } = this.store;
        if (this.sceneTimer !== null || this.slicesTimer !== null || (this.sceneDirty && this.store.visible('3d'))) return false;
        const now = performance.now();
        for (const name of ['3d', ...state.panes]) {
            if (!this.store.visible(name)) continue;
            // Its frame is on its way (an overdue one holds this no longer than it holds cine).
            const w = this.waiting[name];
            if (w?.since) {
                if (now - w.since < OVERDUE_MS) return false;
                continue;
            }
            // Answered but not drawn yet (decoding), or refused.
            if (this.layout.pane(name)?.shown?.volumeId !== state.volumeId && now - since < OVERDUE_MS) return false;
        }
        return true;
    }

    // A new connection: nothing is waited for, and every pane's request goes out again.
    reset() {
        this.video.reset();
        this.lastSeq.clear();
        for (const k of Object.keys(this.waiting)) delete this.waiting[k];
        for (const k of Object.keys(this.bitmapSeq)) delete this.bitmapSeq[k];
        this.sentSlices.clear();
    }

    // The slice panes took other orientations: each takes the next frame of its new one.
    panesRenamed() {
        for (const name of this.store.state.panes) this.lastSeq.delete(name);
    }

    forgetStill() {
        this.lastStill = null;
    }

    // Blanks every pane with a notice, dropping its frame and what it waited for.
    clearPanes(notice) {
        for (const name of Object.keys(this.bitmaps)) {
            delete this.bitmaps[name];
            delete this.bitmapSeq[name];
        }
        for (const k of Object.keys(this.waiting)) delete this.waiting[k];
        this.answers.clear();
        this.layout.view3d.clear(notice);
        this.layout.slicePanes.forEach((p) => p.clear(notice));
        this.status.setBadge('loading');
    }

    // ---- frames -------------------------------------------------------------------------------

    async frameArrived(frame) {
        const { header, image } = frame;
        const name = header.pane || '3d';
        const pane = this.layout.pane(name);
        if (!pane) return;
        if (name === '3d') this.video.noteLink(header.stats);
        // An H.264 frame is decoded whatever happens to it: the next one predicts from it
        // (video.js). It is drawn under the same rules as any frame.
        const video = header.format === 'IMAGE_FORMAT_H264';
        const seq = Number(header.sequence ?? 0);
        const overtaken = seq < (this.lastSeq.get(name) ?? -1);   // an older frame overtaken by a newer one
        if (overtaken && !video) return;
        // The request this frame answers says what it shows. A frame of another volume than the
        // one the page shows now, or of a request this page did not make, is never drawn.
        const updateId = String(header.updateId ?? '');
        const shown = this.answers.get(updateId);
        const draw = !overtaken && shown?.pane === name && shown.volumeId === this.store.state.volumeId;
        if (!draw) {
            debug.dropped = (debug.dropped ?? 0) + 1;
            if (!video) return;
        }
        const type = video ? 'video/h264' : mimeOf(image);
        if (draw) {
            this.lastSeq.set(name, seq);
            this.noteAnswer(name, updateId);
            this.noteFrame(name, seq, frame, type);
        }
        if (!type) {
            showError('Unreadable frame.', 'The daemon sent an image that is neither PNG nor JPEG.');
            return;
        }
        let bitmap;
        try {
            bitmap = video ? await this.video.decode(frame) : await createImageBitmap(new Blob([image], { type }));
        } catch {
            return;
        }
        if (!bitmap) return;
        if (!draw || seq !== this.lastSeq.get(name)) {
            bitmap.close();
            return;   // not this page's, or a newer frame arrived while this one decoded
        }
        this.bitmaps[name] = bitmap;
        this.bitmapSeq[name] = seq;
        pane.show(bitmap, shown);
        this.checkOverdue();
    }

    // The test hook's record of a frame about to be decoded; for the 3-D pane also the still kept
    // for "3-D frame only" and the status line.
    noteFrame(name, seq, { header, image, latencyMs, bytes }, type) {
        const quality = header.stats?.quality ?? 'QUALITY_STILL';
        const still = quality !== 'QUALITY_INTERACTIVE';
        // A progressive still's first pass (full resolution, interactive step): the refined still
        // with the same updateId follows unless the view moves.
        const preview = Boolean(header.stats?.preview);
        debug.counts[name] = (debug.counts[name] ?? 0) + 1;
        debug.frames[name] = {
            sequence: seq, updateId: header.updateId ?? '', quality, width: header.width,
            height: header.height, format: header.format ?? '', bytes, imageBytes: image.length,
            latencyMs, at: performance.now(), stats: header.stats ?? {},
        };
        if (name !== '3d') return;
        if (preview) debug.previews = (debug.previews ?? 0) + 1;
        else if (!still) debug.interactives = (debug.interactives ?? 0) + 1;
        if (still) {
            debug.stills += 1;
            if (type === 'image/png') {
                this.lastStill = { image: image.slice(), width: header.width, height: header.height, sequence: seq };
            }
        }
        const kind = preview ? 'refining' : still ? 'still' : 'interactive';
        this.status.frame3d(header, latencyMs, bytes, kind, this.layout.view3d.stale,
            this.store.state.stillTarget);
    }

    // A pane whose newest request has waited longer than OVERDUE_MS is marked stale (dimmed, its
    // badge and a notice saying so), and the top bar says the page is waiting for the server. Both
    // clear when the answer comes.
    checkOverdue() {
        const now = performance.now();
        let oldest = 0;
        for (const [name, pane, el] of this.layout.sections()) {
            const w = this.waiting[name];
            const late = this.conn.connected && this.store.visible(name) && Boolean(w?.since) && now - w.since > OVERDUE_MS;
            if (late) oldest = Math.max(oldest, now - w.since);
            if (late && !pane.stale) this.conn.ping();   // is the daemon there at all? the pong says
            if (late !== pane.stale) {
                pane.stale = late;
                el.classList.toggle('stale', late);
                pane.paint();
            }
            if (name === '3d') {
                this.status.badge3d(late, pane.loading);
            } else {
                const badge = el.querySelector('.pane-state');
                const text = late ? 'waiting for the server…' : pane.loading ? 'loading' : '';
                if (badge.textContent !== text) {
                    badge.textContent = text;
                    badge.className = `badge pane-state ${late ? 'stale' : pane.loading ? 'loading' : ''}`;
                }
            }
        }
        this.status.overdue(oldest);
        debug.overdueMs = oldest;
    }
}
