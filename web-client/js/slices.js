// Slice panes (axial, coronal, sagittal, oblique), rendered by the daemon. The client knows each
// pane's plane (as renderer/slice.cpp defines it) so it can map clicks to patient space, draw the
// shared crosshair over the frame, and scroll one voxel spacing along the pane's normal.

import { capture } from './pointer.js';
import {
    add, cross, dot, scale, sub, unit, viewBasis, volumeAxes, volumeBounds, volumeSpacing,
} from './camera.js';
import {
    drawBox, drawCornerLabels, drawLabel, drawNotice, labelFont, measureLabel,
} from './overlay.js';
import { toVec3 } from './state.js';

const ENUM = {
    axial: 'SLICE_ORIENTATION_AXIAL',
    coronal: 'SLICE_ORIENTATION_CORONAL',
    sagittal: 'SLICE_ORIENTATION_SAGITTAL',
    oblique: 'SLICE_ORIENTATION_OBLIQUE',
};
export const TITLES = { axial: 'Axial', coronal: 'Coronal', sagittal: 'Sagittal', oblique: 'Oblique' };

// Screen-edge letters of a patient direction (LPS: +x left, +y posterior, +z superior).
function letter(v) {
    const a = [Math.abs(v[0]), Math.abs(v[1]), Math.abs(v[2])];
    const i = a.indexOf(Math.max(...a));
    return [['R', 'L'], ['A', 'P'], ['I', 'S']][i][v[i] > 0 ? 1 : 0];
}

// The plane a pane shows. `P` is the shared crosshair point: the plane passes through it, while
// the pane's view stays centred on the volume (standard panes) or the camera's focal point
// (oblique), so clicking moves the crosshair rather than the image.
export function slicePlane(orientation, info, P, camera, widthPx, heightPx) {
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
    const towardsViewer = cross(right, up);
    const centre = add(viewCentre, scale(towardsViewer, dot(sub(P, viewCentre), towardsViewer)));
    return { orientation, centre, right, up, towardsViewer, fov, normal, upHint, bounds: b };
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

export function sliceRequest(pane, plane, volumeId, windowLevel, widthPx, heightPx) {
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
    return req;
}

export class SlicePane {
    // callbacks: setCentre(P, dragging), windowLevel(delta {dx, dy} | null when released, start),
    //            scroll(pane, steps)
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
        c.addEventListener('pointerdown', (e) => {
            if (!this.plane) return;
            c.focus({ preventScroll: true });
            capture(c, e.pointerId);
            e.preventDefault();
            const p = this.pos(e);
            if (e.button === 2) {
                this.drag = { mode: 'wl', x: p.x, y: p.y, id: e.pointerId };
                this.cb.windowLevel(this.name, { dx: 0, dy: 0 }, true);
            } else if (e.button === 0) {
                this.drag = { mode: 'point', id: e.pointerId };
                this.cb.setCentre(this.toPatient(p.x, p.y), true);
            }
        });
        c.addEventListener('pointermove', (e) => {
            const d = this.drag;
            if (!d || d.id !== e.pointerId) return;
            const p = this.pos(e);
            if (d.mode === 'wl') this.cb.windowLevel(this.name, { dx: p.x - d.x, dy: p.y - d.y }, false);
            else this.cb.setCentre(this.toPatient(p.x, p.y), true);
        });
        const end = (e) => {
            if (!this.drag || this.drag.id !== e.pointerId) return;
            const mode = this.drag.mode;
            this.drag = null;
            if (mode === 'wl') this.cb.windowLevel(this.name, null, false);
            else this.cb.setCentre(null, false);
        };
        c.addEventListener('pointerup', end);
        c.addEventListener('pointercancel', end);
        c.addEventListener('wheel', (e) => {
            e.preventDefault();
            // Wheel up (away from the user) goes up through the stack: superior, anterior, left.
            if (e.deltaY !== 0) this.cb.scroll(this.name, e.deltaY < 0 ? 1 : -1);
        }, { passive: false });
        c.addEventListener('keydown', (e) => {
            const steps = { ArrowUp: 1, ArrowDown: -1, PageUp: 10, PageDown: -10 }[e.key];
            if (steps === undefined) return;
            e.preventDefault();
            e.stopPropagation();
            this.cb.scroll(this.name, steps);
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

    // Frame, then the crosshair, the orientation letters and the labels of the frame on top. The
    // position and window/level are those of the request the frame answers, never newer ones.
    paint() {
        const c = this.canvas;
        const ctx = c.getContext('2d');
        ctx.fillStyle = '#000';
        ctx.fillRect(0, 0, c.width, c.height);
        this.boxes = [];
        const shown = this.bitmap ? this.shown : null;
        if (shown) ctx.drawImage(this.bitmap, 0, 0, c.width, c.height);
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
        if (p) {
            const m = Math.round(4 * dpr);
            const blue = 'rgb(140, 210, 255)';
            const opts = (ax, ay) => ({ ax, ay, font, dpr });
            const top = drawLabel(ctx, letter(p.up), c.width / 2, m, opts(0.5, 0), blue);
            const bottom = drawLabel(ctx, letter(scale(p.up, -1)), c.width / 2, c.height - m, opts(0.5, 1), blue);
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
            this.boxes.push(side(letter(scale(p.right, -1)), m, 0), side(letter(p.right), c.width - m, 1));
        }
        if (this.loading) this.boxes.push(drawNotice(ctx, this.loading, font, dpr));
        else if (this.stale && shown) this.boxes.push(drawNotice(ctx, 'Waiting for the server…', font, dpr));
    }
}
