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
};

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
SURLENS_HD SURLENS_INLINE void CameraRay(const RayCamera<T>& c, int px, int py, int w, int h,
                                         V3<T>* origin, V3<T>* dir) {
    const T sx = (T(2) * (static_cast<T>(px) + T(0.5)) / static_cast<T>(w) - T(1)) * c.half_w;
    const T sy = (T(1) - T(2) * (static_cast<T>(py) + T(0.5)) / static_cast<T>(h)) * c.half_h;
    if (c.ortho) {
        *origin = c.eye + c.right * sx + c.up * sy;
        *dir = c.forward;
    } else {
        *origin = c.eye;
        *dir = Normalize(c.forward + c.right * sx + c.up * sy);
    }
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

// Transfer-function lookup with linear interpolation between table entries.
template <typename T>
SURLENS_HD SURLENS_INLINE V4<T> LookupTf(const TfView& tf, T s) {
    T x = s * static_cast<T>(tf.scale) + static_cast<T>(tf.offset);
    x = Clamp(x, T(0), static_cast<T>(tf.size - 1));
    const int i = Min(static_cast<int>(x), tf.size - 2 < 0 ? 0 : tf.size - 2);
    const T f = tf.size > 1 ? x - static_cast<T>(i) : T(0);
    const V4<float> a = tf.rgba[i];
    const V4<float> b = tf.rgba[tf.size > 1 ? i + 1 : i];
    return {static_cast<T>(a.x) + (static_cast<T>(b.x) - static_cast<T>(a.x)) * f,
            static_cast<T>(a.y) + (static_cast<T>(b.y) - static_cast<T>(a.y)) * f,
            static_cast<T>(a.z) + (static_cast<T>(b.z) - static_cast<T>(a.z)) * f,
            static_cast<T>(a.w) + (static_cast<T>(b.w) - static_cast<T>(a.w)) * f};
}

// Linear interpolation in a float table at fractional index x (clamped).
template <typename T>
SURLENS_HD SURLENS_INLINE T LookupScalar(const float* table, int size, T x) {
    x = Clamp(x, T(0), static_cast<T>(size - 1));
    const int i = Min(static_cast<int>(x), size - 2 < 0 ? 0 : size - 2);
    const T f = size > 1 ? x - static_cast<T>(i) : T(0);
    const T a = static_cast<T>(table[i]);
    const T b = static_cast<T>(table[size > 1 ? i + 1 : i]);
    return a + (b - a) * f;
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

// Blinn-Phong with a headlight, two-sided: colour * (ka + kd N.L) + ks (N.H)^p.
// Returns the unshaded colour where the gradient vanishes or is not finite.
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> Shade(V3<T> colour, V3<T> grad, V3<T> to_light, V3<T> to_eye,
                                      const Material<T>& m) {
    const T len = Length(grad);
    if (!(len > T(1e-6)) || !IsFinite(len)) return colour;
    V3<T> n = grad * (T(-1) / len);     // normals point from high to low values
    if (Dot(n, to_eye) < T(0)) n = -n;  // two-sided lighting
    const T ndl = Dot(n, to_light);
    const T diffuse = ndl > T(0) ? ndl : T(0);
    T spec = T(0);
    if (ndl > T(0) && m.specular > T(0)) {
        const V3<T> hv = Normalize(to_light + to_eye);
        const T ndh = Dot(n, hv);
        if (ndh > T(0)) spec = m.specular * PowSpecular(ndh, m.power);
    }
    const T k = m.ambient + m.diffuse * diffuse;
    return V3<T>{colour.x * k + spec, colour.y * k + spec, colour.z * k + spec};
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
// before the first one past that block (the loop's ++k lands there), counts the skipped samples
// and returns true.
template <typename T, class Pred>
SURLENS_HD SURLENS_INLINE bool SkipBlockAhead(const SkipGridView& g, V3<T> o, V3<T> d, V3<T> p,
                                              T t0, T step, T jitter, int count, Pred skip_block,
                                              int* k, std::uint32_t* skipped) {
    int bx, by, bz;
    const int b = SkipBlock(g, p, &bx, &by, &bz);
    if (!skip_block(b)) return false;
    const T te = BlockExit(g, o, d, bx, by, bz);
    const int next = static_cast<int>(Ceil((te - t0) / step - jitter));
    const int nk = next > *k + 1 ? next : *k + 1;
    *skipped += static_cast<std::uint32_t>(Min(nk, count) - *k);
    *k = nk - 1;
    return true;
}

// Marches one ray. `vol` samples the intensity (or label) volume, `labels` the overlay labels.
template <typename T, class S, class L>
SURLENS_HD RayResult<T> MarchRay(const FrameParams<T>& P, const S& vol, const L& labels, V3<T> ro,
                                 V3<T> rd, T jitter) {
    RayResult<T> out{{T(0), T(0), T(0), T(0)}, 0u, 0u};
    const V3<T> o = P.geom.world_to_index * (ro - P.geom.origin);
    const V3<T> d = P.geom.world_to_index * rd;
    T t0 = P.camera.near_mm, t1 = P.camera.far_mm;
    if (!ClipRay(P, o, d, &t0, &t1)) return out;

    const T step = P.step_mm;
    const T span = (t1 - t0) / step - jitter;
    if (span < T(0)) return out;
    const int count = static_cast<int>(Floor(span)) + 1;
    const bool skipping = P.skip.visible != nullptr;
    const V3<T> to_eye = -rd;
    const V3<T> to_light = -P.camera.forward;  // headlight
    const auto invisible = [&P](int b) { return !P.skip.visible[b]; };

    if (P.blend == kBlendComposite) {
        V3<T> acc{T(0), T(0), T(0)};
        T alpha = T(0);
        for (int k = 0; k < count; ++k) {
            const T t = t0 + (static_cast<T>(k) + jitter) * step;
            const V3<T> p = o + d * t;
            if (skipping && SkipBlockAhead(P.skip, o, d, p, t0, step, jitter, count, invisible, &k,
                                           &out.skipped)) {
                continue;
            }
            const T s = vol.Sample(p);
            ++out.samples;
            if (!(s == s)) continue;  // NaN voxels are transparent
            const V4<T> c = LookupTf(P.tf, s);
            T a = c.w;
            if (!(a > T(0))) continue;
            V3<T> rgb{c.x, c.y, c.z};
            if (P.label_mode == kLabelsOverlay) {
                const int label = static_cast<int>(labels.Nearest(p));
                if (label > 0 && label < P.labels.count) {
                    const V4<float> lc = P.labels.rgba[label];
                    const T w = static_cast<T>(lc.w);
                    rgb = V3<T>{rgb.x + (static_cast<T>(lc.x) - rgb.x) * w,
                                rgb.y + (static_cast<T>(lc.y) - rgb.y) * w,
                                rgb.z + (static_cast<T>(lc.z) - rgb.z) * w};
                }
            }
            if (P.shade || P.grad_opacity.a) {
                const V3<T> g = Gradient(vol, P.geom.world_to_index, p);
                if (P.grad_opacity.a) {
                    const T gm = Length(g) * Abs(P.slope);
                    a *= IsFinite(gm) ? LookupGradOpacity(P.grad_opacity, gm) : T(0);
                    if (!(a > T(0))) continue;
                }
                if (P.shade) rgb = Shade(rgb, g, to_light, to_eye, P.material);
            }
            // Each sample stands for the segment around it; the first and last segments reach
            // the entry and exit points, so a constant medium integrates exactly at any step.
            T as;
            if (k == 0 || k == count - 1) {
                const T lo = k == 0 ? t0 : Max(t0, t - step * T(0.5));
                const T hi = k == count - 1 ? t1 : Min(t1, t + step * T(0.5));
                as = CorrectOpacity(a, P.step_ratio * (hi - lo) / step);
            } else if (P.tf.alpha_step && !P.grad_opacity.a) {
                // Interior sample, opacity from the TF alone: the table already holds
                // 1 - (1 - a)^step_ratio per entry.
                as = LookupScalar<T>(P.tf.alpha_step, P.tf.size,
                                     s * static_cast<T>(P.tf.scale) + static_cast<T>(P.tf.offset));
            } else {
                as = CorrectOpacity(a, P.step_ratio);
            }
            const T w = (T(1) - alpha) * as;
            acc = acc + rgb * w;
            alpha += w;
            if (alpha >= P.early_termination) break;
        }
        out.rgba = {acc.x, acc.y, acc.z, alpha};
        return out;
    }

    if (P.blend == kBlendIso) {
        T prev = T(0);
        bool have_prev = false;
        for (int k = 0; k < count; ++k) {
            const T t = t0 + (static_cast<T>(k) + jitter) * step;
            const V3<T> p = o + d * t;
            if (skipping && SkipBlockAhead(P.skip, o, d, p, t0, step, jitter, count, invisible, &k,
                                           &out.skipped)) {
                have_prev = false;
                continue;
            }
            T s = vol.Sample(p);
            ++out.samples;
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
                    rgb = Shade(rgb, Gradient(vol, P.geom.world_to_index, ph), to_light, to_eye,
                                P.material);
                out.rgba = {rgb.x, rgb.y, rgb.z, T(1)};
                return out;
            }
            if (k == 0 && inside) {
                // The ray starts inside the surface (camera or clip plane cuts it): show the cut.
                const V4<T> c = LookupTf(P.tf, P.iso_value);
                out.rgba = {c.x, c.y, c.z, T(1)};
                return out;
            }
            prev = s;
            have_prev = true;
        }
        return out;
    }

    // MIP, MinIP and average intensity.
    const bool is_max = P.blend == kBlendMip;
    const bool is_min = P.blend == kBlendMinip;
    T best = is_max ? T(-1e38) : T(1e38);
    T sum = T(0);
    int n = 0;
    for (int k = 0; k < count; ++k) {
        const T t = t0 + (static_cast<T>(k) + jitter) * step;
        const V3<T> p = o + d * t;
        // A block that cannot beat the current extreme is skipped.
        const auto no_better = [&](int b) {
            return (is_max && static_cast<T>(P.skip.minmax[2 * b + 1]) <= best) ||
                   (is_min && static_cast<T>(P.skip.minmax[2 * b]) >= best);
        };
        if (P.skip.minmax && (is_max || is_min) && n > 0 &&
            SkipBlockAhead(P.skip, o, d, p, t0, step, jitter, count, no_better, &k, &out.skipped)) {
            continue;
        }
        const T s = vol.Sample(p);
        ++out.samples;
        if (!(s == s)) continue;
        ++n;
        if (is_max) {
            best = Max(best, s);
        } else if (is_min) {
            best = Min(best, s);
        } else {
            sum += s;
        }
    }
    if (n == 0) return out;
    const T v = (is_max || is_min) ? best : sum / static_cast<T>(n);
    const V4<T> c = LookupTf(P.tf, v);
    const T a = Clamp(c.w, T(0), T(1));
    out.rgba = {c.x * a, c.y * a, c.z * a, a};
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
