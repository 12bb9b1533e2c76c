// Stability where ray-casting methods are known to fail, measured: thin vessels at coarse steps,
// sharp transfer-function peaks (post-classification banding), flat regions (vanishing gradients),
// strongly anisotropic voxels, the camera inside the volume and near/far clipping, one-slice and
// one-voxel volumes, NaN/Inf voxels, huge dynamic ranges, GPU hardware trilinear (8-bit weights,
// emulated) against software trilinear, and JPEG against the lossless still. Every test prints
// the figures that docs/ACCURACY.md tabulates (lines starting with "stability:").
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "renderer/calibration.h"
#include "renderer/cpu_renderer.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"
#include "renderer/histogram.h"
#include "renderer/image.h"
#include "tests/support/hw_trilinear.h"
#include "tests/support/scenes.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// A volume of `type` voxels centred at the origin, zero-filled.
std::shared_ptr<Volume> MakeGrid(Dims3 dims, Vec3d spacing, ScalarType type) {
    auto v = std::make_shared<Volume>();
    v->dims = dims;
    v->spacing = spacing;
    for (int a = 0; a < 3; ++a)
        v->origin[static_cast<std::size_t>(a)] =
            -0.5 * static_cast<double>(dims[static_cast<std::size_t>(a)] - 1) *
            spacing[static_cast<std::size_t>(a)];
    v->type = type;
    v->data.assign(v->ByteCount(), 0);
    return v;
}

template <typename S>
S* Voxels(Volume& v) {
    return reinterpret_cast<S*>(v.data.data());
}

std::size_t Index(const Volume& v, std::int64_t i, std::int64_t j, std::int64_t k) {
    return static_cast<std::size_t>(i + v.dims[0] * (j + v.dims[1] * k));
}

// Orthographic camera looking along +y (screen right = +x, screen up = +z), or along another
// axis with the given up vector.
Camera Ortho(double half_height, Vec3d forward = {0, 1, 0}, Vec3d up = {0, 0, 1}) {
    Camera c;
    c.orthographic = true;
    c.focal_point = {0, 0, 0};
    c.position = {-500 * forward[0], -500 * forward[1], -500 * forward[2]};
    c.view_up = up;
    c.parallel_scale = half_height;
    return c;
}

// World x (and z) of the centre of pixel column px (row py) for Ortho() looking along +y.
double PixelX(const Scene& s, int px) {
    const double half_w = s.camera.parallel_scale * s.width / s.height;
    return (2.0 * (px + 0.5) / s.width - 1.0) * half_w;
}
double PixelZ(const Scene& s, int py) {
    return (1.0 - 2.0 * (py + 0.5) / s.height) * s.camera.parallel_scale;
}

TransferFunction WhiteMedium(double lo, double hi, double a_lo, double a_hi, bool shade = false) {
    TransferFunction tf;
    tf.name = "white";
    tf.colour = {{lo, 1, 1, 1}, {hi, 1, 1, 1}};
    tf.opacity = {{lo, a_lo}, {hi, a_hi}};
    tf.shade = shade;
    return tf;
}

double Lum(const float* p) { return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]; }

// RMS difference of luminance (8-bit levels) between two renders over the central disc of
// radius `frac` of the half-size: how much noise in the data changed the picture there.
double DiscRmse(const ImageF& a, const ImageF& b, double frac) {
    double sum = 0;
    int n = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x) {
            const double dx = x + 0.5 - a.width / 2.0, dy = y + 0.5 - a.height / 2.0;
            if (dx * dx + dy * dy > frac * frac * a.width * a.width / 4) continue;
            const double d = 255 * (Lum(a.Pixel(x, y)) - Lum(b.Pixel(x, y)));
            sum += d * d;
            ++n;
        }
    return n ? std::sqrt(sum / n) : 0;
}

std::string Fmt3(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.3f", v);
    return b;
}

bool AllFinite(const ImageF& f) {
    for (float x : f.rgba)
        if (!std::isfinite(x)) return false;
    return true;
}

double MaxAbsDiff(const ImageF& a, const ImageF& b, int channel_count = 4) {
    double m = 0;
    for (std::size_t p = 0; p < a.PixelCount(); ++p)
        for (int c = 0; c < channel_count; ++c)
            m = std::max(m, std::abs(static_cast<double>(a.rgba[p * 4 + c]) - b.rgba[p * 4 + c]));
    return m;
}

// ---- thin vessels -----------------------------------------------------------------------------

TEST(Vessel, OneVoxelVesselIsVisibleAtEveryStepUpToOneVoxel) {
    // The seed's MRA case: a vessel one voxel wide (u16 1000 on a background of 100) along x.
    auto v = MakeGrid({48, 48, 48}, {1, 1, 1}, ScalarType::kU16);
    auto* p = Voxels<std::uint16_t>(*v);
    std::fill(p, p + v->VoxelCount(), std::uint16_t{100});
    for (int i = 2; i < 46; ++i) p[Index(*v, i, 24, 24)] = 1000;
    // Voxel (i, 24, 24) sits at world z = 24 - 23.5 = 0.5 mm.
    const double vessel_z = 0.5;
    TransferFunction mip;
    mip.colour = {{100, 0, 0, 0}, {1000, 1, 1, 1}};
    mip.opacity = {{100, 1}, {1000, 1}};
    mip.shade = false;
    TransferFunction dvr;
    dvr.colour = {{100, 1, 1, 1}, {1000, 1, 1, 1}};
    dvr.opacity = {{300, 0}, {1000, 0.9}};
    dvr.shade = false;
    CpuRenderer r(2);
    for (double azimuth : {0.0, 35.0}) {
        for (BlendMode mode : {BlendMode::kMip, BlendMode::kComposite}) {
            Scene s;
            s.volume = v;
            s.tf = mode == BlendMode::kMip ? mip : dvr;
            s.settings.mode = mode;
            s.camera = Ortho(12);
            Azimuth(s.camera, azimuth);
            s.width = s.height = 96;
            s.settings.early_termination = 1.0;
            Scene ref = s;
            ref.settings.quality = Quality::kReference;
            const ImageF rf = r.RenderLinear(ref);
            // Vessel pixels: the row(s) nearest the vessel, away from the image edges.
            std::vector<std::pair<int, int>> px;
            for (int y = 0; y < s.height; ++y) {
                if (std::abs(PixelZ(s, y) - vessel_z) > 0.3) continue;
                for (int x = 8; x < s.width - 8; ++x) px.emplace_back(x, y);
            }
            ASSERT_GT(px.size(), 60u);
            const double cosine = std::cos(azimuth * 3.14159265358979 / 180);
            for (double step : {0.25, 0.5, 1.0, 1.5, 2.0, 3.0}) {
                s.settings.step_mm = step;
                const ImageF f = r.RenderLinear(s);
                ASSERT_TRUE(AllFinite(f));
                double lo = 1e9, hi = 0;
                int faint = 0;
                for (auto [x, y] : px) {
                    // MIP: grey level above the background; DVR: opacity.
                    const double a =
                        mode == BlendMode::kMip ? Lum(f.Pixel(x, y)) : f.Pixel(x, y)[3];
                    const double b =
                        mode == BlendMode::kMip ? Lum(rf.Pixel(x, y)) : rf.Pixel(x, y)[3];
                    ASSERT_GT(b, 0.05);
                    const double ratio = a / b;
                    lo = std::min(lo, ratio);
                    hi = std::max(hi, ratio);
                    faint += ratio < 0.5 ? 1 : 0;
                }
                // MIP: the sample nearest the vessel's centre lies within step/2 along the ray,
                // i.e. within step * cos / 2 voxels across it; trilinear falls off linearly.
                const double bound = std::max(0.0, 1.0 - step * cosine / 2);
                std::printf(
                    "stability: vessel %s azimuth %2.0f step %.2f voxel: contrast/reference min "
                    "%.3f max %.3f, pixels under half contrast %5.1f %%%s\n",
                    BlendModeName(mode), azimuth, step, lo, hi,
                    100.0 * faint / static_cast<double>(px.size()),
                    mode == BlendMode::kMip ? (" (bound " + Fmt3(bound) + ")").c_str() : "");
                if (mode == BlendMode::kMip) {
                    EXPECT_GE(lo, bound - 0.01) << "step " << step;
                    if (step <= 1.0) {
                        EXPECT_GE(lo, 0.5) << "the vessel fades at step " << step;
                        EXPECT_EQ(faint, 0);
                    }
                } else if (step <= 1.0) {
                    EXPECT_GT(lo, 0.2) << "the vessel vanishes in DVR at step " << step;
                }
                if (step == 3.0 && azimuth == 0.0) {
                    // Beyond two voxels a sample can miss the vessel's support altogether.
                    EXPECT_GT(faint, static_cast<int>(px.size() / 10));
                }
            }
        }
    }
}

// ---- sharp transfer-function peak ---------------------------------------------------------------

TEST(SharpTransferFunction, PreIntegrationRemovesThePostClassificationBanding) {
    // Value = distance from the centre (mm), a smooth ramp; the TF is a 0.6-unit-wide opacity
    // peak at 20: an isosurface-like thin shell. Plain post-classification samples the TF at the
    // sample points only, so at coarse steps the shell is hit at varying phases: rings (no
    // jitter) or noise (jitter). Pre-integration integrates the TF between successive samples and
    // finds the shell at any phase.
    auto v = MakeGrid({64, 64, 64}, {1, 1, 1}, ScalarType::kF32);
    auto* p = Voxels<float>(*v);
    for (int k = 0; k < 64; ++k)
        for (int j = 0; j < 64; ++j)
            for (int i = 0; i < 64; ++i)
                p[Index(*v, i, j, k)] = static_cast<float>(std::sqrt(
                    (i - 31.5) * (i - 31.5) + (j - 31.5) * (j - 31.5) + (k - 31.5) * (k - 31.5)));
    TransferFunction tf;
    tf.colour = {{0, 1, 1, 1}, {60, 1, 1, 1}};
    tf.opacity = {{0, 0}, {19.7, 0}, {20, 0.8}, {20.3, 0}, {60, 0}};
    tf.shade = false;
    Scene s;
    s.volume = v;
    s.tf = tf;
    s.camera = Ortho(24);
    s.width = s.height = 96;
    s.settings.early_termination = 1.0;
    // The peak is sharp: auto picks pre-integration for it.
    EXPECT_EQ(ClassifyTransferFunction(tf, 54.6), TfClass::kSharp);
    CpuRenderer r(2);
    Scene ref = s;
    ref.settings.quality = Quality::kReference;  // post-classified at 1/20 voxel
    const Image rf = ToImage(r.RenderLinear(ref));
    double prev_rmse[2] = {1e9, 1e9};
    for (double step : {1.0, 0.5, 0.25, 0.125, 0.0625}) {
        for (int jitter = 0; jitter < 2; ++jitter) {
            s.settings.step_mm = step;
            s.settings.jitter = jitter == 1;
            RenderStats post_st, pre_st;
            s.settings.preintegration = Preintegration::kOff;
            const ImageDiff d = CompareImages(ToImage(r.RenderLinear(s, &post_st)), rf);
            s.settings.preintegration = Preintegration::kAuto;
            const ImageDiff e = CompareImages(ToImage(r.RenderLinear(s, &pre_st)), rf);
            std::printf(
                "stability: sharp TF peak step %.4f voxel jitter %s: post-classified max err %3d, "
                "RMSE %6.2f, PSNR %5.1f dB (%llu samples); pre-integrated max err %3d, RMSE "
                "%5.2f, PSNR %5.1f dB (%llu samples)\n",
                step, jitter ? "on " : "off", d.max_abs_error, d.rmse, d.psnr_db,
                static_cast<unsigned long long>(post_st.samples), e.max_abs_error, e.rmse,
                e.psnr_db, static_cast<unsigned long long>(pre_st.samples));
            // Post-classification converges with the step only.
            if (jitter == 0) {
                EXPECT_LT(d.rmse, prev_rmse[jitter]) << "step " << step;
            } else {
                EXPECT_LT(d.rmse, prev_rmse[jitter] * 1.05) << "step " << step;
            }
            prev_rmse[jitter] = d.rmse;
            if (step == 1.0 && jitter == 0) {
                EXPECT_GT(d.max_abs_error, 10) << "no banding?";
            }
            if (step == 0.0625) {
                EXPECT_LE(d.max_abs_error, 6);
            }
            // The remedy meets at every step up to one voxel (the interactive level's) a bound
            // that post-classification misses at the still level's 1/4 voxel (RMSE 5.5) and at
            // the interactive level's 1 voxel (RMSE 44-60).
            EXPECT_LT(e.rmse, 1.0) << "step " << step;
            EXPECT_LE(e.max_abs_error, 12) << "step " << step;
            if (step >= 0.25) {
                EXPECT_GT(d.rmse, 4.0) << "step " << step;
            }
            // The cost: the same samples but for those taken again after a skipped block.
            EXPECT_LE(pre_st.samples, post_st.samples * 11 / 10 + 100) << "step " << step;
        }
    }
}

TEST(SharpTransferFunction, PreIntegrationOnCtSoftTissueAtTheLevels) {
    // CT-Soft-Tissue (opacity 0 -> 1 within 7 HU) on the synthetic CT, as the bench renders it:
    // its surface is an isosurface-like crossing that post-classification finds at a depth that
    // varies with the step's phase.
    auto colin = bench::LoadCached(test::DataPath("mricron/ch2.nii.gz"));
    auto ct =
        bench::SyntheticCt(*colin, *bench::LoadCached(test::DataPath("mricron/ch2bet.nii.gz")));
    const Histogram h = ComputeHistogram(*ct);
    Scene s;
    s.volume = ct;
    s.tf = MakePreset("CT-Soft-Tissue", h);
    s.camera = bench::ObliqueCamera(*ct, 1.3);
    s.width = s.height = 96;
    const auto range = ct->ValueRange();
    ASSERT_EQ(ClassifyTransferFunction(s.tf, range[1] - range[0]), TfClass::kSharp);
    CpuRenderer r(2);
    Scene ref = s;
    ref.settings.quality = Quality::kReference;
    ref.settings.step_mm = 0.05 / 8;  // converged (docs/ACCURACY.md, section 2: 3 halvings)
    const Image rf = ToImage(r.RenderLinear(ref));
    for (Quality q : {Quality::kInteractive, Quality::kStill}) {
        s.settings.quality = q;
        s.settings.resolution_scale = 1.0;  // the classification's error, not the resolution's
        RenderStats post_st, pre_st;
        s.settings.preintegration = Preintegration::kOff;
        const ImageDiff d = CompareImages(ToImage(r.RenderLinear(s, &post_st)), rf);
        s.settings.preintegration = Preintegration::kAuto;
        const ImageDiff e = CompareImages(ToImage(r.RenderLinear(s, &pre_st)), rf);
        std::printf(
            "stability: CT-Soft-Tissue %s step, full resolution: post-classified PSNR %.2f dB, "
            "RMSE %.2f (%llu samples); pre-integrated PSNR %.2f dB, RMSE %.2f (%llu samples)\n",
            QualityName(q), d.psnr_db, d.rmse, static_cast<unsigned long long>(post_st.samples),
            e.psnr_db, e.rmse, static_cast<unsigned long long>(pre_st.samples));
        EXPECT_GT(e.psnr_db, d.psnr_db + 10) << QualityName(q);
        EXPECT_GT(e.psnr_db, q == Quality::kStill ? 38.0 : 30.0) << QualityName(q);
        EXPECT_LT(d.psnr_db, q == Quality::kStill ? 30.0 : 20.0) << QualityName(q);
        EXPECT_LE(pre_st.samples, post_st.samples * 13 / 10) << QualityName(q);
    }
}

TEST(SharpTransferFunction, PreIntegrationKeepsMediaSkippingShadingAndOverlaysRight) {
    CpuRenderer r(2);
    // A constant medium integrates exactly at any step and quality, also through the first and
    // last segments (camera inside, clipped range).
    auto box = MakeGrid({33, 33, 33}, {1, 1, 1}, ScalarType::kF32);
    std::fill(Voxels<float>(*box), Voxels<float>(*box) + box->VoxelCount(), 1.0f);
    const double a = 0.05;
    for (Quality q : {Quality::kInteractive, Quality::kStill, Quality::kReference}) {
        for (double near_mm : {0.0, 3.3}) {
            for (double step : {0.0, 0.7, 3.0}) {
                Scene s;
                s.volume = box;
                s.tf = WhiteMedium(0, 1, a, a);
                s.settings.quality = q;
                s.settings.step_mm = step;
                s.settings.preintegration = Preintegration::kOn;
                s.settings.early_termination = 1.0;
                s.camera.position = {0, 0, 0};
                s.camera.focal_point = {0, 10, 0};
                s.camera.view_up = {0, 0, 1};
                s.camera.near_mm = near_mm;
                s.width = s.height = 33;
                const ImageF f = r.RenderLinear(s);
                EXPECT_NEAR(f.Pixel(f.width / 2, f.height / 2)[3],
                            1 - std::pow(1 - a, 16 - near_mm), 2e-4)
                    << QualityName(q) << " step " << step << " near " << near_mm;
            }
        }
    }
    // Skipping is exact: the skip grid never hides a segment that crosses a visible value. A
    // shell of the sharp peak in an otherwise empty volume, rays entering and leaving visible
    // blocks at every phase, at steps up to one voxel and beyond a block.
    auto v = MakeGrid({64, 64, 64}, {1, 1, 1}, ScalarType::kF32);
    auto* p = Voxels<float>(*v);
    for (int k = 0; k < 64; ++k)
        for (int j = 0; j < 64; ++j)
            for (int i = 0; i < 64; ++i)
                p[Index(*v, i, j, k)] = static_cast<float>(std::sqrt(
                    (i - 31.5) * (i - 31.5) + (j - 31.5) * (j - 31.5) + (k - 31.5) * (k - 31.5)));
    Scene s;
    s.volume = v;
    s.tf.colour = {{0, 1, 0.5, 0.2}, {60, 0.2, 0.5, 1}};
    s.tf.opacity = {{0, 0}, {19.7, 0}, {20, 0.8}, {20.3, 0}, {60, 0}};
    s.tf.shade = true;
    s.settings.preintegration = Preintegration::kOn;
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 31);
    Elevation(s.camera, 17);
    s.width = s.height = 64;
    for (double step : {0.25, 1.0, 2.7, 9.0}) {
        for (bool jitter : {false, true}) {
            s.settings.step_mm = step;
            s.settings.jitter = jitter;
            s.settings.empty_space_skipping = true;
            RenderStats on_st;
            const ImageF on = r.RenderLinear(s, &on_st);
            s.settings.empty_space_skipping = false;
            const ImageF off = r.RenderLinear(s);
            const double diff = MaxAbsDiff(on, off);
            std::printf(
                "stability: pre-integration, skipping on vs off, step %.2f mm jitter %s: max diff "
                "%.2g (%llu samples, %llu skipped)\n",
                step, jitter ? "on " : "off", diff, static_cast<unsigned long long>(on_st.samples),
                static_cast<unsigned long long>(on_st.skipped));
            EXPECT_LT(diff, 1e-6) << "step " << step;
            EXPECT_GT(on_st.skipped, on_st.samples) << "step " << step;
        }
    }
    // Shading, gradient opacity, a highlight range and a label overlay (Colin27, MR-Default):
    // pre-integration converges to the converged reference as post-classification does, and is
    // no further from it at any step (the highlight's edges are sharp: there it is closer).
    auto colin = bench::LoadCached(test::DataPath("mricron/ch2.nii.gz"));
    const Histogram h = ComputeHistogram(*colin);
    auto labels = std::make_shared<Volume>(*colin);
    for (std::size_t i = 0; i < labels->data.size(); ++i)
        labels->data[i] = static_cast<std::uint8_t>(colin->data[i] > 90 ? 1 + (i % 181) / 91 : 0);
    labels->is_label_map = true;
    Scene c;
    c.volume = colin;
    c.labels = labels;
    c.label_colours = LabelColours::Default(3);
    c.label_colours.rgba[1][3] = 0.5f;
    c.tf = MakePreset("MR-Default", h);
    c.tf.gradient_opacity = DefaultGradientOpacity(h);
    c.settings.gradient_opacity = true;
    c.settings.highlight = Highlight{h.Percentile(0.6), h.Percentile(0.65), 1, 0, 0, 0.8};
    c.camera = bench::ObliqueCamera(*colin, 1.3);
    c.width = c.height = 64;
    c.settings.jitter = false;
    Scene cref = c;
    cref.settings.quality = Quality::kReference;
    const Image crf = ToImage(r.RenderLinear(cref));
    for (double step : {0.5, 0.25, 0.125}) {
        c.settings.step_mm = step;
        c.settings.preintegration = Preintegration::kOff;
        const ImageDiff d = CompareImages(ToImage(r.RenderLinear(c)), crf);
        c.settings.preintegration = Preintegration::kOn;
        const ImageF pre = r.RenderLinear(c);
        ASSERT_TRUE(AllFinite(pre));
        const ImageDiff e = CompareImages(ToImage(pre), crf);
        std::printf(
            "stability: shaded MR-Default with gradient opacity, highlight and labels, step %.3f "
            "mm: post-classified PSNR %.1f dB (max err %d), pre-integrated %.1f dB (max err %d)\n",
            step, d.psnr_db, d.max_abs_error, e.psnr_db, e.max_abs_error);
        EXPECT_GT(e.psnr_db, d.psnr_db - 0.5) << "step " << step;
        EXPECT_GT(e.psnr_db, step < 0.2 ? 40.0 : 30.0) << "step " << step;
    }
}

// ---- flat regions -------------------------------------------------------------------------------

TEST(FlatRegions, NoNanAndNoSpeckleWhereTheGradientVanishes) {
    // A sphere of value 60 (smooth 2 mm edge) in 40^3 f32 voxels, shaded DVR whose opacity ramps
    // over 20..60: the interior is flat, its gradient zero.
    const int n = 40;
    auto make = [&](double noise) {
        auto v = MakeGrid({n, n, n}, {1, 1, 1}, ScalarType::kF32);
        auto* p = Voxels<float>(*v);
        std::mt19937 rng(7);
        std::uniform_real_distribution<double> u(-1, 1);
        for (int k = 0; k < n; ++k)
            for (int j = 0; j < n; ++j)
                for (int i = 0; i < n; ++i) {
                    const double r = std::sqrt((i - 19.5) * (i - 19.5) + (j - 19.5) * (j - 19.5) +
                                               (k - 19.5) * (k - 19.5));
                    const double x = 60 * std::clamp((15 - r) / 2 + 0.5, 0.0, 1.0);
                    p[Index(*v, i, j, k)] = static_cast<float>(x + (r < 13 ? noise * u(rng) : 0));
                }
        return v;
    };
    TransferFunction tf;
    tf.colour = {{0, 1, 0.9, 0.8}, {60, 1, 0.9, 0.8}};
    tf.opacity = {{0, 0}, {20, 0}, {60, 0.3}};
    tf.shade = true;
    CpuRenderer r(2);
    auto render = [&](std::shared_ptr<Volume> v, bool gradient_opacity) {
        Scene s;
        s.volume = v;
        s.tf = tf;
        s.tf.gradient_opacity = {{0.5, 0}, {3, 1}};  // real units per mm: surfaces only
        s.settings.gradient_opacity = gradient_opacity;
        s.settings.jitter = false;  // speckle from the normals alone, not from sampling noise
        s.camera = DefaultCamera(*v);
        Azimuth(s.camera, 25);
        Elevation(s.camera, 20);
        Zoom(s.camera, 1.5);
        s.width = s.height = 96;
        return r.RenderLinear(s);
    };
    // The picture's change from noise, inside the disc where the rays cross the flat interior.
    const ImageF exact = render(make(0), false), exact_go = render(make(0), true);
    const ImageF tiny = render(make(1e-8), false);   // |gradient| ~1e-8/mm
    const ImageF small = render(make(1e-3), false);  // 0.002 % of the range: invisible in the TF
    const ImageF mr = render(make(1.0), false);      // 1.7 % of the range: MR-like noise
    const ImageF small_go = render(make(1e-3), true), mr_go = render(make(1.0), true);
    for (const ImageF* f : {&exact, &exact_go, &tiny, &small, &mr, &small_go, &mr_go})
        ASSERT_TRUE(AllFinite(*f));
    const double s_tiny = DiscRmse(tiny, exact, 0.4), s_small = DiscRmse(small, exact, 0.4),
                 s_mr = DiscRmse(mr, exact, 0.4), s_small_go = DiscRmse(small_go, exact_go, 0.4),
                 s_mr_go = DiscRmse(mr_go, exact_go, 0.4);
    std::printf(
        "stability: flat interior, speckle = RMS change of the picture from noise in the data "
        "(8-bit levels): noise 1e-8 %.3f, noise 1e-3 %.3f (with gradient opacity %.3f), noise "
        "1.0 %.3f (with gradient opacity %.3f)\n",
        s_tiny, s_small, s_small_go, s_mr, s_mr_go);
    EXPECT_LT(s_tiny, 0.01);  // gradients under the threshold: unshaded, no speckle
    // Noise far below anything the TF can show must not turn the normals at random. Shade()'s
    // threshold is relative to the data (FrameParams.flat_gradient, 1e-4 of the TF table's value
    // range per voxel: 0.006 per mm here; noise of 1e-3 makes gradients up to 0.0017 per mm):
    // 0.05 levels. An absolute 1e-6 per mm gave 43.3. MR-like noise (1.0) is a real gradient
    // and stays shaded; gradient opacity hides the flat interior there.
    EXPECT_LT(s_small, 0.5);
    EXPECT_LT(s_small_go, 0.5);
    EXPECT_GT(s_mr, 10.0);
    EXPECT_LT(s_mr_go, s_mr / 4);

    // Where the gradient vanishes at a point: the iso surface just under a smooth maximum, and
    // every blend mode over an exactly flat u8 volume.
    auto peak = MakeGrid({21, 21, 21}, {1, 1, 1}, ScalarType::kF32);
    auto* pk = Voxels<float>(*peak);
    for (int k = 0; k < 21; ++k)
        for (int j = 0; j < 21; ++j)
            for (int i = 0; i < 21; ++i)
                pk[Index(*peak, i, j, k)] = static_cast<float>(
                    std::cos(0.1 * std::sqrt((i - 10) * (i - 10) + (j - 10) * (j - 10) +
                                             (k - 10) * (k - 10))));
    auto flat = MakeGrid({16, 16, 16}, {1, 1, 1}, ScalarType::kU8);
    std::fill(flat->data.begin(), flat->data.end(), std::uint8_t{128});
    for (auto vol : {peak, flat}) {
        for (BlendMode m : {BlendMode::kComposite, BlendMode::kIsosurface, BlendMode::kMip,
                            BlendMode::kMinip, BlendMode::kAverage}) {
            Scene s;
            s.volume = vol;
            s.tf = WhiteMedium(-1, 255, 0.2, 0.2, true);
            s.settings.mode = m;
            s.settings.iso_value = vol == peak ? 0.9999 : 128.0;
            s.settings.gradient_opacity = m == BlendMode::kComposite;
            s.tf.gradient_opacity = {{0.001, 0}, {0.01, 1}};
            s.camera = DefaultCamera(*vol);
            Azimuth(s.camera, 33);
            Elevation(s.camera, 11);
            s.width = s.height = 32;
            for (Quality q : {Quality::kStill, Quality::kReference}) {
                s.settings.quality = q;
                const ImageF f = r.RenderLinear(s);
                ASSERT_TRUE(AllFinite(f)) << BlendModeName(m);
                if (vol == flat && m != BlendMode::kComposite) {
                    // Flat data: no gradient anywhere, so every covered pixel has one colour.
                    double lo = 1e9, hi = -1e9;
                    for (std::size_t i = 0; i < f.PixelCount(); ++i) {
                        if (f.rgba[i * 4 + 3] < 0.999) continue;
                        lo = std::min(lo, static_cast<double>(f.rgba[i * 4]));
                        hi = std::max(hi, static_cast<double>(f.rgba[i * 4]));
                    }
                    EXPECT_LE(hi - lo, 1e-5) << BlendModeName(m);
                }
            }
        }
    }
}

// ---- anisotropic voxels -------------------------------------------------------------------------

TEST(Anisotropic, HalfByHalfByFourMillimetreVoxelsKeepProportions) {
    // A sphere of radius 18 mm sampled on 0.5 x 0.5 x 4 mm voxels, as a ramp 8 mm wide (two slices)
    // so the data itself holds a round object: value 0.5 at r = R.
    const double R = 18;
    auto v = MakeGrid({96, 96, 13}, {0.5, 0.5, 4}, ScalarType::kF32);
    auto* p = Voxels<float>(*v);
    for (int k = 0; k < 13; ++k)
        for (int j = 0; j < 96; ++j)
            for (int i = 0; i < 96; ++i) {
                const Vec3d w = v->IndexToLps(i, j, k);
                const double r = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
                p[Index(*v, i, j, k)] = static_cast<float>(std::clamp((R - r) / 8 + 0.5, 0.0, 1.0));
            }
    Scene s;
    s.volume = v;
    s.tf = WhiteMedium(0, 1, 1, 1);
    s.settings.mode = BlendMode::kIsosurface;
    s.settings.iso_value = 0.5;
    s.camera = Ortho(24);
    s.width = s.height = 128;  // 0.375 mm pixels
    CpuRenderer r(2);
    const ImageF f = r.RenderLinear(s);
    const double px = 2.0 * s.camera.parallel_scale / s.height;
    // The data's own silhouette in the plane y = 0 (the sphere's widest section): where the
    // trilinear field crosses 0.5 along x, per image row.
    const core::GridSampler<float, double> field{p, 96, 96, 13};
    auto data_half_width = [&](double z) {
        const double kz = (z - v->origin[2]) / 4, jy = (0 - v->origin[1]) / 0.5;
        double lo = 0, hi = 24;  // x in mm; the field is 1 at x = 0 (|z| < R) and falls outward
        if (field.Sample({(0 - v->origin[0]) / 0.5, jy, kz}) < 0.5) return 0.0;
        for (int it = 0; it < 50; ++it) {
            const double m = (lo + hi) / 2;
            (field.Sample({(m - v->origin[0]) / 0.5, jy, kz}) >= 0.5 ? lo : hi) = m;
        }
        return lo;
    };
    double worst_vs_data = 0, worst_data_vs_circle = 0, worst_vs_circle = 0;
    double top = -1e9, bottom = 1e9, widest = 0;
    for (int y = 0; y < s.height; ++y) {
        int left = -1, right = -1;
        for (int x = 0; x < s.width; ++x) {
            if (f.Pixel(x, y)[3] > 0.5) {
                if (left < 0) left = x;
                right = x;
            }
        }
        const double z = PixelZ(s, y);
        const double dw = data_half_width(z);
        if (left < 0) {
            EXPECT_LT(dw, 1.5 * px) << "row z = " << z;
            continue;
        }
        top = std::max(top, z);
        bottom = std::min(bottom, z);
        const double half = (PixelX(s, right) - PixelX(s, left) + px) / 2;
        widest = std::max(widest, 2 * half);
        const double circle = std::sqrt(std::max(0.0, R * R - z * z));
        if (std::abs(z) < R - 2) {
            worst_vs_data = std::max(worst_vs_data, std::abs(half - dw));
            worst_data_vs_circle = std::max(worst_data_vs_circle, std::abs(dw - circle));
            worst_vs_circle = std::max(worst_vs_circle, std::abs(half - circle));
        }
    }
    const double height = top - bottom + px;
    std::printf(
        "stability: anisotropic 0.5x0.5x4 mm sphere R 18: extent x %.2f mm, z %.2f mm (ratio "
        "%.4f); silhouette vs data %.3f mm, data vs circle %.3f mm, render vs circle %.3f mm "
        "(pixel %.3f mm)\n",
        widest, height, height / widest, worst_vs_data, worst_data_vs_circle, worst_vs_circle, px);
    EXPECT_NEAR(widest, 2 * R, 2 * px);
    EXPECT_NEAR(height, 2 * R, 2 * px);
    EXPECT_NEAR(height / widest, 1.0, 0.03);
    // No staircase beyond the data: the rendered outline follows the data's to within a pixel.
    EXPECT_LE(worst_vs_data, px + 0.05);
    EXPECT_LE(worst_vs_circle, worst_data_vs_circle + px + 0.05);

    // Opacity along the 4 mm axis and across the 0.5 mm axes uses millimetres.
    auto slab = MakeGrid({8, 8, 6}, {0.5, 0.5, 4}, ScalarType::kF32);
    std::fill(Voxels<float>(*slab), Voxels<float>(*slab) + slab->VoxelCount(), 1.0f);
    const double a = 0.05;
    for (Quality q : {Quality::kInteractive, Quality::kStill, Quality::kReference}) {
        for (int axis : {0, 2}) {
            Scene t;
            t.volume = slab;
            t.tf = WhiteMedium(0, 1, a, a);
            t.settings.quality = q;
            t.settings.early_termination = 1.0;
            t.camera = axis == 2 ? Ortho(1, {0, 0, 1}, {0, 1, 0}) : Ortho(1, {1, 0, 0}, {0, 0, 1});
            t.width = t.height = 8;
            const ImageF g = r.RenderLinear(t);  // interactive: 4 x 4 pixels
            const float centre = g.Pixel(g.width / 2, g.height / 2)[3];
            const double chord = axis == 2 ? 5 * 4.0 : 7 * 0.5;
            const double expected = 1 - std::pow(1 - a, chord);
            std::printf(
                "stability: anisotropic slab %s along %s (%.1f mm): alpha %.5f expected %.5f\n",
                QualityName(q), axis == 2 ? "z" : "x", chord, centre, expected);
            EXPECT_NEAR(centre, expected, 2e-4) << QualityName(q) << " axis " << axis;
        }
    }
}

// ---- camera inside, near and far ----------------------------------------------------------------

TEST(Camera, InsideOnTheFaceAndClippedAtEveryQuality) {
    // Box of 33^3 unit voxels (faces at +-16 mm), opacity 0.05 per mm, perspective camera.
    auto v = MakeGrid({33, 33, 33}, {1, 1, 1}, ScalarType::kF32);
    std::fill(Voxels<float>(*v), Voxels<float>(*v) + v->VoxelCount(), 1.0f);
    const double a = 0.05;
    auto alpha_of = [&](double mm) { return 1 - std::pow(1 - a, std::max(mm, 0.0)); };
    CpuRenderer r(2);
    struct View {
        const char* name;
        Vec3d eye, dir;
        double near_mm, far_mm;
        double chord;  // medium along the centre ray
    };
    const double d3 = 1 / std::sqrt(3.0);
    const std::vector<View> views = {
        {"inside, along +y", {0, 0, 0}, {0, 1, 0}, 0, 1e30, 16},
        {"inside, diagonal", {2, -3, 1}, {d3, d3, d3}, 0, 1e30, (16 - 2) * std::sqrt(3.0)},
        {"eye on the face", {0, -16, 0}, {0, 1, 0}, 0, 1e30, 32},
        {"outside, near 20 far 40", {0, -30, 0}, {0, 1, 0}, 20, 40, 40 - 20},
        {"inside, near 10", {0, 0, 0}, {0, 1, 0}, 10, 1e30, 6},
        {"inside, far 5", {0, 0, 0}, {0, 1, 0}, 0, 5, 5},
        {"near 4, far 4.001", {0, 0, 0}, {0, 1, 0}, 4, 4.001, 0.001},
    };
    for (const View& w : views) {
        for (Quality q : {Quality::kInteractive, Quality::kStill, Quality::kReference}) {
            Scene s;
            s.volume = v;
            s.tf = WhiteMedium(0, 1, a, a);
            s.settings.quality = q;
            s.settings.early_termination = 1.0;
            s.camera.position = w.eye;
            s.camera.focal_point = {w.eye[0] + w.dir[0] * 10, w.eye[1] + w.dir[1] * 10,
                                    w.eye[2] + w.dir[2] * 10};
            s.camera.view_up = std::abs(w.dir[2]) > 0.9 ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
            s.camera.near_mm = w.near_mm;
            s.camera.far_mm = w.far_mm;
            s.width = s.height = 33;
            const ImageF f = r.RenderLinear(s);
            ASSERT_TRUE(AllFinite(f));
            // Interactive renders 17x17: the centre pixel is still the centre ray.
            const float got = f.Pixel(f.width / 2, f.height / 2)[3];
            const double expected = alpha_of(w.chord);
            std::printf("stability: camera %-26s %-11s centre alpha %.5f expected %.5f\n", w.name,
                        QualityName(q), got, expected);
            EXPECT_NEAR(got, expected, 2e-4) << w.name << " " << QualityName(q);
        }
    }
    // An empty clipping range is refused with a sentence, not rendered.
    Scene s;
    s.volume = v;
    s.tf = WhiteMedium(0, 1, a, a);
    s.camera.near_mm = 8;
    s.camera.far_mm = 4;
    try {
        r.RenderLinear(s);
        ADD_FAILURE() << "near > far was accepted";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("clipping range"), std::string::npos) << e.what();
    }
}

// ---- one slice, one voxel -----------------------------------------------------------------------

TEST(TinyVolumes, OneSliceAndOneVoxelAreSlabsOfTheirSpacing) {
    const double a = 0.2;
    CpuRenderer r(2);
    // 16 x 16 x 1 with 2.5 mm slices: a slab 15 x 15 x 2.5 mm (the one slice's thickness).
    auto slice = MakeGrid({16, 16, 1}, {1, 1, 2.5}, ScalarType::kF32);
    std::fill(Voxels<float>(*slice), Voxels<float>(*slice) + slice->VoxelCount(), 1.0f);
    // 1 x 1 x 1 with 2 mm spacing: a 2 mm cube.
    auto voxel = MakeGrid({1, 1, 1}, {2, 2, 2}, ScalarType::kF32);
    Voxels<float>(*voxel)[0] = 1.0f;
    // Pixels whose centre lies strictly inside |x| < ex, |y| < ey on the screen of Ortho(h).
    auto inside = [](int size, double h, double ex, double ey) {
        int n = 0;
        for (int y = 0; y < size; ++y)
            for (int x = 0; x < size; ++x) {
                const double sx = (2.0 * (x + 0.5) / size - 1) * h;
                const double sy = (1 - 2.0 * (y + 0.5) / size) * h;
                n += std::abs(sx) < ex && std::abs(sy) < ey ? 1 : 0;
            }
        return n;
    };
    for (Quality q : {Quality::kStill, Quality::kReference}) {
        for (double step : {0.0, 0.3, 1.0, 2.0, 2.5, 7.0}) {
            for (bool jitter : {true, false}) {
                auto run = [&](std::shared_ptr<Volume> vol, Camera cam, int size) {
                    Scene s;
                    s.volume = vol;
                    s.tf = WhiteMedium(0, 1, a, a);
                    s.camera = cam;
                    s.width = s.height = size;
                    s.settings.quality = q;
                    s.settings.step_mm = step;
                    s.settings.jitter = jitter;
                    s.settings.early_termination = 1.0;
                    s.settings.resolution_scale = 1.0;
                    return r.RenderLinear(s);
                };
                // A step longer than the structure with jitter on (the reference never jitters):
                // the jittered sample may fall past the exit; the core then samples the chord's
                // middle, so every pixel still sees the structure (docs/ACCURACY.md 6.5).
                // Face-on through the slice: alpha = 1 - (1 - a)^2.5 on the 15 mm square.
                const ImageF face = run(slice, Ortho(10.1, {0, 0, 1}, {0, 1, 0}), 40);
                int covered = 0;
                for (std::size_t i = 0; i < face.PixelCount(); ++i) {
                    if (face.rgba[i * 4 + 3] > 0) {
                        ++covered;
                        ASSERT_NEAR(face.rgba[i * 4 + 3], 1 - std::pow(1 - a, 2.5), 2e-4)
                            << "step " << step;
                    }
                }
                const int want_face = inside(40, 10.1, 7.5, 7.5);
                // Edge-on: a line 2.5 mm thick with 15 mm of medium along y.
                const ImageF edge = run(slice, Ortho(10.1), 40);
                int rows = 0;
                for (int y = 0; y < edge.height; ++y) {
                    const float al = edge.Pixel(20, y)[3];
                    if (al > 0) {
                        ++rows;
                        EXPECT_NEAR(al, 1 - std::pow(1 - a, 15.0), 2e-4) << "step " << step;
                    }
                }
                EXPECT_EQ(rows, inside(40, 10.1, 10.1, 1.25) / 40) << "step " << step;
                // The one-voxel cube along each axis: alpha = 1 - (1 - a)^2 over a 2 mm square.
                int cube = 0;
                for (Vec3d dir : {Vec3d{0, 1, 0}, Vec3d{1, 0, 0}, Vec3d{0, 0, 1}}) {
                    const Vec3d up = dir[2] > 0 ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
                    const ImageF c = run(voxel, Ortho(2, dir, up), 16);
                    for (std::size_t i = 0; i < c.PixelCount(); ++i) {
                        if (c.rgba[i * 4 + 3] > 0) {
                            ++cube;
                            ASSERT_NEAR(c.rgba[i * 4 + 3], 1 - std::pow(1 - a, 2.0), 2e-4);
                        }
                    }
                }
                const int want_cube = 3 * inside(16, 2, 1, 1);
                EXPECT_EQ(covered, want_face) << "step " << step << " jitter " << jitter;
                EXPECT_EQ(cube, want_cube) << "step " << step << " jitter " << jitter;
                if (q == Quality::kStill && jitter && step >= 2.0) {
                    std::printf(
                        "stability: step %.1f mm, jitter on: the 2.5 mm slice covers %.1f %% of "
                        "its pixels, the 2 mm voxel %.1f %%\n",
                        step, 100.0 * covered / want_face, 100.0 * cube / want_cube);
                }
            }
        }
    }
    std::printf(
        "stability: one slice (2.5 mm) and one voxel (2 mm): alpha exact (2e-4) and full coverage "
        "at every step and quality, jittered or not\n");
}

// ---- NaN and infinite voxels --------------------------------------------------------------------

TEST(NonFinite, NanAndInfVoxelsStayLocalAndNeverReachThePixels) {
    auto clean = MakeGrid({32, 32, 32}, {1, 1, 1}, ScalarType::kF32);
    std::fill(Voxels<float>(*clean), Voxels<float>(*clean) + clean->VoxelCount(), 1.0f);
    auto bad = std::make_shared<Volume>(*clean);
    const float inf = std::numeric_limits<float>::infinity();
    struct Bad {
        int i, j, k;
        float value;
        const char* name;
    };
    const Bad bads[] = {{10, 16, 10, std::numeric_limits<float>::quiet_NaN(), "NaN"},
                        {22, 16, 10, inf, "+Inf"},
                        {10, 16, 22, -inf, "-Inf"},
                        {22, 16, 22, inf, "+Inf next to -Inf"},
                        {23, 16, 22, -inf, "-Inf next to +Inf"}};
    for (const Bad& b : bads) Voxels<float>(*bad)[Index(*bad, b.i, b.j, b.k)] = b.value;
    CpuRenderer r(2);
    for (BlendMode m : {BlendMode::kComposite, BlendMode::kMip, BlendMode::kMinip,
                        BlendMode::kAverage, BlendMode::kIsosurface}) {
        for (bool shade : {false, true}) {
            Scene s;
            s.volume = clean;
            s.tf = WhiteMedium(0, 2, 0.05, 0.05, shade);
            s.tf.colour = {{0, 0, 0, 0}, {2, 1, 1, 1}};  // +Inf shows as the table's top entry
            s.settings.mode = m;
            s.settings.iso_value = 0.5;
            s.settings.early_termination = 1.0;
            s.camera = Ortho(16);
            s.width = s.height = 64;  // 0.5 mm pixels
            const ImageF want = r.RenderLinear(s);
            s.volume = bad;
            const ImageF got = r.RenderLinear(s);
            ASSERT_TRUE(AllFinite(got)) << BlendModeName(m);
            int affected = 0;
            double worst = 0;
            for (int y = 0; y < 64; ++y)
                for (int x = 0; x < 64; ++x) {
                    // Voxel (i, ., k) sits at world x = i - 15.5, z = k - 15.5.
                    bool near = false;
                    for (const Bad& b : bads) {
                        near = near || (std::abs(PixelX(s, x) - (b.i - 15.5)) < 1.0 &&
                                        std::abs(PixelZ(s, y) - (b.k - 15.5)) < 1.0);
                    }
                    const float* g = got.Pixel(x, y);
                    const float* w = want.Pixel(x, y);
                    double d = 0;
                    for (int c = 0; c < 4; ++c)
                        d = std::max(d, std::abs(static_cast<double>(g[c]) - w[c]));
                    if (!near) {
                        ASSERT_EQ(d, 0.0) << BlendModeName(m) << " pixel " << x << "," << y
                                          << ": a non-finite voxel reached beyond its support";
                    } else if (d > 0) {
                        ++affected;
                        worst = std::max(worst, d);
                    }
                }
            std::printf(
                "stability: non-finite voxels, %s%s: %d pixels differ (all within one voxel of a "
                "bad voxel), largest change %.3f\n",
                BlendModeName(m), shade ? " shaded" : "", affected, worst);
        }
    }
    // The block grid and the histogram leave non-finite voxels out of the value range.
    const BlockGrid g = BlockGrid::Build(*bad);
    EXPECT_EQ(g.finite_min, 1.0);
    EXPECT_EQ(g.finite_max, 1.0);
    EXPECT_EQ(ComputeHistogram(*bad).non_finite, 5u);
}

// ---- huge dynamic range -------------------------------------------------------------------------

TEST(DynamicRange, ValuesFrom1eMinus30To1e30) {
    const double R = 12;
    auto sphere = [&](double scale, double background) {
        auto v = MakeGrid({32, 32, 32}, {1, 1, 1}, ScalarType::kF32);
        auto* p = Voxels<float>(*v);
        for (int k = 0; k < 32; ++k)
            for (int j = 0; j < 32; ++j)
                for (int i = 0; i < 32; ++i) {
                    const double r = std::sqrt((i - 15.5) * (i - 15.5) + (j - 15.5) * (j - 15.5) +
                                               (k - 15.5) * (k - 15.5));
                    const double x = std::clamp((R - r) / 3 + 0.5, 0.0, 1.0);
                    p[Index(*v, i, j, k)] = static_cast<float>(x > 0 ? x * scale : background);
                }
        return v;
    };
    CpuRenderer r(2);
    auto scene = [&](std::shared_ptr<Volume> v, double scale, bool shade, Quality q) {
        Scene s;
        s.volume = v;
        s.tf.colour = {{0, 0.2, 0.4, 1}, {scale, 1, 0.9, 0.6}};
        s.tf.opacity = {{0, 0}, {0.3 * scale, 0}, {scale, 0.4}};
        s.tf.shade = shade;
        s.settings.quality = q;
        s.settings.jitter = false;
        s.camera = DefaultCamera(*v);
        Azimuth(s.camera, 20);
        s.width = s.height = 48;
        return s;
    };
    // Scale invariance: the same object at 1 and at 1e30 (background 1e-30) renders alike.
    struct Row {
        const char* what;
        double value;
    };
    for (bool shade : {false, true}) {
        for (Quality q : {Quality::kStill, Quality::kReference}) {
            const ImageF unit = r.RenderLinear(scene(sphere(1, 0), 1, shade, q));
            const ImageF huge = r.RenderLinear(scene(sphere(1e30, 1e-30), 1e30, shade, q));
            // The mitigation available today: stored values 0..1 with slope 1e30 (a reader
            // that normalises huge float data into slope/intercept).
            auto normalised = sphere(1, 1e-60);
            normalised->slope = 1e30;
            const ImageF sloped = r.RenderLinear(scene(normalised, 1e30, shade, q));
            ASSERT_TRUE(AllFinite(huge));
            ASSERT_TRUE(AllFinite(sloped));
            const double d_huge = 255 * MaxAbsDiff(unit, huge, 3);
            const double d_sloped = 255 * MaxAbsDiff(unit, sloped, 3);
            std::printf(
                "stability: values x1e30 (background 1e-30), %s %s: max diff to x1 %.2f levels; "
                "stored 0..1 with slope 1e30: %.2f levels\n",
                shade ? "shaded" : "unshaded", QualityName(q), d_huge, d_sloped);
            EXPECT_LT(d_sloped, 0.6);
            // Float gradients of 1e30 / mm overflow in |g|^2: Shade() scales them by their
            // largest component first (unshaded before: 122 levels at the still level).
            EXPECT_LT(d_huge, 0.6);
        }
    }
    // One outlier voxel of 1e30 used to stretch the 4096-entry table over 0..1e30: the object
    // (values 0..1) fell into entry 0 and vanished (alpha 0.992 -> 0.000, 232 levels). The table
    // now spans the TF's own point range within the volume's values: the outlier changes nothing
    // (skipping on or off: the skip grid reads the same clamped table).
    auto outlier = sphere(1, 0);
    Voxels<float>(*outlier)[0] = 1e30f;
    Scene plain = scene(sphere(1, 0), 1, false, Quality::kStill);
    plain.tf.opacity.push_back({1.01, 0});  // values above the object's are transparent
    Scene with_outlier = plain;
    with_outlier.volume = outlier;
    const ImageF want = r.RenderLinear(plain);
    const ImageF kept = r.RenderLinear(with_outlier);
    with_outlier.settings.empty_space_skipping = false;
    const ImageF kept_noskip = r.RenderLinear(with_outlier);
    ASSERT_TRUE(AllFinite(kept));
    double max_want = 0, max_kept = 0;
    for (std::size_t i = 0; i < want.PixelCount(); ++i) {
        max_want = std::max(max_want, static_cast<double>(want.rgba[i * 4 + 3]));
        max_kept = std::max(max_kept, static_cast<double>(kept.rgba[i * 4 + 3]));
    }
    const double d_kept = 255 * MaxAbsDiff(want, kept, 3);
    const double d_skip = 255 * MaxAbsDiff(kept, kept_noskip, 4);
    std::printf(
        "stability: one 1e30 outlier voxel: object alpha %.3f -> %.3f, max error %.2f levels "
        "(skipping on vs off %.2g)\n",
        max_want, max_kept, d_kept, d_skip);
    EXPECT_GT(max_want, 0.5);
    EXPECT_LT(d_kept, 1.0);
    EXPECT_LT(d_skip, 1e-3);

    // Values beyond the table clamp to its end entries, which hold the TF's values there: a TF
    // over 0.2..0.8 of a 0..1 volume, non-zero and different at both ends.
    Scene part = scene(sphere(1, 0), 1, false, Quality::kStill);
    part.tf.colour = {{0.2, 0.1, 0.2, 0.3}, {0.8, 0.9, 0.8, 0.7}};
    part.tf.opacity = {{0.2, 0.3}, {0.5, 0.9}, {0.8, 0.1}};
    FramePlan<float> plan;
    BuildFramePlan(part, part.camera, nullptr, &plan);
    double worst = 0;
    for (double x : {-1e30, -5.0, 0.0, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 1.0, 7.0, 1e30}) {
        const core::V4<double> c = core::LookupTf(plan.params.tf, x);
        const auto want_c = part.tf.Colour(x);
        worst = std::max({worst, std::abs(c.x - want_c[0]), std::abs(c.y - want_c[1]),
                          std::abs(c.z - want_c[2]), std::abs(c.w - part.tf.Opacity(x))});
    }
    std::printf(
        "stability: TF table over the TF's points, lookups inside and beyond: max error "
        "%.2g\n",
        worst);
    EXPECT_LT(worst, 5e-4);  // linear between entries: 2e-4 across the kink at 0.5
}

// ---- hardware trilinear (8-bit weights) ---------------------------------------------------------

TEST(HardwareTrilinear, EmulatedEightBitWeightsAgainstSoftware) {
    // The emulation harness reproduces the CPU backend exactly with the software sampler.
    auto colin = bench::LoadCached(test::DataPath("mricron/ch2.nii.gz"));
    const Histogram h = ComputeHistogram(*colin);
    CpuRenderer r(2);
    {
        Scene s;
        s.volume = colin;
        s.tf = MakePreset("MR-Default", h);
        s.camera = bench::ObliqueCamera(*colin, 1.3);
        s.width = s.height = 48;
        s.settings.empty_space_skipping = false;
        FramePlan<float> plan;
        BuildFramePlan(s, s.camera, nullptr, &plan);
        const core::GridSampler<std::uint8_t, float> soft{colin->As<std::uint8_t>(), 181, 217, 181};
        const ImageF mine = bench::RenderWithSampler(plan.params, soft, 2);
        const ImageF cpu = r.RenderLinear(s);
        // The renderer library is built for x86-64-v3 (fused multiply-add), this test is not:
        // equal up to float rounding, and equal 8-bit pixels but for rounding at .5.
        const double diff = MaxAbsDiff(mine, cpu);
        std::printf(
            "stability: bench loop with the software sampler vs CpuRenderer: max diff %.2g\n",
            diff);
        // 3.4e-3 in one pixel at the still level's 1/4-voxel step: one shaded sample whose normal
        // rounds differently with and without fused multiply-add.
        EXPECT_LT(diff, 5e-3) << "the harness must reproduce the CPU backend";
        EXPECT_LE(CompareImages(ToImage(mine), ToImage(cpu)).max_abs_error, 1);
    }
    // Sampler level: on a ramp of D per voxel, |hw - sw| <= D/512 (round) or D/256 (truncate), and
    // the quantisation is really there.
    {
        const double D = 1000;
        std::vector<float> ramp(16 * 4 * 4);
        for (int k = 0; k < 4; ++k)
            for (int j = 0; j < 4; ++j)
                for (int i = 0; i < 16; ++i)
                    ramp[static_cast<std::size_t>(i + 16 * (j + 4 * k))] =
                        static_cast<float>(D * i);
        const core::GridSampler<float, float> sw{ramp.data(), 16, 4, 4};
        const bench::Fixed8TrilinearSampler<float, float> hw_r{ramp.data(), 16, 4, 4,
                                                               bench::WeightRounding::kRound};
        const bench::Fixed8TrilinearSampler<float, float> hw_t{ramp.data(), 16, 4, 4,
                                                               bench::WeightRounding::kTruncate};
        std::mt19937 rng(3);
        std::uniform_real_distribution<float> ux(0, 15), uy(0, 3);
        double er = 0, et = 0;
        for (int n = 0; n < 20000; ++n) {
            const core::V3<float> q{ux(rng), uy(rng), uy(rng)};
            er = std::max(er, static_cast<double>(std::abs(hw_r.Sample(q) - sw.Sample(q))));
            et = std::max(et, static_cast<double>(std::abs(hw_t.Sample(q) - sw.Sample(q))));
        }
        // At voxel centres the two agree exactly.
        EXPECT_EQ(hw_r.Sample({3, 1, 2}), sw.Sample({3, 1, 2}));
        std::printf(
            "stability: 8-bit weights on a ramp of %g per voxel: max |hw - sw| %.3f (round), "
            "%.3f (truncate); bounds %.3f, %.3f\n",
            D, er, et, D / 512, D / 256);
        EXPECT_LE(er, D / 512 * 1.001 + 0.01);
        EXPECT_GE(er, D / 512 * 0.9);
        EXPECT_LE(et, D / 256 * 1.001 + 0.01);
        EXPECT_GE(et, D / 256 * 0.9);
        // Through a linear grey ramp of width W (data units, black to white), the pixel error is
        // 255 D / (512 W) levels: visible (>= 1 level) once the TF goes from black to white
        // within about half of one voxel's change in value.
        for (double W : {4000.0, 1000.0, 500.0, 250.0, 100.0}) {
            double worst = 0;
            for (int n = 0; n < 20000; ++n) {
                const core::V3<float> q{ux(rng), uy(rng), uy(rng)};
                const double a = sw.Sample(q), b = hw_r.Sample(q);
                const double v0 = std::floor(a / W) * W;  // a ramp starting under this sample
                auto grey = [&](double x) { return 255 * std::clamp((x - v0) / W, 0.0, 1.0); };
                worst = std::max(worst, std::abs(grey(a) - grey(b)));
            }
            std::printf(
                "stability: 8-bit weights, TF ramp of %.2f voxel-changes: max pixel error "
                "%.2f levels (predicted %.2f)\n",
                W / D, worst, 255 * D / (512 * W));
            EXPECT_LE(worst, 255 * D / (512 * W) * 1.01 + 0.01);
        }
    }
    // Real scenes at still settings: where does the difference show?
    auto ct =
        bench::SyntheticCt(*colin, *bench::LoadCached(test::DataPath("mricron/ch2bet.nii.gz")));
    const Histogram hct = ComputeHistogram(*ct);
    struct Case {
        const char* name;
        std::shared_ptr<const Volume> v;
        TransferFunction tf;
        BlendMode mode;
        double max_allowed;  // 8-bit levels, for the assertion
    };
    TransferFunction iso_tf = MakePreset("MR-Default", h);
    const std::vector<Case> cases = {
        {"Colin27 MR-Default DVR", colin, MakePreset("MR-Default", h), BlendMode::kComposite, 30},
        {"Colin27 MR-MIP MIP", colin, MakePreset("MR-MIP", h), BlendMode::kMip, 30},
        {"Colin27 isosurface", colin, iso_tf, BlendMode::kIsosurface, 255},
        {"synthetic CT CT-Bone DVR", ct, MakePreset("CT-Bone", hct), BlendMode::kComposite, 60},
        {"synthetic CT CT-Soft-Tissue DVR", ct, MakePreset("CT-Soft-Tissue", hct),
         BlendMode::kComposite, 255},
    };
    for (const Case& c : cases) {
        Scene s;
        s.volume = c.v;
        s.tf = c.tf;
        s.settings.mode = c.mode;
        s.settings.iso_value = h.Percentile(0.35);
        s.camera = bench::ObliqueCamera(*c.v, 1.3);
        s.width = s.height = 96;
        const BlockGrid grid = BlockGrid::Build(*c.v);
        const Image sw = ToImage(bench::RenderFiltered(s, &grid, bench::Filter::kSoftware, 2));
        for (auto filter : {bench::Filter::kFixed8Round, bench::Filter::kFixed8Truncate}) {
            const Image hw = ToImage(bench::RenderFiltered(s, &grid, filter, 2));
            const ImageDiff d = CompareImages(hw, sw);
            int over2 = 0;
            for (std::size_t i = 0; i < hw.PixelCount(); ++i) {
                int m = 0;
                for (int ch = 0; ch < 3; ++ch)
                    m = std::max(m, std::abs(hw.rgba[i * 4 + ch] - sw.rgba[i * 4 + ch]));
                over2 += m > 2 ? 1 : 0;
            }
            std::printf(
                "stability: 8-bit weights (%s) vs software, %s: PSNR %.1f dB, max err %d, mean "
                "%.3f, pixels off by > 2 levels %.2f %%\n",
                filter == bench::Filter::kFixed8Round ? "round" : "truncate", c.name, d.psnr_db,
                d.max_abs_error, d.mean_abs_error,
                100.0 * over2 / static_cast<double>(hw.PixelCount()));
            EXPECT_LE(d.max_abs_error, c.max_allowed) << c.name;
            EXPECT_GT(d.psnr_db, 25.0) << c.name;
        }
    }
}

// ---- JPEG against the lossless still ------------------------------------------------------------

TEST(Jpeg, QualityAgainstTheLosslessStill) {
    auto colin = bench::LoadCached(test::DataPath("mricron/ch2.nii.gz"));
    const Histogram h = ComputeHistogram(*colin);
    CpuRenderer r(2);
    struct Case {
        const char* name;
        TransferFunction tf;
        BlendMode mode;
    };
    const std::vector<Case> cases = {
        {"MR-Default DVR", MakePreset("MR-Default", h), BlendMode::kComposite},
        {"MR-MIP MIP", MakePreset("MR-MIP", h), BlendMode::kMip}};
    for (const Case& c : cases) {
        Scene s;
        s.volume = colin;
        s.tf = c.tf;
        s.settings.mode = c.mode;
        s.camera = bench::ObliqueCamera(*colin, 1.3);
        s.width = s.height = 256;
        const Image still = r.Render(s);
        const std::vector<std::uint8_t> png = EncodePng(still);
        const Image back = DecodePng(png.data(), png.size());
        Image rgb = still;  // PNG is sent without alpha
        for (std::size_t i = 0; i < rgb.PixelCount(); ++i) rgb.rgba[i * 4 + 3] = 255;
        EXPECT_EQ(back.rgba, rgb.rgba) << "PNG must be lossless";
        std::printf("stability: JPEG vs lossless still, %s 256x256: PNG %zu bytes\n", c.name,
                    png.size());
        double prev_psnr = 0;
        std::size_t prev_bytes = 0;
        for (int q : {50, 75, 85, 90, 95, 100}) {
            const std::vector<std::uint8_t> jpg = EncodeJpeg(still, q);
            const Image dec = DecodeJpeg(jpg.data(), jpg.size());
            const ImageDiff d = CompareImages(dec, still);
            std::printf(
                "stability: JPEG q%3d %s: PSNR %.2f dB, SSIM %.4f, max err %3d, mean %.3f, "
                "%zu bytes (%.1f %% of PNG)\n",
                q, c.name, d.psnr_db, d.ssim, d.max_abs_error, d.mean_abs_error, jpg.size(),
                100.0 * static_cast<double>(jpg.size()) / static_cast<double>(png.size()));
            EXPECT_GT(d.psnr_db, prev_psnr - 0.3) << "quality " << q;
            EXPECT_GT(jpg.size(), prev_bytes) << "quality " << q;
            if (q >= 85) {
                EXPECT_GT(d.psnr_db, 35.0);
            }
            if (q == 100) {
                EXPECT_GT(d.ssim, 0.99);
            }
            prev_psnr = d.psnr_db;
            prev_bytes = jpg.size();
        }
    }
}

// ---- the calibration the daemon reports
// -----------------------------------------------------------

TEST(Calibration, EveryLevelAndModeHasAMeasuredEstimate) {
    for (Quality q : {Quality::kInteractive, Quality::kStill, Quality::kReference}) {
        for (BlendMode m : {BlendMode::kComposite, BlendMode::kMip, BlendMode::kMinip,
                            BlendMode::kAverage, BlendMode::kIsosurface}) {
            const ErrorEstimate e = EstimateError(q, m);
            EXPECT_TRUE(e.measured) << QualityName(q) << " " << BlendModeName(m);
            EXPECT_GE(e.p99_error, 0);
            EXPECT_LE(e.p99_error, e.max_error);
            EXPECT_LE(e.max_error, 255);
            EXPECT_GT(e.psnr_db, 0);
            EXPECT_EQ(EstimatedMaxError(q, m), e.p99_error);
            // Sharp TFs: their own row where measured (DVR), else the smooth one.
            const ErrorEstimate sharp = EstimateError(q, m, TfClass::kSharp);
            EXPECT_TRUE(sharp.measured);
            if (m != BlendMode::kComposite) {
                EXPECT_EQ(sharp.p99_error, e.p99_error);
            }
        }
        // Finer levels are estimated at least as accurate as coarser ones.
        if (q != Quality::kInteractive) {
            const Quality coarser = q == Quality::kStill ? Quality::kInteractive : Quality::kStill;
            EXPECT_LE(EstimatedMaxError(q, BlendMode::kComposite),
                      EstimatedMaxError(coarser, BlendMode::kComposite));
        }
    }
    EXPECT_NE(std::string(CalibrationSource()).find("surlens-bench"), std::string::npos);
    // The presets: CT-Soft-Tissue's opacity jumps 0 -> 1 within 7 HU, MR-Default ramps slowly.
    auto colin = bench::LoadCached(test::DataPath("mricron/ch2.nii.gz"));
    const Histogram h = ComputeHistogram(*colin);
    EXPECT_EQ(ClassifyTransferFunction(MakePreset("CT-Soft-Tissue", h), 4095), TfClass::kSharp);
    EXPECT_EQ(ClassifyTransferFunction(MakePreset("CT-AAA", h), 4095), TfClass::kSharp);
    EXPECT_EQ(ClassifyTransferFunction(MakePreset("CT-Bone", h), 4095), TfClass::kSmooth);
    EXPECT_EQ(ClassifyTransferFunction(MakePreset("MR-Default", h), h.hi - h.lo), TfClass::kSmooth);
    EXPECT_EQ(ClassifyTransferFunction(MakePreset("MR-MIP", h), h.hi - h.lo), TfClass::kSmooth);
    // CT-Soft-Tissue gets the sharp row: pre-integrated at the levels, it is no longer the worst
    // (still p99 150 levels post-classified, 2 pre-integrated), but it is its own measurement.
    for (Quality q : {Quality::kInteractive, Quality::kStill}) {
        const ErrorEstimate soft =
            EstimateError(q, BlendMode::kComposite, MakePreset("CT-Soft-Tissue", h), {-1024, 3071});
        const ErrorEstimate sharp = EstimateError(q, BlendMode::kComposite, TfClass::kSharp);
        EXPECT_EQ(soft.p99_error, sharp.p99_error);
        EXPECT_EQ(soft.psnr_db, sharp.psnr_db);
        EXPECT_NE(sharp.psnr_db, EstimateError(q, BlendMode::kComposite).psnr_db);
    }
}

}  // namespace
}  // namespace surlens
