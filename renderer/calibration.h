// What a frame's error is, estimated from measurement: surlens-bench renders scenes at every
// quality level, compares what a viewer gets (the displayed frame after upscaling and encoding:
// interactive frames as JPEG 85, still frames as PNG) with a converged reference, and the worst
// figures over the scenes it measured are kept here per quality level, blend mode and class of
// transfer function (docs/ACCURACY.md explains the method and lists the scenes).
//
// The number a frame reports (EstimatedMaxError) is the 99th percentile of the per-pixel error
// max(|dR|, |dG|, |dB|) in 8-bit levels (0..255): 99 % of the frame's pixels lie within this of
// the converged image. Not the literal maximum: in every level some pixel at a silhouette (a
// chord shorter than one step, an upscaled edge) is off by 150..255 levels, so the literal maximum
// says nothing about a level; it is kept in ErrorEstimate::max_error for completeness.
#pragma once

#include <array>

#include "renderer/renderer.h"
#include "renderer/scene.h"
#include "renderer/transfer_function.h"

namespace surlens {

// Transfer functions whose opacity jumps within a sliver of the value range (CT-Soft-Tissue,
// CT-AAA) behave like isosurfaces under post-classification: their error is far larger at every
// practical step (docs/ACCURACY.md, "sharp transfer-function peak"). The interactive and still
// levels pre-integrate them (RenderSettings::preintegration auto); they are calibrated apart.
enum class TfClass { kSmooth, kSharp };

// kSharp when some segment of the opacity function changes by at least 0.3 (opacity per unit
// distance) over at most 1 % of `value_range` (the volume's real-value range, hi - lo).
TfClass ClassifyTransferFunction(const TransferFunction& tf, double value_range);

struct ErrorEstimate {
    double p99_error = 255;   // 8-bit levels: 99 % of pixels within this of the reference
    double max_error = 255;   // 8-bit levels: the largest single-pixel error measured
    double mean_error = 255;  // 8-bit levels: mean absolute error over R, G, B
    double psnr_db = 0;       // the lowest PSNR measured
    double ssim = 0;          // the lowest SSIM measured
    bool measured = false;    // false: no measurement for this combination (the values above
                              // are then the worst possible)
    // A measured estimate (measured = true) from a calibration row's figures.
    static ErrorEstimate Measured(double p99, double max, double mean, double psnr, double ssim) {
        return {p99, max, mean, psnr, ssim, true};
    }
};

// The worst measured figures for frames of quality `q` in `mode` with transfer functions of class
// `tf`. Quality::kReference gives the reference's own convergence (how much halving its step
// changed it). A sharp class without its own measurement for `mode` falls back to the smooth one.
ErrorEstimate EstimateError(Quality q, BlendMode mode, TfClass tf = TfClass::kSmooth);

// The same for a scene's transfer function over a volume whose real values span `value_range`.
ErrorEstimate EstimateError(Quality q, BlendMode mode, const TransferFunction& tf,
                            const std::array<double, 2>& value_range);

// What every frame reports: EstimateError(q, mode).p99_error, the 99th-percentile per-pixel
// error in 8-bit levels for smooth transfer functions.
double EstimatedMaxError(Quality q, BlendMode mode);

// The command, machine and date that produced the table.
const char* CalibrationSource();

// Error targets (RenderSettings::target_error). A second table (calibration_targets.cpp), one part
// per backend, lists for each blend mode, TF class and encoder the settings surlens-bench measured
// on its calibration scenes with, for each, the worst error over them and its cost (frame time
// over the still level's, on that backend: on the GPU a fine step costs little beside the PNG
// encode, on the CPU it is most of the frame). bench/target_table.py makes the rows.
struct TargetSetting {
    double step_vox = 0;           // in units of the smallest voxel spacing
    double early_termination = 0;  // composite
    double resolution_scale = 1;
    bool preintegration = false;      // composite
    bool hardware_trilinear = false;  // CUDA's hardware filtering (8-bit weights)
    int jpeg_quality = 0;             // the encoder it was measured with; 0: PNG
    double relative_cost = 0;
    // The worst over the calibration scenes, with PSNR and p99 widened by the mode's margin: how
    // far leave-one-out found one scene to fall short of the worst over the others. Targets are
    // held to these figures.
    ErrorEstimate error;
};

struct TargetChoice {
    TargetSetting setting;
    bool calibrated = false;  // false: nothing measured for this backend, mode, TF class and
                              // encoder; the scene keeps its quality level's knobs
    bool met = false;  // false: no calibrated setting meets the target; the most accurate is used
};

// The cheapest calibrated setting whose worst error meets `target` (among those within 5 % of the
// cheapest cost, the most accurate: on the GPU many steps cost the same). `jpeg_quality` 0: frames
// sent as PNG.
TargetChoice ChooseForTarget(const TargetError& target, Backend backend, BlendMode mode, TfClass tf,
                             int jpeg_quality);

// When scene->settings.target_error is set: chooses (the TF class from `value_range`, the volume's
// real-value range), writes the choice into the settings' step, early termination, resolution
// scale, pre-integration and trilinear fields, and returns it; otherwise returns {} and changes
// nothing. Label maps are not calibrated.
TargetChoice ApplyTargetError(Scene* scene, Backend backend,
                              const std::array<double, 2>& value_range, int jpeg_quality);

// The runs the target table was filled from, for one backend.
const char* TargetCalibrationSource(Backend backend);

}  // namespace surlens
