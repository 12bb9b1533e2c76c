// Slice panes (axial, coronal, sagittal, oblique), rendered by the daemon. The client knows each
// pane's plane (as renderer/slice.cpp defines it) so it can map clicks to patient space, draw the
// shared crosshair over the frame, and scroll one voxel spacing along the pane's normal. Each pane
// has its own zoom and pan (the request's field of view and centre), and shows, as a PACS viewer
// does, its image number ("image n / N") with a scroll bar, and a scale bar.

import { capture } from './pointer.js';
import {
    add, cross, dot, indexToLps, scale, sub, unit, viewBasis, volumeAxes, volumeBounds, volumeDims,
    volumeSpacing,
} from './camera.js';
import {
    BACKING, FAMILY, WEIGHT, drawBox, drawCornerLabels, drawLabel, drawNotice, labelFont, measureLabel,
} from './overlay.js';
import { SLAB_MODES, toVec3 } from './state.js';

const ENUM = {
    axial: 'SLICE_ORIENTATION_AXIAL',
    coronal: 'SLICE_ORIENTATION_CORONAL',
    sagittal: 'SLICE_ORIENTATION_SAGITTAL',
    oblique: 'SLICE_ORIENTATION_OBLIQUE',
};
export const TITLES = { axial: 'Axial', coronal: 'Coronal', sagittal: 'Sagittal', oblique: 'Oblique' };

// The letter of a patient direction (LPS: +x left, +y posterior, +z superior), as on a screen edge.
export function patientLetter(v) {
    const a = [Math.abs(v[0]), Math.abs(v[1]), Math.abs(v[2])];
    const i = a.indexOf(Math.max(...a));
    return [['R', 'L'], ['A', 'P'], ['I', 'S']][i][v[i] > 0 ? 1 : 0];
}

// The plane a pane shows. `P` is the shared crosshair point: the plane passes through it, while
// the pane's view stays centred on the volume (standard panes) or the camera's focal point
// (oblique), so clicking moves the crosshair rather than the image. `view` is the pane's zoom
// (1: the volume fits the pane; the field of view is the fitted one divided by it) and pan (the
// view centre moved by pan[0] mm along the pane's right and pan[1] mm along its up).
export function slicePlane(orientation, info, P, camera, widthPx, heightPx, view = null) {
    const b = volumeBounds(info);
    const ext = sub(b.hi, b.lo);
    const aspect = heightPx / Math.max(1, widthPx);
    let right, up, viewCentre, fov, normal = null, upHint = null;
    if (orientation === 'oblique' && camera) {
        // Seen as the 3-D camera sees it: normal towards the viewer (-forward), up = view-up.
        const basis = viewBasis(camera);
        normal = scale(basis.forward, -1);
        upHint = basis.up;
        right = unit(cross(upHint, normal));
        up = cross(normal, right);
        viewCentre = camera.focalPoint;
        fov = b.radius * 2 * Math.max(1, aspect);
    } else {
        let w, h;
        if (orientation === 'axial') {
            right = [1, 0, 0]; up = [0, -1, 0]; w = ext[0]; h = ext[1];
        } else if (orientation === 'coronal') {
            right = [1, 0, 0]; up = [0, 0, 1]; w = ext[0]; h = ext[2];
        } else {
            right = [0, 1, 0]; up = [0, 0, 1]; w = ext[1]; h = ext[2];
        }
        viewCentre = b.centre;
        fov = Math.max(h, w * aspect, 1) * 1.02;
    }
    const zoom = view?.zoom > 0 ? view.zoom : 1;
    const pan = view?.pan ?? [0, 0];
    viewCentre = add(viewCentre, add(scale(right, pan[0]), scale(up, pan[1])));
    const towardsViewer = cross(right, up);
    const centre = add(viewCentre, scale(towardsViewer, dot(sub(P, viewCentre), towardsViewer)));
    return {
        orientation, centre, right, up, towardsViewer, fov: fov / zoom, fitFov: fov, zoom, pan: [...pan],
        normal, upHint, bounds: b, box: footprintCorners(info),
    };
}

// The corners (LPS) of the volume's voxel footprint: half a voxel beyond the border centres, where
// the daemon stops sampling and paints black (renderer/slice.cpp RenderPlane).
function footprintCorners(info) {
    const [ni, nj, nk] = volumeDims(info);
    const out = [];
    for (let corner = 0; corner < 8; ++corner) {
        out.push(indexToLps(info, corner & 1 ? ni - 0.5 : -0.5, corner & 2 ? nj - 0.5 : -0.5,
            corner & 4 ? nk - 0.5 : -0.5));
    }
    return out;
}

// The polygon (canvas px of a width × height pane) where `plane` cuts the volume's footprint: the
// part of the frame that shows the volume; empty when the plane misses it.
export function footprintPolygon(plane, width, height) {
    if (!plane.box) return [];
    const n = plane.towardsViewer;
    const dist = plane.box.map((q) => dot(sub(q, plane.centre), n));
    const pts = [];
    for (let a = 0; a < 8; ++a) {
        for (const bit of [1, 2, 4]) {
            const b = a | bit;
            if (b === a) continue;
            const [da, db] = [dist[a], dist[b]];
            if ((da < 0 && db < 0) || (da > 0 && db > 0) || da === db) continue;
            const t = da / (da - db);
            pts.push(add(plane.box[a], scale(sub(plane.box[b], plane.box[a]), t)));
        }
    }
    if (pts.length < 3) return [];
    const mm = plane.fov / height;
    const xy = pts.map((q) => {
        const d = sub(q, plane.centre);
        return [width / 2 + dot(d, plane.right) / mm, height / 2 - dot(d, plane.up) / mm];
    });
    const cx = xy.reduce((s, q) => s + q[0], 0) / xy.length;
    const cy = xy.reduce((s, q) => s + q[1], 0) / xy.length;
    return xy.sort((p, q) => Math.atan2(p[1] - cy, p[0] - cx) - Math.atan2(q[1] - cy, q[0] - cx));
}

// Where a plane lies in the stack of images along its pane's scroll direction, in voxel steps
// (sliceStep): image n of N, n = 1 at the bottom of the stack (inferior for axial, posterior for
// coronal, the patient's right for sagittal, away from the viewer for oblique), so wheel-up adds
// one. N spans the volume's voxel centres along that direction: the volume's dimension along the
// pane's normal when an index axis lies along it.
export function slicePosition(info, plane) {
    const dir = scrollDirection(plane);
    const step = sliceStep(info, dir);
    const [ni, nj, nk] = volumeDims(info);
    let lo = Infinity;
    let hi = -Infinity;
    for (let corner = 0; corner < 8; ++corner) {
        const t = dot(indexToLps(info, corner & 1 ? ni - 1 : 0, corner & 2 ? nj - 1 : 0, corner & 4 ? nk - 1 : 0), dir);
        lo = Math.min(lo, t);
        hi = Math.max(hi, t);
    }
    const N = Math.max(1, Math.round((hi - lo) / step + 1e-6) + 1);
    const t = dot(plane.centre, dir);
    const n = Math.min(N, Math.max(1, Math.round((t - lo) / step) + 1));
    return { n, N, t, lo, hi, step, dir };
}

// The scale bar's length: the longest 1, 2 or 5 × 10^k mm that is at most `maxMm`.
export function niceLength(maxMm) {
    if (!(maxMm > 0) || !Number.isFinite(maxMm)) return 0;
    const p = 10 ** Math.floor(Math.log10(maxMm));
    for (const m of [5, 2, 1]) if (m * p <= maxMm * (1 + 1e-9)) return m * p;
    return p;
}

function mmText(mm) {
    return mm >= 1 ? `${Math.round(mm)} mm` : `${Number(mm.toPrecision(1))} mm`;
}

// One voxel step along the pane's normal: the spacing of the index axis most aligned with it.
export function sliceStep(info, n) {
    const axes = volumeAxes(info);
    const sp = volumeSpacing(info);
    let best = 0;
    let bestDot = -1;
    for (let a = 0; a < 3; ++a) {
        const d = Math.abs(dot(axes[a], n));
        if (d > bestDot + 1e-9) {
            best = a;
            bestDot = d;
        }
    }
    return bestDot > 0.99 ? sp[best] : Math.min(...sp);
}

// The patient direction that "up" (wheel away from the user, ↑, PageUp) moves a pane's plane in:
// superior for axial, anterior for coronal, left for sagittal, towards the viewer for oblique.
export function scrollDirection(plane) {
    if (plane.orientation === 'axial') return [0, 0, 1];
    if (plane.orientation === 'coronal') return [0, -1, 0];
    if (plane.orientation === 'sagittal') return [1, 0, 0];
    return plane.towardsViewer;
}

export function clampToBounds(p, b) {
    return p.map((x, a) => Math.min(b.hi[a], Math.max(b.lo[a], x)));
}

// "MIP slab 10 mm"
export function slabLabel(sl) {
    const name = SLAB_MODES.find((m) => m.value === sl.mode)?.label ?? 'Slab';
    return `${name} slab ${Number(sl.thickness.toFixed(1))} mm`;
}

// `slab`: {mode, thickness} of a thick slab ('' mode: a thin slice): each pixel then projects the
// samples along the pane's normal over ±thickness / 2 (docs/PROTOCOL.md).
export function sliceRequest(pane, plane, volumeId, windowLevel, widthPx, heightPx, slab = null) {
    const req = {
        volumeId,
        pane,
        orientation: ENUM[plane.orientation],
        centre: toVec3(plane.centre),
        fieldOfViewMm: plane.fov,
        width: widthPx,
        height: heightPx,
    };
    if (plane.normal) {
        req.normal = toVec3(plane.normal);
        req.up = toVec3(plane.upHint);
    }
    if (windowLevel) {
        req.window = windowLevel.window;
        req.level = windowLevel.level;
    }
    if (slab?.mode && slab.thickness > 0) {
        req.slabThicknessMm = slab.thickness;
        req.slabMode = slab.mode;
    }
    return req;
}

export class SlicePane {
    // callbacks: setCentre(P, dragging), windowLevel(delta {dx, dy} | null when released, start),
    //            scroll(pane, steps), hover(pane, P | null), activate(pane) (pointer or focus on it),
    //            pan(pane, [right, up] mm from the drag's start | null when released, start),
    //            zoom(pane, factor, about: {x, y} CSS px | null for the centre), fit(pane),
    //            key(pane, key) for the digit keys (window presets),
    //            measure(pane, phase 'down' | 'move' | 'up', P, {x, y} CSS px) -> true when a
    //            measuring tool takes the left button (then it sets no crosshair),
    //            overlay(pane, ctx, plane, dpr, font): draws over the frame (the measurements)
    constructor(root, name, callbacks) {
        this.root = root;
        this.name = name;
        this.cb = callbacks;
        this.canvas = root.querySelector('canvas');
        this.plane = null;
        this.crosshair = null;
        this.bitmap = null;
        this.shown = null;      // the request the shown frame answers: {plane, left, right, ...}
        this.loading = '';      // a notice while no frame matches the labels
        this.stale = false;     // an answer is overdue
        this.boxes = [];        // overlay boxes drawn last (canvas px), for the tests
        this.drag = null;
        this.hoverAt = null;    // CSS px of the cursor over the pane (no button held), or null
        this.invert = false;    // the frame drawn inverted (a display setting: no new request)
        this.scrollbar = null;  // the scroll bar drawn last (canvas px): {x, y, w, h, thumbY, thumbH}
        this.scale = null;      // the scale bar drawn last: {mm, px, mmPerPixel} (canvas px)
        this.cine = false;      // cine runs in this pane (drawn as a mark in its corner)
        this.listen();
    }

    cssSize() {
        const r = this.canvas.getBoundingClientRect();
        return { w: Math.max(1, r.width), h: Math.max(1, r.height) };
    }

    // Patient position under CSS pixel (x, y) of the pane.
    toPatient(x, y) {
        const p = this.plane;
        const { w, h } = this.cssSize();
        const mm = p.fov / h;
        return add(add(p.centre, scale(p.right, (x - w / 2) * mm)), scale(p.up, (h / 2 - y) * mm));
    }

    pos(e) {
        const r = this.canvas.getBoundingClientRect();
        return { x: e.clientX - r.left, y: e.clientY - r.top };
    }

    listen() {
        const c = this.canvas;
        c.addEventListener('contextmenu', (e) => e.preventDefault());
        c.addEventListener('focus', () => this.cb.activate?.(this.name));
        c.addEventListener('pointerdown', (e) => {
            if (!this.plane) return;
            c.focus({ preventScroll: true });
            this.cb.activate?.(this.name);
            capture(c, e.pointerId);
            e.preventDefault();
            const p = this.pos(e);
            if (e.button === 1 || (e.button === 0 && e.shiftKey)) {
                // Pan: the image follows the pointer (the view centre moves the other way).
                const mm = this.plane.fov / this.cssSize().h;
                this.drag = { mode: 'pan', x: p.x, y: p.y, mm, id: e.pointerId };
                this.cb.pan?.(this.name, [0, 0], true);
            } else if (e.button === 2) {
                this.drag = { mode: 'wl', x: p.x, y: p.y, id: e.pointerId };
                this.cb.windowLevel(this.name, { dx: 0, dy: 0 }, true);
            } else if (e.button === 0 && this.cb.measure?.(this.name, 'down', this.toPatient(p.x, p.y), p)) {
                this.drag = { mode: 'measure', id: e.pointerId };
            } else if (e.button === 0) {
                this.drag = { mode: 'point', id: e.pointerId };
                this.cb.setCentre(this.toPatient(p.x, p.y), true);
            }
        });
        c.addEventListener('pointermove', (e) => {
            const d = this.drag;
            if (!d && this.plane && this.cb.hover) {
                this.hoverAt = this.pos(e);
                this.cb.hover(this.name, this.toPatient(this.hoverAt.x, this.hoverAt.y));
            }
            if (!d || d.id !== e.pointerId) return;
            const p = this.pos(e);
            if (d.mode === 'wl') this.cb.windowLevel(this.name, { dx: p.x - d.x, dy: p.y - d.y }, false);
            else if (d.mode === 'pan') this.cb.pan?.(this.name, [-(p.x - d.x) * d.mm, (p.y - d.y) * d.mm], false);
            else if (d.mode === 'measure') this.cb.measure?.(this.name, 'move', this.toPatient(p.x, p.y), p);
            else this.cb.setCentre(this.toPatient(p.x, p.y), true);
        });
        const end = (e) => {
            if (!this.drag || this.drag.id !== e.pointerId) return;
            const mode = this.drag.mode;
            this.drag = null;
            if (mode === 'wl') this.cb.windowLevel(this.name, null, false);
            else if (mode === 'pan') this.cb.pan?.(this.name, null, false);
            else if (mode === 'measure') {
                const p = this.pos(e);
                if (this.plane) this.cb.measure?.(this.name, 'up', this.toPatient(p.x, p.y), p);
            }
            else this.cb.setCentre(null, false);
        };
        c.addEventListener('pointerup', end);
        c.addEventListener('pointerleave', () => {
            this.hoverAt = null;
            this.cb.hover?.(this.name, null);
        });
        c.addEventListener('pointercancel', end);
        c.addEventListener('wheel', (e) => {
            e.preventDefault();
            if (e.deltaY === 0) return;
            if (e.ctrlKey || e.metaKey) {
                // Ctrl+wheel (and a touchpad's pinch) zooms about the cursor: a notch is 2^¼.
                const lines = e.deltaMode === 1 ? 33 : e.deltaMode === 2 ? 400 : 1;
                const factor = 2 ** Math.max(-1, Math.min(1, (-e.deltaY * lines) / 400));
                this.cb.zoom?.(this.name, factor, this.pos(e));
                return;
            }
            // Wheel up (away from the user) goes up through the stack: superior, anterior, left.
            this.cb.scroll(this.name, e.deltaY < 0 ? 1 : -1);
        }, { passive: false });
        c.addEventListener('keydown', (e) => {
            if (e.ctrlKey || e.metaKey || e.altKey) return;
            const steps = { ArrowUp: 1, ArrowDown: -1, PageUp: 10, PageDown: -10 }[e.key];
            const zoom = { '+': Math.SQRT2, '=': Math.SQRT2, '-': Math.SQRT1_2 }[e.key];
            if (steps !== undefined) this.cb.scroll(this.name, steps);
            else if (zoom !== undefined) this.cb.zoom?.(this.name, zoom, null);
            else if (e.key === '0') this.cb.fit?.(this.name);
            else if (/^[1-8]$/.test(e.key)) this.cb.key?.(this.name, e.key);
            else return;
            e.preventDefault();
            e.stopPropagation();
        });
    }

    // A decoded frame and the request it answers (what it shows: plane, position, window/level).
    show(bitmap, shown) {
        this.bitmap = bitmap;
        this.shown = shown;
        this.loading = '';
        this.paint();
    }

    // No frame of what the labels describe yet: a blank pane saying so.
    clear(loading) {
        this.bitmap = null;
        this.shown = null;
        this.loading = loading;
        this.paint();
    }

    // Frame, then the crosshair, the scroll bar, the orientation letters and the labels of the
    // frame on top; then, where they fit, the image number and the scale bar. The position,
    // window/level, image number and scale are those of the request the frame answers, never
    // newer ones.
    paint() {
        const c = this.canvas;
        const ctx = c.getContext('2d');
        ctx.fillStyle = '#000';
        ctx.fillRect(0, 0, c.width, c.height);
        this.boxes = [];
        this.scrollbar = null;
        this.scale = null;
        const shown = this.bitmap ? this.shown : null;
        if (shown) this.drawFrame(ctx, c.width, c.height);
        const p = shown?.plane ?? this.plane;
        const cssH = Math.max(1, c.getBoundingClientRect().height);
        const dpr = c.height / cssH;
        const font = labelFont(cssH, dpr);
        if (p && shown && this.crosshair) {
            const mm = p.fov / c.height;
            const d = sub(this.crosshair, p.centre);
            const x = c.width / 2 + dot(d, p.right) / mm;
            const y = c.height / 2 - dot(d, p.up) / mm;
            const gap = 8 * dpr;
            ctx.strokeStyle = 'rgba(255, 210, 60, 0.75)';
            ctx.lineWidth = dpr;
            ctx.beginPath();
            ctx.moveTo(0, y); ctx.lineTo(x - gap, y);
            ctx.moveTo(x + gap, y); ctx.lineTo(c.width, y);
            ctx.moveTo(x, 0); ctx.lineTo(x, y - gap);
            ctx.moveTo(x, y + gap); ctx.lineTo(x, c.height);
            ctx.stroke();
        }
        // The measurements that lie in the plane of the frame shown, under the pane's labels.
        if (p && shown) this.cb.overlay?.(this.name, ctx, p, dpr, font);
        if (shown?.index) this.drawScrollbar(ctx, shown.index, dpr);
        if (p) {
            const m = Math.round(4 * dpr);
            const blue = 'rgb(140, 210, 255)';
            const opts = (ax, ay) => ({ ax, ay, font, dpr });
            const top = drawLabel(ctx, patientLetter(p.up), c.width / 2, m, opts(0.5, 0), blue);
            const bottom = drawLabel(ctx, patientLetter(scale(p.up, -1)), c.width / 2, c.height - m, opts(0.5, 1), blue);
            this.boxes.push(top, bottom);
            let low = c.height;
            if (shown) {
                const corner = drawCornerLabels(ctx, shown.left ?? [], shown.right ?? [],
                    { font, dpr, avoid: bottom, colour: 'rgb(238, 238, 238)' });
                this.boxes.push(...corner);
                low = Math.min(low, ...corner.map((b) => b.y));
            }
            // The side letters sit at mid-height, or higher in a short pane: above the corner
            // labels and below the top letter, never on them; in a pane too short for three rows
            // they go to the top row's corners.
            const side = (text, x, ax) => {
                const b = measureLabel(ctx, text, x, c.height / 2, opts(ax, 0.5));
                const lo = top.y + top.h + 1;
                const hi = low - m - b.h;
                b.y = hi >= lo ? Math.max(lo, Math.min(b.y, hi)) : top.y;
                return drawBox(ctx, b, blue);
            };
            this.boxes.push(side(patientLetter(scale(p.right, -1)), m, 0), side(patientLetter(p.right), c.width - m, 1));
            if (shown) {
                // The top corners, where they are free (a tiny pane keeps its letters instead).
                const white = 'rgb(238, 238, 238)';
                if (shown.index) {
                    const text = `image ${shown.index.n} / ${shown.index.N}${this.cine ? '  ▶ cine' : ''}`;
                    const b = measureLabel(ctx, text, m, m, { ...opts(0, 0), maxW: c.width / 2 - top.w / 2 - 2 * m });
                    if (this.free(b)) this.boxes.push(drawBox(ctx, b, white));
                }
                this.drawScaleBar(ctx, shown.plane ?? p, font, dpr, m, top);
            }
        }
        if (this.loading) this.boxes.push(drawNotice(ctx, this.loading, font, dpr));
        else if (this.stale && shown) this.boxes.push(drawNotice(ctx, 'Waiting for the server…', font, dpr));
    }

    // The frame at width × height: inverted, when the pane is, where it shows the volume (each 8-bit
    // grey v drawn as 255 - v: exact for a windowed slice), while the black around the volume stays
    // black, as a PACS viewer inverts the image and not the viewport around it.
    drawFrame(ctx, width, height) {
        ctx.drawImage(this.bitmap, 0, 0, width, height);
        const plane = this.shown?.plane;
        if (!this.invert || !plane) return;
        // The polygon in the pane's pixels, scaled to the size drawn at (a digest is square).
        const c = this.canvas;
        const poly = footprintPolygon(plane, c.width, c.height);
        if (poly.length < 3) return;
        const kx = width / c.width;
        const ky = height / c.height;
        ctx.save();
        ctx.beginPath();
        poly.forEach(([x, y], i) => (i ? ctx.lineTo(x * kx, y * ky) : ctx.moveTo(x * kx, y * ky)));
        ctx.closePath();
        ctx.clip();
        ctx.filter = 'invert(1)';
        ctx.drawImage(this.bitmap, 0, 0, width, height);
        ctx.restore();
    }

    // True when box b lies inside the canvas and clear of every box drawn so far.
    free(b) {
        const c = this.canvas;
        if (b.x < 0 || b.y < 0 || b.x + b.w > c.width || b.y + b.h > c.height) return false;
        return this.boxes.every((a) => b.x >= a.x + a.w || a.x >= b.x + b.w || b.y >= a.y + a.h || a.y >= b.y + b.h);
    }

    // A thin bar along the right edge: the whole stack, and the shown image's place in it (the
    // top of the bar is the top of the stack, where wheel-up goes).
    drawScrollbar(ctx, index, dpr) {
        const c = this.canvas;
        if (!(index.N > 1)) return;
        const w = Math.max(2, Math.round(3 * dpr));
        const h = c.height;
        const thumbH = Math.min(h, Math.max(Math.round(8 * dpr), h / index.N));
        const thumbY = Math.round(((index.N - index.n) / (index.N - 1)) * (h - thumbH));
        const x = c.width - w;
        ctx.fillStyle = 'rgba(70, 80, 92, 0.9)';
        ctx.fillRect(x, 0, w, h);
        ctx.fillStyle = 'rgba(140, 210, 255, 0.95)';
        ctx.fillRect(x, thumbY, w, thumbH);
        this.scrollbar = { x, y: 0, w, h, thumbY, thumbH };
    }

    // The scale bar in the top-right corner: a round length (1, 2 or 5 × 10^k mm) at most a
    // quarter of the pane's width, from the frame's field of view (mm per pixel = fov / height).
    drawScaleBar(ctx, plane, font, dpr, m, top) {
        const c = this.canvas;
        const mmPerPixel = plane.fov / c.height;
        const right = c.width - m;
        const room = right - (top.x + top.w) - m;   // beside the top letter
        const text = measureLabel(ctx, '500 mm', 0, 0, { font, dpr });
        const gap = Math.round(6 * dpr);
        const maxPx = Math.min(c.width / 4, room - text.w - gap);
        const mm = niceLength(maxPx * mmPerPixel);
        if (!(mm > 0)) return;
        const px = mm / mmPerPixel;
        const label = measureLabel(ctx, mmText(mm), 0, 0, { font, dpr });
        const w = Math.ceil(label.w + gap + px + label.pad);
        const b = { x: Math.round(right - w), y: m, w, h: label.h, text: mmText(mm), size: label.size, pad: label.pad };
        if (!this.free(b)) return;
        ctx.fillStyle = BACKING;
        ctx.fillRect(b.x, b.y, b.w, b.h);
        ctx.font = `${WEIGHT} ${label.size}px ${FAMILY}`;
        ctx.fillStyle = 'rgb(238, 238, 238)';
        ctx.textAlign = 'left';
        ctx.textBaseline = 'middle';
        ctx.fillText(label.text, b.x + label.pad, b.y + b.h / 2 + 0.5);
        const x0 = b.x + label.w + gap;
        const y = b.y + Math.round(b.h / 2);
        const tick = Math.max(2, Math.round(b.h * 0.22));
        ctx.strokeStyle = 'rgb(238, 238, 238)';
        ctx.lineWidth = Math.max(1, Math.round(1.5 * dpr));
        ctx.beginPath();
        ctx.moveTo(x0, y); ctx.lineTo(x0 + px, y);
        ctx.moveTo(x0, y - tick); ctx.lineTo(x0, y + tick);
        ctx.moveTo(x0 + px, y - tick); ctx.lineTo(x0 + px, y + tick);
        ctx.stroke();
        this.boxes.push(b);
        this.scale = { mm, px, mmPerPixel, x: x0, y, box: b };
    }
}
