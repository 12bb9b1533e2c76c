#include "renderer/scene.h"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "renderer/error.h"

namespace surlens {

namespace {
constexpr const char* kBlendNames[] = {"dvr", "mip", "minip", "average", "iso"};
constexpr const char* kQualityNames[] = {"interactive", "still", "reference"};
constexpr const char* kPreintegrationNames[] = {"auto", "on", "off"};
static_assert(std::size(kBlendNames) == static_cast<std::size_t>(kBlendModeCount),
              "a BlendMode without a name");
static_assert(std::size(kQualityNames) == static_cast<std::size_t>(kQualityCount),
              "a Quality without a name");
static_assert(std::size(kPreintegrationNames) == static_cast<std::size_t>(kPreintegrationCount),
              "a Preintegration without a name");

template <class Enum, std::size_t N>
bool ParseName(const char* const (&names)[N], const std::string& s, Enum* out) {
    for (std::size_t i = 0; i < N; ++i) {
        if (s == names[i]) {
            *out = static_cast<Enum>(i);
            return true;
        }
    }
    return false;
}

template <std::size_t N>
std::string JoinNames(const char* const (&names)[N], const char* sep) {
    const bool prose = std::string(sep) != "|";
    std::string out;
    for (std::size_t i = 0; i < N; ++i) {
        if (i > 0) out += prose && i + 1 == N ? " or " : sep;
        out += names[i];
    }
    return out;
}
}  // namespace

const char* BlendModeName(BlendMode m) { return kBlendNames[static_cast<int>(m)]; }

bool ParseBlendMode(const std::string& s, BlendMode* m) {
    if (ParseName(kBlendNames, s, m)) return true;
    // The long names, accepted as well.
    if (s == "composite") {
        *m = BlendMode::kComposite;
        return true;
    }
    if (s == "isosurface") {
        *m = BlendMode::kIsosurface;
        return true;
    }
    return false;
}

const char* QualityName(Quality q) { return kQualityNames[static_cast<int>(q)]; }

bool ParseQuality(const std::string& s, Quality* q) { return ParseName(kQualityNames, s, q); }

const char* PreintegrationName(Preintegration p) {
    return kPreintegrationNames[static_cast<int>(p)];
}

bool ParsePreintegration(const std::string& s, Preintegration* p) {
    return ParseName(kPreintegrationNames, s, p);
}

std::string BlendModeNames(const char* sep) { return JoinNames(kBlendNames, sep); }
std::string QualityNames(const char* sep) { return JoinNames(kQualityNames, sep); }
std::string PreintegrationNames(const char* sep) { return JoinNames(kPreintegrationNames, sep); }

LabelColours LabelColours::Default(int count) {
    LabelColours c;
    c.rgba.resize(static_cast<std::size_t>(std::max(count, 1)));
    for (std::size_t n = 0; n < c.rgba.size(); ++n)
        c.rgba[n] = DefaultLabelColour(static_cast<int>(n));
    return c;
}

LabelColours LabelColours::FromTable(const std::vector<LabelInfo>& table, int count) {
    LabelColours c = Default(count);
    for (const LabelInfo& l : table) {
        if (l.value <= 0 || l.value >= static_cast<std::int64_t>(c.rgba.size())) continue;
        c.rgba[static_cast<std::size_t>(l.value)] = {l.rgba[0] / 255.0f, l.rgba[1] / 255.0f,
                                                     l.rgba[2] / 255.0f, l.rgba[3] / 255.0f};
    }
    return c;
}

LabelColours LabelColours::For(const Volume& labels, double max_value) {
    const double top =
        std::isfinite(max_value) ? std::clamp(std::floor(max_value), 0.0, 65535.0) : 0.0;
    return FromTable(labels.label_table, static_cast<int>(top) + 1);
}

void ValidateScene(const Scene& scene, const RenderLimits& limits) {
    if (!scene.volume) Fail(ErrorCode::kInvalidArgument, "scene: no volume.");
    const Volume& v = *scene.volume;
    if (v.VoxelCount() == 0 || v.data.size() != v.ByteCount()) {
        Fail(ErrorCode::kInvalidArgument, "scene: the volume holds no voxel data.");
    }
    for (int a = 0; a < 3; ++a) {
        if (v.dims[a] > (1 << 30))
            Fail(ErrorCode::kInvalidArgument, "scene: a volume axis is too long.");
    }
    if (scene.width < 1 || scene.height < 1 || scene.width > limits.max_width ||
        scene.height > limits.max_height) {
        Fail(ErrorCode::kInvalidArgument,
             "viewport: " + std::to_string(scene.width) + "x" + std::to_string(scene.height) +
                 " pixels is outside 1x1 .. " + std::to_string(limits.max_width) + "x" +
                 std::to_string(limits.max_height) + ".");
    }
    ValidateCamera(scene.camera);
    if (!scene.labels_only) scene.tf.Validate();
    const RenderSettings& s = scene.settings;
    if (s.step_mm < 0 || !std::isfinite(s.step_mm)) {
        Fail(ErrorCode::kInvalidArgument,
             "settings: step_mm must be positive (or 0 for automatic).");
    }
    if (s.step_mm > 0) {
        // Bound the work per ray: at most ~1M samples across the volume's diagonal.
        double diag2 = 0;
        for (int a = 0; a < 3; ++a) {
            const double len = static_cast<double>(v.dims[a]) * v.spacing[a];
            diag2 += len * len;
        }
        const double diag = std::sqrt(diag2);
        if (diag / s.step_mm > 1e6) {
            Fail(
                ErrorCode::kInvalidArgument,
                "settings: step_mm is too small for this volume (over a million samples per ray).");
        }
    }
    if (!(s.resolution_scale >= 0 && s.resolution_scale <= 2)) {
        Fail(ErrorCode::kInvalidArgument,
             "settings: resolution_scale must lie in (0, 2] (or 0 for automatic).");
    }
    if (!(s.early_termination >= 0 && s.early_termination <= 1)) {
        Fail(ErrorCode::kInvalidArgument,
             "settings: early_termination must lie in (0, 1] (or 0 for automatic).");
    }
    for (int a = 0; a < 3; ++a) {
        if (!(s.crop[a] >= 0 && s.crop[a + 3] <= 1 && s.crop[a] < s.crop[a + 3])) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings: the crop box must satisfy 0 <= min < max <= 1 on every axis.");
        }
    }
    if (s.clip_planes.size() > 6)
        Fail(ErrorCode::kInvalidArgument, "settings: at most 6 clip planes.");
    for (const auto& p : s.clip_planes) {
        const double n = std::sqrt(p.normal[0] * p.normal[0] + p.normal[1] * p.normal[1] +
                                   p.normal[2] * p.normal[2]);
        if (!(n > 1e-9) || !std::isfinite(n) ||
            !std::isfinite(p.point[0] + p.point[1] + p.point[2])) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings: a clip plane needs a finite point and a non-zero normal.");
        }
    }
    if (s.highlight) {
        const Highlight& h = *s.highlight;
        if (!(h.lo <= h.hi) || !(h.opacity >= 0 && h.opacity <= 1) || !(h.r >= 0 && h.r <= 1) ||
            !(h.g >= 0 && h.g <= 1) || !(h.b >= 0 && h.b <= 1)) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings: the highlight needs lo <= hi and colour/opacity in [0, 1].");
        }
    }
    if (s.target_error) {
        const TargetError& t = *s.target_error;
        if (t.metric == ErrorMetric::kPsnrDb && !(t.value > 0 && t.value <= 100)) {
            Fail(ErrorCode::kInvalidArgument, "settings: a PSNR target must lie in (0, 100] dB.");
        }
        if (t.metric == ErrorMetric::kP99 && !(t.value >= 0 && t.value <= 255)) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings: a 99th-percentile error target must lie in [0, 255] 8-bit levels.");
        }
    }
    if (!(s.eye_separation_mm >= 0 && s.eye_separation_mm < 1000)) {
        Fail(ErrorCode::kInvalidArgument, "settings: eye separation must lie in [0, 1000) mm.");
    }
    if (s.mode == BlendMode::kIsosurface && !std::isnan(s.iso_value) &&
        !std::isfinite(s.iso_value)) {
        Fail(ErrorCode::kInvalidArgument, "settings: the iso value must be finite.");
    }
    if (scene.labels) {
        if (scene.labels->dims != v.dims) {
            Fail(ErrorCode::kInvalidArgument,
                 "labels: the label volume must lie on the intensity volume's grid (same "
                 "dimensions).");
        }
        if (IsFloatType(scene.labels->type)) {
            Fail(ErrorCode::kInvalidArgument, "labels: a label volume must hold integers.");
        }
    }
    if (scene.labels_only && IsFloatType(v.type)) {
        Fail(ErrorCode::kInvalidArgument, "labels: a label volume must hold integers.");
    }
    if ((scene.labels || scene.labels_only) && scene.label_colours.rgba.size() > 65536) {
        Fail(ErrorCode::kInvalidArgument, "labels: at most 65536 label colours.");
    }
}

}  // namespace surlens
