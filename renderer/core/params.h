// Everything one frame's ray march reads, as plain structs of values and raw pointers, valid on
// the host and (with device pointers) on the GPU. The domain layer builds them once per frame
// (renderer/frame_plan.h); backends only supply a sampler and a loop over pixels.
//
// Buffer formats shared with the GPU:
//   TfView.rgba       float4[size]       colour (linear, not premultiplied) and opacity per unit
//                                        distance; entry e covers stored value (e - offset) / scale
//   TfView.alpha_step float[size]        optional: 1 - (1 - rgba.w)^step_ratio, same entries
//   PreintView.table  float4[3*size]     optional (pre-integration): per entry e of TfView,
//                                        [3e] + [3e+1] the integral from entry 0 to entry e of
//                                        (tau, tau r, tau g, tau b) as a float pair (hi + lo),
//                                        [3e+2] the integral over [e, e+1] (entry units);
//                                        tau = -ln(1 - a): extinction per unit distance
//   GradOpacityView.a float[size]        opacity factor; entry e covers |grad| = e / scale
//   LabelView.rgba    float4[count]      colour and opacity per label value (0 .. count-1)
//   SkipGridView      uint8 visible[bx*by*bz]      1: the block may contribute under this TF
//                     float2 minmax[bx*by*bz]      stored-value range of the block (incl. its
//                                                  +1 border voxels, the trilinear support)
//   block b covers index coordinates [b*block, (b+1)*block] on each axis; x fastest.
#pragma once

#include <cstdint>

#include "renderer/core/vec.h"

namespace surlens::core {

enum Blend : int {
    kBlendComposite = 0,
    kBlendMip = 1,
    kBlendMinip = 2,
    kBlendAverage = 3,
    kBlendIso = 4
};

enum LabelMode : int { kLabelsNone = 0, kLabelsOverlay = 1 };

template <typename T>
struct RayCamera {
    V3<T> eye;    // perspective: centre of projection; orthographic: centre of the view plane
    V3<T> right;  // unit vectors, world (LPS mm)
    V3<T> up;
    V3<T> forward;
    T half_w;  // perspective: tan(half horizontal angle); orthographic: half width in mm
    T half_h;
    T near_mm;  // ray distance limits from the eye (orthographic: from the view plane)
    T far_mm;
    int ortho;
};

template <typename T>
struct VolumeGeom {
    M3<T> world_to_index;  // inverse of (axes * diag(spacing))
    V3<T> origin;          // world position of voxel (0,0,0)
    int nx, ny, nz;
};

struct TfView {
    const V4<float>* rgba;
    const float* alpha_step;  // optional: opacity corrected for one full step, per entry
    int size;
    float scale;
    float offset;
};

// Pre-integrated classification: prefix integrals of the table's extinction and extinction-
// weighted colour over the table coordinate x = value * tf.scale + tf.offset (the TfView's
// entries, linear between them), so the integral over any value interval is a difference of two
// lookups. Kept as a float pair (hi + lo) per entry: differences of large prefixes keep the
// precision of the difference, not of the prefix.
struct PreintView {
    const V4<float>* table;  // nullptr: post-classification
    V4<float> below, above;  // the integrand beyond entry 0 and entry size-1 (the TF is constant)
};

struct GradOpacityView {
    const float* a;  // nullptr: gradient opacity off
    int size;
    float scale;
};

struct LabelView {
    const V4<float>* rgba;
    int count;
};

struct SkipGridView {
    const std::uint8_t* visible;  // nullptr: no empty-space skipping
    const float* minmax;          // 2 floats per block
    int bx, by, bz;
    int block;
};

// Visibility of skip-grid block b under this frame's classification (1: it may contribute).
// Composite: some table entry that trilinear interpolation over the block's value range touches has
// non-zero opacity; next_visible[e] is the first entry >= e with opacity > 0 (tf.size when none),
// so the test is O(1). Isosurface: the block's range holds the iso value. Backends fill
// SkipGridView.visible with it: the CPU on the host, the GPU in a kernel, from the same code.
SURLENS_HD inline std::uint8_t BlockVisible(const float* minmax, int b, int blend, const TfView& tf,
                                            const int* next_visible, float iso_value) {
    const float bmin = minmax[2 * b], bmax = minmax[2 * b + 1];
    if (blend == kBlendIso) return bmin <= iso_value && bmax >= iso_value ? 1 : 0;
    const float xa = bmin * tf.scale + tf.offset, xb = bmax * tf.scale + tf.offset;
    const int n = tf.size;
    // Clamp in float before converting: a huge range must not overflow the int conversion.
    const int ea = static_cast<int>(Floor(Clamp(xa, 0.f, static_cast<float>(n - 1))));
    const int eb = static_cast<int>(Ceil(Clamp(xb, 0.f, static_cast<float>(n - 1))));
    return next_visible[ea] <= eb ? 1 : 0;
}

template <typename T>
struct Material {
    T ambient, diffuse, specular, power;
};

template <typename T>
struct FrameParams {
    RayCamera<T> camera;
    VolumeGeom<T> geom;
    V3<T> crop_lo, crop_hi;  // index space, inside [0, n-1]
    V4<T> planes[6];         // index space: keep where dot(n, p) + w >= 0
    int plane_count;
    TfView tf;
    PreintView preint;  // composite: pre-integration when preint.table is set
    GradOpacityView grad_opacity;
    LabelView labels;
    int label_mode;
    SkipGridView skip;
    Material<T> material;
    int shade;
    int blend;
    T step_mm;
    T step_ratio;         // step_mm / opacity unit distance
    T early_termination;  // stop compositing when accumulated opacity reaches this
    T iso_value;          // stored units
    T slope;              // stored -> real units (for gradient magnitudes)
    // Gradient magnitude (stored units per mm) below which a normal means nothing: Shade() gives
    // the unshaded colour there and fades shading in up to twice this (near-flat noise must not
    // turn normals at random). BuildFramePlan sets it relative to the TF table's value range.
    T flat_gradient;
    int jitter;
    int width, height;  // pixels of the rendered image
};

}  // namespace surlens::core
