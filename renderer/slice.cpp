#include "renderer/slice.h"

#include <algorithm>
#include <cmath>

#include "renderer/core/sampler.h"
#include "renderer/error.h"
#include "renderer/histogram.h"
#include "renderer/vec3.h"

namespace surlens {

namespace {

using vec3::Cross;
using vec3::Dot;
using vec3::Unit;

template <typename S>
double SampleReal(const Volume& v, double i, double j, double k) {
    const core::GridSampler<S, double> g{v.As<S>(), static_cast<int>(v.dims[0]),
                                         static_cast<int>(v.dims[1]), static_cast<int>(v.dims[2])};
    return g.Sample(core::V3<double>{i, j, k}) * v.slope + v.intercept;
}

double SampleAt(const Volume& v, double i, double j, double k) {
    return VisitScalarType(v.type,
                           [&](auto zero) { return SampleReal<decltype(zero)>(v, i, j, k); });
}

// World -> fractional index: inverse of origin + axes * spacing * ijk.
struct IndexMap {
    double m[9];
    Vec3d origin;
    explicit IndexMap(const Volume& v) : origin(v.origin) {
        double a[9];
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) a[r * 3 + c] = v.axes[c][r] * v.spacing[c];
        }
        const double A = a[4] * a[8] - a[5] * a[7], B = -(a[3] * a[8] - a[5] * a[6]),
                     C = a[3] * a[7] - a[4] * a[6];
        const double s = 1.0 / (a[0] * A + a[1] * B + a[2] * C);
        const double inv[9] = {
            A * s, -(a[1] * a[8] - a[2] * a[7]) * s, (a[1] * a[5] - a[2] * a[4]) * s,
            B * s, (a[0] * a[8] - a[2] * a[6]) * s,  -(a[0] * a[5] - a[2] * a[3]) * s,
            C * s, -(a[0] * a[7] - a[1] * a[6]) * s, (a[0] * a[4] - a[1] * a[3]) * s};
        std::copy(inv, inv + 9, m);
    }
    Vec3d operator()(const Vec3d& p) const {
        return Linear({p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]});
    }
    // A patient-space displacement in index units.
    Vec3d Linear(const Vec3d& d) const {
        return {m[0] * d[0] + m[1] * d[1] + m[2] * d[2], m[3] * d[0] + m[4] * d[1] + m[5] * d[2],
                m[6] * d[0] + m[7] * d[1] + m[8] * d[2]};
    }
};

bool InFootprint(const Volume& v, const Vec3d& ijk) {
    for (int a = 0; a < 3; ++a) {
        if (!(ijk[a] >= -0.5 && ijk[a] <= static_cast<double>(v.dims[a]) - 0.5)) return false;
    }
    return true;
}

}  // namespace

SlicePlane StandardSlicePlane(const Volume& v, SliceOrientation o, const Vec3d* centre) {
    const Bounds b = VolumeBounds(v);
    SlicePlane p;
    p.centre = centre ? *centre : b.Centre();
    double w = 0, h = 0;
    const Vec3d ext{b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]};
    switch (o) {
        case SliceOrientation::kAxial:
            p.right = {1, 0, 0};
            p.up = {0, -1, 0};
            w = ext[0];
            h = ext[1];
            break;
        case SliceOrientation::kCoronal:
            p.right = {1, 0, 0};
            p.up = {0, 0, 1};
            w = ext[0];
            h = ext[2];
            break;
        case SliceOrientation::kSagittal:
        case SliceOrientation::kOblique:
            p.right = {0, 1, 0};
            p.up = {0, 0, 1};
            w = ext[1];
            h = ext[2];
            break;
    }
    p.fov_mm = std::max({w, h, 1.0}) * 1.02;
    return p;
}

SlicePlane ObliqueSlicePlane(const Volume& v, const Vec3d& centre, const Vec3d& normal,
                             const Vec3d& up) {
    const Vec3d n = Unit(normal);
    if (Dot(n, n) < 0.5)
        Fail(ErrorCode::kInvalidArgument, "slice: the oblique normal must be non-zero.");
    Vec3d right = Unit(Cross(up, n));
    if (Dot(right, right) < 0.5) right = Unit(Cross(Vec3d{0, 0, 1}, n));
    if (Dot(right, right) < 0.5) right = Unit(Cross(Vec3d{0, 1, 0}, n));
    SlicePlane p;
    p.centre = centre;
    p.right = right;
    p.up = Cross(n, right);
    p.fov_mm = VolumeBounds(v).Radius() * 2.0;
    return p;
}

namespace {

// Nearest voxel of a fractional index inside the footprint.
std::uint64_t NearestIndex(const Volume& v, const Vec3d& ijk) {
    std::int64_t n[3];
    for (int a = 0; a < 3; ++a) {
        n[a] = static_cast<std::int64_t>(
            std::lround(std::clamp(ijk[a], 0.0, static_cast<double>(v.dims[a] - 1))));
    }
    return static_cast<std::uint64_t>(n[0] + v.dims[0] * (n[1] + v.dims[1] * n[2]));
}

// The colour of label value `label` (real units), or nullptr for the background, a hidden label
// or a value without a colour.
const std::array<float, 4>* LabelColour(const LabelColours& colours, double label) {
    if (!(label >= 1) || label >= static_cast<double>(colours.rgba.size())) return nullptr;
    const auto& c = colours.rgba[static_cast<std::size_t>(std::lround(label))];
    return c[3] > 0 ? &c : nullptr;
}

// Walks the pane's pixels: `base(ijk, rgb)` colours a pixel inside the volume's footprint (black
// outside), then the overlay labels, when given, are blended over (nearest sampling).
template <typename Base>
Image RenderPlane(const Volume& v, const SlicePlane& plane, int width, int height,
                  const Volume* labels, const LabelColours* colours, Base&& base) {
    const IndexMap to_index(v);
    const double px = plane.fov_mm / height;
    const double nx = static_cast<double>(v.dims[0]), ny = static_cast<double>(v.dims[1]),
                 nz = static_cast<double>(v.dims[2]);
    Image img(width, height);
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            const double sx = (x + 0.5 - width / 2.0) * px, sy = (height / 2.0 - y - 0.5) * px;
            const Vec3d p{plane.centre[0] + plane.right[0] * sx + plane.up[0] * sy,
                          plane.centre[1] + plane.right[1] * sx + plane.up[1] * sy,
                          plane.centre[2] + plane.right[2] * sx + plane.up[2] * sy};
            const Vec3d ijk = to_index(p);
            std::uint8_t* out = img.Pixel(x, y);
            // Inside the voxel footprint (half a voxel beyond the border centres).
            if (ijk[0] < -0.5 || ijk[1] < -0.5 || ijk[2] < -0.5 || ijk[0] > nx - 0.5 ||
                ijk[1] > ny - 0.5 || ijk[2] > nz - 0.5) {
                out[0] = out[1] = out[2] = 0;
                out[3] = 255;
                continue;
            }
            double rgb[3] = {0, 0, 0};
            base(ijk, rgb);
            if (labels && colours) {
                const auto index = NearestIndex(*labels, ijk);
                const double label = labels->StoredAt(index) * labels->slope + labels->intercept;
                if (const auto* c = LabelColour(*colours, label)) {
                    const double a = 0.5 * (*c)[3];
                    for (int n = 0; n < 3; ++n) rgb[n] = rgb[n] * (1 - a) + (*c)[n] * a;
                }
            }
            for (int n = 0; n < 3; ++n) {
                out[n] = static_cast<std::uint8_t>(std::lround(std::clamp(rgb[n], 0.0, 1.0) * 255));
            }
            out[3] = 255;
        }
    }
    return img;
}

void CheckSliceArgs(const Volume& v, const SlicePlane& plane, int width, int height,
                    const Volume* labels) {
    CheckImageSize(width, height, "slice");
    if (!(plane.fov_mm > 0) || !std::isfinite(plane.fov_mm)) {
        Fail(ErrorCode::kInvalidArgument, "slice: the field of view must be positive.");
    }
    if (labels && labels->dims != v.dims) {
        Fail(ErrorCode::kInvalidArgument, "slice: the label volume must lie on the volume's grid.");
    }
}

}  // namespace

bool VoxelAt(const Volume& v, const Vec3d& p, std::array<std::int64_t, 3>* ijk) {
    const Vec3d f = IndexMap(v)(p);
    for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(f[a]) || f[a] < -0.5 || f[a] > static_cast<double>(v.dims[a]) - 0.5) {
            return false;
        }
    }
    for (int a = 0; a < 3; ++a) {
        (*ijk)[a] = static_cast<std::int64_t>(
            std::lround(std::clamp(f[a], 0.0, static_cast<double>(v.dims[a] - 1))));
    }
    return true;
}

Image RenderSlice(const Volume& v, const SlicePlane& plane, WindowLevel wl, int width, int height,
                  const Volume* labels, const LabelColours* colours) {
    CheckSliceArgs(v, plane, width, height, labels);
    if (!(wl.window > 0)) {
        const Histogram h = ComputeHistogram(v, 256);
        const double lo = h.Percentile(0.01), hi = h.Percentile(0.99);
        wl.window = std::max(hi - lo, 1e-6);
        wl.level = (lo + hi) / 2;
    }
    const double lo = wl.level - wl.window / 2;
    const auto grey = [&](double val, double* rgb) {
        const double g = std::isfinite(val) ? (val - lo) / wl.window : 0.0;
        rgb[0] = rgb[1] = rgb[2] = std::clamp(g, 0.0, 1.0);
    };
    if (!(plane.slab_mm > 0)) {
        return RenderPlane(
            v, plane, width, height, labels, colours,
            [&](const Vec3d& ijk, double* rgb) { grey(SampleAt(v, ijk[0], ijk[1], ijk[2]), rgb); });
    }
    const SlabSteps steps = SlabStepsFor(v, plane);
    const Vec3d dn =
        IndexMap(v).Linear({steps.normal[0] * steps.step_mm, steps.normal[1] * steps.step_mm,
                            steps.normal[2] * steps.step_mm});
    const BlendMode mode = plane.slab_mode;
    return RenderPlane(
        v, plane, width, height, labels, colours, [&](const Vec3d& ijk, double* rgb) {
            double acc = mode == BlendMode::kMinip ? HUGE_VAL
                         : mode == BlendMode::kMip ? -HUGE_VAL
                                                   : 0.0;
            int n = 0;
            for (int k = -steps.half_count; k <= steps.half_count; ++k) {
                const Vec3d q{ijk[0] + k * dn[0], ijk[1] + k * dn[1], ijk[2] + k * dn[2]};
                if (!InFootprint(v, q)) continue;
                const double val = SampleAt(v, q[0], q[1], q[2]);
                if (!std::isfinite(val)) continue;
                ++n;
                if (mode == BlendMode::kMip) {
                    acc = std::max(acc, val);
                } else if (mode == BlendMode::kMinip) {
                    acc = std::min(acc, val);
                } else {
                    acc += val;
                }
            }
            if (n == 0) return grey(NAN, rgb);
            grey(mode == BlendMode::kAverage ? acc / n : acc, rgb);
        });
}

SlabSteps SlabStepsFor(const Volume& v, const SlicePlane& plane) {
    if (!(plane.slab_mm >= 0) || plane.slab_mm > kMaxSlabMm) {
        Fail(ErrorCode::kInvalidArgument,
             "slice: the slab thickness must be 0 to " + std::to_string(int(kMaxSlabMm)) + " mm.");
    }
    if (!IsProjection(plane.slab_mode)) {
        Fail(ErrorCode::kInvalidArgument, "slice: a slab projects by MIP, MinIP or average.");
    }
    SlabSteps s;
    s.normal = Unit(Cross(plane.right, plane.up));
    // One voxel step: the spacing of the index axis most aligned with the normal (the viewer's
    // scroll step), so that an axis-aligned slab through voxel centres samples voxel centres.
    int best = 0;
    double best_dot = -1;
    for (int a = 0; a < 3; ++a) {
        const double d = std::abs(Dot(s.normal, v.axes[a]));
        if (d > best_dot) best_dot = d, best = a;
    }
    s.step_mm = v.spacing[best];
    const double half = plane.slab_mm / 2;
    if (half / s.step_mm > kMaxSlabHalfSamples) s.step_mm = half / kMaxSlabHalfSamples;
    s.half_count = static_cast<int>(std::floor(half / s.step_mm + 1e-9));
    return s;
}

Image RenderLabelSlice(const Volume& v, const SlicePlane& plane, const LabelColours& own, int width,
                       int height, const Volume* labels, const LabelColours* colours) {
    CheckSliceArgs(v, plane, width, height, labels);
    if (IsFloatType(v.type)) {
        Fail(ErrorCode::kInvalidArgument, "slice: a label volume must hold integers.");
    }
    if (plane.slab_mm > 0) {
        Fail(ErrorCode::kInvalidArgument,
             "slice: a label map is drawn by label and has no slab projection; send "
             "slabThicknessMm 0.");
    }
    return RenderPlane(
        v, plane, width, height, labels, colours, [&](const Vec3d& ijk, double* rgb) {
            const double label = v.StoredAt(NearestIndex(v, ijk)) * v.slope + v.intercept;
            if (const auto* c = LabelColour(own, label)) {
                for (int n = 0; n < 3; ++n) rgb[n] = (*c)[n] * (*c)[3];
            }
        });
}

RoiStats EllipseStats(const Volume& v, const Vec3d& centre, const Vec3d& right_in,
                      const Vec3d& up_in, double radius_right_mm, double radius_up_mm) {
    const auto finite = [](const Vec3d& a) {
        return std::isfinite(a[0]) && std::isfinite(a[1]) && std::isfinite(a[2]);
    };
    if (!finite(centre) || !finite(right_in) || !finite(up_in)) {
        Fail(ErrorCode::kInvalidArgument, "roiStats: centre, right and up must be finite.");
    }
    const double limit =
        2 * VolumeBounds(v).Radius() + 2 * std::max({v.spacing[0], v.spacing[1], v.spacing[2]});
    if (!(radius_right_mm > 0) || !(radius_up_mm > 0) || radius_right_mm > limit ||
        radius_up_mm > limit) {
        Fail(ErrorCode::kInvalidArgument,
             "roiStats: the radii must be positive and at most the volume's diagonal.");
    }
    const Vec3d right = Unit(right_in);
    const double along = Dot(up_in, right);
    const Vec3d up = Unit(
        {up_in[0] - along * right[0], up_in[1] - along * right[1], up_in[2] - along * right[2]});
    if (Dot(right, right) < 0.5 || Dot(up, up) < 0.5) {
        Fail(ErrorCode::kInvalidArgument,
             "roiStats: right and up must be non-zero and not parallel.");
    }
    const IndexMap to_index(v);
    const Vec3d f = to_index(centre);
    double min_spacing = v.spacing[0];
    for (int a = 1; a < 3; ++a) min_spacing = std::min(min_spacing, v.spacing[a]);
    // The grid along one in-plane direction: a voxel axis's spacing, on voxel centres, when the
    // direction lies along that axis; else the smallest spacing, from the ellipse's centre.
    const auto grid = [&](const Vec3d& dir, double* step, double* offset) {
        *step = min_spacing;
        *offset = 0;
        for (int a = 0; a < 3; ++a) {
            const double d = Dot(dir, v.axes[a]);
            if (std::abs(d) > 1 - 1e-6) {
                *step = v.spacing[a];
                *offset = (std::round(f[a]) - f[a]) * (d > 0 ? 1 : -1) * v.spacing[a];
            }
        }
    };
    double du = 0, u0 = 0, dv = 0, v0 = 0;
    grid(right, &du, &u0);
    grid(up, &dv, &v0);
    const double expected = M_PI * radius_right_mm * radius_up_mm / (du * dv);
    if (expected > kMaxRoiSamples) {
        Fail(ErrorCode::kInvalidArgument, "roiStats: the ellipse covers more than " +
                                              std::to_string(kMaxRoiSamples) +
                                              " voxels; draw a smaller one.");
    }
    RoiStats r;
    r.area_mm2 = M_PI * radius_right_mm * radius_up_mm;
    r.grid_right_mm = du;
    r.grid_up_mm = dv;
    double mean = 0, m2 = 0;
    const auto i0 = static_cast<std::int64_t>(std::ceil((-radius_right_mm - u0) / du - 1e-9));
    const auto i1 = static_cast<std::int64_t>(std::floor((radius_right_mm - u0) / du + 1e-9));
    const auto j0 = static_cast<std::int64_t>(std::ceil((-radius_up_mm - v0) / dv - 1e-9));
    const auto j1 = static_cast<std::int64_t>(std::floor((radius_up_mm - v0) / dv + 1e-9));
    for (std::int64_t j = j0; j <= j1; ++j) {
        const double y = v0 + static_cast<double>(j) * dv;
        for (std::int64_t i = i0; i <= i1; ++i) {
            const double x = u0 + static_cast<double>(i) * du;
            const double e = (x / radius_right_mm) * (x / radius_right_mm) +
                             (y / radius_up_mm) * (y / radius_up_mm);
            if (e > 1 + 1e-9) continue;
            const Vec3d p{centre[0] + x * right[0] + y * up[0],
                          centre[1] + x * right[1] + y * up[1],
                          centre[2] + x * right[2] + y * up[2]};
            std::array<std::int64_t, 3> ijk{};
            if (!VoxelAt(v, p, &ijk)) {
                r.partial = true;
                continue;
            }
            const double val = v.ValueAt(ijk[0], ijk[1], ijk[2]);
            ++r.samples;
            if (r.samples == 1) {
                r.min = r.max = val;
            } else {
                r.min = std::min(r.min, val);
                r.max = std::max(r.max, val);
            }
            // Welford: one pass, no cancellation.
            const double d = val - mean;
            mean += d / static_cast<double>(r.samples);
            m2 += d * (val - mean);
        }
    }
    if (r.samples > 0) {
        r.mean = mean;
        r.sd = std::sqrt(std::max(0.0, m2 / static_cast<double>(r.samples)));
    }
    return r;
}

}  // namespace surlens
