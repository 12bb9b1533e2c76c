// The panes and their layout: the 3-D view and the three slice panes, which orientation each slice
// pane shows (one pane per orientation), the 2×2 and 1×1 layouts with the pane shown alone, the
// canvases' sizes (device pixels within the daemon's limits), and each slice pane's plane.

import { $ } from './dom.js';
import { ORIENTATIONS, sliceViewOf } from './state.js';
import { SlicePane, TITLES, slicePlane } from './slices.js';
import { View3D } from './view3d.js';

export class Layout {
    // cb: {view3d: View3D's callbacks but `interaction`, slice: SlicePane's callbacks,
    //      renamed(from, to): a slice pane went from orientation `from` to `to` (panes swapped),
    //      resized(): the canvases took their sizes}
    constructor(store, cb) {
        this.store = store;
        this.cb = cb;
        this.viewer = $('viewer');
        this.interacting = false;   // a drag or pinch in the 3-D view is under way
        this.view3d = new View3D($('view3d'), {
            ...cb.view3d,
            interaction: (active) => { this.interacting = active; },
        });
        this.slotEls = [...document.querySelectorAll('.pane-slice')];
        this.slicePanes = this.slotEls.map((el, slot) => {
            const select = el.querySelector('select.orientation');
            for (const o of ORIENTATIONS) select.add(new Option(TITLES[o], o));
            select.addEventListener('change', () => this.setOrientation(slot, select.value));
            return new SlicePane(el, store.state.panes[slot], cb.slice);
        });
        document.querySelectorAll('.maximize').forEach((btn) => {
            btn.addEventListener('click', () => {
                this.toggle(btn.dataset.pane === '3d' ? '3d' : store.state.panes[Number(btn.dataset.slot)]);
            });
        });
        $('layout').addEventListener('click', () => this.toggle(null));
        let resizeTimer = null;
        new ResizeObserver(() => {
            clearTimeout(resizeTimer);
            resizeTimer = setTimeout(() => this.resize(), 120);
        }).observe(this.viewer);
    }

    // The 3-D view or the slice pane that shows orientation `name`, or null.
    pane(name) {
        if (name === '3d') return this.view3d;
        return this.slicePane(name);
    }

    slicePane(name) {
        return this.slicePanes.find((p) => p.name === name) ?? null;
    }

    // [name, pane, its <section>] of every pane, the 3-D view first.
    sections() {
        return [['3d', this.view3d, document.querySelector('.pane-3d')],
            ...this.slicePanes.map((p, slot) => [p.name, p, this.slotEls[slot]])];
    }

    setOrientation(slot, orientation) {
        const { state } = this.store;
        const other = state.panes.indexOf(orientation);
        if (other === slot) return;
        // Swap with the pane that shows it, so each orientation has one pane (frames name their pane).
        if (other >= 0) state.panes[other] = state.panes[slot];
        const from = state.panes[slot];
        state.panes[slot] = orientation;
        this.applyPaneNames();
        this.cb.renamed(from, orientation);
        this.store.slicesChanged(true);
    }

    // Each slice pane takes the orientation the state gives its slot.
    applyPaneNames() {
        const { state } = this.store;
        this.slicePanes.forEach((pane, slot) => {
            if (pane.name !== state.panes[slot] || !pane.bitmap) pane.clear(this.store.info ? 'Loading…' : '');
            pane.name = state.panes[slot];
            this.slotEls[slot].querySelector('select.orientation').value = pane.name;
            this.slotEls[slot].setAttribute('aria-label', `${TITLES[pane.name]} slice`);
        });
    }

    apply() {
        const { state } = this.store;
        this.viewer.classList.toggle('layout-2x2', state.layout === '2x2');
        this.viewer.classList.toggle('layout-1x1', state.layout === '1x1');
        const names = ['3d', ...state.panes];
        if (!names.includes(state.maximized)) state.maximized = '3d';
        document.querySelectorAll('.pane').forEach((el) => {
            const name = el.dataset.pane === '3d' ? '3d' : state.panes[Number(el.dataset.slot)];
            el.classList.toggle('shown', state.maximized === name);
            const btn = el.querySelector('.maximize');
            btn.textContent = state.layout === '1x1' ? '⤡' : '⤢';
            btn.setAttribute('aria-label', state.layout === '1x1' ? 'Back to the 2×2 layout' : 'Show this pane alone');
        });
        $('layout').firstChild.textContent = state.layout === '2x2' ? 'Layout 1×1 ' : 'Layout 2×2 ';
        this.resize();
    }

    // 2×2 to 1×1 with pane `name` alone (or the last one shown alone), and back.
    toggle(name) {
        const { state } = this.store;
        if (state.layout === '2x2') {
            state.layout = '1x1';
            if (name) state.maximized = name;
        } else {
            state.layout = '2x2';
        }
        this.apply();
        this.store.hashChanged();
    }

    // Canvas backing sizes follow their boxes (device pixels, within the daemon's limits).
    requestSize(canvas) {
        const r = canvas.getBoundingClientRect();
        const dpr = Math.min(window.devicePixelRatio || 1, 2);
        const maxW = this.store.hello?.maxWidth || 4096;
        const maxH = this.store.hello?.maxHeight || 4096;
        let w = Math.max(16, Math.round(r.width * dpr));
        let h = Math.max(16, Math.round(r.height * dpr));
        const k = Math.min(1, maxW / w, maxH / h);
        w = Math.max(16, Math.floor(w * k));
        h = Math.max(16, Math.floor(h * k));
        return { w, h };
    }

    resize() {
        let changed3d = false;
        let changedSlices = false;
        for (const canvas of document.querySelectorAll('.pane canvas')) {
            if (canvas.getBoundingClientRect().width === 0) continue;
            const { w, h } = this.requestSize(canvas);
            if (canvas.width !== w || canvas.height !== h) {
                canvas.width = w;
                canvas.height = h;
                if (canvas.id === 'view3d') changed3d = true;
                else changedSlices = true;
            }
        }
        this.view3d.paint();
        this.updatePlanes();
        this.paintSlices();
        this.cb.resized();
        if (changed3d) this.store.sceneChanged();
        // Resized panes, and panes that just became visible, need a slice.
        this.store.slicesChanged(changedSlices);
    }

    paintSlices() {
        this.slicePanes.forEach((p) => p.paint());
    }

    // Each slice pane's plane through the crosshair, with its zoom and pan.
    updatePlanes() {
        const { state, info } = this.store;
        if (!info || !state.centre) return;
        for (const pane of this.slicePanes) {
            const c = pane.canvas;
            pane.plane = slicePlane(pane.name, info, state.centre, state.camera, c.width, c.height,
                sliceViewOf(state, pane.name));
            pane.crosshair = state.centre;
        }
    }
}
