// Slice panes' tools in the renderer: slab MIP/MinIP/average against brute force over the voxels,
// and ellipse ROI statistics against regions of known values, on anisotropic and oblique grids.
#include "renderer/slice.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "renderer/error.h"

namespace surlens {
namespace {

// nx x ny x nz int16 voxels with `spacing`, origin at the first voxel's centre, identity axes.
std::shared_ptr<Volume> MakeGrid(int nx, int ny, int nz, Vec3d spacing) {
    auto v = std::make_shared<Volume>();
    v->dims = {nx, ny, nz};
    v->spacing = spacing;
    v->origin = {-10, 20, -30};
    v->type = ScalarType::kI16;
    v->data.assign(v->ByteCount(), 0);
    return v;
}

void Set(Volume& v, std::int64_t i, std::int64_t j, std::int64_t k, int value) {
    auto* p = reinterpret_cast<std::int16_t*>(v.data.data());
    p[i + v.dims[0] * (j + v.dims[1] * k)] = static_cast<std::int16_t>(value);
}

// Deterministic values 0..255 (a small LCG), so that every voxel differs from its neighbours.
void FillNoise(Volume& v) {
    std::uint32_t s = 12345;
    for (std::int64_t k = 0; k < v.dims[2]; ++k) {
        for (std::int64_t j = 0; j < v.dims[1]; ++j) {
            for (std::int64_t i = 0; i < v.dims[0]; ++i) {
                s = s * 1664525u + 1013904223u;
                Set(v, i, j, k, static_cast<int>((s >> 24) & 0xff));
            }
        }
    }
}

// An axial pane whose pixel centres are the voxel centres of layer k (in-plane spacing 1 mm):
// pixel (x, y) shows voxel (x, y, k) (right along +i, up along -j, as an axial pane shows them).
SlicePlane AxialOnVoxels(const Volume& v, double k) {
    SlicePlane p;
    p.centre = v.IndexToLps(static_cast<double>(v.dims[0] - 1) / 2.0,
                            static_cast<double>(v.dims[1] - 1) / 2.0, k);
    p.right = {1, 0, 0};
    p.up = {0, -1, 0};
    p.fov_mm = static_cast<double>(v.dims[1]) * v.spacing[1];
    return p;
}

// Grey == value for values 0..255.
constexpr WindowLevel kIdentity{255, 127.5};

TEST(Slab, MipMinipAverageEqualBruteForceOverTheVoxels) {
    // Anisotropic along the normal: 2.5 mm between layers, 1 mm in plane.
    auto v = MakeGrid(24, 20, 16, {1, 1, 2.5});
    FillNoise(*v);
    const int k = 8;
    SlicePlane plane = AxialOnVoxels(*v, k);
    plane.slab_mm = 10;  // +-5 mm: layers k-2 .. k+2
    const SlabSteps steps = SlabStepsFor(*v, plane);
    EXPECT_DOUBLE_EQ(steps.step_mm, 2.5);
    EXPECT_EQ(steps.half_count, 2);
    for (BlendMode mode : {BlendMode::kMip, BlendMode::kMinip, BlendMode::kAverage}) {
        plane.slab_mode = mode;
        const Image img = RenderSlice(*v, plane, kIdentity, 24, 20);
        for (int y = 0; y < 20; ++y) {
            for (int x = 0; x < 24; ++x) {
                double mx = -1, mn = 1e9, sum = 0;
                for (int kk = k - 2; kk <= k + 2; ++kk) {
                    const double val = v->ValueAt(x, y, kk);
                    mx = std::max(mx, val);
                    mn = std::min(mn, val);
                    sum += val;
                }
                const double want = mode == BlendMode::kMip     ? mx
                                    : mode == BlendMode::kMinip ? mn
                                                                : sum / 5;
                ASSERT_NEAR(img.Pixel(x, y)[0], want, mode == BlendMode::kAverage ? 0.5 : 0.0)
                    << "mode " << static_cast<int>(mode) << " pixel " << x << "," << y;
            }
        }
    }
}

TEST(Slab, TheSlabStopsAtTheVolumeAndThinSlabsAreSlices) {
    auto v = MakeGrid(16, 16, 6, {1, 1, 2});
    FillNoise(*v);
    SlicePlane plane = AxialOnVoxels(*v, 0);  // the first layer: half the slab lies outside
    const Image thin = RenderSlice(*v, plane, kIdentity, 16, 16);
    plane.slab_mm = 1.5;  // less than a step: one sample, the slice itself
    EXPECT_EQ(RenderSlice(*v, plane, kIdentity, 16, 16).rgba, thin.rgba);
    plane.slab_mm = 8;  // +-4 mm: layers 0..2 inside (-2, -1 outside)
    const Image mip = RenderSlice(*v, plane, kIdentity, 16, 16);
    for (int y = 0; y < 16; ++y) {
        for (int x = 0; x < 16; ++x) {
            const double want =
                std::max({v->ValueAt(x, y, 0), v->ValueAt(x, y, 1), v->ValueAt(x, y, 2)});
            ASSERT_EQ(mip.Pixel(x, y)[0], want) << x << "," << y;
        }
    }
}

TEST(Slab, ObliqueSlabsBoundTheSlice) {
    auto v = MakeGrid(20, 20, 20, {1, 1.2, 1.5});
    FillNoise(*v);
    const Vec3d c = v->IndexToLps(9.5, 9.5, 9.5);
    SlicePlane plane = ObliqueSlicePlane(*v, c, {0.3, -0.5, 0.8}, {0, 0, 1});
    const Image thin = RenderSlice(*v, plane, kIdentity, 48, 48);
    plane.slab_mm = 12;
    plane.slab_mode = BlendMode::kMip;
    const Image mip = RenderSlice(*v, plane, kIdentity, 48, 48);
    plane.slab_mode = BlendMode::kMinip;
    const Image minip = RenderSlice(*v, plane, kIdentity, 48, 48);
    int brighter = 0, shown = 0;
    for (int y = 0; y < 48; ++y) {
        for (int x = 0; x < 48; ++x) {
            ASSERT_GE(mip.Pixel(x, y)[0], thin.Pixel(x, y)[0]);
            ASSERT_LE(minip.Pixel(x, y)[0], thin.Pixel(x, y)[0]);
            brighter += mip.Pixel(x, y)[0] > thin.Pixel(x, y)[0];
            shown += mip.Pixel(x, y)[0] > 0;
        }
    }
    EXPECT_GT(shown, 48 * 48 / 5);
    EXPECT_GT(brighter, shown / 2);  // the slab shows more than the plane
}

TEST(Slab, BadSlabsAreRefused) {
    auto v = MakeGrid(8, 8, 8, {1, 1, 1});
    SlicePlane plane = AxialOnVoxels(*v, 4);
    plane.slab_mm = kMaxSlabMm + 1;
    EXPECT_THROW(RenderSlice(*v, plane, kIdentity, 8, 8), Error);
    plane.slab_mm = 10;
    plane.slab_mode = BlendMode::kComposite;
    EXPECT_THROW(RenderSlice(*v, plane, kIdentity, 8, 8), Error);
    plane.slab_mode = BlendMode::kMip;
    LabelColours colours;
    colours.rgba.assign(4, {1, 0, 0, 1});
    EXPECT_THROW(RenderLabelSlice(*v, plane, colours, 8, 8), Error);
    // A thick slab with fine voxels samples at most kMaxSlabHalfSamples on each side.
    auto fine = MakeGrid(8, 8, 8, {1, 1, 0.1});
    SlicePlane thick = AxialOnVoxels(*fine, 4);
    thick.slab_mm = 300;
    EXPECT_EQ(SlabStepsFor(*fine, thick).half_count, kMaxSlabHalfSamples);
}

TEST(RoiStats, AnAxialEllipseCountsTheVoxelCentresInsideIt) {
    // Anisotropic in plane: 0.8 x 1.1 mm.
    auto v = MakeGrid(40, 30, 5, {0.8, 1.1, 3});
    FillNoise(*v);
    const int k = 2;
    const Vec3d c = v->IndexToLps(17.3, 14.6, k);  // off the voxel centres
    const double a = 9.0, b = 6.5;
    const RoiStats r = EllipseStats(*v, c, {1, 0, 0}, {0, -1, 0}, a, b);
    // Brute force: voxels of layer k whose centres are inside the ellipse.
    std::uint64_t n = 0;
    double sum = 0, sum2 = 0, mn = 1e9, mx = -1e9;
    for (int j = 0; j < 30; ++j) {
        for (int i = 0; i < 40; ++i) {
            const Vec3d p = v->IndexToLps(i, j, k);
            const double x = p[0] - c[0], y = -(p[1] - c[1]);
            if ((x / a) * (x / a) + (y / b) * (y / b) > 1) continue;
            const double val = v->ValueAt(i, j, k);
            ++n, sum += val, sum2 += val * val;
            mn = std::min(mn, val), mx = std::max(mx, val);
        }
    }
    ASSERT_GT(n, 100u);
    EXPECT_EQ(r.samples, n);
    const double count = static_cast<double>(n), mean = sum / count;
    EXPECT_NEAR(r.mean, mean, 1e-9);
    EXPECT_NEAR(r.sd, std::sqrt(sum2 / count - mean * mean), 1e-6);
    EXPECT_EQ(r.min, mn);
    EXPECT_EQ(r.max, mx);
    EXPECT_NEAR(r.area_mm2, M_PI * a * b, 1e-9);
    EXPECT_FALSE(r.partial);
    EXPECT_DOUBLE_EQ(r.grid_right_mm, 0.8);
    EXPECT_DOUBLE_EQ(r.grid_up_mm, 1.1);
}

TEST(RoiStats, AKnownRegionGivesItsValueExactlyInAnyPlane) {
    auto v = MakeGrid(30, 30, 30, {0.9, 1.3, 1.7});
    for (int k = 5; k < 25; ++k) {
        for (int j = 5; j < 25; ++j) {
            for (int i = 5; i < 25; ++i) Set(*v, i, j, k, -37);  // e.g. HU of fat-ish tissue
        }
    }
    v->slope = 1;
    v->intercept = 0;
    const Vec3d c = v->IndexToLps(14.5, 14.5, 14.5);
    // Oblique: a plane at an angle to every axis.
    const double s = 1 / std::sqrt(2.0);
    const RoiStats r = EllipseStats(*v, c, {s, s, 0}, {0, 0, 1}, 6, 4);
    EXPECT_GT(r.samples, 40u);  // pi * 6 * 4 mm^2 on a 0.9 x 1.7 mm grid: about 49
    EXPECT_EQ(r.mean, -37);
    EXPECT_EQ(r.sd, 0);
    EXPECT_EQ(r.min, -37);
    EXPECT_EQ(r.max, -37);
    EXPECT_FALSE(r.partial);
    // The grid is the smallest spacing along a direction off the axes.
    EXPECT_DOUBLE_EQ(r.grid_right_mm, 0.9);
    // The same through the rescale: slope 2, intercept -1000 (a CT's HU).
    v->slope = 2;
    v->intercept = -1000;
    EXPECT_EQ(EllipseStats(*v, c, {s, s, 0}, {0, 0, 1}, 6, 4).mean, -1074);
}

TEST(RoiStats, AnEllipseOverTheEdgeIsPartial) {
    auto v = MakeGrid(10, 10, 3, {1, 1, 1});
    for (int j = 0; j < 10; ++j) {
        for (int i = 0; i < 10; ++i) Set(*v, i, j, 1, 5);
    }
    const RoiStats r = EllipseStats(*v, v->IndexToLps(0, 5, 1), {1, 0, 0}, {0, -1, 0}, 3, 3);
    EXPECT_TRUE(r.partial);
    EXPECT_EQ(r.mean, 5);
    // Inside: the half disc with x >= 0 (the centre's column included), radius 3 on a 1 mm grid.
    EXPECT_EQ(r.samples, 18u);
    // Wholly outside: no samples, partial, zero statistics.
    const RoiStats out = EllipseStats(*v, {500, 500, 500}, {1, 0, 0}, {0, 1, 0}, 2, 2);
    EXPECT_EQ(out.samples, 0u);
    EXPECT_TRUE(out.partial);
}

TEST(RoiStats, BadEllipsesAreRefused) {
    auto v = MakeGrid(10, 10, 10, {1, 1, 1});
    const Vec3d c = v->IndexToLps(5, 5, 5);
    EXPECT_THROW(EllipseStats(*v, c, {1, 0, 0}, {0, 1, 0}, 0, 2), Error);
    EXPECT_THROW(EllipseStats(*v, c, {1, 0, 0}, {0, 1, 0}, 2, -1), Error);
    EXPECT_THROW(EllipseStats(*v, c, {1, 0, 0}, {2, 0, 0}, 2, 2), Error);  // parallel
    EXPECT_THROW(EllipseStats(*v, c, {0, 0, 0}, {0, 1, 0}, 2, 2), Error);
    EXPECT_THROW(EllipseStats(*v, {NAN, 0, 0}, {1, 0, 0}, {0, 1, 0}, 2, 2), Error);
    EXPECT_THROW(EllipseStats(*v, c, {1, 0, 0}, {0, 1, 0}, 1e6, 2), Error);  // beyond the volume
    // Too many samples: 0.01 mm voxels under a 25 mm circle would be 20 M.
    auto fine = MakeGrid(3000, 3000, 1, {0.01, 0.01, 1});
    EXPECT_THROW(EllipseStats(*fine, fine->IndexToLps(1500, 1500, 0), {1, 0, 0}, {0, 1, 0}, 25, 25),
                 Error);
}

}  // namespace
}  // namespace surlens
