// What the editor needs to start from a preset. The daemon does not send a preset's points back, so
// the client keeps 3D Slicer's preset values (the same table as renderer/transfer_function.cpp) and
// fits them to the volume's histogram the way the daemon does (MR presets by percentiles). A preset
// the daemon lists but this table lacks starts from defaultPoints() over the histogram.

// name: [opacity x,a pairs], [colour x,r,g,b], shade, [ambient, diffuse, specular, power],
//       MR fit: [ref_lo, ref_hi, pct_lo, pct_hi] or null.
const SLICER = {
    'CT-AAA': [
        [-3024, 0, 143.556, 0, 166.222, 0.686275, 214.389, 0.696078, 419.736, 0.833333, 3071, 0.803922],
        [-3024, 0, 0, 0, 143.556, 0.615686, 0.356863, 0.184314, 166.222, 0.882353, 0.603922, 0.290196,
            214.389, 1, 1, 1, 419.736, 1, 0.937033, 0.954531, 3071, 0.827451, 0.658824, 1],
        true, [0.1, 0.9, 0.2, 10], null],
    'CT-Bone': [
        [-3024, 0, -16.4458, 0, 641.385, 0.715686, 3071, 0.705882],
        [-3024, 0, 0, 0, -16.4458, 0.729412, 0.254902, 0.301961, 641.385, 0.905882, 0.815686,
            0.552941, 3071, 1, 1, 1],
        true, [0.1, 0.9, 0.2, 10], null],
    'CT-Lung': [
        [-1000, 0, -600, 0, -599, 0.15, -400, 0.15, -399, 0, 2952, 0],
        [-1000, 0.3, 0.3, 1, -600, 0, 0, 1, -530, 0.134704, 0.781726, 0.0724558, -460, 0.929244, 1,
            0.109473, -400, 0.888889, 0.254949, 0.0240258, 2952, 1, 0.3, 0.3],
        true, [0.2, 1, 0, 1], null],
    'CT-MIP': [
        [-3024, 0, -637.62, 0, 700, 1, 3071, 1],
        [-3024, 0, 0, 0, -637.62, 1, 1, 1, 700, 1, 1, 1, 3071, 1, 1, 1],
        true, [0.1, 0.9, 0.2, 10], null],
    'CT-Muscle': [
        [-3024, 0, -155.407, 0, 217.641, 0.676471, 419.736, 0.833333, 3071, 0.803922],
        [-3024, 0, 0, 0, -155.407, 0.54902, 0.25098, 0.14902, 217.641, 0.882353, 0.603922,
            0.290196, 419.736, 1, 0.937033, 0.954531, 3071, 0.827451, 0.658824, 1],
        true, [0.1, 0.9, 0.2, 10], null],
    'CT-Soft-Tissue': [
        [-2048, 0, -167.01, 0, -160, 1, 240, 1, 3661, 1],
        [-2048, 0, 0, 0, -167.01, 0, 0, 0, -160, 0.0556356, 0.0556356, 0.0556356, 240, 1, 1, 1,
            3661, 1, 1, 1],
        false, [0.2, 1, 0, 1], null],
    'MR-Angio': [
        [-2048, 0, 151.354, 0, 158.279, 0.4375, 190.112, 0.580357, 200.873, 0.732143, 3661, 0.741071],
        [-2048, 0, 0, 0, 151.354, 0, 0, 0, 158.279, 0.74902, 0.376471, 0, 190.112, 1, 0.866667,
            0.733333, 200.873, 0.937255, 0.937255, 0.937255, 3661, 1, 1, 1],
        true, [0.2, 1, 0, 1], [151.354, 200.873, 0.97, 0.995]],
    'MR-Default': [
        [0, 0, 20, 0, 40, 0.15, 120, 0.3, 220, 0.375, 1024, 0.5],
        [0, 0, 0, 0, 20, 0.168627, 0, 0, 40, 0.403922, 0.145098, 0.0784314, 120, 0.780392,
            0.607843, 0.380392, 220, 0.847059, 0.835294, 0.788235, 1024, 1, 1, 1],
        true, [0.2, 1, 0, 1], [20, 220, 0.02, 0.98]],
    'MR-MIP': [
        [0, 0, 98.3725, 0, 416.637, 1, 2800, 1],
        [0, 1, 1, 1, 98.3725, 1, 1, 1, 416.637, 1, 1, 1, 2800, 1, 1, 1],
        false, [0.2, 1, 0, 1], [98.3725, 416.637, 0.3, 0.995]],
};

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

export function presetShade(name) {
    return SLICER[name] ? SLICER[name][2] : true;
}

export function presetLighting(name) {
    const l = SLICER[name]?.[3];
    return l ? { ambient: l[0], diffuse: l[1], specular: l[2], specularPower: l[3] }
        : { ...DEFAULT_LIGHTING };
}

export function knownPreset(name) {
    return Object.prototype.hasOwnProperty.call(SLICER, name);
}

// The preset's colour and opacity functions fitted to the histogram, in real units.
export function presetFunctions(name, hist) {
    const def = SLICER[name];
    if (!def) return null;
    let a = 1;
    let b = 0;
    if (def[4]) {
        const [refLo, refHi, pLo, pHi] = def[4];
        const lo = histogramPercentile(hist, pLo);
        let hi = histogramPercentile(hist, pHi);
        if (!(hi > lo)) hi = lo + 1;
        a = (hi - lo) / (refHi - refLo);
        b = lo - a * refLo;
    }
    const opacity = [];
    for (let i = 0; i + 1 < def[0].length; i += 2) opacity.push({ x: a * def[0][i] + b, a: def[0][i + 1] });
    const colour = [];
    for (let i = 0; i + 3 < def[1].length; i += 4) {
        colour.push({ x: a * def[1][i] + b, r: def[1][i + 1], g: def[1][i + 2], b: def[1][i + 3] });
    }
    return { opacity, colour };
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
    const f = presetFunctions(name, hist);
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
