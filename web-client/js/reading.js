// The reading tools of the slice panes (the sidebar's *Slice panes* section and the panes' own
// input): the crosshair, scrolling, window/level by right-drag, typed or from the CT window
// presets, invert, the slab, each pane's zoom and pan, and cine.

import { add, scale, volumeBounds } from './camera.js';
import { $ } from './dom.js';
import { isCt } from './presets.js';
import { SLAB_MM, SLAB_MODES, ZOOM_RANGE, sliceViewOf } from './state.js';
import { clampToBounds, scrollDirection, slabLabel, slicePosition, sliceStep } from './slices.js';
import { toast } from './status.js';
import { CT_WINDOWS, windowByKey, windowPresetOf } from './windows.js';

export class ReadingTools {
    constructor(store, conn, layout, render) {
        Object.assign(this, { store, conn, layout, render });
        this.wlStart = null;      // W/L when a right-drag began
        this.panStart = null;     // the pane's pan when a pan drag began
        // The slice pane that keys without a pane (cine) act on: the one last clicked or focused.
        this.activeSlice = '';
        // Cine: the pane steps one image at a time at the set rate, from the last image back to the
        // first; a step waits for the previous image to arrive, so a slow daemon slows it.
        this.cine = { pane: '', fps: 10, timer: null, steps: 0 };
        this.listen();
    }

    listen() {
        const { state } = this.store;
        $('wl-window').addEventListener('change', () => this.typedWindowLevel());
        $('wl-level').addEventListener('change', () => this.typedWindowLevel());
        $('wl-preset').append(...CT_WINDOWS.map((w) => {
            const o = new Option(`${w.key} · ${w.label} ${w.window}/${w.level}`, w.key);
            o.title = `${w.label}: window ${w.window} HU, level ${w.level} HU (key ${w.key})`;
            return o;
        }));
        $('wl-preset').addEventListener('change', (e) => {
            if (e.target.value) this.applyWindowPreset(e.target.value);
            this.sync();
        });
        $('slab-mode').append(...SLAB_MODES.map((m) => new Option(m.label, m.value)));
        $('slab-mode').addEventListener('change', (e) => this.setSlab(e.target.value, state.slab.thickness));
        $('slab-thickness').addEventListener('input', (e) => this.setSlab(state.slab.mode, Number(e.target.value)));
        $('slab-mm').addEventListener('change', (e) => {
            const t = Number(e.target.value);
            if (!(t >= SLAB_MM.min && t <= SLAB_MM.max)) {
                toast(`The slab thickness must be ${SLAB_MM.min} to ${SLAB_MM.max} mm.`);
                this.sync(true);
                return;
            }
            this.setSlab(state.slab.mode, t);
        });
        $('invert').addEventListener('change', (e) => this.setInvert(e.target.checked));
        $('slice-fit').addEventListener('click', () => this.fitSlice(''));
        $('cine').addEventListener('click', () => this.toggleCine());
        $('cine-fps').addEventListener('change', () => {
            $('cine-fps').value = String(this.cineRate());
            if (this.cine.timer) this.startCine(this.cine.pane);
        });
    }

    // ---- the crosshair and scrolling ------------------------------------------------------------

    // The crosshair to point `p` (LPS mm), kept inside the volume.
    setCentre(p) {
        const { info } = this.store;
        if (!info || !p) return;
        this.store.state.centre = clampToBounds(p, volumeBounds(info));
        this.store.slicesChanged();
    }

    scrollSlice(name, steps) {
        const { state, info } = this.store;
        const pane = this.layout.pane(name);
        if (!info || !pane?.plane) return;
        // Positive steps go up through the stack (superior, anterior, left; oblique: towards the viewer).
        const dir = scrollDirection(pane.plane);
        const step = sliceStep(info, dir);
        state.centre = clampToBounds(add(state.centre, scale(dir, step * steps)), volumeBounds(info));
        this.store.slicesChanged();
    }

    // ---- window and level -----------------------------------------------------------------------

    // Window/level by right-drag: horizontal widens the window, vertical raises the level.
    windowLevelDrag(delta, start) {
        const { state } = this.store;
        if (!this.store.info) return;
        if (start) this.wlStart = { window: state.window, level: state.level };
        if (!delta || !this.wlStart) {
            this.wlStart = null;
            return;
        }
        const hist = this.store.viewHist();
        const range = Math.max(Number(hist.hi) - Number(hist.lo), 1e-6);
        const k = range / 400;
        state.window = Math.max(range / 1000, this.wlStart.window + delta.dx * k);
        state.level = this.wlStart.level + delta.dy * k;
        this.sync();
        this.store.slicesChanged();
    }

    // A CT window preset (windows.js) by its key '1'..'8': the slices' window and level, in HU.
    applyWindowPreset(key) {
        const { info } = this.store;
        const w = windowByKey(key);
        if (!w || !info) return;
        if (info.labelMap) {
            toast('A label map is drawn by label: it has no window and level.');
            return;
        }
        if (!isCt(info)) {
            toast(`The window presets are in Hounsfield units, for CT volumes; this volume is ${info.modality || 'not a CT'}.`);
            return;
        }
        this.store.state.window = w.window;
        this.store.state.level = w.level;
        this.sync();
        this.store.slicesChanged();
    }

    // The W and L fields: a typed value applies on Enter or when the field is left.
    typedWindowLevel() {
        const { info } = this.store;
        if (!info || info.labelMap) return;
        const w = Number($('wl-window').value);
        const l = Number($('wl-level').value);
        if (!(w > 0) || !Number.isFinite(w) || !Number.isFinite(l) || $('wl-level').value.trim() === '') {
            toast('The window must be a positive number and the level a number.');
            this.sync(true);
            return;
        }
        this.store.state.window = w;
        this.store.state.level = l;
        this.sync(true);
        this.store.slicesChanged();
    }

    // ---- slab and invert ------------------------------------------------------------------------

    // The slab of the slice panes: off, or MIP / MinIP / average over a thickness (mm) around each
    // slice, in every slice pane (the daemon projects it, SliceRequest.slabThicknessMm).
    setSlab(mode, thickness) {
        const t = Number(thickness);
        this.store.state.slab = {
            mode: SLAB_MODES.some((m) => m.value === mode) ? mode : '',
            thickness: t >= SLAB_MM.min && t <= SLAB_MM.max ? t : SLAB_MM.start,
        };
        this.sync(true);
        this.store.slicesChanged();
    }

    // b: off → MIP → MinIP → average → off.
    cycleSlab() {
        const { state, info } = this.store;
        if (!info || info.labelMap) {
            toast('A label map is drawn by label: it has no slab.');
            return;
        }
        const i = SLAB_MODES.findIndex((m) => m.value === state.slab.mode);
        const next = SLAB_MODES[(i + 1) % SLAB_MODES.length];
        this.setSlab(next.value, state.slab.thickness);
        toast(next.value ? `Slab: ${slabLabel(state.slab)}` : 'Slab off: thin slices');
    }

    setInvert(on) {
        this.store.state.invert = on;
        this.sync();
        this.store.hashChanged();
    }

    // The controls in line with the state (W/L fields, preset menu, invert, slab). A field being
    // typed in keeps its text unless `force`.
    sync(force = false) {
        const { state, info } = this.store;
        const grey = Boolean(info) && !info.labelMap;
        const ct = grey && isCt(info);
        for (const id of ['wl-window', 'wl-level', 'invert']) $(id).disabled = !grey;
        $('wl-preset-row').hidden = !ct;
        if (state.window !== null) {
            for (const [id, v] of [['wl-window', state.window], ['wl-level', state.level]]) {
                if (force || document.activeElement !== $(id)) $(id).value = String(Number(v.toPrecision(6)));
            }
        }
        $('wl-preset').value = windowPresetOf(state.window, state.level)?.key ?? '';
        $('invert').checked = state.invert;
        // The slab: a label map has none; the thickness is set while a mode is chosen.
        $('slab-mode').disabled = !grey;
        $('slab-mode').value = state.slab.mode;
        const thick = grey && Boolean(state.slab.mode);
        $('slab-thickness').disabled = !thick;
        $('slab-mm').disabled = !thick;
        $('slab-thickness').value = String(Math.min(100, Math.max(1, Math.round(state.slab.thickness))));
        if (force || document.activeElement !== $('slab-mm')) $('slab-mm').value = String(state.slab.thickness);
        const inverted = state.invert && grey;
        for (const pane of this.layout.slicePanes) {
            if (pane.invert !== inverted) {
                pane.invert = inverted;
                pane.paint();
            }
        }
    }

    // ---- zoom and pan ---------------------------------------------------------------------------

    activate(name) {
        this.activeSlice = name;
    }

    // The pane last clicked or focused, else the first one shown.
    activeSliceName() {
        const { state } = this.store;
        if (this.activeSlice && state.panes.includes(this.activeSlice) && this.store.visible(this.activeSlice)) return this.activeSlice;
        return state.panes.find((p) => this.store.visible(p)) ?? '';
    }

    setSliceView(name, v) {
        const { state } = this.store;
        state.sliceViews = { ...state.sliceViews, [name]: v };
        if (v.zoom === 1 && v.pan[0] === 0 && v.pan[1] === 0) delete state.sliceViews[name];
        this.store.slicesChanged();
    }

    // Zoom a slice pane by `factor` (> 1 magnifies: the field of view shrinks by it), about the
    // point under `about` (CSS px) or the pane's centre.
    zoomSlice(name, factor, about) {
        const pane = this.layout.pane(name);
        if (!this.store.info || !pane?.plane || !(factor > 0)) return;
        const v = sliceViewOf(this.store.state, name);
        const zoom = Math.min(ZOOM_RANGE[1], Math.max(ZOOM_RANGE[0], v.zoom * factor));
        const f = zoom / v.zoom;
        if (about && f !== 1) {
            // The point under the cursor stays under it.
            const { w, h } = pane.cssSize();
            const mm = pane.plane.fov / h;
            const k = 1 - 1 / f;
            v.pan = [v.pan[0] + (about.x - w / 2) * mm * k, v.pan[1] + (h / 2 - about.y) * mm * k];
        }
        v.zoom = zoom;
        this.setSliceView(name, v);
    }

    // Pan a slice pane: the view centre moves `deltaMm` (right, up) from where the drag started.
    panSlice(name, deltaMm, start) {
        if (!this.store.info) return;
        if (start) this.panStart = sliceViewOf(this.store.state, name).pan;
        if (!deltaMm || !this.panStart) {
            if (!deltaMm) this.panStart = null;
            return;
        }
        const v = sliceViewOf(this.store.state, name);
        v.pan = [this.panStart[0] + deltaMm[0], this.panStart[1] + deltaMm[1]];
        this.setSliceView(name, v);
    }

    // Back to the fitted view (no zoom, no pan): one pane, or every pane.
    fitSlice(name) {
        if (name) {
            this.setSliceView(name, { zoom: 1, pan: [0, 0] });
        } else {
            this.store.state.sliceViews = {};
            this.store.slicesChanged();
        }
    }

    // ---- cine -----------------------------------------------------------------------------------

    startCine(name) {
        if (!this.store.info || !name) {
            toast('Cine needs a slice pane on screen.');
            return;
        }
        this.stopCine();
        const { cine } = this;
        cine.pane = name;
        cine.steps = 0;
        cine.fps = this.cineRate();
        cine.timer = setInterval(() => this.cineStep(), 1000 / cine.fps);
        const pane = this.layout.pane(name);
        pane.cine = true;
        pane.paint();
        $('cine').setAttribute('aria-pressed', 'true');
    }

    stopCine() {
        if (!this.cine.timer) return;
        clearInterval(this.cine.timer);
        this.cine.timer = null;
        for (const p of this.layout.slicePanes) {
            if (p.cine) {
                p.cine = false;
                p.paint();
            }
        }
        $('cine').setAttribute('aria-pressed', 'false');
    }

    toggleCine() {
        if (this.cine.timer) this.stopCine();
        else this.startCine(this.activeSliceName());
    }

    // A slice pane went from orientation `from` to `to`: cine in it stops.
    paneRenamed(from, to) {
        if (this.cine.timer && (this.cine.pane === from || this.cine.pane === to)) this.stopCine();
    }

    cineRate() {
        const v = Math.round(Number($('cine-fps').value));
        return Number.isFinite(v) ? Math.min(30, Math.max(1, v)) : 10;
    }

    cineStep() {
        const { state, info } = this.store;
        const { cine } = this;
        const pane = this.layout.pane(cine.pane);
        const shown = this.store.visible(cine.pane);
        if (!info || !pane?.plane || !shown || !this.conn.connected) {
            if (!info || !pane || !shown) this.stopCine();
            return;
        }
        if (this.render.slicesPending() || this.render.awaiting(cine.pane)) return;
        const pos = slicePosition(info, pane.plane);
        if (pos.n >= pos.N) {
            // From the top of the stack back to its first image.
            state.centre = clampToBounds(add(state.centre, scale(pos.dir, pos.lo - pos.t)), volumeBounds(info));
            this.store.slicesChanged();
        } else {
            this.scrollSlice(cine.pane, 1);
        }
        cine.steps += 1;
    }
}
