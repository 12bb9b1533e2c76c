// The volumes: the list (one entry per volume, one per group of frames of a 4-D file), which one
// is shown (a click, a load, a link, a reconnect), its details (getVolume) and the view it starts
// with, and the view of each volume seen in this browser session, which comes back when you switch
// back to it. The frames of one group are one study and share one view, kept under the group.

import { defaultCamera, volumeBounds } from './camera.js';
import { $ } from './dom.js';
import { defaultPreset, histogramPercentile, usePresets } from './presets.js';
import { clampToBounds } from './slices.js';
import { defaultState } from './state.js';
import { showError, toast } from './status.js';
import { baseName, describe, frameCount, frameIndex, volumeTitle } from './volume_info.js';

// The parts of the view that belong to one volume (or one group of frames): kept for each seen in
// this browser session (sessionStorage).
const VIEW_KEYS = ['camera', 'mode', 'preset', 'points', 'shift', 'shade', 'iso', 'highlight', 'crop',
    'clip', 'centre', 'window', 'level', 'tfByFamily', 'invert', 'sliceViews', 'slab', 'measurements', 'frame'];
const MAX_REMEMBERED = 32;

function storedViews() {
    try {
        const m = JSON.parse(sessionStorage.getItem('surlens-views') ?? '[]');
        return new Map(Array.isArray(m) ? m.filter((e) => Array.isArray(e) && typeof e[0] === 'string') : []);
    } catch {
        return new Map();
    }
}

export class Volumes {
    // frames: the Frames of 4-D volumes (frames.js).
    // cb: {leaving(): another volume (not another frame of the group) is about to be shown,
    //      blank(): no volume is shown, ready(): the shown volume's details arrived and the view
    //      is set up, frameShown(): another frame of the shown group is shown,
    //      launching() -> whether a launch link's series is still to be shown}
    constructor(store, conn, render, frames, cb) {
        Object.assign(this, { store, conn, render, frames, cb });
        this.pendingVolumeId = '';   // asked for with getVolume, not yet answered
        this.fetched = false;        // the shown volume's details arrived on this connection
        this.viewMemory = storedViews();
        this.warningsShown = new Set();   // stored volumes the daemon found damaged, said once each
        conn.on('volumes', (answer) => this.listArrived(answer));
    }

    // Whether volume `id` is the one shown or about to be.
    awaited(id) {
        return id === this.pendingVolumeId || id === this.store.state.volumeId;
    }

    // A new connection: the shown volume's details are asked for again.
    reset() {
        this.fetched = false;
        this.frames.reset();
    }

    // ---- the view of each volume ----------------------------------------------------------------

    find(id) {
        const { info } = this.store;
        return info?.id === id ? info : this.store.volumes.find((x) => x.id === id);
    }

    // What a volume's view is remembered under: its group for a frame of one, else its id (frame
    // 0's id is the group's, so a load answered with frame 0 finds the group's view before the list
    // does).
    viewKey(id) {
        return this.find(id)?.frameGroup || id;
    }

    // The volume that shows frame `frame` of the group `id` belongs to (`id` itself when it has no
    // group, no frame is asked for, or the group has no such frame).
    frameMember(id, frame) {
        const v = this.find(id);
        if (!v?.frameGroup || !Number.isInteger(frame)) return id;
        return this.frames.members(v.frameGroup).find((m) => frameIndex(m) === frame)?.id ?? id;
    }

    rememberView() {
        const { state, info } = this.store;
        if (!state.volumeId || info?.id !== state.volumeId || !state.camera) return;
        const v = {};
        for (const k of VIEW_KEYS) v[k] = structuredClone(state[k]);
        const key = this.viewKey(state.volumeId);
        this.viewMemory.delete(key);
        this.viewMemory.set(key, v);
        while (this.viewMemory.size > MAX_REMEMBERED) this.viewMemory.delete(this.viewMemory.keys().next().value);
        try {
            sessionStorage.setItem('surlens-views', JSON.stringify([...this.viewMemory]));
        } catch { /* storage full or off: the memory stays in this page */ }
    }

    // A volume seen before gets its view back; a new one starts from its own defaults. The layout,
    // the panes and the blend mode stay.
    restoreView(id) {
        const { state } = this.store;
        const fresh = defaultState();
        Object.assign(state, {
            camera: null, points: null, centre: null, window: null, level: null, iso: null,
            shift: 0, shade: null, crop: fresh.crop, clip: fresh.clip,
            highlight: { ...fresh.highlight, colour: state.highlight.colour },
            preset: '', tfByFamily: {}, invert: false, sliceViews: {},
            slab: { mode: '', thickness: state.slab.thickness }, measurements: [], frame: null,
        });
        const saved = this.viewMemory.get(this.viewKey(id));
        if (saved) for (const k of VIEW_KEYS) if (saved[k] !== undefined) state[k] = structuredClone(saved[k]);
    }

    // ---- showing a volume -----------------------------------------------------------------------

    // Shows volume `id`; `keepView`: with the view as it is (a link, a reconnect, the same study).
    select(id, keepView) {
        const { state } = this.store;
        // The frames of one group are one view: going from one to another is no switch.
        const switching = this.viewKey(id) !== this.viewKey(state.volumeId);
        if (switching) {
            this.rememberView();
            this.cb.leaving();
            this.frames.stop();
        }
        if (!keepView && switching) {
            this.restoreView(id);
            this.render.forgetStill();
        }
        // A group opens at the view's frame (remembered, or the link's), else at the frame asked for.
        id = this.frameMember(id, state.frame);
        this.frames.cancelPending();
        if (this.store.info?.id !== id) {
            // Until the new volume's frames come, no pane may show the old one's pixels.
            this.store.info = null;
            this.render.forgetStill();
            this.cb.blank();
            const name = baseName(this.store.volumes.find((v) => v.id === id)) || 'the volume';
            $('volume-title').textContent = `Loading ${name}…`;
            this.render.clearPanes(`Loading ${name}…`);
            this.frames.sync();
        }
        state.volumeId = id;
        this.pendingVolumeId = id;
        this.renderList();
        this.conn.send({ getVolume: { id } });
    }

    // Another frame of the shown group, its details at hand: the same view, on that frame's voxels.
    showFrame(v) {
        const { state } = this.store;
        this.store.info = v;
        state.volumeId = v.id;
        state.frame = frameIndex(v);
        this.fetched = true;
        this.render.forgetStill();   // "3-D frame only" saves a still of the frame shown, not of the previous one
        $('volume-title').textContent = volumeTitle(v);
        this.cb.frameShown();
        this.renderList();
        this.frames.sync();
        this.store.sceneChanged();
        this.store.slicesChanged(true);
        this.frames.prefetch();
    }

    // A getVolume answer (or a load's volume).
    volumeArrived(v) {
        v.histogram = v.histogram ?? { lo: v.valueRange?.[0] ?? 0, hi: v.valueRange?.[1] ?? 1, counts: [] };
        v = this.frames.arrived(v, this.pendingVolumeId);
        if (!v || !this.awaited(v.id)) return;   // shown as a frame of the group, or fetched ahead
        if (!this.frames.useBase(v)) return;     // opens once its group's frame 0 arrives
        this.pendingVolumeId = '';
        this.fetched = true;
        this.store.info = v;
        this.startView();
        $('volume-title').textContent = volumeTitle(v);
        for (const w of v.warnings ?? []) toast(`${v.name}: ${w}`);
        this.cb.ready();
        this.renderList();
        this.frames.sync();
        this.store.sceneChanged();
        this.store.slicesChanged(true);
    }

    // What the view lacks it takes from the shown volume (through its group's frame 0): camera,
    // crosshair, W/L, iso-value, highlight range and preset; the crosshair stays inside it.
    startView() {
        const { state, info } = this.store;
        const base = this.store.viewBase();
        usePresets(base);
        const b = volumeBounds(info);
        const hist = base.histogram;
        if (!state.camera) state.camera = defaultCamera(info);
        if (!state.centre) state.centre = b.centre;
        state.centre = clampToBounds(state.centre, b);
        state.frame = frameCount(info) > 1 ? frameIndex(info) : null;
        if (state.window === null) {
            const p1 = histogramPercentile(hist, 0.01);
            const p99 = histogramPercentile(hist, 0.99);
            state.window = Math.max(p99 - p1, 1e-6);
            state.level = (p1 + p99) / 2;
        }
        if (state.iso === null) state.iso = histogramPercentile(hist, 0.5);
        if (!state.highlight.on && state.highlight.lo === state.highlight.hi) {
            state.highlight.lo = histogramPercentile(hist, 0.7);
            state.highlight.hi = histogramPercentile(hist, 0.9);
        }
        const presets = this.store.presets;
        if (!state.preset || !presets.includes(state.preset)) state.preset = defaultPreset(info, state.mode, presets);
    }

    // ---- the list -------------------------------------------------------------------------------

    listArrived(answer) {
        const { state } = this.store;
        const list = answer.volumes ?? [];
        const fresh = (answer.warnings ?? []).filter((w) => !this.warningsShown.has(w));
        if (fresh.length) {
            for (const w of fresh) this.warningsShown.add(w);
            // Each notice names the volume, where its files were kept and what to do.
            showError('A stored volume failed its integrity check.', fresh.join(' '));
        }
        this.store.volumes = list;
        this.renderList();
        this.frames.sync();
        if (this.pendingVolumeId && list.some((v) => v.id === this.pendingVolumeId)) return;
        // A launch link shows its own series once loaded, not whichever volume is listed first.
        if (this.cb.launching()) return;
        if (state.volumeId && list.some((v) => v.id === state.volumeId)) {
            // Reconnected, or opened from a link: keep the view, fetch the volume's details again.
            if (!this.fetched || this.store.info?.id !== state.volumeId) this.select(state.volumeId, true);
        } else if (list.length) {
            if (state.volumeId && !fresh.length) {   // a fresh integrity notice already says why
                showError('Volume not found.', 'The volume this view showed is not on the daemon any more; showing the first loaded volume instead.');
            }
            this.select(list[0].id, false);
        } else {
            this.store.info = null;
            state.volumeId = '';
            this.cb.blank();
            $('volume-title').textContent = 'no volume loaded';
            this.frames.sync();
        }
    }

    renderList() {
        const ul = $('volume-list');
        ul.replaceChildren();
        if (this.store.volumes.length === 0) {
            const li = document.createElement('li');
            li.className = 'empty';
            li.textContent = 'No volume loaded. Load one by its path under a data root.';
            ul.append(li);
            return;
        }
        // One entry per volume, and one per group of frames (listed where its first frame is).
        const groupsDone = new Set();
        for (const v of this.store.volumes) {
            if (v.frameGroup && groupsDone.has(v.frameGroup)) continue;
            if (v.frameGroup) groupsDone.add(v.frameGroup);
            const li = document.createElement('li');
            li.append(this.entry(v));
            ul.append(li);
        }
    }

    // The list's button for volume `v`, or for the group of frames it belongs to.
    entry(v) {
        const { state, info } = this.store;
        const members = v.frameGroup ? this.frames.members(v.frameGroup) : [v];
        const first = members[0];
        const b = document.createElement('button');
        b.type = 'button';
        b.setAttribute('role', 'option');
        const selected = v.frameGroup ? info?.frameGroup === v.frameGroup || members.some((m) => m.id === state.volumeId)
            : v.id === state.volumeId;
        b.setAttribute('aria-selected', String(selected));
        b.dataset.id = first.id;
        const name = document.createElement('span');
        name.className = 'name';
        const meta = document.createElement('span');
        meta.className = 'meta';
        if (v.frameGroup) {
            b.dataset.group = v.frameGroup;
            const of = frameCount(first);
            name.textContent = `${baseName(first)} · ${members.length < of ? `${members.length} of ${of}` : members.length} frames`;
            meta.textContent = describe(first);
            b.title = `${baseName(first)}: ${members.length} frames of a 4-D file, played with Frames below`;
        } else {
            name.textContent = v.name || v.id;
            meta.textContent = describe(v);
            b.title = v.description || v.name || v.id;
        }
        b.append(name, meta);
        b.addEventListener('click', () => {
            // The study shown already: its frames are the Frames control's.
            if (v.frameGroup && this.store.info?.frameGroup === v.frameGroup) return;
            this.select(first.id, false);
        });
        return b;
    }

    // A volume or frame asked for is gone from the daemon. True when the error was about one.
    errorArrived(e) {
        if (this.frames.errorArrived(e, this.pendingVolumeId)) return true;
        if (e.code !== 'NOT_FOUND' || !this.pendingVolumeId) return false;
        this.pendingVolumeId = '';
        showError('Volume not found.', `${e.message} The list is refreshed.`, [
            { label: 'Refresh list', fn: () => this.conn.send({ listVolumes: {} }) },
        ]);
        this.conn.send({ listVolumes: {} });
        return true;
    }
}
