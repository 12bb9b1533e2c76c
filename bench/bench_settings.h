// surlens-bench: the grid of settings measured for each scene.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "renderer/calibration.h"
#include "renderer/scene.h"
#include "tests/support/scenes.h"

namespace surlens::gridbench {

// One setting of the knobs. Values of 0 mean "from the quality level".
struct Setting {
    std::string knob;   // step, early-termination, resolution, skipping, trilinear, encoder,
                        // level, pre-integration, candidate, grid
    std::string label;  // short text next to the point in the chart
    Quality quality = Quality::kStill;
    double step_vox = 0.5;  // in units of the smallest voxel spacing
    double et = 0.99;
    double res = 1.0;
    bool skipping = true;
    bool hw_trilinear = false;  // cuda: hardware filtering; cpu: 8-bit weights emulated
    int jpeg_quality = 0;       // 0: PNG (lossless)
    Preintegration preint = Preintegration::kAuto;
    std::optional<TargetError> target;  // knob "target": the error asked for,
    TargetChoice choice;                // and the calibrated setting ChooseForTarget picked
};

// The settings of one case, in chart order. `cuda`: the quality levels keep the daemon's
// default, hardware trilinear filtering.
std::vector<Setting> SettingsFor(const bench::Case& c, bool quick, bool cuda);

// --targets: the still level (for its time), then one setting per error target (PSNR 30, 35, 40,
// 45 dB and p99 16, 8 levels as PNG; PSNR 30, 33 dB as JPEG 85), each what ChooseForTarget picks
// for this backend, blend mode and TF class.
std::vector<Setting> TargetSettings(const bench::Case& c, TfClass tf, bool cuda);

}  // namespace surlens::gridbench
