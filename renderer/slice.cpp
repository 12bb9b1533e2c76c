#include "renderer/slice.h"

#include <algorithm>
#include <cmath>

#include "renderer/core/sampler.h"
#include "renderer/error.h"
#include "renderer/histogram.h"

namespace surlens {

namespace {

Vec3d Cross(const Vec3d& a, const Vec3d& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3d Unit(const Vec3d& a) {
    const double n = std::sqrt(Dot(a, a));
    return n > 0 ? Vec3d{a[0] / n, a[1] / n, a[2] / n} : Vec3d{0, 0, 0};
}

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
        const Vec3d d{p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]};
        return {m[0] * d[0] + m[1] * d[1] + m[2] * d[2], m[3] * d[0] + m[4] * d[1] + m[5] * d[2],
                m[6] * d[0] + m[7] * d[1] + m[8] * d[2]};
    }
};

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
    return RenderPlane(v, plane, width, height, labels, colours,
                       [&](const Vec3d& ijk, double* rgb) {
                           const double val = SampleAt(v, ijk[0], ijk[1], ijk[2]);
                           const double g = std::isfinite(val) ? (val - lo) / wl.window : 0.0;
                           rgb[0] = rgb[1] = rgb[2] = std::clamp(g, 0.0, 1.0);
                       });
}

Image RenderLabelSlice(const Volume& v, const SlicePlane& plane, const LabelColours& own, int width,
                       int height, const Volume* labels, const LabelColours* colours) {
    CheckSliceArgs(v, plane, width, height, labels);
    if (IsFloatType(v.type)) {
        Fail(ErrorCode::kInvalidArgument, "slice: a label volume must hold integers.");
    }
    return RenderPlane(
        v, plane, width, height, labels, colours, [&](const Vec3d& ijk, double* rgb) {
            const double label = v.StoredAt(NearestIndex(v, ijk)) * v.slope + v.intercept;
            if (const auto* c = LabelColour(own, label)) {
                for (int n = 0; n < 3; ++n) rgb[n] = (*c)[n] * (*c)[3];
            }
        });
}

}  // namespace surlens
