// Picking (renderer/pick.h) on phantoms with closed-form answers: an isosurface pick lands on the
// analytic sphere within half a voxel, on isotropic and anisotropic voxels and through a
// perspective camera inside nothing; MIP picks the bright voxel; DVR picks where a slab's opacity
// reaches one half; misses say so; bad pixels are refused.
#include "renderer/pick.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "renderer/error.h"
#include "tests/support/phantoms.h"

namespace surlens {
namespace {

using test::SphereVolume;
using test::StepTf;

// Looking along +y (anterior to posterior) from y = -300 mm.
Scene SceneOf(std::shared_ptr<Volume> v, BlendMode mode, bool ortho) {
    Scene s;
    s.volume = std::move(v);
    s.tf = StepTf(0.5, 0.9);
    s.width = s.height = 200;
    s.camera.orthographic = ortho;
    s.camera.focal_point = {0, 0, 0};
    s.camera.position = {0, -300, 0};
    s.camera.view_up = {0, 0, 1};
    s.camera.parallel_scale = 30;
    s.camera.view_angle_deg = 12;
    s.settings.mode = mode;
    s.settings.iso_value = 0.5;
    return s;
}

double Radius(const Vec3d& p) { return std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]); }

TEST(Pick, IsosurfaceLandsOnTheAnalyticSphere) {
    const double R = 20;
    for (const Vec3d spacing : {Vec3d{1, 1, 1}, Vec3d{0.6, 1.0, 2.5}}) {
        for (const bool ortho : {true, false}) {
            const Scene s = SceneOf(SphereVolume(spacing[2] > 2 ? 64 : 56, R, spacing),
                                    BlendMode::kIsosurface, ortho);
            const double half_voxel = 0.5 * *std::max_element(spacing.begin(), spacing.end());
            int hits = 0;
            for (const auto& [x, y] : {std::pair{100.0, 100.0},
                                       {70.0, 100.0},
                                       {100.0, 140.0},
                                       {130.5, 60.25},
                                       {100.0, 45.0}}) {
                const PickResult r = Pick(s, x, y);
                ASSERT_TRUE(r.hit)
                    << x << "," << y << " ortho " << ortho << " spacing z " << spacing[2];
                ++hits;
                EXPECT_NEAR(Radius(r.point), R, half_voxel)
                    << "pixel " << x << "," << y << " ortho " << ortho << " spacing " << spacing[0]
                    << "x" << spacing[1] << "x" << spacing[2];
                // The front of the sphere: the side facing the camera (y < 0).
                EXPECT_LT(r.point[1], 0.0);
                EXPECT_TRUE(r.inside);
                EXPECT_NEAR(r.value, 0.5, 0.6);
            }
            EXPECT_EQ(hits, 5);
            // The centre pixel's point is straight ahead: x = z = 0, y = -R.
            const PickResult c = Pick(s, 100, 100);
            EXPECT_NEAR(c.point[0], 0, 1e-6);
            EXPECT_NEAR(c.point[2], 0, 1e-6);
            EXPECT_NEAR(c.point[1], -R, half_voxel);
            EXPECT_NEAR(c.depth_mm, 300 - R, half_voxel);
        }
    }
}

TEST(Pick, MissesSayWhereNothingIsShown) {
    const Scene s = SceneOf(SphereVolume(56, 20), BlendMode::kIsosurface, true);
    // A corner pixel: the ray passes the sphere inside the volume's box, or misses the box.
    EXPECT_FALSE(Pick(s, 2, 2).hit);
    Scene dvr = SceneOf(SphereVolume(56, 20), BlendMode::kComposite, true);
    dvr.tf = StepTf(2.0, 0.9);  // nothing reaches the threshold: fully transparent
    EXPECT_FALSE(Pick(dvr, 100, 100).hit);
}

TEST(Pick, MipPicksTheBrightVoxel) {
    auto v = SphereVolume(41, 5);  // a small dim ball...
    float* p = reinterpret_cast<float*>(v->data.data());
    const int n = 41;
    std::fill(p, p + n * n * n, 0.1f);
    p[20 + n * (27 + n * 20)] = 1.0f;  // ...and one bright voxel 7 mm behind the centre
    Scene s = SceneOf(v, BlendMode::kMip, true);
    s.tf = StepTf(0.0, 1.0);
    const PickResult r = Pick(s, 100, 100);
    ASSERT_TRUE(r.hit);
    EXPECT_NEAR(r.point[1], 7.0, 0.5);
    ASSERT_TRUE(r.inside);
    EXPECT_EQ(r.voxel[1], 27);
    EXPECT_DOUBLE_EQ(r.value, 1.0);
}

TEST(Pick, DvrPicksWhereTheOpacityReachesAHalf) {
    // A uniform volume of opacity a per mm: along the ray, opacity 1 - (1 - a)^d reaches 0.5 at
    // d = ln 0.5 / ln(1 - a) mm behind the entry face.
    auto v = SphereVolume(41, 100);  // R far beyond the box: every voxel is 1
    Scene s = SceneOf(v, BlendMode::kComposite, true);
    const double a = 0.1;
    s.tf = StepTf(0.5, a);
    const PickResult r = Pick(s, 100, 100);
    ASSERT_TRUE(r.hit);
    const double entry = -20;  // the box's front face (voxel centres at -20..20)
    const double expected = entry + std::log(0.5) / std::log(1 - a);
    // Within one still step (the still level's step is at most half a voxel here).
    EXPECT_NEAR(r.point[1], expected, 0.6);
}

TEST(Pick, RefusesPixelsOutsideTheFrame) {
    const Scene s = SceneOf(SphereVolume(24, 8), BlendMode::kIsosurface, true);
    for (const auto& [x, y] : {std::pair{-1.0, 5.0}, {5.0, 201.0}, {NAN, 3.0}}) {
        try {
            (void)Pick(s, x, y);
            ADD_FAILURE() << "accepted " << x << "," << y;
        } catch (const Error& e) {
            EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        }
    }
}

}  // namespace
}  // namespace surlens
