// The shared core through the CPU backend: closed-form accuracy, convergence, determinism, every
// blend mode, and the scene checks.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "renderer/cancel.h"
#include "renderer/cpu_renderer.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"
#include "tests/support/phantoms.h"

namespace surlens {
namespace {

// A cubic volume of n^3 float voxels, 1 mm, centred at the origin, axes LPS-identity.
std::shared_ptr<Volume> MakeVolume(int n, ScalarType type = ScalarType::kF32) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    v->spacing = {1, 1, 1};
    v->origin = {-(n - 1) / 2.0, -(n - 1) / 2.0, -(n - 1) / 2.0};
    v->type = type;
    v->data.assign(v->ByteCount(), 0);
    return v;
}

void SetF32(Volume& v, int i, int j, int k, float value) {
    float* p = reinterpret_cast<float*>(v.data.data());
    p[i + v.dims[0] * (j + v.dims[1] * k)] = value;
}

using test::StepTf;

Camera OrthoAlongY(const Volume& v, double half_height) {
    Camera c;
    c.orthographic = true;
    const Bounds b = VolumeBounds(v);
    c.focal_point = b.Centre();
    c.position = {c.focal_point[0], c.focal_point[1] - 500, c.focal_point[2]};
    c.view_up = {0, 0, 1};
    c.parallel_scale = half_height;
    return c;
}

Scene BaseScene(std::shared_ptr<Volume> v, TransferFunction tf, int size) {
    Scene s;
    s.volume = std::move(v);
    s.tf = std::move(tf);
    s.width = s.height = size;
    s.camera = OrthoAlongY(*s.volume, 40);
    return s;
}

TEST(ClosedForm, ConstantExtinctionBoxTransmittanceIsExact) {
    // Box of 33^3 voxels: chord along y is (n - 1) mm = 32 mm between the voxel-centre faces.
    auto v = MakeVolume(33);
    for (int k = 0; k < 33; ++k)
        for (int j = 0; j < 33; ++j)
            for (int i = 0; i < 33; ++i) SetF32(*v, i, j, k, 1.0f);
    const double a = 0.05;  // opacity per mm
    const double sigma = -std::log(1 - a);
    const double expected = 1 - std::exp(-sigma * 32.0);
    CpuRenderer r(2);
    for (Quality q : {Quality::kStill, Quality::kReference}) {
        for (double step : {0.0, 0.37, 1.7}) {
            Scene s = BaseScene(v, StepTf(0.5, a), 32);
            s.camera.parallel_scale = 10;  // all rays inside the box
            s.settings.quality = q;
            s.settings.step_mm = step;
            s.settings.early_termination = 1.0;
            const ImageF f = r.RenderLinear(s);
            for (std::size_t p = 0; p < f.PixelCount(); ++p) {
                ASSERT_NEAR(f.rgba[p * 4 + 3], expected, 2e-4)
                    << "quality " << QualityName(q) << " step " << step;
                ASSERT_NEAR(f.rgba[p * 4 + 0], expected, 2e-4);
            }
        }
    }
}

// Sphere of radius R (mm) as a clamped distance ramp, 0.5 at r = R.
std::shared_ptr<Volume> SpherePhantom(int n, double R) { return test::SphereVolume(n, R); }

double SphereMaxError(CpuRenderer& r, const std::shared_ptr<Volume>& v, double R, Quality q,
                      double step) {
    const double a = 0.03, sigma = -std::log(1 - a);
    Scene s = BaseScene(v, StepTf(0.5, a), 64);
    s.camera.parallel_scale = 25;
    s.settings.quality = q;
    s.settings.step_mm = step;
    s.settings.jitter = false;
    s.settings.early_termination = 1.0;
    const ImageF f = r.RenderLinear(s);
    double worst = 0;
    const double px = 2 * s.camera.parallel_scale / s.height;
    for (int y = 0; y < s.height; ++y) {
        for (int x = 0; x < s.width; ++x) {
            const double dx = (x + 0.5 - s.width / 2.0) * px, dz = (s.height / 2.0 - y - 0.5) * px;
            const double d2 = dx * dx + dz * dz;
            // Skip the rim, where the chord's derivative is unbounded.
            if (d2 > (R - 1.5) * (R - 1.5)) continue;
            const double chord = 2 * std::sqrt(R * R - d2);
            const double expected = 1 - std::exp(-sigma * chord);
            worst = std::max(
                worst,
                std::abs(f.rgba[(static_cast<std::size_t>(y) * s.width + x) * 4 + 3] - expected));
        }
    }
    return worst;
}

TEST(ClosedForm, SphereTransmittanceBoundedAndConverges) {
    const double R = 20;
    auto v = SpherePhantom(48, R);
    CpuRenderer r(2);
    const double coarse = SphereMaxError(r, v, R, Quality::kStill, 1.0);
    const double still = SphereMaxError(r, v, R, Quality::kStill, 0.0);  // 0.5 mm
    const double fine = SphereMaxError(r, v, R, Quality::kStill, 0.1);
    const double reference = SphereMaxError(r, v, R, Quality::kReference, 0.0);
    std::printf("sphere max |alpha error|: step 1: %.5f, 0.5: %.5f, 0.1: %.5f, reference: %.5f\n",
                coarse, still, fine, reference);
    EXPECT_LT(still, 0.02);
    // The floor is the phantom's own discretisation (a trilinear distance ramp), not the step.
    EXPECT_LT(reference, 0.008);
    EXPECT_LT(fine, still);
    EXPECT_LT(still, coarse);
    EXPECT_LE(reference, fine + 1e-4);
}

TEST(ClosedForm, ErrorAgainstReferenceShrinksWithStep) {
    // Shaded DVR of the sphere against the converged reference: error falls as the step falls.
    auto v = SpherePhantom(40, 15);
    CpuRenderer r(2);
    TransferFunction tf;
    tf.colour = {{0, 0.9, 0.6, 0.4}, {1, 1, 1, 1}};
    tf.opacity = {{0, 0}, {0.3, 0}, {0.7, 0.5}, {1, 0.8}};
    Scene s = BaseScene(v, tf, 64);
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 30);
    Elevation(s.camera, 20);
    s.settings.quality = Quality::kReference;
    const ImageF ref = r.RenderLinear(s);
    double last_psnr = 0;
    for (double step : {2.0, 1.0, 0.5, 0.25}) {
        s.settings.quality = Quality::kStill;
        s.settings.step_mm = step;
        s.settings.jitter = false;
        s.settings.early_termination = 0.9999;  // as the reference: isolate the step's error
        const ImageDiff d = CompareImagesF(r.RenderLinear(s), ref);
        std::printf("step %.2f: PSNR %.2f dB against the reference\n", step, d.psnr_db);
        EXPECT_GT(d.psnr_db, last_psnr) << "step " << step;
        last_psnr = d.psnr_db;
    }
    EXPECT_GT(last_psnr, 40.0);
}

TEST(BlendModes, MipFindsTheKnownMaximum) {
    auto v = MakeVolume(32);
    for (int k = 0; k < 32; ++k)
        for (int j = 0; j < 32; ++j)
            for (int i = 0; i < 32; ++i) SetF32(*v, i, j, k, static_cast<float>((i + j + k) % 7));
    SetF32(*v, 20, 10, 8, 100.0f);
    TransferFunction tf;
    tf.colour = {{0, 1, 1, 1}, {100, 1, 1, 1}};
    tf.opacity = {{0, 0}, {100, 1}};
    tf.shade = false;
    Scene s = BaseScene(v, tf, 64);
    s.camera.parallel_scale = 16;
    s.settings.mode = BlendMode::kMip;
    s.settings.jitter = false;
    s.settings.step_mm = 0.05;
    CpuRenderer r(2);
    const ImageF f = r.RenderLinear(s);
    // The brightest pixel is where voxel (20, 10, 8) projects, and it sees (nearly) the maximum.
    std::size_t best = 0;
    for (std::size_t p = 0; p < f.PixelCount(); ++p) {
        if (f.rgba[p * 4 + 3] > f.rgba[best * 4 + 3]) best = p;
    }
    const Vec3d world = v->IndexToLps(20, 10, 8);
    const double px = 2 * s.camera.parallel_scale / s.height;
    const int ex =
        static_cast<int>(std::floor((world[0] - s.camera.focal_point[0]) / px + s.width / 2.0));
    const int ey =
        static_cast<int>(std::floor(s.height / 2.0 - (world[2] - s.camera.focal_point[2]) / px));
    EXPECT_LE(std::abs(static_cast<int>(best % 64) - ex), 1);
    EXPECT_LE(std::abs(static_cast<int>(best / 64) - ey), 1);
    // Trilinear interpolation: the pixel centre sits within half a pixel of the voxel centre.
    EXPECT_GT(f.rgba[best * 4 + 3], 0.5f);
    // MIP never exceeds the maximum, and MinIP of the same volume sees the minimum (0).
    EXPECT_LE(f.rgba[best * 4 + 3], 1.0f + 1e-6f);
    s.settings.mode = BlendMode::kMinip;
    const ImageF g = r.RenderLinear(s);
    for (std::size_t p = 0; p < g.PixelCount(); ++p) EXPECT_LE(g.rgba[p * 4 + 3], 0.061f);
}

TEST(BlendModes, AverageIsTheMeanAlongTheRay) {
    auto v = MakeVolume(17);
    for (int k = 0; k < 17; ++k)
        for (int j = 0; j < 17; ++j)
            for (int i = 0; i < 17; ++i)
                SetF32(*v, i, j, k, static_cast<float>(j));  // ramp along y
    TransferFunction tf;
    tf.colour = {{0, 1, 1, 1}, {16, 1, 1, 1}};
    tf.opacity = {{0, 0}, {16, 1}};
    Scene s = BaseScene(v, tf, 16);
    s.camera.parallel_scale = 6;
    s.settings.mode = BlendMode::kAverage;
    s.settings.jitter = false;
    s.settings.step_mm = 0.01;
    CpuRenderer r(1);
    const ImageF f = r.RenderLinear(s);
    for (std::size_t p = 0; p < f.PixelCount(); ++p) EXPECT_NEAR(f.rgba[p * 4 + 3], 0.5f, 2e-3f);
}

TEST(BlendModes, IsosurfaceHitsTheSphere) {
    const double R = 12;
    auto v = SpherePhantom(32, R);
    TransferFunction tf = StepTf(0.5, 1);
    Scene s = BaseScene(v, tf, 48);
    s.camera.parallel_scale = 16;
    s.settings.mode = BlendMode::kIsosurface;
    s.settings.iso_value = 0.5;
    s.settings.shade = false;
    CpuRenderer r(2);
    const ImageF f = r.RenderLinear(s);
    const double px = 2 * s.camera.parallel_scale / s.height;
    int wrong = 0;
    for (int y = 0; y < s.height; ++y) {
        for (int x = 0; x < s.width; ++x) {
            const double dx = (x + 0.5 - 24) * px, dz = (24 - y - 0.5) * px;
            const double d = std::sqrt(dx * dx + dz * dz);
            const float a = f.rgba[(static_cast<std::size_t>(y) * 48 + x) * 4 + 3];
            if (d < R - 0.7 && a != 1.0f) ++wrong;
            if (d > R + 0.7 && a != 0.0f) ++wrong;
        }
    }
    EXPECT_EQ(wrong, 0);
}

TEST(Determinism, SameRequestSameBytesAcrossThreadCounts) {
    auto v = SpherePhantom(32, 11);
    TransferFunction tf;
    tf.colour = {{0, 0.9, 0.5, 0.3}, {1, 1, 1, 1}};
    tf.opacity = {{0, 0}, {0.2, 0.05}, {1, 0.6}};
    Scene s = BaseScene(v, tf, 96);
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 17);
    s.settings.quality = Quality::kInteractive;
    CpuRenderer one(1), two(2);
    const Image a = one.Render(s), b = two.Render(s), c = two.Render(s);
    EXPECT_EQ(a.rgba, b.rgba);
    EXPECT_EQ(b.rgba, c.rgba);
    EXPECT_EQ(EncodePng(b), EncodePng(c));
}

TEST(EmptySpaceSkipping, SameImageFewerSamples) {
    auto v = SpherePhantom(64, 10);  // mostly empty
    TransferFunction tf;
    tf.colour = {{0, 0.9, 0.5, 0.3}, {1, 1, 1, 1}};
    tf.opacity = {{0, 0}, {0.3, 0}, {1, 0.6}};
    Scene s = BaseScene(v, tf, 64);
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 33);
    CpuRenderer r(2);
    RenderStats with, without;
    const Image a = r.Render(s, &with);
    s.settings.empty_space_skipping = false;
    const Image b = r.Render(s, &without);
    EXPECT_EQ(a.rgba, b.rgba);
    EXPECT_LT(with.samples * 3, without.samples);
    EXPECT_GT(with.skipped, 0u);
    // MIP skipping too.
    s.settings.mode = BlendMode::kMip;
    s.settings.empty_space_skipping = true;
    const Image c = r.Render(s, &with);
    s.settings.empty_space_skipping = false;
    const Image d = r.Render(s, &without);
    EXPECT_EQ(c.rgba, d.rgba);
    EXPECT_LT(with.samples, without.samples);
}

TEST(EmptySpaceSkipping, SameImageAlongAnAxisFromInsideAndOnAnisotropicVoxels) {
    // The walk over runs of skipped blocks (SkipBlockAhead) must skip only samples a lookup per
    // sample would skip: rays along an axis (two direction components zero), a camera inside the
    // volume, voxels of 0.7 x 1 x 2.5 mm; composite (with and without pre-integration and
    // shading), isosurface and MIP.
    auto v = test::SphereVolume(64, 9, {0.7, 1.0, 2.5});
    TransferFunction tf;
    tf.colour = {{0, 0.9, 0.5, 0.3}, {1, 1, 1, 1}};
    tf.opacity = {{0, 0}, {0.3, 0}, {1, 0.6}};
    tf.shade = true;
    Camera along_y = OrthoAlongY(*v, 30);
    Camera along_z = along_y;
    along_z.position = {along_z.focal_point[0], along_z.focal_point[1],
                        along_z.focal_point[2] + 500};
    along_z.view_up = {0, 1, 0};
    Camera inside = DefaultCamera(*v);
    inside.position = {2, -16, 5};  // in the box (+-22 x +-31.5 x +-79 mm), outside the sphere
    inside.focal_point = {0, 0, 0};
    inside.view_up = {0, 0, 1};
    inside.near_mm = 0;
    inside.view_angle_deg = 70;
    Camera oblique = DefaultCamera(*v);
    Azimuth(oblique, 27);
    Elevation(oblique, 19);
    const std::pair<const char*, Camera> cameras[] = {
        {"along y", along_y}, {"along z", along_z}, {"inside", inside}, {"oblique", oblique}};
    struct Mode {
        BlendMode mode;
        Preintegration preint;
        bool shade;
    };
    const Mode modes[] = {{BlendMode::kComposite, Preintegration::kOff, true},
                          {BlendMode::kComposite, Preintegration::kOn, true},
                          {BlendMode::kComposite, Preintegration::kOff, false},
                          {BlendMode::kIsosurface, Preintegration::kOff, true},
                          {BlendMode::kMip, Preintegration::kOff, false}};
    CpuRenderer r(2);
    for (const auto& [name, camera] : cameras) {
        for (const Mode& m : modes) {
            Scene s = BaseScene(v, tf, 48);
            s.camera = camera;
            s.settings.mode = m.mode;
            s.settings.preintegration = m.preint;
            s.settings.shade = m.shade;
            RenderStats with, without;
            const Image a = r.Render(s, &with);
            s.settings.empty_space_skipping = false;
            const Image b = r.Render(s, &without);
            EXPECT_EQ(a.rgba, b.rgba)
                << name << ", mode " << static_cast<int>(m.mode)
                << (m.preint == Preintegration::kOn ? ", pre-integrated" : "");
            EXPECT_GT(with.skipped, 0u) << name;
            EXPECT_LT(with.samples, without.samples) << name;
        }
    }
}

TEST(Robustness, FlatRegionsAndNonFiniteVoxelsGiveNoNan) {
    auto v = MakeVolume(24);
    for (int k = 0; k < 24; ++k)
        for (int j = 0; j < 24; ++j)
            for (int i = 0; i < 24; ++i) SetF32(*v, i, j, k, 5.0f);  // flat: zero gradient
    SetF32(*v, 12, 12, 12, std::numeric_limits<float>::quiet_NaN());
    SetF32(*v, 3, 12, 12, std::numeric_limits<float>::infinity());
    SetF32(*v, 20, 12, 12, -std::numeric_limits<float>::infinity());
    TransferFunction tf;
    tf.colour = {{0, 1, 0.5, 0.2}, {10, 1, 1, 1}};
    tf.opacity = {{0, 0}, {10, 0.3}};
    tf.shade = true;
    Scene s = BaseScene(v, tf, 48);
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 20);
    s.settings.gradient_opacity = false;
    CpuRenderer r(2);
    for (BlendMode m : {BlendMode::kComposite, BlendMode::kMip, BlendMode::kMinip,
                        BlendMode::kAverage, BlendMode::kIsosurface}) {
        s.settings.mode = m;
        s.settings.iso_value = 4.0;
        const ImageF f = r.RenderLinear(s);
        for (float x : f.rgba) ASSERT_TRUE(std::isfinite(x)) << BlendModeName(m);
    }
}

TEST(Robustness, TinyVolumesRender) {
    // A 1x1x1 volume and a single slice render without error and show something.
    for (Dims3 dims : {Dims3{1, 1, 1}, Dims3{16, 16, 1}, Dims3{1, 9, 9}}) {
        auto v = std::make_shared<Volume>();
        v->dims = dims;
        v->type = ScalarType::kU8;
        v->data.assign(v->ByteCount(), 200);
        TransferFunction tf;
        tf.colour = {{0, 1, 1, 1}, {255, 1, 1, 1}};
        tf.opacity = {{0, 0}, {100, 0.9}, {255, 0.9}};
        Scene s = BaseScene(v, tf, 32);
        s.camera = DefaultCamera(*v);
        Azimuth(s.camera, 10);
        Elevation(s.camera, 10);
        CpuRenderer r(1);
        const ImageF f = r.RenderLinear(s);
        float max_alpha = 0;
        for (std::size_t p = 0; p < f.PixelCount(); ++p)
            max_alpha = std::max(max_alpha, f.rgba[p * 4 + 3]);
        EXPECT_GT(max_alpha, 0.0f) << dims[0] << "x" << dims[1] << "x" << dims[2];
    }
}

TEST(Camera, InsideTheVolumeAndClipping) {
    auto v = SpherePhantom(40, 15);
    TransferFunction tf = StepTf(0.5, 0.05);
    Scene s = BaseScene(v, tf, 32);
    CpuRenderer r(1);
    // Camera at the centre looking along +y: the ray sees half a chord (15 mm of medium).
    s.camera.orthographic = false;
    s.camera.position = VolumeBounds(*v).Centre();
    s.camera.focal_point = {s.camera.position[0], s.camera.position[1] + 10, s.camera.position[2]};
    s.settings.early_termination = 1.0;
    s.settings.jitter = false;
    const ImageF f = r.RenderLinear(s);
    const std::size_t centre = (16 * 32 + 16) * 4 + 3;
    EXPECT_NEAR(f.rgba[centre], 1 - std::exp(std::log(0.95) * 15.0), 0.01);
    // A near plane 10 mm ahead leaves 5 mm; far plane at 12 mm leaves 2 mm.
    s.camera.near_mm = 10;
    EXPECT_NEAR(r.RenderLinear(s).rgba[centre], 1 - std::exp(std::log(0.95) * 5.0), 0.01);
    s.camera.far_mm = 12;
    EXPECT_NEAR(r.RenderLinear(s).rgba[centre], 1 - std::exp(std::log(0.95) * 2.0), 0.01);
}

TEST(ClipPlanes, CutTheVolumeWhereTheyShould) {
    auto v = MakeVolume(21);
    for (int k = 0; k < 21; ++k)
        for (int j = 0; j < 21; ++j)
            for (int i = 0; i < 21; ++i) SetF32(*v, i, j, k, 1.0f);
    Scene s = BaseScene(v, StepTf(0.5, 0.1), 40);
    s.camera.parallel_scale = 8;
    s.settings.early_termination = 1.0;
    // Keep x >= 0 (patient left half): the image's right half (screen right = +x).
    s.settings.clip_planes.push_back({{0, 0, 0}, {1, 0, 0}});
    CpuRenderer r(1);
    const ImageF f = r.RenderLinear(s);
    EXPECT_EQ(f.rgba[(20 * 40 + 5) * 4 + 3], 0.0f);
    EXPECT_GT(f.rgba[(20 * 40 + 35) * 4 + 3], 0.5f);
    // Crop to the front half along y: chord halves (10 mm instead of 20 mm).
    s.settings.clip_planes.clear();
    s.settings.crop = {0, 0, 0, 1, 0.5, 1};
    const ImageF g = r.RenderLinear(s);
    EXPECT_NEAR(g.rgba[(20 * 40 + 20) * 4 + 3], 1 - std::pow(0.9, 10.0), 1e-3);
}

TEST(Stereo, AnaglyphDiffersFromMonoAndKeepsSize) {
    auto v = SpherePhantom(32, 10);
    TransferFunction tf;
    tf.colour = {{0, 1, 1, 1}, {1, 1, 1, 1}};
    tf.opacity = {{0, 0}, {0.4, 0}, {1, 0.7}};
    Scene s = BaseScene(v, tf, 64);
    s.camera = DefaultCamera(*v);
    CpuRenderer r(2);
    const Image mono = r.Render(s);
    s.settings.stereo_anaglyph = true;
    const Image st = r.Render(s);
    EXPECT_EQ(st.width, 64);
    EXPECT_NE(mono.rgba, st.rgba);
}

TEST(Highlight, PaintsTheRangeInItsColour) {
    auto v = MakeVolume(16);
    for (int k = 0; k < 16; ++k)
        for (int j = 0; j < 16; ++j)
            for (int i = 0; i < 16; ++i) SetF32(*v, i, j, k, i < 8 ? 10.0f : 50.0f);
    TransferFunction tf;
    tf.colour = {{0, 1, 1, 1}, {100, 1, 1, 1}};
    tf.opacity = {{0, 0.2}, {100, 0.2}};
    tf.shade = false;
    Scene s = BaseScene(v, tf, 32);
    s.camera.parallel_scale = 6;
    s.settings.highlight = Highlight{40, 60, 1, 0, 0, 0.5};
    CpuRenderer r(1);
    const ImageF f = r.RenderLinear(s);
    const float* left = &f.rgba[(16 * 32 + 4) * 4];    // x < 0: values 10, white
    const float* right = &f.rgba[(16 * 32 + 28) * 4];  // x > 0: values 50, highlighted red
    EXPECT_NEAR(left[0], left[1], 1e-5);
    EXPECT_GT(right[0], 0.5f);
    EXPECT_LT(right[1], 1e-5f);
}

TEST(Validation, BadScenesAreRefusedWithAClearMessage) {
    auto v = SpherePhantom(16, 5);
    Scene s = BaseScene(v, StepTf(0.5, 0.1), 32);
    CpuRenderer r(1);
    auto expect_invalid = [&](Scene bad, const std::string& needle) {
        try {
            r.Render(bad);
            ADD_FAILURE() << "accepted: " << needle;
        } catch (const Error& e) {
            EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
            EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
        }
    };
    Scene wide = s;
    wide.width = 100000;
    expect_invalid(wide, "viewport");
    Scene cam = s;
    cam.camera.focal_point = cam.camera.position;
    expect_invalid(cam, "camera");
    Scene tf = s;
    tf.tf.opacity = {{1, 0.5}, {0, 0.2}};
    expect_invalid(tf, "sorted");
    Scene crop = s;
    crop.settings.crop = {0.5, 0, 0, 0.4, 1, 1};
    expect_invalid(crop, "crop");
    Scene step = s;
    step.settings.step_mm = 1e-9;
    expect_invalid(step, "step");
    Scene planes = s;
    planes.settings.clip_planes.assign(7, ClipPlane{});
    expect_invalid(planes, "clip planes");
}

TEST(Quality, InteractiveRendersFewerPixelsAndUpscales) {
    auto v = SpherePhantom(32, 10);
    Scene s = BaseScene(v, StepTf(0.5, 0.1), 128);
    s.settings.quality = Quality::kInteractive;
    CpuRenderer r(2);
    RenderStats st;
    const Image img = r.Render(s, &st);
    EXPECT_EQ(img.width, 128);
    EXPECT_EQ(st.render_width, 64);
    EXPECT_DOUBLE_EQ(st.step_mm, 1.0);
}

// A render whose thread's token is cancelled stops with RenderCancelled; the token of another
// scope, or none, leaves renders alone, and the renderer keeps working afterwards.
TEST(Cancel, ACancelledTokenStopsTheRenderAndNothingElse) {
    auto v = SpherePhantom(32, 10);
    const Scene s = BaseScene(v, StepTf(0.5, 0.1), 96);
    CpuRenderer r(2);
    const Image before = r.Render(s);
    CancelToken cancelled;
    cancelled.Cancel();
    {
        const CancelScope scope(&cancelled);
        EXPECT_THROW(r.Render(s), RenderCancelled);
        {
            const CancelScope inner(nullptr);  // scopes nest: no token here
            EXPECT_EQ(r.Render(s).rgba, before.rgba);
        }
        EXPECT_THROW(r.Render(s), RenderCancelled);
    }
    EXPECT_EQ(CurrentCancelToken(), nullptr);
    CancelToken live;
    const CancelScope scope(&live);
    EXPECT_EQ(r.Render(s).rgba, before.rgba);
}

}  // namespace
}  // namespace surlens
