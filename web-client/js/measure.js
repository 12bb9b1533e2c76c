// Measurements (issue 16): length, angle and ellipse ROI, drawn on the slice panes and, for points
// picked on the 3-D view, over the 3-D frame. Every point is kept in patient space (LPS mm), mapped
// from the pane's pixels through the pane's own plane (centre, right, up, field of view / height,
// as the crosshair is), so lengths and angles are right on anisotropic and oblique volumes. An
// ellipse's statistics come from the daemon (`roiStats`, docs/PROTOCOL.md) in real units (HU for a
// CT). The measurements of the shown volume are in the view state (state.measurements): the view
// link, a reload and switching back to the volume bring them back.

import { add, dot, norm, projectPoint, scale, sub, unit } from './camera.js';
import { drawBox, measureLabel } from './overlay.js';
import { MAX_MEASUREMENTS, MEASURE_POINTS, toVec3 } from './state.js';
import { TITLES, sliceStep } from './slices.js';

export const TOOLS = [
    { name: 'length', key: 'm', label: 'Length',
        hint: 'Length: click two points in a slice pane, or drag from one to the other; or click two points on the 3-D view. Esc cancels.' },
    { name: 'angle', key: 'n', label: 'Angle',
        hint: 'Angle: click three points, the vertex second, in a slice pane or on the 3-D view. Esc cancels.' },
    { name: 'ellipse', key: 'o', label: 'Ellipse ROI',
        hint: 'Ellipse ROI: drag a box in a slice pane; the ellipse fills it. Its mean, SD, min, max and area appear beside it.' },
];
const NO_TOOL_HINT = 'Choose a tool (or press m, n, o), then click in a slice pane. Click an entry to go to it.';

const COLOUR = 'rgb(120, 255, 150)';
const PENDING = 'rgb(255, 190, 70)';
const CLICK_PX = 4;            // a press released within this many CSS px is a click, not a drag
const SAME_POINT_PX = 3;       // a click this close to the previous point adds no point
const STATS_WAIT_MS = 15000;   // an ellipse's statistics not answered by then: said so
const STATS_AT_ONCE = 2;       // the daemon measures at most 2 ROIs at once per session

// ---- values -------------------------------------------------------------------------------------

export function lengthMm(points) {
    return norm(sub(points[1], points[0]));
}

// The angle at points[1] between the arms to points[0] and points[2], in degrees.
export function angleDeg(points) {
    const a = unit(sub(points[0], points[1]));
    const b = unit(sub(points[2], points[1]));
    return (Math.acos(Math.min(1, Math.max(-1, dot(a, b)))) * 180) / Math.PI;
}

// An ellipse's centre, unit axes (the pane's right and up when drawn) and semi-axes (mm).
export function ellipseAxes(points) {
    const r = sub(points[1], points[0]);
    const u = sub(points[2], points[0]);
    return { centre: points[0], right: unit(r), up: unit(u), a: norm(r), b: norm(u) };
}

const fixed1 = (x) => (Number.isFinite(x) ? x.toFixed(1) : '–');
const valueText = (x) => (Number.isInteger(x) ? String(x) : fixed1(x));

export function areaText(mm2) {
    return mm2 >= 100 ? `${(mm2 / 100).toFixed(2)} cm²` : `${mm2.toFixed(1)} mm²`;
}

// The ROI answer with proto3 JSON's left-out zero fields filled in.
function statsOf(r) {
    return {
        samples: Number(r.samples ?? 0), mean: Number(r.mean ?? 0), sd: Number(r.sd ?? 0),
        min: Number(r.min ?? 0), max: Number(r.max ?? 0), areaMm2: Number(r.areaMm2 ?? 0),
        partial: Boolean(r.partial),
    };
}

export class Measurements {
    // els: {tools: {name: button}, hint, list, clear, exportButton}
    // cb: {state, info() -> VolumeInfo, unit() -> 'HU' | '', conn, plane(pane) -> the pane's
    //      plane now, changed() (repaint, hash), toast(text), download(blob, name), fileStem(),
    //      goTo(P) (the crosshair to a point)}
    constructor(els, cb) {
        this.els = els;
        this.cb = cb;
        this.tool = '';
        this.pending = null;     // a measurement being made in a slice pane
        this.pending3d = null;   // one being made from 3-D picks: {type, points}
        this.inFlight = new Map();   // roiStats requestId -> {m, volumeId, timer, tries}
        this.queue = [];             // ellipses waiting to be measured: {m, tries}
        this.drawn = {};         // pane -> [{index, px: [[x, y] canvas px]}] drawn last
        this.placed = [];        // the label blocks drawn so far in the pane being painted
        for (const t of TOOLS) els.tools[t.name].addEventListener('click', () => this.setTool(this.tool === t.name ? '' : t.name));
        els.clear.addEventListener('click', () => this.clear());
        els.exportButton.addEventListener('click', () => this.exportJson());
        this.sync();
    }

    get list() {
        return this.cb.state.measurements;
    }

    setTool(name) {
        this.tool = TOOLS.some((t) => t.name === name) ? name : '';
        this.pending = null;
        this.pending3d = null;
        this.sync();
        this.cb.changed(false);
    }

    // Esc: drops the measurement being made, or else puts the tool away. True when it did either.
    cancel() {
        if (this.pending || this.pending3d) {
            this.pending = null;
            this.pending3d = null;
            this.sync();
            this.cb.changed(false);
            return true;
        }
        if (this.tool) {
            this.setTool('');
            return true;
        }
        return false;
    }

    // ---- input --------------------------------------------------------------------------------

    // A pointer on slice pane `pane` (phase 'down', 'move' while pressed, 'up'): true when a tool
    // takes it (the pane then sets no crosshair).
    pointer(pane, phase, P, at) {
        if (!this.tool || !this.cb.info()) return false;
        const plane = this.cb.plane(pane);
        if (!plane) return false;
        let p = this.pending;
        if (phase === 'down') {
            if (!p || p.pane !== pane || !this.samePlane(p.plane, plane)) {
                p = this.pending = { type: this.tool, pane, plane, points: [P], cursor: P, down: at, last: at };
            } else if (Math.hypot(at.x - p.last.x, at.y - p.last.y) > SAME_POINT_PX) {
                p.points.push(P);
                Object.assign(p, { cursor: P, down: at, last: at });
            } else {
                p.down = at;
            }
            this.finishIfDone();
        } else if (p && p.pane === pane) {
            p.cursor = P;
            if (phase === 'up' && p.down) {
                // A drag ends its segment (or the ellipse's box) where it is released.
                if (Math.hypot(at.x - p.down.x, at.y - p.down.y) > CLICK_PX) {
                    p.points.push(P);
                    p.last = at;
                    this.finishIfDone();
                }
                if (this.pending) this.pending.down = null;
            }
        }
        if (phase !== 'move') this.sync();
        this.cb.changed(false);
        return true;
    }

    // The cursor over a slice pane (no button held): the rubber band follows it.
    hover(pane, P) {
        const p = this.pending;
        if (!p || p.pane !== pane) return;
        p.cursor = P;
        this.cb.changed(false);
    }

    // A point picked on the 3-D view. With Length or Angle chosen it becomes the next point of
    // the measurement being made there; true when it did.
    picked(P) {
        if (this.tool === 'ellipse') this.cb.toast('An ellipse ROI lies in a plane: drag a box in a slice pane.');
        if (this.tool !== 'length' && this.tool !== 'angle') return false;
        if (!this.pending3d || this.pending3d.type !== this.tool) this.pending3d = { type: this.tool, points: [] };
        const q = this.pending3d;
        q.points.push([...P]);
        const need = MEASURE_POINTS[q.type];
        if (q.points.length >= need) {
            this.pending3d = null;
            this.add({ type: q.type, pane: '3d', points: q.points });
        } else {
            this.cb.toast(`${q.type === 'length' ? 'Length' : 'Angle'}: point ${q.points.length} of ${need} picked; click the next one on the 3-D view.`);
            this.sync();
            this.cb.changed(false);
        }
        return true;
    }

    // Within half a slice step of each other along the normal, and parallel.
    samePlane(a, b) {
        const info = this.cb.info();
        const half = sliceStep(info, b.towardsViewer) / 2;
        return Math.abs(dot(a.towardsViewer, b.towardsViewer)) > 0.9999 &&
            Math.abs(dot(sub(a.centre, b.centre), b.towardsViewer)) <= half;
    }

    finishIfDone() {
        const p = this.pending;
        const need = p.type === 'angle' ? 3 : 2;
        if (p.points.length < need) return;
        this.pending = null;
        if (p.type !== 'ellipse') {
            this.add({ type: p.type, pane: p.pane, points: p.points.slice(0, need) });
            return;
        }
        // The box's corners: the ellipse fills it, its axes along the pane's right and up.
        const [c0, c1] = p.points;
        const d = sub(c1, c0);
        const a = Math.abs(dot(d, p.plane.right)) / 2;
        const b = Math.abs(dot(d, p.plane.up)) / 2;
        if (!(a > 0.05 && b > 0.05)) {
            this.cb.toast('Drag a box to draw an ellipse (it was too thin).');
            return;
        }
        const centre = add(c0, scale(d, 0.5));
        this.add({ type: 'ellipse', pane: p.pane,
            points: [centre, add(centre, scale(p.plane.right, a)), add(centre, scale(p.plane.up, b))] });
    }

    add(m) {
        if (this.list.length >= MAX_MEASUREMENTS) {
            this.cb.toast(`At most ${MAX_MEASUREMENTS} measurements per volume: delete some first.`);
            return;
        }
        const record = { type: m.type, pane: m.pane, points: m.points.map((q) => [...q]) };
        this.list.push(record);
        if (record.type === 'ellipse') this.requestStats(record);
        this.sync();
        this.cb.changed(true);
    }

    remove(record) {
        const i = this.list.indexOf(record);
        if (i < 0) return;
        this.list.splice(i, 1);
        this.sync();
        this.cb.changed(true);
    }

    clear() {
        if (!this.list.length && !this.pending && !this.pending3d) return;
        this.list.splice(0, this.list.length);
        this.pending = null;
        this.pending3d = null;
        this.sync();
        this.cb.changed(true);
    }

    // ---- the daemon's ROI statistics ----------------------------------------------------------

    // Ellipses are measured in turn, at most STATS_AT_ONCE at a time.
    requestStats(m, tries = 0) {
        if (this.queue.some((q) => q.m === m) || [...this.inFlight.values()].some((f) => f.m === m)) return;
        delete m.statsError;
        this.queue.push({ m, tries });
        this.pump();
    }

    pump() {
        while (this.inFlight.size < STATS_AT_ONCE && this.queue.length) {
            const { m, tries } = this.queue.shift();
            if (this.list.includes(m)) this.send(m, tries);
        }
    }

    send(m, tries) {
        const info = this.cb.info();
        const conn = this.cb.conn;
        if (!info || !conn.connected) return;
        const e = ellipseAxes(m.points);
        const id = conn.nextRequestId();
        const msg = {
            volumeId: info.id, centre: toVec3(e.centre), right: toVec3(e.right), up: toVec3(e.up),
            radiusRightMm: e.a, radiusUpMm: e.b, requestId: id,
        };
        if (!conn.send({ roiStats: msg })) return;
        const timer = setTimeout(() => {
            if (!this.inFlight.has(id)) return;
            this.inFlight.delete(id);
            m.statsError = 'no answer from the daemon';
            this.sync();
            this.cb.changed(false);
            this.pump();
        }, STATS_WAIT_MS);
        this.inFlight.set(id, { m, volumeId: info.id, timer, tries });
        this.lastRequest = msg;
    }

    statsArrived(r) {
        const f = this.inFlight.get(String(r.requestId ?? ''));
        if (!f) return;
        this.inFlight.delete(String(r.requestId));
        clearTimeout(f.timer);
        if (String(r.volumeId ?? '') === f.volumeId && f.volumeId === this.cb.info()?.id) {
            f.m.stats = statsOf(r);
            delete f.m.statsError;
            this.lastAnswer = r;
            this.sync();
            this.cb.changed(false);
        } else if (this.list.includes(f.m) && !f.m.stats) {
            // Measured on a frame no longer shown (a 4-D volume): again, on the frame shown now.
            this.requestStats(f.m, f.tries);
        }
        this.pump();
    }

    // An error echoing one of our request ids: the ellipse says why it has no statistics.
    errorArrived(e) {
        const id = String(e.updateId ?? '');
        const f = this.inFlight.get(id);
        if (!f) return false;
        this.inFlight.delete(id);
        clearTimeout(f.timer);
        if (e.code === 'RESOURCE_EXHAUSTED' && f.tries < 5) {
            // Busy (another page of this session measuring too): ask again shortly.
            setTimeout(() => this.requestStats(f.m, f.tries + 1), 300 * (f.tries + 1));
        } else {
            f.m.statsError = e.message || e.code || 'refused';
            this.sync();
            this.cb.changed(false);
        }
        this.pump();
        return true;
    }

    // The shown volume's details arrived (a new volume, a reconnect): ellipses without
    // statistics ask for them.
    volumeReady() {
        for (const m of this.list) if (m.type === 'ellipse' && !m.stats) this.requestStats(m);
        this.pending = null;
        this.pending3d = null;
        this.sync();
    }

    // Another frame of the same 4-D study is shown: the points stay (the frames share their
    // patient space), the ellipses are measured again on the new frame's voxels.
    frameChanged() {
        for (const m of this.list) {
            if (m.type !== 'ellipse') continue;
            delete m.stats;
            delete m.statsError;
            this.requestStats(m);
        }
        this.sync();
        this.cb.changed(false);
    }

    // A new connection: answers to what was asked on the old one will not come.
    reset() {
        for (const f of this.inFlight.values()) clearTimeout(f.timer);
        this.inFlight.clear();
        this.queue = [];
    }

    // ---- what a measurement says --------------------------------------------------------------

    value(m) {
        if (m.type === 'length') return { value: lengthMm(m.points), unit: 'mm' };
        if (m.type === 'angle') return { value: angleDeg(m.points), unit: 'deg' };
        return { value: m.stats ? m.stats.mean : null, unit: this.cb.unit() };
    }

    // The label's lines: "23.4 mm", "90.0°", or the ellipse's "41.2 ± 3.1 HU", "min 30 · max 52",
    // "area 3.14 cm²".
    lines(m) {
        if (m.type === 'length') return [`${fixed1(lengthMm(m.points))} mm`];
        if (m.type === 'angle') return [`${fixed1(angleDeg(m.points))}°`];
        const e = ellipseAxes(m.points);
        const area = areaText(Math.PI * e.a * e.b);
        if (m.statsError) return [`no statistics: ${m.statsError}`, `area ${area}`];
        if (!m.stats) return ['measuring…', `area ${area}`];
        const s = m.stats;
        if (!s.samples) return ['outside the volume', `area ${area}`];
        const u = this.cb.unit() ? ` ${this.cb.unit()}` : '';
        const out = [`${fixed1(s.mean)} ± ${fixed1(s.sd)}${u}`, `min ${valueText(s.min)} · max ${valueText(s.max)}`, `area ${area}`];
        if (s.partial) out.push('partly outside the volume');
        return out;
    }

    where(m) {
        return m.pane === '3d' ? '3-D' : TITLES[m.pane] ?? m.pane;
    }

    // ---- drawing ------------------------------------------------------------------------------

    // Over a slice pane's frame: the measurements whose points lie within half a slice step of
    // the plane of the frame shown (and, for an ellipse, in a parallel plane), and the one being
    // made there.
    drawInSlice(pane, ctx, plane, dpr, font) {
        const info = this.cb.info();
        this.drawn[pane] = [];
        if (!info) return;
        const c = ctx.canvas;
        this.placed = [];
        const mm = plane.fov / c.height;
        const px = (P) => {
            const d = sub(P, plane.centre);
            return [c.width / 2 + dot(d, plane.right) / mm, c.height / 2 - dot(d, plane.up) / mm];
        };
        const half = sliceStep(info, plane.towardsViewer) / 2 + 1e-6;
        const inPlane = (P) => Math.abs(dot(sub(P, plane.centre), plane.towardsViewer)) <= half;
        this.list.forEach((m, i) => {
            if (!m.points.every(inPlane)) return;
            if (m.type === 'ellipse') {
                const e = ellipseAxes(m.points);
                if (Math.abs(dot(e.right, plane.towardsViewer)) > 1e-3 || Math.abs(dot(e.up, plane.towardsViewer)) > 1e-3) return;
            }
            const at = this.draw(ctx, m, px, COLOUR, dpr, font, i + 1);
            this.drawn[pane].push({ index: i + 1, px: at });
        });
        const p = this.pending;
        if (p && p.pane === pane) {
            const pts = [...p.points];
            if (p.cursor && Math.hypot(...sub(p.cursor, pts[pts.length - 1])) > 1e-9) pts.push(p.cursor);
            this.drawPending(ctx, p.type, pts, px, p.plane, dpr);
        }
    }

    // Over the 3-D frame (with the camera it was rendered with): the measurements made from picks.
    drawIn3d(ctx, camera, dpr, font) {
        const c = ctx.canvas;
        this.drawn['3d'] = [];
        this.placed = [];
        const project = (P) => {
            const q = projectPoint(camera, P, c.width, c.height);
            return q ? [q.x, q.y] : null;
        };
        this.list.forEach((m, i) => {
            if (m.pane !== '3d' || !m.points.every((P) => project(P))) return;
            const at = this.draw(ctx, m, project, COLOUR, dpr, font, i + 1);
            this.drawn['3d'].push({ index: i + 1, px: at });
        });
        const q = this.pending3d;
        if (q?.points.length && q.points.every((P) => project(P))) this.drawPending(ctx, q.type, q.points, project, null, dpr);
    }

    // Lines with a dark edge, so they read over bright and dark tissue alike.
    stroke(ctx, path, colour, dpr) {
        ctx.save();
        ctx.lineJoin = 'round';
        ctx.lineCap = 'round';
        ctx.strokeStyle = 'rgba(0, 0, 0, 0.7)';
        ctx.lineWidth = 3.5 * dpr;
        ctx.stroke(path);
        ctx.strokeStyle = colour;
        ctx.lineWidth = 1.5 * dpr;
        ctx.stroke(path);
        ctx.restore();
    }

    // The ellipse's outline in pixels: parametric, so a rotated ellipse (an oblique pane) is right.
    ellipsePath(points, px) {
        const e = ellipseAxes(points);
        const c0 = px(e.centre);
        const ra = px(add(e.centre, scale(e.right, e.a)));
        const ub = px(add(e.centre, scale(e.up, e.b)));
        const ax = [ra[0] - c0[0], ra[1] - c0[1]];
        const bx = [ub[0] - c0[0], ub[1] - c0[1]];
        const path = new Path2D();
        const out = [];
        for (let k = 0; k <= 96; ++k) {
            const t = (k / 96) * 2 * Math.PI;
            const x = c0[0] + Math.cos(t) * ax[0] + Math.sin(t) * bx[0];
            const y = c0[1] + Math.cos(t) * ax[1] + Math.sin(t) * bx[1];
            if (k) path.lineTo(x, y);
            else path.moveTo(x, y);
            out.push([x, y]);
        }
        return { path, outline: out, centre: c0 };
    }

    draw(ctx, m, px, colour, dpr, font, number) {
        const at = m.points.map(px);
        const lines = this.lines(m);
        let anchor;
        if (m.type === 'ellipse') {
            const { path, outline, centre } = this.ellipsePath(m.points, px);
            this.stroke(ctx, path, colour, dpr);
            const right = Math.max(...outline.map((q) => q[0]));
            anchor = { x: right + 6 * dpr, y: centre[1], ax: 0, ay: 0.5 };
        } else {
            const path = new Path2D();
            at.forEach(([x, y], i) => (i ? path.lineTo(x, y) : path.moveTo(x, y)));
            if (m.type === 'angle') {
                // A small arc at the vertex between the arms.
                const [a, v, b] = at;
                const r = 14 * dpr;
                const t0 = Math.atan2(a[1] - v[1], a[0] - v[0]);
                const t1 = Math.atan2(b[1] - v[1], b[0] - v[0]);
                let d = t1 - t0;
                while (d > Math.PI) d -= 2 * Math.PI;
                while (d < -Math.PI) d += 2 * Math.PI;
                path.moveTo(v[0] + r * Math.cos(t0), v[1] + r * Math.sin(t0));
                path.arc(v[0], v[1], r, t0, t0 + d, d < 0);
            }
            this.stroke(ctx, path, colour, dpr);
            this.ends(ctx, m.type === 'angle' ? [at[0], at[2]] : at, colour, dpr);
            const v = m.type === 'angle' ? at[1] : at[0][0] >= at[1][0] ? at[0] : at[1];
            anchor = { x: v[0] + 8 * dpr, y: v[1] - 8 * dpr, ax: 0, ay: 1 };
        }
        // The label: a number, then the value (as in the list), on a dark backing inside the pane,
        // moved down past the labels already drawn in this pane rather than over them.
        const text = [`${number}  ${lines[0]}`, ...lines.slice(1)];
        const boxes = text.map((t) => measureLabel(ctx, t, 0, 0, { font, dpr }));
        const h = boxes.reduce((s, b) => s + b.h, 0);
        const w = Math.max(...boxes.map((b) => b.w));
        const c = ctx.canvas;
        const x = Math.min(Math.max(0, Math.round(anchor.x)), Math.max(0, c.width - w));
        const fits = (y0) => Math.min(Math.max(0, y0), Math.max(0, c.height - h));
        let y = fits(anchor.y - anchor.ay * h);
        for (let tries = 0; tries < 16; ++tries) {
            const hit = this.placed.find((r) => x < r.x + r.w && r.x < x + w && y < r.y + r.h && r.y < y + h);
            if (!hit) break;
            y = hit.y + hit.h + 1;
            if (y + h > c.height) {
                y = fits(y);   // no room below: over the others, inside the pane
                break;
            }
        }
        this.placed.push({ x, y, w, h });
        for (const b of boxes) {
            b.x = x;
            b.y = Math.round(y);
            drawBox(ctx, b, colour);
            y += b.h;
        }
        return at;
    }

    ends(ctx, pts, colour, dpr) {
        ctx.save();
        for (const [x, y] of pts) {
            ctx.beginPath();
            ctx.arc(x, y, 2.5 * dpr, 0, 2 * Math.PI);
            ctx.fillStyle = 'rgba(0, 0, 0, 0.7)';
            ctx.fill();
            ctx.beginPath();
            ctx.arc(x, y, 1.8 * dpr, 0, 2 * Math.PI);
            ctx.fillStyle = colour;
            ctx.fill();
        }
        ctx.restore();
    }

    // The measurement being made: its points so far and the cursor (an ellipse: the box's
    // ellipse from the first corner to the cursor).
    drawPending(ctx, type, pts, px, plane, dpr) {
        if (type === 'ellipse' && plane && pts.length >= 2) {
            const d = sub(pts[pts.length - 1], pts[0]);
            const a = Math.abs(dot(d, plane.right)) / 2;
            const b = Math.abs(dot(d, plane.up)) / 2;
            if (a > 0 && b > 0) {
                const centre = add(pts[0], scale(d, 0.5));
                const e = [centre, add(centre, scale(plane.right, a)), add(centre, scale(plane.up, b))];
                this.stroke(ctx, this.ellipsePath(e, px).path, PENDING, dpr);
            }
            return;
        }
        const at = pts.map(px);
        const path = new Path2D();
        at.forEach(([x, y], i) => (i ? path.lineTo(x, y) : path.moveTo(x, y)));
        this.stroke(ctx, path, PENDING, dpr);
        this.ends(ctx, at, PENDING, dpr);
    }

    // ---- the list -----------------------------------------------------------------------------

    sync() {
        const { tools, hint, list, clear, exportButton } = this.els;
        for (const t of TOOLS) tools[t.name].setAttribute('aria-pressed', String(this.tool === t.name));
        const tool = TOOLS.find((t) => t.name === this.tool);
        let text = tool ? tool.hint : NO_TOOL_HINT;
        const made = this.pending ?? this.pending3d;
        if (made) {
            const need = made.type === 'angle' ? 3 : 2;
            text = `${tool?.label ?? ''}: ${made.points.length} of ${need} ${made.type === 'ellipse' ? 'corners' : 'points'} set. Esc cancels.`;
        }
        hint.textContent = text;
        clear.disabled = this.list.length === 0;
        exportButton.disabled = this.list.length === 0;
        list.replaceChildren(...(this.list.length ? this.list.map((m, i) => this.item(m, i + 1)) : [this.empty()]));
    }

    empty() {
        const li = document.createElement('li');
        li.className = 'empty';
        li.textContent = 'No measurements yet.';
        return li;
    }

    item(m, n) {
        const li = document.createElement('li');
        li.dataset.type = m.type;
        const go = document.createElement('button');
        go.type = 'button';
        go.className = 'measure-go';
        const kind = { length: 'Length', angle: 'Angle', ellipse: 'Ellipse' }[m.type];
        const head = document.createElement('span');
        head.className = 'measure-kind';
        head.textContent = `${n} ${kind} · ${this.where(m)}`;
        const val = document.createElement('span');
        val.className = 'measure-value';
        val.textContent = this.lines(m).join(', ');
        go.append(head, val);
        go.title = m.pane === '3d' ? 'Move the crosshair to its first point' : 'Move the crosshair to it (its pane then shows it)';
        go.addEventListener('click', () => {
            const c = m.type === 'ellipse' ? m.points[0]
                : scale(m.points.reduce((s, q) => add(s, q), [0, 0, 0]), 1 / m.points.length);
            this.cb.goTo(m.pane === '3d' ? m.points[0] : c);
        });
        const del = document.createElement('button');
        del.type = 'button';
        del.className = 'measure-delete';
        del.textContent = '×';
        del.setAttribute('aria-label', `Delete measurement ${n} (${kind})`);
        del.title = 'Delete';
        del.addEventListener('click', () => this.remove(m));
        li.append(go, del);
        return li;
    }

    // ---- export and the test hook -------------------------------------------------------------

    // Everything a report needs: the volume, then each measurement's points (LPS mm) and value.
    report() {
        const info = this.cb.info();
        return {
            volume: { id: info?.id ?? this.cb.state.volumeId, name: info?.name ?? '' },
            exported: new Date().toISOString(),
            coordinates: 'LPS mm (patient: +x left, +y posterior, +z superior)',
            measurements: this.list.map((m) => {
                const { value, unit: u } = this.value(m);
                const out = { type: m.type, pane: m.pane, points: m.points.map((q) => toVec3(q)), value, unit: u };
                if (m.type === 'ellipse') {
                    const e = ellipseAxes(m.points);
                    out.radiiMm = [e.a, e.b];
                    out.areaMm2 = Math.PI * e.a * e.b;
                    if (m.stats) out.stats = { ...m.stats, unit: u };
                    if (m.statsError) out.statsError = m.statsError;
                }
                return out;
            }),
        };
    }

    exportJson() {
        if (!this.list.length) return;
        const text = JSON.stringify(this.report(), null, 2);
        this.cb.download(new Blob([text], { type: 'application/json' }), `${this.cb.fileStem()}-measurements.json`);
    }

    hook() {
        return this.list.map((m, i) => {
            const drawnIn = {};
            for (const [pane, list] of Object.entries(this.drawn)) {
                const d = list.find((x) => x.index === i + 1);
                if (d) drawnIn[pane] = d.px;
            }
            return {
                index: i + 1, type: m.type, pane: m.pane, points: m.points.map((q) => [...q]),
                ...this.value(m), lines: this.lines(m), stats: m.stats ?? null, statsError: m.statsError ?? null, drawnIn,
            };
        });
    }
}
