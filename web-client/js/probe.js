// What lies under a point, asked of the daemon. A click on the 3-D view is a `pick`: the daemon
// marches the clicked pixel's ray of the frame on screen (renderer/pick.h: the first point where
// DVR reaches half opacity, the isosurface, the MIP maximum) and the slice panes' crosshair goes
// there. Over a slice pane a `probe` asks which voxel lies under the cursor: its label in a label
// map, its value (HU for a CT) otherwise, shown in the pane's header. One of each at a time; the
// newest position waits for the answer (latest wins).

import { debug } from './hook.js';
import { isCt } from './presets.js';
import { toVec3 } from './state.js';
import { toast } from './status.js';
import { fmt } from './tf_editor.js';
import { frameLabel } from './volume_info.js';

export class Probe {
    // cb: {scene(width, height) -> the 3-D view's still Scene, setCentre(P) (the crosshair),
    //      picked(P) (a measuring tool takes the point), measuring() -> whether a tool is chosen}
    constructor(store, conn, layout, cb) {
        Object.assign(this, { store, conn, layout, cb });
        this.pickInFlight = null;   // {id, at}
        this.pickNext = null;       // {x, y}
        this.probeSeq = 0;
        this.probeInFlight = null;  // {id, pane, at}
        this.probeNext = null;      // {pane, point}
        this.probePane = '';        // the pane the cursor is over ('' when none)
        conn.on('pick', (r) => this.pickArrived(r));
        conn.on('probe', (r) => this.probeArrived(r));
    }

    // ---- picking: a click on the 3-D view moves the crosshair there ---------------------------

    pick(x, y) {
        const { state, info } = this.store;
        if (!info || !state.camera) return;
        this.pickNext = { x, y };
        if (this.pickInFlight && performance.now() - this.pickInFlight.at < 3000) return;
        if (!this.conn.connected) return;
        const c = this.layout.view3d.canvas;
        const scene = this.cb.scene(c.width, c.height);
        // From the counter of update and slice ids: an error echoing it as its `updateId` is never
        // taken for the answer to a frame request (and the reverse).
        const id = this.conn.nextRequestId();
        const req = { scene, x: this.pickNext.x, y: this.pickNext.y, requestId: id };
        this.pickNext = null;
        if (this.conn.send({ pick: req })) {
            this.pickInFlight = { id, at: performance.now() };
            debug.pickRequest = req;
        }
    }

    pickArrived(r) {
        if (!this.pickInFlight || String(r.requestId ?? '') !== this.pickInFlight.id) return;
        this.pickInFlight = null;
        debug.pick = r;
        if (r.volumeId === this.store.state.volumeId && this.store.info) {
            if (r.hit && r.point) {
                const p = [Number(r.point.x ?? 0), Number(r.point.y ?? 0), Number(r.point.z ?? 0)];
                this.cb.setCentre(p);
                this.layout.view3d.paint();
                // Patient directions as a reader says them: R 21.4 · A 69.0 · S 50.7 mm.
                const dir = (v, neg, pos) => `${v < 0 ? neg : pos} ${fmt(Math.abs(v))}`;
                const lps = `${dir(p[0], 'R', 'L')} · ${dir(p[1], 'A', 'P')} · ${dir(p[2], 'I', 'S')} mm`;
                toast(r.inside ? `Picked ${lps} · value ${fmt(Number(r.value ?? 0))}` : `Picked ${lps}`);
                // With Length or Angle chosen, the picked point is the measurement's next point (its
                // own toast says which).
                this.cb.picked(p);
            } else {
                toast(this.cb.measuring() ? 'Nothing visible under the click: no point added' : 'Nothing visible under the click');
            }
        }
        if (this.pickNext) this.pick(this.pickNext.x, this.pickNext.y);
    }

    // ---- the value or label under the cursor -------------------------------------------------------

    hover(name, point) {
        if (!point || !this.store.info) {
            if (this.probePane === name || !point) this.setText(name, null);
            if (this.probePane === name) this.probePane = '';
            this.probeNext = null;
            return;
        }
        this.probePane = name;
        this.probeNext = { pane: name, point };
        this.send();
    }

    send() {
        // An answer lost with a dropped connection does not block the next probe for long.
        if (this.probeInFlight && performance.now() - this.probeInFlight.at < 2000) return;
        if (!this.probeNext || !this.conn.connected) return;
        const { pane, point } = this.probeNext;
        this.probeNext = null;
        const id = String(++this.probeSeq);
        if (this.conn.send({ probe: { volumeId: this.store.state.volumeId, point: toVec3(point), requestId: id } })) {
            this.probeInFlight = { id, pane, at: performance.now() };
        }
    }

    probeArrived(r) {
        if (!this.probeInFlight || String(r.requestId ?? '') !== this.probeInFlight.id) return;
        const { pane } = this.probeInFlight;
        this.probeInFlight = null;
        debug.probe = r;
        if (this.probePane === pane && r.volumeId === this.store.state.volumeId) this.setText(pane, r);
        this.send();
    }

    // Pane `name` asked for another slice: under a still cursor, the probe asks again for the spot.
    sliceSent(name) {
        if (name !== this.probePane) return;
        const pane = this.layout.slicePane(this.probePane);
        if (pane?.hoverAt && pane.plane) this.hover(pane.name, pane.toPatient(pane.hoverAt.x, pane.hoverAt.y));
    }

    // "■ Precentral_L · 1" (the table's colour, name and value), "background · 0", or nothing; a
    // frame of a 4-D volume says which ("147.0 · frame 3/5": the pane may still show the previous one).
    setText(name, r) {
        const { info } = this.store;
        const out = this.layout.slicePane(name)?.root.querySelector('.pane-probe');
        if (!out) return;
        out.replaceChildren();
        if (!r || !r.inside) return;
        const value = Number(r.value ?? 0);
        const frame = frameLabel(info) ? ` · ${frameLabel(info)}` : '';
        if (!info?.labelMap) {
            // The voxel's own value (nearest, not interpolated), in Hounsfield units for a CT.
            out.append(`${fmt(value)}${isCt(info) ? ' HU' : ''}${frame}`);
            out.title = `value ${fmt(value)} at voxel ${(r.voxel ?? []).join(', ')}`;
            return;
        }
        const entry = (info?.labels ?? []).find((l) => Number(l.value) === value);
        if (entry && value !== 0) {
            const sw = document.createElement('span');
            sw.className = 'swatch';
            sw.style.background = `rgb(${entry.r ?? 0}, ${entry.g ?? 0}, ${entry.b ?? 0})`;
            out.append(sw);
        }
        const text = r.labelled && r.label ? r.label : value === 0 ? 'background' : 'no name';
        out.append(`${text} · ${fmt(value)}${frame}`);
        out.title = `label ${fmt(value)}${r.label ? `: ${r.label}` : ''} at voxel ${(r.voxel ?? []).join(', ')}`;
    }
}
