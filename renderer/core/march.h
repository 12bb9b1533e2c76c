// The one ray-marching implementation, shared by the CPU and CUDA backends.
//
// A backend calls RenderPixel() for every pixel with a sampler that provides
//     T Sample(V3<T> index_position) const   // stored units, trilinear (or nearest)
// and, for label overlays, a label sampler providing T Nearest(V3<T>) const.
// Rays are generated in patient space (LPS mm) and marched in index space with the ray parameter t
// in millimetres, so steps are physical lengths whatever the voxel spacing.
#pragma once

#include <cstdint>
#include <type_traits>
#include <utility>

#include "renderer/core/params.h"

namespace surlens::core {

template <typename T>
struct RayResult {
    V4<T> rgba;             // premultiplied colour and opacity
    std::uint32_t samples;  // samples taken (classified), for cost accounting
    std::uint32_t skipped;  // samples skipped by the empty-space grid
    // Where along the ray (mm from its origin) the picture comes from, for picking
    // (renderer/pick.h): DVR where the opacity reaches kPickAlpha, the isosurface crossing, the
    // MIP/MinIP extreme's sample, the middle of the chord for the average; negative: nowhere. A
    // frame's kernels ignore it, and the compiler drops its bookkeeping there.
    T depth;
};

// The accumulated opacity at which a DVR ray's picked depth is taken.
constexpr float kPickAlpha = 0.5f;

// Deterministic per-pixel jitter in [0, 1): a fixed integer hash of the pixel position.
SURLENS_HD SURLENS_INLINE float PixelJitter(std::uint32_t x, std::uint32_t y) {
    std::uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return static_cast<float>(h >> 8) * (1.0f / 16777216.0f);
}

// Camera ray through the centre of pixel (px, py); rows top to bottom.
template <typename T>
SURLENS_HD SURLENS_INLINE void CameraRayAt(const RayCamera<T>& c, T fx, T fy, int w, int h,
                                           V3<T>* origin, V3<T>* dir) {
    // (fx, fy): a position in the image, pixels from its top-left corner.
    const T sx = (T(2) * fx / static_cast<T>(w) - T(1)) * c.half_w;
    const T sy = (T(1) - T(2) * fy / static_cast<T>(h)) * c.half_h;
    if (c.ortho) {
        *origin = c.eye + c.right * sx + c.up * sy;
        *dir = c.forward;
    } else {
        *origin = c.eye;
        *dir = Normalize(c.forward + c.right * sx + c.up * sy);
    }
}

// The ray through the centre of pixel (px, py).
template <typename T>
SURLENS_HD SURLENS_INLINE void CameraRay(const RayCamera<T>& c, int px, int py, int w, int h,
                                         V3<T>* origin, V3<T>* dir) {
    CameraRayAt(c, static_cast<T>(px) + T(0.5), static_cast<T>(py) + T(0.5), w, h, origin, dir);
}

// Clips the ray o + t d (index space) to the crop box and the clip planes; false if empty.
template <typename T>
SURLENS_HD SURLENS_INLINE bool ClipRay(const FrameParams<T>& P, V3<T> o, V3<T> d, T* t0, T* t1) {
    const T lo[3] = {P.crop_lo.x, P.crop_lo.y, P.crop_lo.z};
    const T hi[3] = {P.crop_hi.x, P.crop_hi.y, P.crop_hi.z};
    const T oo[3] = {o.x, o.y, o.z};
    const T dd[3] = {d.x, d.y, d.z};
    for (int a = 0; a < 3; ++a) {
        if (Abs(dd[a]) < T(1e-12)) {
            if (oo[a] < lo[a] || oo[a] > hi[a]) return false;
            continue;
        }
        const T inv = T(1) / dd[a];
        T ta = (lo[a] - oo[a]) * inv, tb = (hi[a] - oo[a]) * inv;
        if (ta > tb) {
            const T tmp = ta;
            ta = tb;
            tb = tmp;
        }
        *t0 = Max(*t0, ta);
        *t1 = Min(*t1, tb);
    }
    for (int n = 0; n < P.plane_count; ++n) {
        const V3<T> nn{P.planes[n].x, P.planes[n].y, P.planes[n].z};
        const T f0 = Dot(nn, o) + P.planes[n].w;  // value at t = 0
        const T fd = Dot(nn, d);
        if (Abs(fd) < T(1e-12)) {
            if (f0 < T(0)) return false;
            continue;
        }
        const T tc = -f0 / fd;
        if (fd > T(0)) {
            *t0 = Max(*t0, tc);
        } else {
            *t1 = Min(*t1, tc);
        }
    }
    return *t0 < *t1;
}

// Where value s falls in the TF's tables: entry i and the fraction f towards entry i + 1
// (clamped to the table).
template <typename T>
struct TfCoord {
    int i;
    T f;
};
template <typename T>
SURLENS_HD SURLENS_INLINE TfCoord<T> TfAt(const TfView& tf, T s) {
    T x = s * static_cast<T>(tf.scale) + static_cast<T>(tf.offset);
    x = Clamp(x, T(0), static_cast<T>(tf.size - 1));
    const int i = Min(static_cast<int>(x), tf.size - 2 < 0 ? 0 : tf.size - 2);
    return {i, tf.size > 1 ? x - static_cast<T>(i) : T(0)};
}

// Transfer-function lookup with linear interpolation between table entries.
template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> LookupTfAt(const TfView& tf, TfCoord<T> at) {
    const int i = at.i;
    const T f = at.f;
    const V4<float> a = tf.rgba[i];
    const V4<float> b = tf.rgba[tf.size > 1 ? i + 1 : i];
    return {static_cast<T>(a.x) + (static_cast<T>(b.x) - static_cast<T>(a.x)) * f,
            static_cast<T>(a.y) + (static_cast<T>(b.y) - static_cast<T>(a.y)) * f,
            static_cast<T>(a.z) + (static_cast<T>(b.z) - static_cast<T>(a.z)) * f,
            static_cast<T>(a.w) + (static_cast<T>(b.w) - static_cast<T>(a.w)) * f};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> LookupTf(const TfView& tf, T s) {
    return LookupTfAt(tf, TfAt(tf, s));
}

// The TF's step-corrected opacity (TfView.alpha_step) at the same place, interpolated alike.
template <typename T>
SURLENS_HD SURLENS_INLINE T LookupAlphaStepAt(const TfView& tf, TfCoord<T> at) {
    const T a = static_cast<T>(tf.alpha_step[at.i]);
    const T b = static_cast<T>(tf.alpha_step[tf.size > 1 ? at.i + 1 : at.i]);
    return a + (b - a) * at.f;
}

template <typename T>
SURLENS_HD SURLENS_INLINE T LookupGradOpacity(const GradOpacityView& g, T magnitude) {
    T x = Clamp(magnitude * static_cast<T>(g.scale), T(0), static_cast<T>(g.size - 1));
    const int i = Min(static_cast<int>(x), g.size - 2 < 0 ? 0 : g.size - 2);
    const T f = g.size > 1 ? x - static_cast<T>(i) : T(0);
    const T a = static_cast<T>(g.a[i]);
    const T b = static_cast<T>(g.a[g.size > 1 ? i + 1 : i]);
    return a + (b - a) * f;
}

// Opacity for a step of step_ratio unit distances: 1 - (1 - a)^ratio.
template <typename T>
SURLENS_HD SURLENS_INLINE T CorrectOpacity(T a, T ratio) {
    a = Clamp(a, T(0), T(0.999999));
    return T(1) - Exp(ratio * Log1p(-a));
}

// Gradient of stored values in world units (per mm), by central differences in index space.
// Samplers may provide IndexGradient(p) (the same differences from fewer fetches).
template <class S, class P, class = void>
struct HasIndexGradient : std::false_type {};
template <class S, class P>
struct HasIndexGradient<
    S, P, std::void_t<decltype(std::declval<const S&>().IndexGradient(std::declval<P>()))>>
    : std::true_type {};

template <typename T, class S>
SURLENS_HD SURLENS_INLINE V3<T> Gradient(const S& vol, const M3<T>& world_to_index, V3<T> p) {
    if constexpr (HasIndexGradient<S, V3<T>>::value) {
        return world_to_index.TMul(vol.IndexGradient(p));
    }
    const V3<T> gi{
        (vol.Sample(V3<T>{p.x + T(1), p.y, p.z}) - vol.Sample(V3<T>{p.x - T(1), p.y, p.z})) *
            T(0.5),
        (vol.Sample(V3<T>{p.x, p.y + T(1), p.z}) - vol.Sample(V3<T>{p.x, p.y - T(1), p.z})) *
            T(0.5),
        (vol.Sample(V3<T>{p.x, p.y, p.z + T(1)}) - vol.Sample(V3<T>{p.x, p.y, p.z - T(1)})) *
            T(0.5)};
    // d value / d world = (d index / d world)^T * d value / d index.
    return world_to_index.TMul(gi);
}

// x^p, exact and cheap for the integer powers presets use (1 .. 64), powf otherwise.
template <typename T>
SURLENS_HD SURLENS_INLINE T PowSpecular(T x, T p) {
    const int n = static_cast<int>(p);
    if (static_cast<T>(n) == p && n >= 0 && n <= 64) {
        T r = T(1), b = x;
        for (int e = n; e > 0; e >>= 1) {
            if (e & 1) r *= b;
            b *= b;
        }
        return r;
    }
    return Pow(x, p);
}

// A ray's lighting directions (unit vectors, world space).
template <typename T>
struct RayLight {
    V3<T> to_light, to_eye;
    V3<T> half;  // Normalize(to_light + to_eye), once per ray
};

template <typename T>
SURLENS_HD SURLENS_INLINE RayLight<T> MakeRayLight(V3<T> to_light, V3<T> to_eye) {
    return {to_light, to_eye, Normalize(to_light + to_eye)};
}

// Blinn-Phong with a headlight, two-sided: colour * (ka + kd N.L) + ks (N.H)^p.
// Returns the unshaded colour where |gradient| <= flat (no direction worth shading: near-flat
// noise; FrameParams.flat_gradient) or where it is not finite, and fades the shading in between
// flat and 2 flat so that no edge appears where the gradient crosses the threshold.
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> Shade(V3<T> colour, V3<T> grad, const RayLight<T>& light,
                                      const Material<T>& m, T flat) {
    const V3<T> to_light = light.to_light, to_eye = light.to_eye;
    T len = Length(grad), unit = len;
    if (!IsFinite(len) || len < T(1e-18)) {
        // |g|^2 overflowed (values beyond ~1e19 in float) or underflowed: scale by the largest
        // component first.
        const T big = Max(Abs(grad.x), Max(Abs(grad.y), Abs(grad.z)));
        if (!(big > T(1e-37)) || !IsFinite(big)) return colour;
        grad = grad * (T(1) / big);
        unit = Length(grad);
        len = big * unit;
    }
    if (!(len > flat)) return colour;
    // Normals point from high to low values, turned to face the eye (two-sided lighting); the
    // sign is chosen without a branch (it is a coin toss inside noisy tissue).
    const T inv = T(1) / unit;
    const V3<T> n = grad * (Dot(grad, to_eye) > T(0) ? inv : -inv);
    const T ndl = Dot(n, to_light);
    const T diffuse = ndl > T(0) ? ndl : T(0);
    T spec = T(0);
    if (ndl > T(0) && m.specular > T(0)) {
        const T ndh = Dot(n, light.half);
        if (ndh > T(0)) spec = m.specular * PowSpecular(ndh, m.power);
    }
    T k = m.ambient + m.diffuse * diffuse;
    if (len < flat * T(2)) {
        const T w = len / flat - T(1);  // 0 at flat, 1 at 2 flat
        k = T(1) + (k - T(1)) * w;
        spec *= w;
    }
    return V3<T>{colour.x * k + spec, colour.y * k + spec, colour.z * k + spec};
}

// The overlay label's colour at p blended over rgb by the label's opacity (label 0: none).
template <typename T, class L>
SURLENS_HD SURLENS_INLINE V3<T> OverlayLabel(const FrameParams<T>& P, const L& labels, V3<T> p,
                                             V3<T> rgb) {
    const int label = static_cast<int>(labels.Nearest(p));
    if (!(label > 0 && label < P.labels.count)) return rgb;
    const V4<float> lc = P.labels.rgba[label];
    const T w = static_cast<T>(lc.w);
    return V3<T>{rgb.x + (static_cast<T>(lc.x) - rgb.x) * w,
                 rgb.y + (static_cast<T>(lc.y) - rgb.y) * w,
                 rgb.z + (static_cast<T>(lc.z) - rgb.z) * w};
}

// Index of the skip-grid block holding index-space point p (clamped).
template <typename T>
SURLENS_HD SURLENS_INLINE int SkipBlock(const SkipGridView& g, V3<T> p, int* bx, int* by, int* bz) {
    const T inv = T(1) / static_cast<T>(g.block);
    *bx = Clamp(static_cast<int>(Floor(p.x * inv)), 0, g.bx - 1);
    *by = Clamp(static_cast<int>(Floor(p.y * inv)), 0, g.by - 1);
    *bz = Clamp(static_cast<int>(Floor(p.z * inv)), 0, g.bz - 1);
    return *bx + g.bx * (*by + g.by * *bz);
}

// Ray parameter where o + t d leaves block (bx, by, bz).
template <typename T>
SURLENS_HD SURLENS_INLINE T BlockExit(const SkipGridView& g, V3<T> o, V3<T> d, int bx, int by,
                                      int bz) {
    const T b = static_cast<T>(g.block);
    const T lo[3] = {static_cast<T>(bx) * b, static_cast<T>(by) * b, static_cast<T>(bz) * b};
    const T oo[3] = {o.x, o.y, o.z};
    const T dd[3] = {d.x, d.y, d.z};
    T t = T(1e30);
    for (int a = 0; a < 3; ++a) {
        if (dd[a] > T(1e-12)) t = Min(t, (lo[a] + b - oo[a]) / dd[a]);
        if (dd[a] < T(-1e-12)) t = Min(t, (lo[a] - oo[a]) / dd[a]);
    }
    return t;
}

// If the skip-grid block holding p is one `skip_block(b)` rejects, moves *k to the last sample
// before the first one past the run of such blocks along the ray (the loop's ++k lands there),
// counts the skipped samples and returns true. On the host the run is walked block by block (3-D
// DDA); on the GPU only the block holding p is skipped, as the walk was slower there (its state
// and loop slowed shaded 512^3 frames by about a quarter on an H200; docs/BENCHMARKS.md, "After
// the DDA walk"). Both skip only samples in rejected blocks.
template <typename T, class Pred>
SURLENS_HD SURLENS_INLINE bool SkipBlockAhead(const SkipGridView& g, V3<T> o, V3<T> d, V3<T> p,
                                              T t0, T step, T jitter, int count, Pred skip_block,
                                              int* k, std::uint32_t* skipped) {
    int bx, by, bz;
    const int b = SkipBlock(g, p, &bx, &by, &bz);
#if defined(__CUDA_ARCH__)
    if (!skip_block(b)) return false;
    const T te = BlockExit(g, o, d, bx, by, bz);
    const int next = static_cast<int>(Ceil((te - t0) / step - jitter));
    const int nk = next > *k + 1 ? next : *k + 1;
    *skipped += static_cast<std::uint32_t>(Min(nk, count) - *k);
    *k = nk - 1;
    return true;
#else
    if (!skip_block(b)) return false;
    // Walk the blocks the ray crosses (3-D DDA) while skip_block holds; the run ends where the
    // last of them is left (exactly as BlockExit computes it), or with the ray where it leaves
    // the grid.
    const T bs = static_cast<T>(g.block);
    const T oo[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z};
    const int n[3] = {g.bx, g.by, g.bz};
    int c[3] = {bx, by, bz}, dir[3] = {0, 0, 0};
    T tmax[3] = {T(1e30), T(1e30), T(1e30)}, tdelta[3] = {T(1e30), T(1e30), T(1e30)};
    for (int a = 0; a < 3; ++a) {
        if (dd[a] > T(1e-12)) {
            dir[a] = 1;
            tmax[a] = (static_cast<T>(c[a] + 1) * bs - oo[a]) / dd[a];
            tdelta[a] = bs / dd[a];
        } else if (dd[a] < T(-1e-12)) {
            dir[a] = -1;
            tmax[a] = (static_cast<T>(c[a]) * bs - oo[a]) / dd[a];
            tdelta[a] = -bs / dd[a];
        }
    }
    // The walk's state in scalars, the axis taken by selects: which boundary comes first is
    // unpredictable along a diagonal ray, and arrays indexed by it would go through memory.
    T tx = tmax[0], ty = tmax[1], tz = tmax[2];
    int cx = c[0], cy = c[1], cz = c[2];
    int last[3] = {cx, cy, cz};
    bool leaves = false;
    for (;;) {
        // The axis whose boundary comes first, ties to the lower axis.
        const bool yz = ty < tx;
        const bool az = tz < (yz ? ty : tx);
        const bool ay = yz && !az, ax = !yz && !az;
        if ((az ? dir[2] : (ay ? dir[1] : dir[0])) == 0) {
            leaves = true;  // parallel to every axis left: cannot happen for a real ray
            break;
        }
        cx += ax ? dir[0] : 0;
        cy += ay ? dir[1] : 0;
        cz += az ? dir[2] : 0;
        if (static_cast<unsigned>(cx) >= static_cast<unsigned>(n[0]) ||
            static_cast<unsigned>(cy) >= static_cast<unsigned>(n[1]) ||
            static_cast<unsigned>(cz) >= static_cast<unsigned>(n[2])) {
            leaves = true;
            break;
        }
        if (!skip_block(cx + g.bx * (cy + g.by * cz))) break;
        last[0] = cx;
        last[1] = cy;
        last[2] = cz;
        tx += ax ? tdelta[0] : T(0);
        ty += ay ? tdelta[1] : T(0);
        tz += az ? tdelta[2] : T(0);
    }
    int nk = count;
    if (!leaves) {
        const T te = BlockExit(g, o, d, last[0], last[1], last[2]);
        const int next = static_cast<int>(Ceil((te - t0) / step - jitter));
        nk = next > *k + 1 ? next : *k + 1;
    }
    *skipped += static_cast<std::uint32_t>(Min(nk, count) - *k);
    *k = nk - 1;
    return true;
#endif
}

// SkipBlockAhead for predicates that can hold only in invisible blocks (composite, isosurface):
// on the host a visible block, once found, is not looked up again for the samples before it
// ends. Sample k is looked up only from *visible_until on (the ray's first sample past the last
// visible block found; 0 at the start of a ray).
template <typename T, class Pred>
SURLENS_HD SURLENS_INLINE bool SkipInvisibleAhead(const SkipGridView& g, V3<T> o, V3<T> d, V3<T> p,
                                                  T t0, T step, T jitter, int count,
                                                  Pred skip_block, int* k, std::uint32_t* skipped,
                                                  int* visible_until) {
#if !defined(__CUDA_ARCH__)
    if (*k < *visible_until) return false;
    int bx, by, bz;
    const int b = SkipBlock(g, p, &bx, &by, &bz);
    if (g.visible[b]) {
        const T te = BlockExit(g, o, d, bx, by, bz);
        *visible_until = static_cast<int>(Ceil((te - t0) / step - jitter));
        return false;
    }
#else
    (void)visible_until;
#endif
    return SkipBlockAhead(g, o, d, p, t0, step, jitter, count, skip_block, k, skipped);
}

// ---- pre-integrated classification (composite) -------------------------------------------------
//
// Between two samples the value is taken to vary linearly, and the TF (extinction
// tau = -ln(1 - a) per unit distance and colour) is integrated over the values it passes: a peak of
// the TF thinner than one step is then found whatever the phase of the samples. The integral over
// a value interval is a difference of two prefix integrals (PreintView), so the table is one
// dimensional and independent of the step. The segment's colour is its extinction-weighted mean
// colour; segments whose optical depth exceeds kPreintMaxDepth are split into parts of the same
// linear value model (no extra volume samples), composited front to back, so the colour is also
// attenuated within an optically thick segment.

constexpr float kPreintMaxDepth = 0.5f;   // optical depth of one part of a split segment
constexpr int kPreintMaxParts = 64;       // parts of a segment at most
constexpr float kPreintFlat = 1.0f / 64;  // table entries: a smaller change is a constant value

template <typename T>
struct PreintPoint {
    V4<T> hi, rest;  // the prefix integral at x is hi + rest; hi is a stored float, exact
};

template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> ToV4(const V4<float>& a) {
    return {static_cast<T>(a.x), static_cast<T>(a.y), static_cast<T>(a.z), static_cast<T>(a.w)};
}

// The integrand (tau, tau r, tau g, tau b) at table coordinate x: the cell's mean, the end
// entries' beyond the table.
template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> PreintIntegrand(const PreintView& pv, int size, T x) {
    if (!(x > T(0))) return ToV4<T>(pv.below);
    if (!(x < static_cast<T>(size - 1))) return ToV4<T>(pv.above);
    return ToV4<T>(pv.table[3 * static_cast<int>(x) + 2]);
}

// The prefix integral at table coordinate x (linear within a cell, extended beyond the ends).
template <typename T>
SURLENS_HD SURLENS_INLINE PreintPoint<T> PreintPrefix(const PreintView& pv, int size, T x) {
    const T last = static_cast<T>(size - 1);
    int e = 0;
    T f = x;
    V4<float> slope = pv.below;
    if (x > T(0) && x < last) {
        e = static_cast<int>(x);
        f = x - static_cast<T>(e);
        slope = pv.table[3 * e + 2];
    } else if (!(x <= T(0))) {
        e = size - 1;
        f = x - last;
        slope = pv.above;
    }
    const V4<float> h = pv.table[3 * e], l = pv.table[3 * e + 1];
    return {ToV4<T>(h),
            {static_cast<T>(l.x) + static_cast<T>(slope.x) * f,
             static_cast<T>(l.y) + static_cast<T>(slope.y) * f,
             static_cast<T>(l.z) + static_cast<T>(slope.z) * f,
             static_cast<T>(l.w) + static_cast<T>(slope.w) * f}};
}

// Mean integrand over the value interval from xa to xb (either order; a, b their prefixes).
template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> PreintMean(const PreintView& pv, int size, T xa, T xb,
                                           const PreintPoint<T>& a, const PreintPoint<T>& b) {
    const T dx = xb - xa;
    if (!(Abs(dx) > static_cast<T>(kPreintFlat))) {
        return PreintIntegrand(pv, size, (xa + xb) * T(0.5));
    }
    const T inv = T(1) / dx;
    return {((b.hi.x - a.hi.x) + (b.rest.x - a.rest.x)) * inv,
            ((b.hi.y - a.hi.y) + (b.rest.y - a.rest.y)) * inv,
            ((b.hi.z - a.hi.z) + (b.rest.z - a.rest.z)) * inv,
            ((b.hi.w - a.hi.w) + (b.rest.w - a.rest.w)) * inv};
}

// One segment of `ratio` unit distances over which the table coordinate goes linearly from xa to
// xb (prefixes pa, pb; `mean` = PreintMean over it), front to back: returns its opacity and sets
// *colour to its mean colour (not premultiplied). `gscale` (gradient opacity, 1 when off) scales
// the opacity per unit distance as post-classification does. A split stops once the segment's
// opacity reaches `stop`. *where: the opacity-weighted position of the parts' centres in the
// segment (0 front, 1 back; 0.5 unsplit), where shading is taken.
template <typename T>
SURLENS_HD SURLENS_INLINE T PreintSegment(const PreintView& pv, int size, T xa, T xb,
                                          const PreintPoint<T>& pa, const PreintPoint<T>& pb,
                                          V4<T> mean, T ratio, T gscale, T stop, V3<T>* colour,
                                          T* where) {
    *where = T(0.5);
    if (!(ratio * mean.x > static_cast<T>(kPreintMaxDepth))) {
        // Optically thin: one part, the extinction-weighted mean colour.
        T tau = mean.x;
        const T inv = T(1) / tau;
        *colour = {Clamp(mean.y * inv, T(0), T(1)), Clamp(mean.z * inv, T(0), T(1)),
                   Clamp(mean.w * inv, T(0), T(1))};
        if (gscale != T(1)) tau = -Log1p(-Min((T(1) - Exp(-tau)) * gscale, T(0.999999)));
        return T(1) - Exp(-ratio * tau);
    }
    // The extinction may sit in a part of the segment: size the parts for the larger of the mean
    // and the ends' extinction.
    const T most =
        Max(mean.x, Max(PreintIntegrand(pv, size, xa).x, PreintIntegrand(pv, size, xb).x)) * ratio;
    const int parts = static_cast<int>(
        Min(Ceil(most / static_cast<T>(kPreintMaxDepth)), static_cast<T>(kPreintMaxParts)));
    const T r = ratio / static_cast<T>(parts);
    V4<T> out{T(0), T(0), T(0), T(0)};  // premultiplied
    T moment = T(0);
    T x0 = xa;
    PreintPoint<T> p0 = pa;
    for (int j = 1; j <= parts; ++j) {
        T x1 = xb;
        PreintPoint<T> p1 = pb;
        if (j < parts) {
            x1 = xa + (xb - xa) * (static_cast<T>(j) / static_cast<T>(parts));
            p1 = PreintPrefix(pv, size, x1);
        }
        const V4<T> g = PreintMean(pv, size, x0, x1, p0, p1);
        T tau = g.x;
        if (tau > T(0)) {
            const T inv = T(1) / tau;
            const T cr = Clamp(g.y * inv, T(0), T(1)), cg = Clamp(g.z * inv, T(0), T(1)),
                    cb = Clamp(g.w * inv, T(0), T(1));
            if (gscale != T(1)) tau = -Log1p(-Min((T(1) - Exp(-tau)) * gscale, T(0.999999)));
            const T w = (T(1) - out.w) * (T(1) - Exp(-r * tau));
            out = {out.x + cr * w, out.y + cg * w, out.z + cb * w, out.w + w};
            moment += w * (static_cast<T>(j) - T(0.5));
            if (out.w >= stop) break;
        }
        x0 = x1;
        p0 = p1;
    }
    if (out.w > T(0)) {
        const T inv = T(1) / out.w;
        *colour = {out.x * inv, out.y * inv, out.z * inv};
        *where = moment * inv / static_cast<T>(parts);
    }
    return out.w;
}

// One ray in index space, clipped to the volume, the crop box and the clip planes: samples k = 0..
// count-1 lie at At(k) (t in mm along the world ray), between the entry t0 and the exit t1.
template <typename T>
struct RaySpan {
    V3<T> o, d;  // origin and direction in index space
    T t0, t1, step, jitter;
    int count;
    bool skipping;  // the empty-space grid is on
    RayLight<T> light;
    SURLENS_HD SURLENS_INLINE T At(int k) const { return t0 + (static_cast<T>(k) + jitter) * step; }
    // Skips ahead past blocks for which `pred` holds (see SkipBlockAhead).
    template <class Pred>
    SURLENS_HD SURLENS_INLINE bool SkipAhead(const SkipGridView& g, V3<T> p, Pred pred, int* k,
                                             std::uint32_t* skipped) const {
        return SkipBlockAhead(g, o, d, p, t0, step, jitter, count, pred, k, skipped);
    }
    // The same for predicates that hold only in invisible blocks (see SkipInvisibleAhead).
    template <class Pred>
    SURLENS_HD SURLENS_INLINE bool SkipInvisible(const SkipGridView& g, V3<T> p, Pred pred, int* k,
                                                 std::uint32_t* skipped, int* visible_until) const {
        return SkipInvisibleAhead(g, o, d, p, t0, step, jitter, count, pred, k, skipped,
                                  visible_until);
    }
};

// Emission-absorption with pre-integrated segments. Sample k closes the segment from sample k-1
// (from the entry point for k = 0, at its own value) and the last sample opens the one to the
// exit point, so the segments tile [t0, t1] and a constant medium integrates exactly at any
// step. Gradient, labels and shading are taken at the sample closing the segment.
template <typename T, class S, class L>
SURLENS_HD SURLENS_INLINE void MarchPreintegrated(const FrameParams<T>& P, const S& vol,
                                                  const L& labels, const RaySpan<T>& r,
                                                  RayResult<T>* out) {
    const V3<T> o = r.o, d = r.d;
    const T t0 = r.t0, t1 = r.t1, step = r.step;
    const int count = r.count;
    V3<T> acc{T(0), T(0), T(0)};
    T alpha = T(0);
    const int n = P.tf.size;
    // Table coordinate; far beyond the table the TF is constant: bounded, no overflow.
    const T lim = T(1e6);
    const auto coord = [&P, n, lim](T s) {
        return Clamp(s * static_cast<T>(P.tf.scale) + static_cast<T>(P.tf.offset), -lim,
                     static_cast<T>(n - 1) + lim);
    };
    T xprev = T(0);
    PreintPoint<T> pprev{};
    // have_prev: sample k-1 was taken (not skipped); prev_nan: it was NaN (transparent);
    // prev_invisible: its skip-grid block is invisible. A block is skipped only where the
    // segment into it starts in an invisible block too: both ends of such a segment lie in
    // neighbouring invisible blocks, whose value ranges overlap, so every value between them
    // is invisible and the segment adds nothing. The segment out of a skipped run is
    // integrated from the sample before it, taken again.
    bool have_prev = false, prev_nan = false, prev_invisible = false, done = false;
    int visible_until = 0;
    for (int k = 0; k < count && !done; ++k) {
        const T t = r.At(k);
        const V3<T> p = o + d * t;
        if (r.skipping) {
            bool here_invisible = false;
            const auto skip_here = [&](int b) {
                here_invisible = !P.skip.visible[b];
                return here_invisible && (!have_prev || prev_invisible);
            };
            if (r.SkipInvisible(P.skip, p, skip_here, &k, &out->skipped, &visible_until)) {
                have_prev = false;
                continue;
            }
            prev_invisible = here_invisible;
        }
        const T s = vol.Sample(p);
        ++out->samples;
        if (k > 0 && !have_prev) {
            const T sp = vol.Sample(o + d * r.At(k - 1));
            ++out->samples;
            prev_nan = !(sp == sp);
            if (!prev_nan) {
                xprev = coord(sp);
                pprev = PreintPrefix(P.preint, n, xprev);
            }
        }
        const bool front_ok = k == 0 || !prev_nan;
        have_prev = true;
        prev_nan = !(s == s);
        if (prev_nan) continue;  // NaN voxels are transparent: both segments at this sample
        const T xs = coord(s);
        const PreintPoint<T> ps = PreintPrefix(P.preint, n, xs);
        const T xf = k == 0 ? xs : xprev;
        const PreintPoint<T> pf = k == 0 ? ps : pprev;
        xprev = xs;
        pprev = ps;
        // Segment 0 ends here, segment 1 (the last sample's) runs on to the exit point.
        const T len[2] = {front_ok ? (k == 0 ? t - t0 : step) : T(0),
                          k == count - 1 ? t1 - t : T(0)};
        V4<T> mean[2] = {{T(0), T(0), T(0), T(0)}, {T(0), T(0), T(0), T(0)}};
        if (len[0] > T(0)) mean[0] = PreintMean(P.preint, n, xf, xs, pf, ps);
        if (len[1] > T(0)) mean[1] = PreintIntegrand(P.preint, n, xs);
        if (!(mean[0].x > T(0)) && !(mean[1].x > T(0))) continue;
        // Gradient (shading, gradient opacity) and labels where the segment deposits its
        // opacity: the constant first and last segments at this sample; a segment between two
        // samples at its opacity-weighted centre (its middle with gradient opacity, which
        // must be known before its opacity).
        for (int part = 0; part < 2 && !done; ++part) {
            if (!(len[part] > T(0)) || !(mean[part].x > T(0))) continue;
            const bool between = part == 0 && k > 0;
            const T ratio = P.step_ratio * len[part] / step;
            const T stop = (P.early_termination - alpha) / (T(1) - alpha);
            T where = T(0.5), gscale = T(1);
            V3<T> g{T(0), T(0), T(0)};
            V3<T> at = p;
            if (P.grad_opacity.a) {
                if (between) at = o + d * (t - step * T(0.5));
                g = Gradient(vol, P.geom.world_to_index, at);
                const T gm = Length(g) * Abs(P.slope);
                gscale = IsFinite(gm) ? LookupGradOpacity(P.grad_opacity, gm) : T(0);
                if (!(gscale > T(0))) continue;
            }
            V3<T> rgb;  // the segment's mean colour
            const T as = PreintSegment(P.preint, n, part == 0 ? xf : xs, xs, part == 0 ? pf : ps,
                                       ps, mean[part], ratio, gscale, stop, &rgb, &where);
            if (!(as > T(0))) continue;
            if (between && !P.grad_opacity.a) at = o + d * (t - step * (T(1) - where));
            if (P.label_mode == kLabelsOverlay) rgb = OverlayLabel(P, labels, at, rgb);
            if (P.shade) {
                if (!P.grad_opacity.a) g = Gradient(vol, P.geom.world_to_index, at);
                rgb = Shade(rgb, g, r.light, P.material, P.flat_gradient);
            }
            const T w = (T(1) - alpha) * as;
            acc = acc + rgb * w;
            if (alpha < T(kPickAlpha) && alpha + w >= T(kPickAlpha)) out->depth = t;
            alpha += w;
            done = alpha >= P.early_termination;
        }
    }
    out->rgba = {acc.x, acc.y, acc.z, alpha};
}

// Emission-absorption, one classified sample per step (post-classification).
template <typename T, class S, class L>
SURLENS_HD SURLENS_INLINE void MarchComposite(const FrameParams<T>& P, const S& vol,
                                              const L& labels, const RaySpan<T>& r,
                                              RayResult<T>* out) {
    const auto invisible = [&P](int b) { return !P.skip.visible[b]; };
    V3<T> acc{T(0), T(0), T(0)};
    T alpha = T(0);
    int visible_until = 0;
    for (int k = 0; k < r.count; ++k) {
        const T t = r.At(k);
        const V3<T> p = r.o + r.d * t;
        if (r.skipping && r.SkipInvisible(P.skip, p, invisible, &k, &out->skipped, &visible_until))
            continue;
        const T s = vol.Sample(p);
        ++out->samples;
        if (!(s == s)) continue;  // NaN voxels are transparent
        const TfCoord<T> at = TfAt(P.tf, s);
        const V4<T> c = LookupTfAt(P.tf, at);
        T a = c.w;
        if (!(a > T(0))) continue;
        V3<T> rgb{c.x, c.y, c.z};
        if (P.label_mode == kLabelsOverlay) rgb = OverlayLabel(P, labels, p, rgb);
        if (P.shade || P.grad_opacity.a) {
            const V3<T> g = Gradient(vol, P.geom.world_to_index, p);
            if (P.grad_opacity.a) {
                const T gm = Length(g) * Abs(P.slope);
                a *= IsFinite(gm) ? LookupGradOpacity(P.grad_opacity, gm) : T(0);
                if (!(a > T(0))) continue;
            }
            if (P.shade) rgb = Shade(rgb, g, r.light, P.material, P.flat_gradient);
        }
        // Each sample stands for the segment around it; the first and last segments reach
        // the entry and exit points, so a constant medium integrates exactly at any step.
        T as;
        if (k == 0 || k == r.count - 1) {
            const T lo = k == 0 ? r.t0 : Max(r.t0, t - r.step * T(0.5));
            const T hi = k == r.count - 1 ? r.t1 : Min(r.t1, t + r.step * T(0.5));
            as = CorrectOpacity(a, P.step_ratio * (hi - lo) / r.step);
        } else if (P.tf.alpha_step && !P.grad_opacity.a) {
            // Interior sample, opacity from the TF alone: the table already holds
            // 1 - (1 - a)^step_ratio per entry.
            as = LookupAlphaStepAt(P.tf, at);
        } else {
            as = CorrectOpacity(a, P.step_ratio);
        }
        const T w = (T(1) - alpha) * as;
        acc = acc + rgb * w;
        if (alpha < T(kPickAlpha) && alpha + w >= T(kPickAlpha)) out->depth = t;
        alpha += w;
        if (alpha >= P.early_termination) break;
    }
    out->rgba = {acc.x, acc.y, acc.z, alpha};
}

// First crossing of the iso-value, refined by bisection; a ray that starts inside shows the cut.
template <typename T, class S>
SURLENS_HD SURLENS_INLINE void MarchIso(const FrameParams<T>& P, const S& vol, const RaySpan<T>& r,
                                        RayResult<T>* out) {
    const auto invisible = [&P](int b) { return !P.skip.visible[b]; };
    const V3<T> o = r.o, d = r.d;
    const T step = r.step;
    T prev = T(0);
    bool have_prev = false;
    int visible_until = 0;
    for (int k = 0; k < r.count; ++k) {
        const T t = r.At(k);
        const V3<T> p = o + d * t;
        if (r.skipping &&
            r.SkipInvisible(P.skip, p, invisible, &k, &out->skipped, &visible_until)) {
            have_prev = false;
            continue;
        }
        T s = vol.Sample(p);
        ++out->samples;
        if (!(s == s)) {
            have_prev = false;
            continue;
        }
        if (!have_prev && k > 0) {
            // Resuming after a skip or a NaN: the crossing may lie just behind this sample.
            prev = vol.Sample(o + d * (t - step));
            have_prev = prev == prev;
        }
        const bool inside = s >= P.iso_value;
        if (have_prev && inside != (prev >= P.iso_value)) {
            // Bisection between the previous sample and this one.
            T ta = t - step, tb = t;
            const bool a_inside = prev >= P.iso_value;
            for (int it = 0; it < 12; ++it) {
                const T tm = (ta + tb) * T(0.5);
                const T sm = vol.Sample(o + d * tm);
                if ((sm >= P.iso_value) == a_inside) {
                    ta = tm;
                } else {
                    tb = tm;
                }
            }
            const V3<T> ph = o + d * ((ta + tb) * T(0.5));
            const V4<T> c = LookupTf(P.tf, P.iso_value);
            V3<T> rgb{c.x, c.y, c.z};
            if (P.shade)
                rgb = Shade(rgb, Gradient(vol, P.geom.world_to_index, ph), r.light, P.material,
                            P.flat_gradient);
            out->rgba = {rgb.x, rgb.y, rgb.z, T(1)};
            out->depth = (ta + tb) * T(0.5);
            return;
        }
        if (k == 0 && inside) {
            // The ray starts inside the surface (camera or clip plane cuts it): show the cut.
            const V4<T> c = LookupTf(P.tf, P.iso_value);
            out->rgba = {c.x, c.y, c.z, T(1)};
            out->depth = r.t0;
            return;
        }
        prev = s;
        have_prev = true;
    }
}

// MIP, MinIP and average intensity.
template <typename T, class S>
SURLENS_HD SURLENS_INLINE void MarchProjection(const FrameParams<T>& P, const S& vol,
                                               const RaySpan<T>& r, RayResult<T>* out) {
    const bool is_max = P.blend == kBlendMip;
    const bool is_min = P.blend == kBlendMinip;
    T best = is_max ? T(-1e38) : T(1e38);
    T best_t = T(-1);
    T sum = T(0);
    int n = 0;
    for (int k = 0; k < r.count; ++k) {
        const T t = r.At(k);
        const V3<T> p = r.o + r.d * t;
        // A block that cannot beat the current extreme is skipped.
        const auto no_better = [&](int b) {
            return (is_max && static_cast<T>(P.skip.minmax[2 * b + 1]) <= best) ||
                   (is_min && static_cast<T>(P.skip.minmax[2 * b]) >= best);
        };
        if (P.skip.minmax && (is_max || is_min) && n > 0 &&
            r.SkipAhead(P.skip, p, no_better, &k, &out->skipped)) {
            continue;
        }
        const T s = vol.Sample(p);
        ++out->samples;
        if (!(s == s)) continue;
        ++n;
        if (is_max) {
            if (s > best) best_t = t;
            best = Max(best, s);
        } else if (is_min) {
            if (s < best) best_t = t;
            best = Min(best, s);
        } else {
            sum += s;
        }
    }
    if (n == 0) return;
    out->depth = (is_max || is_min) ? best_t : (r.t0 + r.t1) * T(0.5);
    const T v = (is_max || is_min) ? best : sum / static_cast<T>(n);
    const V4<T> c = LookupTf(P.tf, v);
    const T a = Clamp(c.w, T(0), T(1));
    out->rgba = {c.x * a, c.y * a, c.z * a, a};
}

// Marches one ray: clips it, then hands it to its blend family. `vol` samples the intensity (or
// label) volume, `labels` the overlay labels. To add a blend mode: a March* function above and a
// case here (the rest of the checklist is in docs/ARCHITECTURE.md, "Where do I add…").
template <typename T, class S, class L>
SURLENS_HD SURLENS_HOST_INLINE RayResult<T> MarchRay(const FrameParams<T>& P, const S& vol,
                                                     const L& labels, V3<T> ro, V3<T> rd,
                                                     T jitter) {
    RayResult<T> out{{T(0), T(0), T(0), T(0)}, 0u, 0u, T(-1)};
    RaySpan<T> r;
    r.o = P.geom.world_to_index * (ro - P.geom.origin);
    r.d = P.geom.world_to_index * rd;
    r.t0 = P.camera.near_mm;
    r.t1 = P.camera.far_mm;
    if (!ClipRay(P, r.o, r.d, &r.t0, &r.t1)) return out;
    r.step = P.step_mm;
    r.jitter = jitter;
    const T span = (r.t1 - r.t0) / r.step - jitter;
    if (span < T(0)) {
        // A chord shorter than jitter x step holds no jittered sample: one sample at its middle
        // stands for the whole chord (the end segments are weighted by their length), so a
        // structure thinner than a step does not vanish at random pixels (docs/ACCURACY.md 6.5).
        if (!(r.t1 > r.t0)) return out;
        r.jitter = (r.t1 - r.t0) / (T(2) * r.step);
        r.count = 1;
    } else {
        r.count = static_cast<int>(Floor(span)) + 1;
    }
    r.skipping = P.skip.visible != nullptr;
    r.light = MakeRayLight(-P.camera.forward, -rd);  // headlight

    switch (P.blend) {
        case kBlendComposite:
            if (P.preint.table) {
                MarchPreintegrated(P, vol, labels, r, &out);
            } else {
                MarchComposite(P, vol, labels, r, &out);
            }
            break;
        case kBlendIso:
            MarchIso(P, vol, r, &out);
            break;
        default:
            MarchProjection(P, vol, r, &out);
            break;
    }
    return out;
}

// One pixel: camera ray, jitter, march.
template <typename T, class S, class L>
SURLENS_HD SURLENS_INLINE RayResult<T> RenderPixel(const FrameParams<T>& P, const S& vol,
                                                   const L& labels, int px, int py) {
    V3<T> ro, rd;
    CameraRay(P.camera, px, py, P.width, P.height, &ro, &rd);
    const T j = P.jitter ? static_cast<T>(PixelJitter(static_cast<std::uint32_t>(px),
                                                      static_cast<std::uint32_t>(py)))
                         : T(0);
    return MarchRay(P, vol, labels, ro, rd, j);
}

// Red-cyan anaglyph of two eyes' pixels (8-bit RGBA): red from the left eye's luminance,
// green and blue from the right eye.
SURLENS_HD SURLENS_INLINE void AnaglyphPixel(const std::uint8_t* left, const std::uint8_t* right,
                                             std::uint8_t* out) {
    const float lum = 0.299f * left[0] + 0.587f * left[1] + 0.114f * left[2];
    out[0] = static_cast<std::uint8_t>(lum + 0.5f > 255.f ? 255.f : lum + 0.5f);
    out[1] = right[1];
    out[2] = right[2];
    out[3] = left[3] > right[3] ? left[3] : right[3];
}

}  // namespace surlens::core
