// Transfer-function editor: a canvas over the volume's histogram (log-scaled bars) with the opacity
// curve as draggable points, each carrying a colour. Click adds a point, drag moves it, double-click
// or right-click deletes it; arrow keys nudge the selected point, Delete removes it.

import { capture } from './pointer.js';
import { interp } from './presets.js';

const PAD = { l: 8, r: 8, t: 10, b: 28 };
const HANDLE = 7;  // CSS px radius

export class TfEditor {
    // callbacks: change(points, dragging) — points in displayed units (shift applied);
    //            select(point | null)
    constructor(canvas, callbacks) {
        this.canvas = canvas;
        this.cb = callbacks;
        this.hist = null;
        this.points = [];       // [{x, a, r, g, b}] sorted by x, displayed units
        this.selected = -1;
        this.drag = null;
        this.lo = 0;
        this.hi = 1;
        this.listen();
    }

    setHistogram(hist) {
        this.hist = hist;
        this.lo = Number(hist?.lo ?? 0);
        this.hi = Number(hist?.hi ?? 1);
        if (!(this.hi > this.lo)) this.hi = this.lo + 1;
        this.paint();
    }

    // Shows points (displayed units) without reporting a change.
    setPoints(points, keepSelection = false) {
        this.points = points.map((p) => ({ ...p }));
        if (!keepSelection || this.selected >= this.points.length) this.selected = -1;
        this.paint();
    }

    selectedPoint() {
        return this.selected >= 0 ? this.points[this.selected] : null;
    }

    setSelectedColour({ r, g, b }) {
        const p = this.selectedPoint();
        if (!p) return;
        Object.assign(p, { r, g, b });
        this.paint();
        this.cb.change(this.points, false);
    }

    // ---- geometry

    box() {
        const r = this.canvas.getBoundingClientRect();
        return { w: r.width, h: r.height, x0: PAD.l, x1: r.width - PAD.r, y0: PAD.t, y1: r.height - PAD.b };
    }

    toScreen(p) {
        const b = this.box();
        return {
            x: b.x0 + ((p.x - this.lo) / (this.hi - this.lo)) * (b.x1 - b.x0),
            y: b.y1 - p.a * (b.y1 - b.y0),
        };
    }

    fromScreen(x, y) {
        const b = this.box();
        const fx = Math.min(1, Math.max(0, (x - b.x0) / (b.x1 - b.x0)));
        const fa = Math.min(1, Math.max(0, (b.y1 - y) / (b.y1 - b.y0)));
        return { x: this.lo + fx * (this.hi - this.lo), a: fa };
    }

    hit(x, y) {
        let best = -1;
        let bestD = HANDLE + 4;
        this.points.forEach((p, i) => {
            const s = this.toScreen(p);
            const d = Math.hypot(s.x - x, s.y - y);
            if (d <= bestD) {
                best = i;
                bestD = d;
            }
        });
        return best;
    }

    // ---- input

    pos(e) {
        const r = this.canvas.getBoundingClientRect();
        return { x: e.clientX - r.left, y: e.clientY - r.top };
    }

    select(i) {
        this.selected = i;
        this.cb.select(this.selectedPoint());
        this.paint();
    }

    remove(i) {
        if (i < 0 || this.points.length <= 2) return;
        this.points.splice(i, 1);
        this.select(-1);
        this.cb.change(this.points, false);
    }

    // Moves point i to (x, a), kept between its neighbours so the list stays sorted.
    moveTo(i, x, a) {
        const p = this.points[i];
        const lo = i > 0 ? this.points[i - 1].x : -Infinity;
        const hi = i + 1 < this.points.length ? this.points[i + 1].x : Infinity;
        p.x = Math.min(hi, Math.max(lo, x));
        p.a = Math.min(1, Math.max(0, a));
    }

    listen() {
        const c = this.canvas;
        c.addEventListener('contextmenu', (e) => {
            e.preventDefault();
            const p = this.pos(e);
            this.remove(this.hit(p.x, p.y));
        });
        c.addEventListener('dblclick', (e) => {
            const p = this.pos(e);
            this.remove(this.hit(p.x, p.y));
        });
        c.addEventListener('pointerdown', (e) => {
            if (e.button !== 0 || !this.hist) return;
            c.focus({ preventScroll: true });
            const p = this.pos(e);
            let i = this.hit(p.x, p.y);
            if (i < 0) {
                // A new point on the click, coloured as the function is there.
                const v = this.fromScreen(p.x, p.y);
                const np = {
                    x: v.x, a: v.a,
                    r: interp(this.points, v.x, 'r'), g: interp(this.points, v.x, 'g'),
                    b: interp(this.points, v.x, 'b'),
                };
                i = this.points.findIndex((q) => q.x > v.x);
                if (i < 0) i = this.points.length;
                this.points.splice(i, 0, np);
                this.cb.change(this.points, true);
            }
            this.select(i);
            capture(c, e.pointerId);
            this.drag = { i, id: e.pointerId };
            e.preventDefault();
        });
        c.addEventListener('pointermove', (e) => {
            if (!this.drag || this.drag.id !== e.pointerId) {
                const p = this.pos(e);
                c.style.cursor = this.hit(p.x, p.y) >= 0 ? 'grab' : 'crosshair';
                return;
            }
            const p = this.pos(e);
            const v = this.fromScreen(p.x, p.y);
            this.moveTo(this.drag.i, v.x, v.a);
            this.paint();
            this.cb.select(this.selectedPoint());
            this.cb.change(this.points, true);
        });
        const end = (e) => {
            if (!this.drag || this.drag.id !== e.pointerId) return;
            this.drag = null;
            this.cb.change(this.points, false);
        };
        c.addEventListener('pointerup', end);
        c.addEventListener('pointercancel', end);
        c.addEventListener('keydown', (e) => {
            const i = this.selected;
            if (e.key === 'Tab' || !this.points.length) return;
            if (e.key === 'Delete' || e.key === 'Backspace') {
                this.remove(i);
            } else if (e.key === '[' || e.key === ']') {
                const n = this.points.length;
                this.select(i < 0 ? 0 : (i + (e.key === ']' ? 1 : n - 1)) % n);
            } else if (i >= 0 && e.key.startsWith('Arrow')) {
                const p = this.points[i];
                const dx = (this.hi - this.lo) / 100;
                const step = { ArrowLeft: [-dx, 0], ArrowRight: [dx, 0], ArrowUp: [0, 0.02], ArrowDown: [0, -0.02] }[e.key];
                this.moveTo(i, p.x + step[0], p.a + step[1]);
                this.paint();
                this.cb.select(p);
                this.cb.change(this.points, false);
            } else {
                return;
            }
            e.preventDefault();
            e.stopPropagation();
        });
    }

    // ---- drawing

    paint() {
        const c = this.canvas;
        const dpr = window.devicePixelRatio || 1;
        const r = c.getBoundingClientRect();
        const W = Math.max(1, Math.round(r.width * dpr));
        const H = Math.max(1, Math.round(r.height * dpr));
        if (c.width !== W || c.height !== H) {
            c.width = W;
            c.height = H;
        }
        const ctx = c.getContext('2d');
        ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
        const b = this.box();
        ctx.fillStyle = '#111418';
        ctx.fillRect(0, 0, b.w, b.h);
        // Histogram, log-scaled.
        const counts = (this.hist?.counts ?? []).map(Number);
        if (counts.length) {
            const top = Math.log1p(Math.max(...counts));
            const bw = (b.x1 - b.x0) / counts.length;
            ctx.fillStyle = '#3a4350';
            counts.forEach((n, i) => {
                const h = top > 0 ? (Math.log1p(n) / top) * (b.y1 - b.y0) : 0;
                ctx.fillRect(b.x0 + i * bw, b.y1 - h, Math.max(1, bw - 0.5), h);
            });
        }
        // Colour strip along the bottom, then the opacity curve filled with the colours.
        if (this.points.length) {
            const grad = ctx.createLinearGradient(b.x0, 0, b.x1, 0);
            for (const p of this.points) {
                const f = (p.x - this.lo) / (this.hi - this.lo);
                if (f >= 0 && f <= 1) grad.addColorStop(f, rgb(p));
            }
            ctx.fillStyle = grad;
            ctx.fillRect(b.x0, b.y1 + 3, b.x1 - b.x0, 8);
            ctx.beginPath();
            ctx.moveTo(b.x0, b.y1);
            const first = this.toScreen(this.points[0]);
            ctx.lineTo(b.x0, first.y);
            for (const p of this.points) {
                const s = this.toScreen(p);
                ctx.lineTo(s.x, s.y);
            }
            ctx.lineTo(b.x1, this.toScreen(this.points[this.points.length - 1]).y);
            ctx.lineTo(b.x1, b.y1);
            ctx.closePath();
            ctx.globalAlpha = 0.35;
            ctx.fill();
            ctx.globalAlpha = 1;
            ctx.strokeStyle = '#e8e8e8';
            ctx.lineWidth = 1.5;
            ctx.beginPath();
            this.points.forEach((p, i) => {
                const s = this.toScreen(p);
                if (i === 0) ctx.moveTo(s.x, s.y);
                else ctx.lineTo(s.x, s.y);
            });
            ctx.stroke();
            this.points.forEach((p, i) => {
                const s = this.toScreen(p);
                ctx.beginPath();
                ctx.arc(s.x, s.y, HANDLE, 0, 2 * Math.PI);
                ctx.fillStyle = rgb(p);
                ctx.fill();
                ctx.lineWidth = i === this.selected ? 3 : 1.5;
                ctx.strokeStyle = i === this.selected ? '#4fc3ff' : '#000';
                ctx.stroke();
            });
        } else if (this.hist) {
            ctx.fillStyle = '#9aa4b0';
            ctx.font = '13px system-ui, sans-serif';
            ctx.fillText('Click to edit the transfer function', b.x0 + 6, b.y0 + 16);
        }
        ctx.fillStyle = '#9aa4b0';
        ctx.font = '11px system-ui, sans-serif';
        ctx.textBaseline = 'bottom';
        ctx.textAlign = 'left';
        ctx.fillText(fmt(this.lo), b.x0, b.h - 1);
        ctx.textAlign = 'right';
        ctx.fillText(fmt(this.hi), b.x1, b.h - 1);
    }
}

function rgb(p) {
    const c = (v) => Math.round(Math.min(1, Math.max(0, v)) * 255);
    return `rgb(${c(p.r)}, ${c(p.g)}, ${c(p.b)})`;
}

export function fmt(x) {
    if (!Number.isFinite(x)) return '–';
    const a = Math.abs(x);
    return a >= 1000 ? x.toFixed(0) : a >= 10 ? x.toFixed(1) : x.toFixed(2);
}
