// A scene: volume + camera + transfer function + render settings + viewport. Backends render it.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "renderer/camera.h"
#include "renderer/transfer_function.h"
#include "renderer/volume.h"

namespace surlens {

// To add a blend mode, follow "Adding a blend mode" in docs/ARCHITECTURE.md: the proto value,
// this enum and its count, the name in scene.cpp's kBlendNames (checked against the count), the
// march, the frame plan, the calibration, the viewer.
enum class BlendMode { kComposite, kMip, kMinip, kAverage, kIsosurface };
inline constexpr int kBlendModeCount = static_cast<int>(BlendMode::kIsosurface) + 1;
// The projections: one value per ray, no compositing (their default presets differ).
constexpr bool IsProjection(BlendMode m) {
    return m == BlendMode::kMip || m == BlendMode::kMinip || m == BlendMode::kAverage;
}
enum class Quality { kInteractive, kStill, kReference };
inline constexpr int kQualityCount = static_cast<int>(Quality::kReference) + 1;
// Classification of the composite (DVR) blend mode. Post-classification evaluates the transfer
// function at the samples; pre-integration integrates it over the segment between two samples
// (the value varying linearly), so features of the TF thinner than one step are not missed.
// kAuto: pre-integration for sharp TFs (ClassifyTransferFunction, renderer/calibration.h) at the
// interactive and still levels; the reference level stays post-classified (its own converged
// check, docs/ACCURACY.md).
enum class Preintegration { kAuto, kOn, kOff };
inline constexpr int kPreintegrationCount = static_cast<int>(Preintegration::kOff) + 1;

// An error a frame must meet, asked for instead of a quality level's knobs
// (RenderSettings::target_error): PSNR in dB against the converged reference (at least `value`),
// or the 99th-percentile per-pixel error in 8-bit levels (at most `value`). The renderer's caller
// turns it into a step, early termination, resolution and pre-integration with ApplyTargetError
// (renderer/calibration.h), from what was measured on its backend.
enum class ErrorMetric { kPsnrDb, kP99 };
struct TargetError {
    ErrorMetric metric = ErrorMetric::kPsnrDb;
    double value = 0;
};

const char* BlendModeName(BlendMode m);  // "dvr", "mip", "minip", "average", "iso"
bool ParseBlendMode(const std::string& s, BlendMode* m);
const char* QualityName(Quality q);  // "interactive", "still", "reference"
bool ParseQuality(const std::string& s, Quality* q);
const char* PreintegrationName(Preintegration p);  // "auto", "on", "off"
bool ParsePreintegration(const std::string& s, Preintegration* p);
// The names a parser accepts, for usage lines and errors: "dvr|mip|..." with `sep` "|", or
// "dvr, mip, ... or iso" with sep ", " (the last one joined by " or ").
std::string BlendModeNames(const char* sep);
std::string QualityNames(const char* sep);
std::string PreintegrationNames(const char* sep);

// Keeps the half-space the normal points into.
struct ClipPlane {
    Vec3d point{0, 0, 0};
    Vec3d normal{0, 0, 1};
};

struct RenderSettings {
    BlendMode mode = BlendMode::kComposite;
    Quality quality = Quality::kStill;
    double step_mm = 0;  // 0: chosen from the quality level and the voxel spacing
    double iso_value = std::numeric_limits<double>::quiet_NaN();  // real units; NaN: from the TF
    std::optional<bool> shade;  // unset: the transfer function's choice
    bool gradient_opacity = false;
    // Crop box as fractions of the volume along its index axes: {i0, j0, k0, i1, j1, k1}.
    std::array<double, 6> crop{0, 0, 0, 1, 1, 1};
    std::vector<ClipPlane> clip_planes;  // at most 6
    bool stereo_anaglyph = false;
    double eye_separation_mm = 0;  // 0: 1/30 of the camera distance
    double resolution_scale = 0;   // 0: from the quality level (interactive renders at half size)
    bool empty_space_skipping = true;
    // GPU: hardware trilinear filtering (fast, 8-bit interpolation weights) or software trilinear
    // in float (exact, what the CPU computes). The CPU backend always interpolates in software.
    bool hardware_trilinear = true;
    bool jitter = true;
    double early_termination = 0;                           // 0: from the quality level
    Preintegration preintegration = Preintegration::kAuto;  // composite only
    std::optional<Highlight> highlight;
    // Unset: the quality level's knobs (and the fields above that override them). Set: the caller
    // applies it (ApplyTargetError) before rendering, which fills the fields above.
    std::optional<TargetError> target_error;
};

// Colours of a label map: per label value, RGB and opacity (0 hides the label).
struct LabelColours {
    std::vector<std::array<float, 4>> rgba;  // index = label value
    static LabelColours Default(int count);  // a fixed, distinguishable palette, label 0 hidden
    // `count` entries: a label map's table colours (Volume::label_table) where it lists the value,
    // Default's elsewhere; label 0 hidden.
    static LabelColours FromTable(const std::vector<LabelInfo>& table, int count);
    // For a label volume: FromTable over 0..its largest value (at most 65535).
    static LabelColours For(const Volume& labels, double max_value);
};

struct Scene {
    std::shared_ptr<const Volume> volume;  // intensity volume, or the label map when labels_only
    std::shared_ptr<const Volume> labels;  // optional overlay on the same grid
    LabelColours label_colours;
    bool labels_only = false;  // render `volume` as a label map (nearest, per label)
    Camera camera;
    TransferFunction tf;
    RenderSettings settings;
    int width = 512, height = 512;
};

// Limits every backend enforces before rendering.
struct RenderLimits {
    int max_width = 8192;
    int max_height = 8192;
};

// Checks sizes, camera, transfer function and settings; throws kInvalidArgument naming the field.
void ValidateScene(const Scene& scene, const RenderLimits& limits = {});

}  // namespace surlens
