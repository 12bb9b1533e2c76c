// Error targets (renderer/calibration.h): the choice among the calibrated settings, and what
// ApplyTargetError writes into a scene. That the delivered error meets the target on scenes the
// calibration never saw is surlens-bench --targets' check (docs/ACCURACY.md, "Error targets").
#include <gtest/gtest.h>

#include <memory>

#include "renderer/calibration.h"
#include "renderer/error.h"
#include "renderer/histogram.h"
#include "renderer/transfer_function.h"
#include "tests/support/phantoms.h"

namespace surlens {
namespace {

TargetError Psnr(double db) { return {ErrorMetric::kPsnrDb, db}; }
TargetError P99(double levels) { return {ErrorMetric::kP99, levels}; }

TEST(TargetError, EveryMetTargetIsMetByTheWorstCalibratedError) {
    for (Backend b : {Backend::kCpu, Backend::kCuda}) {
        for (int jpeg : {0, 85}) {
            double last_cost = 0;
            for (double db = 20; db <= 70; db += 0.5) {
                const TargetChoice c =
                    ChooseForTarget(Psnr(db), b, BlendMode::kComposite, TfClass::kSmooth, jpeg);
                ASSERT_TRUE(c.calibrated);
                if (!c.met) continue;
                EXPECT_GE(c.setting.error.psnr_db, db);
                EXPECT_EQ(c.setting.jpeg_quality, jpeg);
                // A tighter target never costs less (but for the 5 % that buys accuracy).
                EXPECT_GE(c.setting.relative_cost * 1.05 + 1e-9, last_cost) << db << " dB";
                last_cost = c.setting.relative_cost;
            }
            for (double levels = 0; levels <= 64; ++levels) {
                const TargetChoice c =
                    ChooseForTarget(P99(levels), b, BlendMode::kMip, TfClass::kSmooth, jpeg);
                if (c.met) {
                    EXPECT_LE(c.setting.error.p99_error, levels);
                }
            }
        }
    }
}

TEST(TargetError, AnUnreachableTargetGetsTheMostAccurateSetting) {
    const TargetChoice easy =
        ChooseForTarget(Psnr(25), Backend::kCpu, BlendMode::kComposite, TfClass::kSmooth, 0);
    const TargetChoice hard =
        ChooseForTarget(Psnr(99), Backend::kCpu, BlendMode::kComposite, TfClass::kSmooth, 0);
    ASSERT_TRUE(easy.met);
    EXPECT_TRUE(hard.calibrated);
    EXPECT_FALSE(hard.met);
    EXPECT_GT(hard.setting.error.psnr_db, easy.setting.error.psnr_db);
    EXPECT_GT(hard.setting.relative_cost, easy.setting.relative_cost);
    EXPECT_LT(hard.setting.step_vox, easy.setting.step_vox);
}

TEST(TargetError, AnEncoderNobodyMeasuredIsNotCalibrated) {
    const TargetChoice c =
        ChooseForTarget(Psnr(30), Backend::kCpu, BlendMode::kComposite, TfClass::kSmooth, 42);
    EXPECT_FALSE(c.calibrated);
    EXPECT_FALSE(c.met);
}

TEST(TargetError, TheTwoBackendsHaveTheirOwnCosts) {
    // A loose target: on the CPU the samples are most of a frame, so it renders at a reduced
    // resolution; on the GPU the PNG encode of the full frame is most of it, so fewer pixels save
    // little and it renders them all at a step as fine as the CPU's, more accurately for free.
    for (double db : {20.0, 25.0}) {
        const TargetChoice cpu =
            ChooseForTarget(Psnr(db), Backend::kCpu, BlendMode::kComposite, TfClass::kSmooth, 0);
        const TargetChoice gpu =
            ChooseForTarget(Psnr(db), Backend::kCuda, BlendMode::kComposite, TfClass::kSmooth, 0);
        ASSERT_TRUE(cpu.met && gpu.met) << db;
        EXPECT_LT(cpu.setting.resolution_scale, 1) << db;
        EXPECT_EQ(gpu.setting.resolution_scale, 1) << db;
        EXPECT_LE(gpu.setting.step_vox, cpu.setting.step_vox) << db;
        EXPECT_GT(gpu.setting.error.psnr_db, cpu.setting.error.psnr_db) << db;
    }
}

TEST(TargetError, ApplyWritesTheChoiceInVoxelsOfTheFinestAxis) {
    Scene s;
    auto v = test::SphereVolume(24, 8.0);
    v->spacing = {0.5, 1.0, 2.0};  // anisotropic: the step is in units of the 0.5 mm axis
    s.volume = v;
    s.tf = MakePreset("MR-Default", ComputeHistogram(*v, 256));
    const auto range = v->ValueRange();
    Scene untouched = s;
    EXPECT_FALSE(ApplyTargetError(&untouched, Backend::kCpu, range, 0).calibrated);
    EXPECT_EQ(untouched.settings.step_mm, 0);  // no target: nothing changes

    s.settings.target_error = Psnr(35);
    const TargetChoice c = ApplyTargetError(&s, Backend::kCpu, range, 0);
    ASSERT_TRUE(c.met);
    EXPECT_DOUBLE_EQ(s.settings.step_mm, c.setting.step_vox * 0.5);
    EXPECT_EQ(s.settings.early_termination, c.setting.early_termination);
    EXPECT_EQ(s.settings.resolution_scale, c.setting.resolution_scale);
    EXPECT_EQ(s.settings.preintegration,
              c.setting.preintegration ? Preintegration::kOn : Preintegration::kOff);
    EXPECT_NO_THROW(ValidateScene(s));
}

TEST(TargetError, ASharpTransferFunctionIsChosenForFromItsOwnRows) {
    Scene s;
    auto v = test::SphereVolume(24, 8.0);
    s.volume = v;
    const auto range = v->ValueRange();
    // Opacity jumps from 0 to 0.9 within 0.1 % of the value range: the sharp class.
    const double mid = 0.5 * (range[0] + range[1]), w = 0.001 * (range[1] - range[0]);
    s.tf.colour = {{range[0], 1, 1, 1}, {range[1], 1, 1, 1}};
    s.tf.opacity = {{range[0], 0}, {mid, 0}, {mid + w, 0.9}, {range[1], 0.9}};
    ASSERT_EQ(ClassifyTransferFunction(s.tf, range[1] - range[0]), TfClass::kSharp);
    s.settings.target_error = Psnr(35);
    const TargetChoice c = ApplyTargetError(&s, Backend::kCpu, range, 0);
    const TargetChoice smooth =
        ChooseForTarget(Psnr(35), Backend::kCpu, BlendMode::kComposite, TfClass::kSmooth, 0);
    ASSERT_TRUE(c.met);
    EXPECT_TRUE(c.setting.preintegration);  // every sharp row that meets 35 dB pre-integrates
    EXPECT_NE(c.setting.relative_cost, smooth.setting.relative_cost);
}

TEST(TargetError, OutOfRangeTargetsAreRefused) {
    Scene s;
    s.volume = test::SphereVolume(16, 5.0);
    s.tf = MakePreset("MR-Default", ComputeHistogram(*s.volume, 256));
    for (const TargetError& t : {Psnr(0), Psnr(101), Psnr(-3), P99(-1), P99(256)}) {
        s.settings.target_error = t;
        EXPECT_THROW(ValidateScene(s), Error) << t.value;
    }
    s.settings.target_error = P99(0);
    EXPECT_NO_THROW(ValidateScene(s));
}

}  // namespace
}  // namespace surlens
