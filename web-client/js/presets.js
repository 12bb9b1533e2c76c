// What the editor needs to start from a preset. The daemon sends every built-in preset as it fitted
// it to the shown volume (VolumeInfo.presets: CT presets in HU as 3D Slicer defines them, MR
// presets placed by the volume's histogram; renderer/transfer_function.cpp is the one table), and
// the default presets it picks (VolumeInfo.defaultPreset, defaultProjectionPreset). This module
// keeps no copy of the table: usePresets() takes the shown volume's list. A preset the daemon did
// not send starts from defaultPoints() over the histogram.

export const DEFAULT_LIGHTING = { ambient: 0.1, diffuse: 0.9, specular: 0.2, specularPower: 10 };

// Value below which `fraction` of the non-background voxels lie (renderer Histogram::Percentile).
export function histogramPercentile(hist, fraction) {
    const counts = (hist?.counts ?? []).map(Number);
    const lo = Number(hist?.lo ?? 0);
    const hi = Number(hist?.hi ?? 0);
    const background = Number(hist?.background ?? lo - 1);
    if (counts.length === 0 || !(hi > lo)) return lo;
    const width = (hi - lo) / counts.length;
    let total = 0;
    let first = 0;
    for (let i = 0; i < counts.length; ++i) {
        if (lo + width * i < background) {
            first = i + 1;
            continue;
        }
        total += counts[i];
    }
    if (total === 0) return lo;
    const target = Math.min(Math.max(fraction, 0), 1) * total;
    let acc = 0;
    for (let i = first; i < counts.length; ++i) {
        const c = counts[i];
        if (acc + c >= target && c > 0) return lo + width * (i + (target - acc) / c);
        acc += c;
    }
    return hi;
}

// The projections (MIP, MinIP, average) have their own transfer function and default preset
// (MR-MIP or CT-MIP); DVR and the isosurface share the other one.
const PROJECTION = new Set(['BLEND_MODE_MIP', 'BLEND_MODE_MINIP', 'BLEND_MODE_AVERAGE']);
export const family = (mode) => (PROJECTION.has(mode) ? 'projection' : 'dvr');

// A CT as the daemon judges it (renderer DefaultPreset: by modality, or without one by values
// down to Hounsfield air): its default preset is a CT preset.
export function isCt(v) {
    return /^CT-/.test(v?.defaultPreset ?? '');
}

// The daemon's own choice for volume `v` in `mode` (VolumeInfo.defaultPreset;
// defaultProjectionPreset for MIP, MinIP and average), where `list` (the hello's presets) has it.
export function defaultPreset(v, mode, list) {
    const want = PROJECTION.has(mode) ? v?.defaultProjectionPreset : v?.defaultPreset;
    return want && list.includes(want) ? want : (list[0] ?? want ?? '');
}

// name -> { opacity: [{x, a}], colour: [{x, r, g, b}], shade, lighting } of the shown volume.
let fitted = new Map();

// Takes the presets of a VolumeInfo with its histogram (GetVolume's answer).
export function usePresets(info) {
    const num = (v, d = 0) => (v === undefined || v === null ? d : Number(v));
    fitted = new Map((info?.presets ?? []).map((p) => [p.preset, {
        opacity: (p.opacity ?? []).map((o) => ({ x: num(o.x), a: num(o.a) })),
        colour: (p.colour ?? []).map((c) => ({ x: num(c.x), r: num(c.r), g: num(c.g), b: num(c.b) })),
        shade: p.shade ?? true,
        lighting: {
            ambient: num(p.ambient, DEFAULT_LIGHTING.ambient),
            diffuse: num(p.diffuse, DEFAULT_LIGHTING.diffuse),
            specular: num(p.specular, DEFAULT_LIGHTING.specular),
            specularPower: num(p.specularPower, DEFAULT_LIGHTING.specularPower),
        },
    }]));
}

export function presetShade(name) {
    return fitted.get(name)?.shade ?? true;
}

export function presetLighting(name) {
    return { ...(fitted.get(name)?.lighting ?? DEFAULT_LIGHTING) };
}

export function knownPreset(name) {
    return fitted.has(name);
}

// The preset's colour and opacity functions as the daemon fitted them, in real units.
export function presetFunctions(name) {
    const f = fitted.get(name);
    return f ? { opacity: f.opacity, colour: f.colour } : null;
}

// Piecewise-linear evaluation with clamping beyond the ends (renderer Interp).
export function interp(points, x, key) {
    if (points.length === 0) return 0;
    if (!(x > points[0].x)) return points[0][key];
    const last = points[points.length - 1];
    if (!(x < last.x)) return last[key];
    let i = 1;
    while (i < points.length && points[i].x <= x) ++i;
    const p0 = points[i - 1];
    const p1 = points[i];
    const w = p1.x > p0.x ? (x - p0.x) / (p1.x - p0.x) : 1;
    return p0[key] + (p1[key] - p0[key]) * w;
}

// Merges separate colour and opacity functions into the editor's points {x, a, r, g, b}, keeping
// only what lies within [lo, hi] (plus both ends), so the function over the data is unchanged.
export function mergeFunctions({ opacity, colour }, lo, hi) {
    const xs = new Set([lo, hi]);
    for (const p of [...opacity, ...colour]) if (p.x > lo && p.x < hi) xs.add(p.x);
    return [...xs].sort((p, q) => p - q).map((x) => ({
        x,
        a: Math.min(1, Math.max(0, interp(opacity, x, 'a'))),
        r: interp(colour, x, 'r'),
        g: interp(colour, x, 'g'),
        b: interp(colour, x, 'b'),
    }));
}

// A neutral starting ramp over the tissue range: transparent below the 10th percentile, rising to
// 0.6 at the 95th, dark red through beige to white.
export function defaultPoints(hist) {
    const lo = Number(hist?.lo ?? 0);
    const hi = Number(hist?.hi ?? 1);
    const p10 = histogramPercentile(hist, 0.1);
    const p50 = histogramPercentile(hist, 0.5);
    const p95 = histogramPercentile(hist, 0.95);
    const pts = [
        { x: lo, a: 0, r: 0, g: 0, b: 0 },
        { x: p10, a: 0, r: 0.55, g: 0.15, b: 0.1 },
        { x: p50, a: 0.25, r: 0.85, g: 0.6, b: 0.4 },
        { x: p95, a: 0.6, r: 1, g: 0.95, b: 0.9 },
        { x: hi, a: 0.6, r: 1, g: 1, b: 1 },
    ];
    const out = [];
    for (const p of pts) if (!out.length || p.x > out[out.length - 1].x) out.push(p);
    return out;
}

// The editor's starting points for a preset on this volume.
export function seedPoints(name, hist, shift = 0) {
    const lo = Number(hist?.lo ?? 0);
    const hi = Number(hist?.hi ?? 1);
    const f = presetFunctions(name);
    if (!f) return defaultPoints(hist);
    const moved = {
        opacity: f.opacity.map((p) => ({ ...p, x: p.x + shift })),
        colour: f.colour.map((p) => ({ ...p, x: p.x + shift })),
    };
    return mergeFunctions(moved, lo, hi > lo ? hi : lo + 1);
}

// The daemon's gradient-opacity ramp for this histogram (renderer DefaultGradientOpacity).
export function defaultGradientOpacity(hist) {
    const span = Math.max(histogramPercentile(hist, 0.99) - histogramPercentile(hist, 0.01), 1e-6);
    return [{ x: 0.02 * span, a: 0 }, { x: 0.15 * span, a: 1 }];
}
