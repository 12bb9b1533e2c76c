// surlens-render: the command line for people, tests and batch jobs.
//   surlens-render info PATH
//   surlens-render render PATH -o OUT.png [options]
//   surlens-render mesh PATH --iso-value V -o OUT.stl [options]
// Errors: exit 1 with one line on stderr beginning "error:"; usage errors exit 2.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/calibration.h"
#include "renderer/camera.h"
#include "renderer/cli/mesh_command.h"
#include "renderer/cli/options.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"
#include "renderer/histogram.h"
#include "renderer/image.h"
#include "renderer/io/reader.h"
#include "renderer/renderer.h"

namespace surlens::cli {
namespace {

// The enum choices come from the renderer's name tables (renderer/scene.h).
std::string Usage() {
    return std::string(
               "usage: surlens-render info PATH [--frame N] [--series UID] [--raw "
               "DIMS:TYPE[:SPACING]]\n"
               "       surlens-render render PATH -o OUT.png [--preset NAME] [--mode ") +
           BlendModeNames("|") +
           "]\n"
           "              [--iso-value V] [--size WxH] [--azimuth DEG] [--elevation DEG] [--zoom "
           "F]\n"
           "              [--step MM] [--quality " +
           QualityNames("|") +
           "] [--highlight LO:HI:#RRGGBB]\n"
           "              [--stereo anaglyph] [--labels LABELVOLUME] [--backend auto|cpu|cuda]\n"
           "              [--format png|jpeg] [--shift DELTA] [--shade on|off] "
           "[--gradient-opacity]\n"
           "              [--ortho] [--no-skip] [--no-jitter] [--crop I0:I1,J0:J1,K0:K1 "
           "(fractions)]\n"
           "              [--preintegration " +
           PreintegrationNames("|") +
           " (dvr; auto: on for sharp transfer functions)]\n"
           "              [--target-psnr DB | --target-p99 LEVELS (error targets: the cheapest "
           "calibrated\n"
           "               settings that meet it on this backend, docs/ACCURACY.md)]\n"
           "       surlens-render mesh PATH --iso-value V -o OUT.stl|.ply|.obj [--smooth N]\n"
           "              [--decimate TRIANGLES] [--largest-component] [--crop i0:i1,j0:j1,k0:k1]\n"
           "       surlens-render presets\n";
}

std::string JsonString(const std::string& s) {
    std::string o = "\"";
    for (char c : s) {
        switch (c) {
            case '"':
                o += "\\\"";
                break;
            case '\\':
                o += "\\\\";
                break;
            case '\n':
                o += "\\n";
                break;
            case '\t':
                o += "\\t";
                break;
            default:
                if (static_cast<unsigned char>(c) < 0x20) {
                    char buf[8];
                    std::snprintf(buf, sizeof(buf), "\\u%04x", c);
                    o += buf;
                } else {
                    o += c;
                }
        }
    }
    return o + "\"";
}

std::string JsonNumber(double v) {
    if (!std::isfinite(v)) return "null";
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.10g", v);
    return buf;
}

// What an error target chose: the setting and its worst calibrated error.
std::string TargetJson(const TargetChoice& c) {
    if (!c.calibrated) return "{\"calibrated\": false, \"met\": false}";
    const TargetSetting& t = c.setting;
    std::ostringstream o;
    o << "{\"calibrated\": true, \"met\": " << (c.met ? "true" : "false")
      << ", \"step_voxels\": " << JsonNumber(t.step_vox)
      << ", \"early_termination\": " << JsonNumber(t.early_termination)
      << ", \"resolution_scale\": " << JsonNumber(t.resolution_scale)
      << ", \"preintegration\": " << (t.preintegration ? "true" : "false")
      << ", \"estimated_psnr_db\": " << JsonNumber(t.error.psnr_db)
      << ", \"estimated_p99_error\": " << JsonNumber(t.error.p99_error) << "}";
    return o.str();
}

std::string JsonVec(const Vec3d& v) {
    std::string s = "[";
    s += JsonNumber(v[0]);
    s += ", ";
    s += JsonNumber(v[1]);
    s += ", ";
    s += JsonNumber(v[2]);
    s += "]";
    return s;
}

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

// Options shared by info and render: which volume to read and how.
io::ReadOptions ReadOptionsFrom(const Args& args) {
    io::ReadOptions o;
    if (args.Has("frame")) o.frame = args.Int("frame", 0, 1 << 30);
    if (args.Has("series")) o.series_uid = args.Str("series");
    if (args.Has("raw")) o.raw = ParseRawHeader(args.Str("raw"));
    if (args.Has("stack-spacing"))
        o.stack = io::StackOptions{ParseVec3(args.Str("stack-spacing"), "--stack-spacing")};
    return o;
}

int Info(const Args& args) {
    if (args.positional.size() != 1) throw UsageError("info takes one PATH");
    const auto t0 = std::chrono::steady_clock::now();
    const Volume v = io::ReadVolume(args.positional[0], ReadOptionsFrom(args));
    const auto t1 = std::chrono::steady_clock::now();
    const auto range = v.ValueRange();
    std::ostringstream o;
    o << "{\"dims\": [" << v.dims[0] << ", " << v.dims[1] << ", " << v.dims[2] << "], "
      << "\"spacing\": " << JsonVec(v.spacing) << ", \"origin\": " << JsonVec(v.origin)
      << ", \"axes\": [" << JsonVec(v.axes[0]) << ", " << JsonVec(v.axes[1]) << ", "
      << JsonVec(v.axes[2]) << "], \"scalar_type\": " << JsonString(ScalarTypeName(v.type))
      << ", \"frames\": " << v.frames << ", \"frame\": " << v.frame << ", \"value_range\": ["
      << JsonNumber(range[0]) << ", " << JsonNumber(range[1])
      << "], \"rescale\": {\"slope\": " << JsonNumber(v.slope)
      << ", \"intercept\": " << JsonNumber(v.intercept)
      << "}, \"label_map\": " << (v.is_label_map ? "true" : "false")
      << ", \"modality\": " << JsonString(v.modality)
      << ", \"description\": " << JsonString(v.description)
      << ", \"load_ms\": " << JsonNumber(Ms(t0, t1)) << ", \"warnings\": [";
    for (std::size_t i = 0; i < v.warnings.size(); ++i)
        o << (i ? ", " : "") << JsonString(v.warnings[i]);
    o << "]}";
    std::cout << o.str() << "\n";
    return 0;
}

int Render(const Args& args) {
    if (args.positional.size() != 1) throw UsageError("render takes one PATH");
    if (!args.Has("o")) throw UsageError("render needs -o OUT");
    const std::string out_path = args.Str("o");
    std::string format = args.Has("format") ? args.Str("format") : "";
    if (format.empty()) {
        const auto dot = out_path.rfind('.');
        const std::string ext = dot == std::string::npos ? "" : out_path.substr(dot + 1);
        format = (ext == "jpg" || ext == "jpeg") ? "jpeg" : "png";
    }
    if (format != "png" && format != "jpeg") throw UsageError("--format must be png or jpeg");

    Backend backend = Backend::kAuto;
    if (args.Has("backend") && !ParseBackend(args.Str("backend"), &backend)) {
        throw UsageError("--backend must be auto, cpu or cuda");
    }

    const auto t0 = std::chrono::steady_clock::now();
    auto volume =
        std::make_shared<Volume>(io::ReadVolume(args.positional[0], ReadOptionsFrom(args)));
    std::shared_ptr<Volume> labels;
    if (args.Has("labels")) labels = std::make_shared<Volume>(io::ReadVolume(args.Str("labels")));
    const auto t1 = std::chrono::steady_clock::now();

    Scene scene;
    scene.volume = volume;
    scene.labels_only = volume->is_label_map && !labels;
    if (labels) scene.labels = labels;
    if (scene.labels_only || labels) {
        const Volume& map = labels ? *labels : *volume;
        scene.label_colours = LabelColours::For(map, std::max(map.ValueRange()[1], 1.0));
    }
    if (args.Has("size")) {
        const auto wh = ParseSize(args.Str("size"));
        scene.width = wh.first;
        scene.height = wh.second;
    }
    RenderSettings& st = scene.settings;
    if (args.Has("mode") && !ParseBlendMode(args.Str("mode"), &st.mode)) {
        throw UsageError("--mode must be " + BlendModeNames(", "));
    }
    if (args.Has("quality") && !ParseQuality(args.Str("quality"), &st.quality)) {
        throw UsageError("--quality must be " + QualityNames(", "));
    }
    const Histogram hist = ComputeHistogram(*volume, 256);
    std::string preset = args.Has("preset") ? args.Str("preset") : "";
    if (preset.empty()) {
        preset = DefaultPreset(volume->modality, volume->ValueRange()[0], IsProjection(st.mode));
    }
    scene.tf = MakePreset(preset, hist);
    if (args.Has("shift")) scene.tf.Shift(args.Double("shift"));
    if (args.Has("iso-value")) st.iso_value = args.Double("iso-value");
    if (args.Has("step")) st.step_mm = args.Double("step");
    if (args.Has("shade")) st.shade = args.Bool("shade");
    st.gradient_opacity = args.Flag("gradient-opacity");
    st.empty_space_skipping = !args.Flag("no-skip");
    st.jitter = !args.Flag("no-jitter");
    if (args.Has("preintegration") &&
        !ParsePreintegration(args.Str("preintegration"), &st.preintegration)) {
        throw UsageError("--preintegration must be " + PreintegrationNames(", "));
    }
    if (args.Has("highlight")) st.highlight = ParseHighlight(args.Str("highlight"));
    if (args.Has("stereo")) {
        if (args.Str("stereo") != "anaglyph") throw UsageError("--stereo must be anaglyph");
        st.stereo_anaglyph = true;
    }
    if (args.Has("crop")) st.crop = ParseCropFractions(args.Str("crop"));
    if (args.Has("target-psnr") && args.Has("target-p99"))
        throw UsageError("give --target-psnr or --target-p99, not both");
    if (args.Has("target-psnr"))
        st.target_error = TargetError{ErrorMetric::kPsnrDb, args.Double("target-psnr")};
    if (args.Has("target-p99"))
        st.target_error = TargetError{ErrorMetric::kP99, args.Double("target-p99")};

    scene.camera = DefaultCamera(*volume, args.Flag("ortho"));
    if (args.Has("azimuth")) Azimuth(scene.camera, args.Double("azimuth"));
    if (args.Has("elevation")) Elevation(scene.camera, args.Double("elevation"));
    if (args.Has("zoom")) Zoom(scene.camera, args.Double("zoom"));

    std::string why;
    auto renderer = CreateRenderer(backend, &why);
    const int jpeg_quality = args.Has("jpeg-quality") ? args.Int("jpeg-quality", 1, 100) : 90;
    const TargetChoice target = ApplyTargetError(&scene, renderer->Kind(), volume->ValueRange(),
                                                 format == "png" ? 0 : jpeg_quality);
    const auto t2 = std::chrono::steady_clock::now();
    RenderStats stats;
    const Image img = renderer->Render(scene, &stats);
    const auto t3 = std::chrono::steady_clock::now();
    const std::vector<std::uint8_t> bytes =
        format == "png" ? EncodePng(img) : EncodeJpeg(img, jpeg_quality);
    const auto t4 = std::chrono::steady_clock::now();
    WriteFile(out_path, bytes);

    std::ostringstream o;
    o << "{\"load_ms\": " << JsonNumber(Ms(t0, t1)) << ", \"render_ms\": " << JsonNumber(Ms(t2, t3))
      << ", \"encode_ms\": " << JsonNumber(Ms(t3, t4)) << ", \"width\": " << img.width
      << ", \"height\": " << img.height << ", \"render_width\": " << stats.render_width
      << ", \"render_height\": " << stats.render_height
      << ", \"preset\": " << JsonString(scene.tf.name)
      << ", \"mode\": " << JsonString(BlendModeName(st.mode))
      << ", \"quality\": " << JsonString(QualityName(st.quality)) << ", \"preintegration\": "
      << (ResolvePreintegration(scene, volume->ValueRange()) ? "true" : "false")
      << ", \"step_mm\": " << JsonNumber(stats.step_mm) << ", \"samples\": " << stats.samples
      << ", \"skipped\": " << stats.skipped << ", \"bytes\": " << bytes.size()
      << ", \"backend\": " << JsonString(renderer->Name());
    if (st.target_error) o << ", \"target\": " << TargetJson(target);
    o << "}";
    std::cout << o.str() << "\n";
    std::cerr << why << "\n";
    return 0;
}

int Main(int argc, char** argv) {
    if (argc < 2) {
        std::cerr << Usage();
        return 2;
    }
    const std::string cmd = argv[1];
    if (cmd == "mesh") return RunMeshCommand(argc - 1, argv + 1);
    if (cmd == "-h" || cmd == "--help" || cmd == "help") {
        std::cout << Usage();
        return 0;
    }
    try {
        if (cmd == "presets") {
            for (const auto& n : PresetNames()) std::cout << n << "\n";
            return 0;
        }
        const Args args = ParseArgs(argc - 2, argv + 2);
        if (cmd == "info") return Info(args);
        if (cmd == "render") return Render(args);
        throw UsageError("unknown command '" + cmd + "'");
    } catch (const UsageError& e) {
        std::cerr << "usage error: " << e.what() << "\n" << Usage();
        return 2;
    } catch (const Error& e) {
        std::cerr << "error: " << e.what() << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "error: " << e.what() << "\n";
        return 1;
    }
}

}  // namespace
}  // namespace surlens::cli

int main(int argc, char** argv) { return surlens::cli::Main(argc, argv); }
