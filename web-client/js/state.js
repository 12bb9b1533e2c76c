// The view state (what the user sees and can restore), its URL-hash codec, its translation to the
// daemon's messages (proto3 JSON of Scene and SliceRequest), and the page's one store that holds
// it (ViewStore). One place maps state to proto.

import { add, scale, validCamera, viewBasis, volumeBounds } from './camera.js';
import { defaultGradientOpacity, presetLighting, presetShade } from './presets.js';

export const MODES = [
    { key: '1', value: 'BLEND_MODE_DVR', label: 'DVR' },
    { key: '2', value: 'BLEND_MODE_MIP', label: 'MIP' },
    { key: '3', value: 'BLEND_MODE_MINIP', label: 'MinIP' },
    { key: '4', value: 'BLEND_MODE_AVERAGE', label: 'Average' },
    { key: '5', value: 'BLEND_MODE_ISO', label: 'Isosurface' },
];
export const ORIENTATIONS = ['axial', 'coronal', 'sagittal', 'oblique'];
export const CLIP_AXES = ['view', 'x', 'y', 'z'];
export const ZOOM_RANGE = [0.25, 64];   // slice pane magnification, 1 = the volume fits the pane
// Thick-slab projections of the slice panes (SliceRequest.slabMode); '' is a thin slice.
export const SLAB_MODES = [
    { value: '', label: 'Off' },
    { value: 'BLEND_MODE_MIP', label: 'MIP' },
    { value: 'BLEND_MODE_MINIP', label: 'MinIP' },
    { value: 'BLEND_MODE_AVERAGE', label: 'Average' },
];
export const SLAB_MM = { min: 0.1, max: 300, start: 10 };   // the daemon caps slabs at 300 mm
// Measurements: their kinds, the points each has (LPS mm), and how many a view keeps.
export const MEASURE_POINTS = { length: 2, angle: 3, ellipse: 3 };
export const MAX_MEASUREMENTS = 200;
const MEASURE_CODE = { length: 'l', angle: 'a', ellipse: 'e' };
const MEASURE_PANES = [...ORIENTATIONS, '3d'];
const MAX_FRAME = 1 << 20;            // no file has more frames (the daemon loads 512 at once)

// A slice pane's zoom and pan ({zoom, pan: [mm along the pane's right, mm along its up]}).
export function sliceViewOf(s, orientation) {
    const v = s.sliceViews?.[orientation];
    return v ? { zoom: v.zoom, pan: [...v.pan] } : { zoom: 1, pan: [0, 0] };
}

function isFitted(v) {
    return !v || (v.zoom === 1 && v.pan[0] === 0 && v.pan[1] === 0);
}

// The still accuracies the viewer offers (PSNR dB against the converged reference; 0: the still
// level). The daemon picks the settings that meet one from its backend's calibration
// (docs/ACCURACY.md 5c) and says in the frame whether it could.
export const STILL_TARGETS = [0, 30, 35, 40, 45];

export function defaultState() {
    return {
        volumeId: '',
        camera: null,                 // {position, focalPoint, viewUp, viewAngleDeg, orthographic, parallelScale}
        mode: 'BLEND_MODE_DVR',
        iso: null,                    // real units; null: the median tissue value
        preset: '',                   // '' until the server's list arrives
        shift: 0,                     // real units added to every point
        shade: null,                  // null: the preset's choice
        gradientOpacity: false,
        points: null,                 // editor points [{x, a, r, g, b}] before shift; null: the preset
        highlight: { on: false, lo: 0, hi: 0, colour: '#ff3030' },
        crop: [0, 0, 0, 1, 1, 1],
        clip: { on: false, axis: 'view', offset: 0, flip: false },
        stereo: false,
        stillTarget: 0,               // PSNR dB the still must reach (targetError); 0: the still level
        layout: '2x2',
        maximized: '3d',              // the pane shown alone in the 1x1 layout
        panes: ['axial', 'coronal', 'sagittal'],
        centre: null,                 // shared crosshair point, LPS mm
        window: null,                 // slice window/level, real units; null: from the histogram
        level: null,
        invert: false,                // slice panes shown inverted (white air on CT)
        sliceViews: {},               // orientation -> {zoom, pan: [right, up] mm}; absent: fitted
        slab: { mode: '', thickness: SLAB_MM.start },   // slice panes' slab: '' thin, or a BlendMode
        // Length, angle and ellipse ROI of this volume: {type, pane (where made: an orientation
        // or '3d'), points: [[x, y, z] LPS mm]}; an ellipse is [centre, end of the semi-axis along
        // the pane's right, end of the one along its up].
        measurements: [],
        tfByFamily: {},               // the other mode family's {preset, points, shift, shade}
        frame: null,                  // a 4-D volume's shown frame (its index in the file); null: 3-D
    };
}

// ---- URL hash -------------------------------------------------------------------------------

const round = (x, d = 3) => Math.round(x * 10 ** d) / 10 ** d;
const roundVec = (v) => v.map((x) => round(x));

function b64urlEncode(text) {
    const bytes = new TextEncoder().encode(text);
    let bin = '';
    for (const b of bytes) bin += String.fromCharCode(b);
    return btoa(bin).replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
}

function b64urlDecode(text) {
    const b64 = text.replace(/-/g, '+').replace(/_/g, '/');
    const bin = atob(b64 + '='.repeat((4 - (b64.length % 4)) % 4));
    const bytes = Uint8Array.from(bin, (c) => c.charCodeAt(0));
    return new TextDecoder().decode(bytes);
}

export function encodeHash(s) {
    const compact = {
        v: s.volumeId,
        m: s.mode,
        p: s.preset,
        sh: round(s.shift),
        l: s.layout,
        mx: s.maximized,
        pn: s.panes,
    };
    if (s.camera) {
        compact.c = [roundVec(s.camera.position), roundVec(s.camera.focalPoint),
            roundVec(s.camera.viewUp), round(s.camera.viewAngleDeg), s.camera.orthographic ? 1 : 0,
            round(s.camera.parallelScale)];
    }
    if (s.iso !== null) compact.iso = round(s.iso);
    if (s.shade !== null) compact.sd = s.shade ? 1 : 0;
    if (s.gradientOpacity) compact.go = 1;
    if (s.points) compact.pts = s.points.map((q) => [round(q.x), round(q.a), round(q.r), round(q.g), round(q.b)]);
    if (s.highlight.on) compact.hl = [round(s.highlight.lo), round(s.highlight.hi), s.highlight.colour];
    if (s.crop.some((x, i) => x !== (i < 3 ? 0 : 1))) compact.cr = s.crop.map((x) => round(x, 4));
    if (s.clip.on) compact.cl = [s.clip.axis, round(s.clip.offset, 4), s.clip.flip ? 1 : 0];
    if (s.stereo) compact.st = 1;
    if (s.stillTarget) compact.tg = s.stillTarget;
    if (s.centre) compact.ce = roundVec(s.centre);
    if (s.window !== null) compact.wl = [round(s.window), round(s.level)];
    if (s.invert) compact.inv = 1;
    const zp = {};
    for (const [o, v] of Object.entries(s.sliceViews ?? {})) {
        if (ORIENTATIONS.includes(o) && !isFitted(v)) zp[o] = [round(v.zoom, 5), round(v.pan[0]), round(v.pan[1])];
    }
    if (Object.keys(zp).length) compact.zp = zp;
    if (s.slab?.mode) compact.sb = [s.slab.mode, round(s.slab.thickness)];
    if (Number.isInteger(s.frame) && s.frame >= 0) compact.fr = s.frame;
    if (s.measurements?.length) {
        // Four decimals (0.1 µm): an ellipse's axes stay along the voxel axes they were drawn on.
        compact.ms = s.measurements.slice(0, MAX_MEASUREMENTS).map((m) =>
            [MEASURE_CODE[m.type], m.pane, m.points.flatMap((q) => q.map((x) => round(x, 4)))]);
    }
    return 's=' + b64urlEncode(JSON.stringify(compact));
}

const isNum = (x) => typeof x === 'number' && Number.isFinite(x);
const isVec = (v) => Array.isArray(v) && v.length === 3 && v.every(isNum);
const clamp01 = (x) => Math.min(1, Math.max(0, x));

// Reads a hash written by encodeHash; anything missing or malformed keeps its default.
export function decodeHash(hash) {
    const s = defaultState();
    const found = /(?:^#?|&)s=([A-Za-z0-9_-]+)/.exec(hash || '');
    if (!found) return s;
    let c;
    try {
        c = JSON.parse(b64urlDecode(found[1]));
    } catch {
        return s;
    }
    if (typeof c !== 'object' || c === null) return s;
    if (typeof c.v === 'string') s.volumeId = c.v;
    if (MODES.some((x) => x.value === c.m)) s.mode = c.m;
    if (typeof c.p === 'string') s.preset = c.p;
    if (isNum(c.sh)) s.shift = c.sh;
    if (c.l === '1x1' || c.l === '2x2') s.layout = c.l;
    if (typeof c.mx === 'string') s.maximized = c.mx;
    if (Array.isArray(c.pn) && c.pn.length === 3 && c.pn.every((o) => ORIENTATIONS.includes(o)) &&
        new Set(c.pn).size === 3) {
        s.panes = c.pn;
    }
    if (Array.isArray(c.c) && c.c.length === 6 && isVec(c.c[0]) && isVec(c.c[1]) && isVec(c.c[2])) {
        const cam = {
            position: c.c[0], focalPoint: c.c[1], viewUp: c.c[2],
            viewAngleDeg: isNum(c.c[3]) ? c.c[3] : 30, orthographic: c.c[4] === 1,
            parallelScale: isNum(c.c[5]) ? c.c[5] : 100,
        };
        if (validCamera(cam)) s.camera = cam;
    }
    if (isNum(c.iso)) s.iso = c.iso;
    if (c.sd === 0 || c.sd === 1) s.shade = c.sd === 1;
    s.gradientOpacity = c.go === 1;
    if (STILL_TARGETS.includes(c.tg)) s.stillTarget = c.tg;
    if (Array.isArray(c.pts) && c.pts.length >= 2 && c.pts.length <= 256 &&
        c.pts.every((q) => Array.isArray(q) && q.length === 5 && q.every(isNum))) {
        const pts = c.pts.map(([x, a, r, g, b]) => ({ x, a: clamp01(a), r: clamp01(r), g: clamp01(g), b: clamp01(b) }));
        if (pts.every((q, i) => i === 0 || q.x >= pts[i - 1].x)) s.points = pts;
    }
    if (Array.isArray(c.hl) && c.hl.length === 3 && isNum(c.hl[0]) && isNum(c.hl[1]) &&
        /^#[0-9a-f]{6}$/i.test(c.hl[2])) {
        s.highlight = { on: true, lo: c.hl[0], hi: c.hl[1], colour: c.hl[2] };
    }
    if (Array.isArray(c.cr) && c.cr.length === 6 && c.cr.every(isNum)) {
        const cr = c.cr.map(clamp01);
        if (cr[0] < cr[3] && cr[1] < cr[4] && cr[2] < cr[5]) s.crop = cr;
    }
    if (Array.isArray(c.cl) && c.cl.length === 3 && CLIP_AXES.includes(c.cl[0]) && isNum(c.cl[1])) {
        s.clip = { on: true, axis: c.cl[0], offset: Math.min(1, Math.max(-1, c.cl[1])), flip: c.cl[2] === 1 };
    }
    s.stereo = c.st === 1;
    if (isVec(c.ce)) s.centre = c.ce;
    if (Array.isArray(c.wl) && c.wl.length === 2 && isNum(c.wl[0]) && c.wl[0] > 0 && isNum(c.wl[1])) {
        s.window = c.wl[0];
        s.level = c.wl[1];
    }
    s.invert = c.inv === 1;
    if (typeof c.zp === 'object' && c.zp !== null) {
        for (const [o, v] of Object.entries(c.zp)) {
            if (ORIENTATIONS.includes(o) && Array.isArray(v) && v.length === 3 && v.every(isNum) &&
                v[0] >= ZOOM_RANGE[0] && v[0] <= ZOOM_RANGE[1]) {
                s.sliceViews[o] = { zoom: v[0], pan: [v[1], v[2]] };
            }
        }
    }
    if (Array.isArray(c.sb) && c.sb.length === 2 && SLAB_MODES.some((m) => m.value && m.value === c.sb[0]) &&
        isNum(c.sb[1]) && c.sb[1] >= SLAB_MM.min && c.sb[1] <= SLAB_MM.max) {
        s.slab = { mode: c.sb[0], thickness: c.sb[1] };
    }
    if (Number.isInteger(c.fr) && c.fr >= 0 && c.fr <= MAX_FRAME) s.frame = c.fr;
    if (Array.isArray(c.ms)) {
        for (const m of c.ms.slice(0, MAX_MEASUREMENTS)) {
            const type = Object.keys(MEASURE_CODE).find((k) => MEASURE_CODE[k] === m?.[0]);
            if (!type || !Array.isArray(m) || m.length !== 3 || !MEASURE_PANES.includes(m[1])) continue;
            const n = MEASURE_POINTS[type];
            if (!Array.isArray(m[2]) || m[2].length !== 3 * n || !m[2].every(isNum)) continue;
            const points = [];
            for (let i = 0; i < n; ++i) points.push(m[2].slice(3 * i, 3 * i + 3));
            s.measurements.push({ type, pane: m[1], points });
        }
    }
    return s;
}

// ---- State -> proto JSON --------------------------------------------------------------------

export const toVec3 = (v) => ({ x: v[0], y: v[1], z: v[2] });

export function hexToRgb(hex) {
    const n = parseInt(hex.slice(1), 16);
    return { r: ((n >> 16) & 255) / 255, g: ((n >> 8) & 255) / 255, b: (n & 255) / 255 };
}

export function rgbToHex({ r, g, b }) {
    const h = (x) => Math.round(clamp01(x) * 255).toString(16).padStart(2, '0');
    return `#${h(r)}${h(g)}${h(b)}`;
}

// The clip plane's point and normal: an offset (-1..1 of the bounding radius) from the volume
// centre along the view direction or a patient axis; `flip` keeps the other side.
export function clipPlane(s, info) {
    const b = volumeBounds(info);
    let n;
    if (s.clip.axis === 'view' && s.camera) n = viewBasis(s.camera).forward;
    else n = s.clip.axis === 'x' ? [1, 0, 0] : s.clip.axis === 'y' ? [0, 1, 0] : [0, 0, 1];
    const point = add(b.centre, scale(n, s.clip.offset * b.radius));
    return { point: toVec3(point), normal: toVec3(s.clip.flip ? scale(n, -1) : n) };
}

// `fixed`: the preset's colour and opacity functions ({colour, opacity}, real units, as the daemon
// fitted them to one volume) to send as explicit points instead of the preset's name, so that
// volumes with other histograms (the frames of a 4-D study) get the very same transfer function.
export function transferFunctionMessage(s, hist, fixed = null) {
    const tf = { preset: s.preset };
    const lighting = presetLighting(s.preset);
    if (s.points) {
        // Explicit points carry the shift themselves, so the daemon need not apply it to them.
        tf.colour = s.points.map((p) => ({ x: p.x + s.shift, r: p.r, g: p.g, b: p.b }));
        tf.opacity = s.points.map((p) => ({ x: p.x + s.shift, a: p.a }));
        tf.gradientOpacity = defaultGradientOpacity(hist);
        tf.shade = s.shade ?? presetShade(s.preset);
        Object.assign(tf, lighting);
    } else if (fixed?.colour?.length && fixed?.opacity?.length) {
        tf.colour = fixed.colour.map((p) => ({ x: p.x + s.shift, r: p.r, g: p.g, b: p.b }));
        tf.opacity = fixed.opacity.map((p) => ({ x: p.x + s.shift, a: p.a }));
        tf.gradientOpacity = defaultGradientOpacity(hist);
        tf.shade = s.shade ?? presetShade(s.preset);
        Object.assign(tf, lighting);
    } else {
        tf.shift = s.shift;
        if (s.shade !== null) tf.shade = s.shade;
    }
    return tf;
}

// `fixedPreset`: see transferFunctionMessage.
export function sceneMessage(s, info, hist, width, height, quality, fixedPreset = null) {
    const settings = {
        mode: s.mode,
        quality,
        gradientOpacity: s.gradientOpacity,
        stereoAnaglyph: s.stereo,
    };
    if (s.mode === 'BLEND_MODE_ISO' && s.iso !== null) settings.isoValue = s.iso;
    // The daemon applies it to the still that ends a motion; moving frames keep the interactive
    // level (docs/PROTOCOL.md).
    if (s.stillTarget) settings.targetError = { psnrDb: s.stillTarget };
    if (s.crop.some((x, i) => x !== (i < 3 ? 0 : 1))) settings.crop = [...s.crop];
    if (s.clip.on) settings.clipPlanes = [clipPlane(s, info)];
    if (s.highlight.on) {
        settings.highlight = { lo: Math.min(s.highlight.lo, s.highlight.hi),
            hi: Math.max(s.highlight.lo, s.highlight.hi), ...hexToRgb(s.highlight.colour), opacity: 1 };
    }
    const cam = s.camera;
    return {
        volumeId: s.volumeId,
        camera: {
            orthographic: cam.orthographic,
            position: toVec3(cam.position),
            focalPoint: toVec3(cam.focalPoint),
            viewUp: toVec3(cam.viewUp),
            viewAngleDeg: cam.viewAngleDeg,
            parallelScale: cam.parallelScale,
        },
        // A label map goes without: the daemon then colours it by its label table.
        ...(info?.labelMap ? {} : { transferFunction: transferFunctionMessage(s, hist, fixedPreset) }),
        settings,
        width,
        height,
    };
}

// ---- The store ------------------------------------------------------------------------------

// The page's one store: the view state (`state`, what a link restores), the daemon's answers the
// view is seen through (its hello, the volume list, the shown volume's details), and the
// announcements of a change: to the 3-D scene or to the slices (render.js sends the requests), and
// to the address bar, which follows the view so that a reload restores it.
export class ViewStore {
    constructor(state) {
        this.state = state;
        this.hello = null;
        this.volumes = [];        // the listed volumes' VolumeInfo
        this.info = null;         // VolumeInfo of the shown volume, with its histogram
        this.groupBase = null;    // {group, info}: the shown group's frame 0 (see viewBase)
        this.listeners = { scene: [], slices: [] };
        this.hashTimer = null;
    }

    // The presets the daemon offers (its hello), by name.
    get presets() {
        return this.hello?.presets ?? [];
    }

    // The volume whose histogram and fitted presets the view uses: the group's frame 0 for a frame
    // of a 4-D study (every frame then has the same transfer function and defaults), else the
    // shown volume.
    viewBase() {
        return this.groupBase && this.info?.frameGroup === this.groupBase.group ? this.groupBase.info : this.info;
    }

    viewHist() {
        return this.viewBase()?.histogram;
    }

    // Whether pane `name` ('3d' or an orientation) is on screen in the layout.
    visible(name) {
        return this.state.layout === '2x2' || this.state.maximized === name;
    }

    // fn() after each change of the 3-D scene; fn(force) after each change of the slices.
    onSceneChanged(fn) {
        this.listeners.scene.push(fn);
    }

    onSlicesChanged(fn) {
        this.listeners.slices.push(fn);
    }

    sceneChanged() {
        this.hashChanged();
        for (const fn of this.listeners.scene) fn();
    }

    // `force`: every slice pane's request goes out again, changed or not.
    slicesChanged(force = false) {
        this.hashChanged();
        for (const fn of this.listeners.slices) fn(force);
    }

    // The address bar's hash, 400 ms after the last change.
    hashChanged() {
        clearTimeout(this.hashTimer);
        this.hashTimer = setTimeout(() => {
            if (this.state.volumeId) history.replaceState(null, '', `#${encodeHash(this.state)}`);
        }, 400);
    }
}
