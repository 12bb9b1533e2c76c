#include "renderer/calibration.h"

#include <cmath>

namespace surlens {

namespace {

struct Row {
    Quality quality;
    BlendMode mode;
    TfClass tf;
    double p99, max, mean, psnr, ssim;
};

// Filled from the output of (CPU backend, 2 shared cores, AMD EPYC; 2026-12-12)
//     build/bench/surlens-bench --quick --size 512 --out /tmp/bench-q
// section "Calibration": per quality level as ResolveQuality defines it (interactive: 1-voxel
// step, half resolution, early termination 0.99, sent as JPEG 85; still: 1/4-voxel step, early
// termination 0.999, PNG; sharp TFs pre-integrated at both, RenderSettings::preintegration auto),
// blend mode and TF class, the worst over the scenes measured at 512 x 512 (scene names after
// each row; docs/ACCURACY.md describes them). Reference rows: the reference against itself at
// half its step. Re-run and paste the rows when ResolveQuality, the core or the encoders change.
// Columns: level, mode, TF class, p99, max, mean (8-bit levels), PSNR dB, SSIM.
constexpr const char* kSource =
    "surlens-bench --quick --size 512 (CPU backend, 2026-12-12), docs/ACCURACY.md";
constexpr Row kTable[] = {
    {Quality::kInteractive, BlendMode::kComposite, TfClass::kSmooth, 28, 115, 2.831, 32.61,
     0.8960},  // big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {Quality::kInteractive, BlendMode::kComposite, TfClass::kSharp, 16, 202, 1.862, 32.34,
     0.9446},  // ct-soft
    {Quality::kInteractive, BlendMode::kMip, TfClass::kSmooth, 18, 144, 2.169, 34.47,
     0.9477},  // colin1mm, vessel
    {Quality::kInteractive, BlendMode::kMinip, TfClass::kSmooth, 11, 169, 0.606, 35.38,
     0.9869},  // colin1mm
    {Quality::kInteractive, BlendMode::kAverage, TfClass::kSmooth, 5, 212, 0.530, 41.06,
     0.9947},  // colin1mm
    {Quality::kInteractive, BlendMode::kIsosurface, TfClass::kSmooth, 27, 162, 1.395, 34.34,
     0.9417},  // colin1mm
    {Quality::kStill, BlendMode::kComposite, TfClass::kSmooth, 6, 26, 0.476, 46.56,
     0.9925},  // big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {Quality::kStill, BlendMode::kComposite, TfClass::kSharp, 2, 227, 0.263, 47.11,
     0.9964},  // ct-soft
    {Quality::kStill, BlendMode::kMip, TfClass::kSmooth, 3, 80, 0.249, 49.56,
     0.9973},  // colin1mm, vessel
    {Quality::kStill, BlendMode::kMinip, TfClass::kSmooth, 1, 201, 0.074, 41.84,
     0.9985},  // colin1mm
    {Quality::kStill, BlendMode::kAverage, TfClass::kSmooth, 1, 255, 0.068, 49.27,
     0.9995},  // colin1mm
    {Quality::kStill, BlendMode::kIsosurface, TfClass::kSmooth, 0, 188, 0.054, 42.20,
     0.9944},  // colin1mm
    {Quality::kReference, BlendMode::kComposite, TfClass::kSmooth, 1, 3, 0.045, 69.61,
     1.0000},  // big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {Quality::kReference, BlendMode::kComposite, TfClass::kSharp, 1, 1, 0.145, 60.49,
     0.9992},  // ct-soft
    {Quality::kReference, BlendMode::kMip, TfClass::kSmooth, 1, 5, 0.027, 66.79,
     1.0000},  // colin1mm, vessel
    {Quality::kReference, BlendMode::kMinip, TfClass::kSmooth, 0, 2, 0.003, 77.88,
     1.0000},  // colin1mm
    {Quality::kReference, BlendMode::kAverage, TfClass::kSmooth, 1, 1, 0.010, 77.98,
     1.0000},  // colin1mm
    {Quality::kReference, BlendMode::kIsosurface, TfClass::kSmooth, 0, 36, 0.000, 73.28,
     1.0000},  // colin1mm
};

}  // namespace

TfClass ClassifyTransferFunction(const TransferFunction& tf, double value_range) {
    if (!(value_range > 0) || !std::isfinite(value_range)) return TfClass::kSmooth;
    const double width = 0.01 * value_range;
    for (std::size_t i = 1; i < tf.opacity.size(); ++i) {
        const double dx = tf.opacity[i].x - tf.opacity[i - 1].x;
        const double da = std::abs(tf.opacity[i].a - tf.opacity[i - 1].a);
        if (da >= 0.3 && dx <= width) return TfClass::kSharp;
    }
    return TfClass::kSmooth;
}

ErrorEstimate EstimateError(Quality q, BlendMode mode, TfClass tf) {
    for (int pass = 0; pass < 2; ++pass) {
        const TfClass want = pass == 0 ? tf : TfClass::kSmooth;
        for (const Row& r : kTable) {
            if (r.quality == q && r.mode == mode && r.tf == want)
                return ErrorEstimate::Measured(r.p99, r.max, r.mean, r.psnr, r.ssim);
        }
        if (tf == TfClass::kSmooth) break;
    }
    return ErrorEstimate{};
}

ErrorEstimate EstimateError(Quality q, BlendMode mode, const TransferFunction& tf,
                            const std::array<double, 2>& value_range) {
    return EstimateError(q, mode, ClassifyTransferFunction(tf, value_range[1] - value_range[0]));
}

double EstimatedMaxError(Quality q, BlendMode mode) { return EstimateError(q, mode).p99_error; }

const char* CalibrationSource() { return kSource; }

}  // namespace surlens
