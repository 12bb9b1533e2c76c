// The 3-D pane: shows the daemon's frames and turns pointer, wheel and touch input into camera
// moves (left-drag rotate, right-drag or wheel zoom, middle- or shift-drag pan, double-click reset;
// one finger rotates, two fingers pinch-zoom and pan), and draws the orientation marker over them.

import { capture } from './pointer.js';
import { pan, projectPoint, trackball, zoom } from './camera.js';
import { drawOrientationMarker } from './orientation.js';
import { drawCornerLabels, drawNotice, labelFont } from './overlay.js';

export class View3D {
    // callbacks: getCamera() -> camera, setCamera(camera) (while dragging), reset(),
    //            interaction(active: bool), pick(x, y) (a click: canvas pixels), crosshair() ->
    //            the slice panes' crosshair (LPS mm) to mark, or null, overlay(ctx, camera, dpr,
    //            font): draws over the frame with the camera it was rendered with (measurements)
    constructor(canvas, callbacks) {
        this.canvas = canvas;
        this.cb = callbacks;
        this.pointers = new Map();   // pointerId -> {x, y}
        this.drag = null;            // {mode, x, y, camera, pinch?}
        this.bitmap = null;
        this.shown = null;      // the update the shown frame answers: {volumeId, left, right, camera}
        this.marker = null;     // the orientation marker drawn last: {cx, cy, r, axes}
        this.cross = null;      // the crosshair mark drawn last: {x, y} canvas pixels
        this.click = null;      // a press that may end as a click: {x, y, at}
        this.pickTimer = null;  // a click waits out a double-click (which resets instead)
        this.loading = '';
        this.stale = false;
        this.boxes = [];
        this.listen();
    }

    cssSize() {
        const r = this.canvas.getBoundingClientRect();
        return { w: Math.max(1, r.width), h: Math.max(1, r.height) };
    }

    listen() {
        const c = this.canvas;
        c.addEventListener('pointerdown', (e) => this.down(e));
        c.addEventListener('pointermove', (e) => this.move(e));
        c.addEventListener('pointerup', (e) => this.up(e));
        c.addEventListener('pointercancel', (e) => this.up(e));
        c.addEventListener('contextmenu', (e) => e.preventDefault());
        c.addEventListener('dblclick', (e) => {
            e.preventDefault();
            clearTimeout(this.pickTimer);
            this.pickTimer = null;
            this.cb.reset();
        });
        c.addEventListener('wheel', (e) => {
            e.preventDefault();
            const lines = e.deltaMode === 1 ? 40 : e.deltaMode === 2 ? 400 : 1;
            const factor = Math.exp((-e.deltaY * lines) / 500);
            this.cb.setCamera(zoom(this.cb.getCamera(), factor));
        }, { passive: false });
        c.addEventListener('keydown', (e) => this.key(e));
    }

    pos(e) {
        const r = this.canvas.getBoundingClientRect();
        return { x: e.clientX - r.left, y: e.clientY - r.top };
    }

    // Starts a gesture from the current pointers, so adding or lifting a finger never jumps.
    begin(mode) {
        const pts = [...this.pointers.values()];
        const cam = this.cb.getCamera();
        if (!cam) return;
        if (pts.length >= 2) {
            const [a, b] = pts;
            this.drag = {
                mode: 'pinch', camera: cam,
                dist: Math.hypot(a.x - b.x, a.y - b.y) || 1,
                cx: (a.x + b.x) / 2, cy: (a.y + b.y) / 2,
            };
        } else if (pts.length === 1) {
            this.drag = { mode, camera: cam, x: pts[0].x, y: pts[0].y };
        } else {
            this.drag = null;
        }
    }

    down(e) {
        if (e.pointerType === 'mouse' && this.pointers.size > 0) return;
        this.canvas.focus({ preventScroll: true });
        capture(this.canvas, e.pointerId);
        this.pointers.set(e.pointerId, this.pos(e));
        let mode = 'rotate';
        if (e.pointerType === 'mouse') {
            if (e.button === 1 || (e.button === 0 && e.shiftKey)) mode = 'pan';
            else if (e.button === 2) mode = 'zoom';
            else if (e.button !== 0) return;
        }
        e.preventDefault();
        const p = this.pos(e);
        this.click = this.pointers.size === 1 && mode === 'rotate' ? { ...p, at: performance.now() } : null;
        if (this.pointers.size === 1) this.cb.interaction(true);
        this.begin(mode);
    }

    move(e) {
        if (!this.pointers.has(e.pointerId) || !this.drag) return;
        this.pointers.set(e.pointerId, this.pos(e));
        const { w, h } = this.cssSize();
        const d = this.drag;
        let cam;
        if (d.mode === 'pinch') {
            const [a, b] = [...this.pointers.values()];
            const dist = Math.hypot(a.x - b.x, a.y - b.y) || 1;
            const cx = (a.x + b.x) / 2;
            const cy = (a.y + b.y) / 2;
            cam = pan(zoom(d.camera, dist / d.dist), cx - d.cx, cy - d.cy, h);
        } else {
            const p = this.pointers.values().next().value;
            const dx = p.x - d.x;
            const dy = p.y - d.y;
            if (d.mode === 'rotate') cam = trackball(d.camera, dx, dy, Math.min(w, h));
            else if (d.mode === 'pan') cam = pan(d.camera, dx, dy, h);
            else cam = zoom(d.camera, Math.exp(-dy / 200));
        }
        this.cb.setCamera(cam);
    }

    up(e) {
        if (!this.pointers.has(e.pointerId)) return;
        const at = this.pos(e);
        const click = this.click;
        this.click = null;
        // A press released where it began, soon: a click picks the point under it (after a
        // double-click's time, which resets the camera instead).
        if (click && e.type === 'pointerup' && Math.hypot(at.x - click.x, at.y - click.y) < 4 &&
            performance.now() - click.at < 500 && this.cb.pick) {
            const { w, h } = this.cssSize();
            const x = (at.x * this.canvas.width) / w;
            const y = (at.y * this.canvas.height) / h;
            clearTimeout(this.pickTimer);
            this.pickTimer = setTimeout(() => {
                this.pickTimer = null;
                this.cb.pick(x, y);
            }, 300);
        }
        this.pointers.delete(e.pointerId);
        if (this.pointers.size === 0) {
            this.drag = null;
            this.cb.interaction(false);
        } else {
            this.begin('rotate');
        }
    }

    // Arrow keys rotate by 5 degrees-ish steps, +/- zoom: the view works without a pointer.
    key(e) {
        const cam = this.cb.getCamera();
        if (!cam) return;
        const { w, h } = this.cssSize();
        const step = Math.min(w, h) / 36;
        const moves = {
            ArrowLeft: () => trackball(cam, -step, 0, Math.min(w, h)),
            ArrowRight: () => trackball(cam, step, 0, Math.min(w, h)),
            ArrowUp: () => trackball(cam, 0, -step, Math.min(w, h)),
            ArrowDown: () => trackball(cam, 0, step, Math.min(w, h)),
            '+': () => zoom(cam, 1.1),
            '=': () => zoom(cam, 1.1),
            '-': () => zoom(cam, 1 / 1.1),
        };
        const f = moves[e.key];
        if (!f) return;
        e.preventDefault();
        e.stopPropagation();
        this.cb.setCamera(f());
    }

    // Draws a decoded frame scaled to the canvas, with the labels of the update it answers.
    show(bitmap, shown) {
        this.bitmap = bitmap;
        this.shown = shown;
        this.loading = '';
        this.paint();
    }

    // A load's preview (LoadProgress.preview): a frame of the images received so far, labelled as
    // such in the corner; the real frames replace it.
    showPreview(bitmap, lines) {
        this.show(bitmap, { left: lines, right: [] });
    }

    // No frame of the shown volume yet: a blank pane saying so.
    clear(loading) {
        this.bitmap = null;
        this.shown = null;
        this.loading = loading;
        this.paint();
    }

    // The slice panes' crosshair where the 3-D frame shows it: a small ring with ticks.
    drawCross(ctx, p, dpr) {
        if (!p || !(p.x >= 0 && p.x <= this.canvas.width && p.y >= 0 && p.y <= this.canvas.height)) return;
        const r = 6 * dpr;
        ctx.save();
        ctx.strokeStyle = 'rgb(255, 214, 10)';
        ctx.lineWidth = 1.5 * dpr;
        ctx.beginPath();
        ctx.arc(p.x, p.y, r, 0, 2 * Math.PI);
        for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {
            ctx.moveTo(p.x + dx * r, p.y + dy * r);
            ctx.lineTo(p.x + dx * 2 * r, p.y + dy * 2 * r);
        }
        ctx.stroke();
        ctx.restore();
        this.cross = { x: p.x, y: p.y };
    }

    paint() {
        const c = this.canvas;
        const ctx = c.getContext('2d');
        ctx.fillStyle = '#000';
        ctx.fillRect(0, 0, c.width, c.height);
        this.boxes = [];
        this.marker = null;
        if (this.bitmap) ctx.drawImage(this.bitmap, 0, 0, c.width, c.height);
        const cssH = Math.max(1, c.getBoundingClientRect().height);
        const dpr = c.height / cssH;
        const font = labelFont(cssH, dpr);
        // The marker shows the camera of the frame on screen (a load's preview has none).
        if (this.bitmap && this.shown?.camera) this.marker = drawOrientationMarker(ctx, this.shown.camera, dpr);
        this.cross = null;
        const centre = this.bitmap && this.shown?.camera ? this.cb.crosshair?.() : null;
        if (centre) this.drawCross(ctx, projectPoint(this.shown.camera, centre, c.width, c.height), dpr);
        if (this.bitmap && this.shown?.camera) this.cb.overlay?.(ctx, this.shown.camera, dpr, font);
        if (this.bitmap && this.shown) {
            this.boxes.push(...drawCornerLabels(ctx, this.shown.left ?? [], this.shown.right ?? [],
                { font, dpr, colour: 'rgb(238, 238, 238)' }));
        }
        if (this.loading) this.boxes.push(drawNotice(ctx, this.loading, font, dpr));
        else if (this.stale && this.bitmap) this.boxes.push(drawNotice(ctx, 'Waiting for the server…', font, dpr));
    }
}
