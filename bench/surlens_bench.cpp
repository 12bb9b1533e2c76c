// The speed/accuracy benchmark. Renders each scene at a grid of settings, compares every displayed
// frame (after upscaling and encoding, what a viewer gets) with a converged reference, and writes
//   DIR/results.csv         one row per setting (timings, samples, PSNR/SSIM/max error, bytes)
//   DIR/speed_accuracy.svg  frame time against error, one curve per knob, Pareto front marked
//   DIR/convergence.csv     the reference against itself at half its step (is it converged?)
//   DIR/costs.csv           what each scene costs: host bytes, skipped samples, pixels
//   DIR/summary.md          the same as markdown tables (also printed)
//
//   surlens-bench [--scene NAME|PATH]... [--backend cpu|cuda] --out DIR [--quick]
//                 [--data DIR] [--size N] [--frames N] [--threads N] [--images]
//
// NAME is one of colin1mm, colin05mm, ct-bone, ct-soft, big512, sphere, vessel, or all (the
// default); PATH is any volume file or DICOM folder the readers accept. The reference is always
// rendered by the CPU backend at Quality::kReference (0.05-voxel step, double precision,
// early termination 0.9999, 65536-entry table, no jitter), whatever backend is measured.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "tests/support/hw_trilinear.h"
#include "tests/support/scenes.h"
#include "bench/svg.h"
#include "renderer/calibration.h"
#include "renderer/cpu_renderer.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"
#include "renderer/image.h"

using namespace surlens;
using Clock = std::chrono::steady_clock;

namespace {

double Ms(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

// Nearest-rank percentile (p in 0..1) of a sample.
double Percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const std::size_t r = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return v[std::min(v.size() - 1, r == 0 ? 0 : r - 1)];
}
double Median(const std::vector<double>& v) { return Percentile(v, 0.5); }

std::string Fmt(const char* f, double v) {
    char b[64];
    std::snprintf(b, sizeof b, f, v);
    return b;
}

std::string CpuModel() {
    std::ifstream in("/proc/cpuinfo");
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind("model name", 0) == 0) {
            const auto c = line.find(':');
            if (c != std::string::npos) return line.substr(c + 2);
        }
    }
    return "unknown CPU";
}

double MaxDiff(const ImageF& a, const ImageF& b) {
    double m = 0;
    for (std::size_t p = 0; p < a.PixelCount() && p < b.PixelCount(); ++p)
        for (int c = 0; c < 3; ++c)
            m = std::max(
                m, 255.0 * std::abs(static_cast<double>(a.rgba[p * 4 + c]) - b.rgba[p * 4 + c]));
    return m;
}

// Percentile of the per-pixel error max(|dR|, |dG|, |dB|) in 8-bit levels.
double PercentileError(const Image& a, const Image& b, double p) {
    std::vector<std::uint64_t> hist(256, 0);
    const std::size_t n = std::min(a.PixelCount(), b.PixelCount());
    for (std::size_t i = 0; i < n; ++i) {
        int m = 0;
        for (int c = 0; c < 3; ++c)
            m = std::max(m, std::abs(a.rgba[i * 4 + c] - b.rgba[i * 4 + c]));
        ++hist[static_cast<std::size_t>(m)];
    }
    const double target = p * static_cast<double>(n);
    double acc = 0;
    for (int e = 0; e < 256; ++e) {
        acc += static_cast<double>(hist[static_cast<std::size_t>(e)]);
        if (acc >= target) return e;
    }
    return 255;
}

// Reference convergence: halving the step must change the image by at most this RMSE.
constexpr double kConvergedRmse = 0.25;

struct Args {
    std::vector<std::string> scenes;
    std::string backend = "cpu";
    std::filesystem::path out;
    std::filesystem::path data = "data";
    bool quick = false, images = false;
    int size = 0, frames = 0, threads = 0;
};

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
};

struct RenderKey {
    double step_mm, et, res;
    bool skipping, hw;
    int quality;
    bool preint;  // pre-integration in effect
    bool operator<(const RenderKey& o) const {
        return std::tie(step_mm, et, res, skipping, hw, quality, preint) <
               std::tie(o.step_mm, o.et, o.res, o.skipping, o.hw, o.quality, o.preint);
    }
};

struct Rendered {
    Image img;
    std::vector<double> render_ms;
    RenderStats stats;
};

struct Row {
    Setting s;
    double step_mm = 0, et = 0, res = 0;
    int render_w = 0, render_h = 0;
    double median_ms = 0, p90_ms = 0, render_ms = 0, encode_ms = 0;
    std::uint64_t samples = 0, skipped = 0;
    ImageDiff d;
    std::size_t bytes = 0;
    double p99_error = 0;  // 99th percentile of the per-pixel max |R, G, B| error, 8-bit levels
    bool preint = false;   // pre-integrated classification in effect
    bool pareto = false;
    double Rmse() const { return std::max(d.rmse, 0.02); }  // chart floor: identical -> 0.02
};

struct Convergence {
    double ref_step_mm = 0, half_step_mm = 0, ref_ms = 0, half_ms = 0;
    ImageDiff f;            // float images, reference against half its step
    ImageDiff b8;           // the same after rounding to 8 bits
    double max_diff_f = 0;  // max |ref - half| over R, G, B in 8-bit levels, unrounded
    int halvings = 0;       // times the reference quality's step was halved to converge
    double p99 = 0;         // 99th-percentile per-pixel difference ref vs half, 8-bit levels
    double closed_form_alpha_err = -1;  // sphere: max |alpha_ref - alpha_exact| (interior)
};

struct CaseResult {
    bench::Case c;
    std::vector<Row> rows;
    Convergence conv;
    std::uint64_t native_bytes = 0, grid_bytes = 0;
    TfClass tf_class = TfClass::kSmooth;
};

// `cuda`: the quality levels keep the daemon's default, hardware trilinear filtering.
std::vector<Setting> SettingsFor(const bench::Case& c, bool quick, bool cuda) {
    std::vector<Setting> out;
    const Setting base;
    auto add = [&](Setting s) { out.push_back(std::move(s)); };
    auto step_label = [](double v) {
        if (v == 0.5) return std::string("1/2");
        if (v == 0.25) return std::string("1/4");
        if (v == 0.125) return std::string("1/8");
        return Fmt("%g", v);
    };
    const std::vector<double> steps = quick ? std::vector<double>{2, 1, 0.5, 0.25, 0.125}
                                            : std::vector<double>{4, 2, 1, 0.5, 0.25, 0.125};
    for (double v : steps) {
        Setting s = base;
        s.knob = "step";
        s.step_vox = v;
        s.label = step_label(v);
        add(s);
    }
    if (c.composite) {
        const std::vector<double> ets = quick
                                            ? std::vector<double>{0.9, 0.95, 0.99, 0.999, 1.0}
                                            : std::vector<double>{0.8, 0.9, 0.95, 0.99, 0.999, 1.0};
        for (double v : ets) {
            Setting s = base;
            s.knob = "early-termination";
            s.et = v;
            s.label = Fmt("%g", v);
            add(s);
        }
    }
    const std::vector<double> scales =
        quick ? std::vector<double>{0.5, 0.75, 1.0} : std::vector<double>{0.25, 0.5, 0.75, 1.0};
    for (double v : scales) {
        Setting s = base;
        s.knob = "resolution";
        s.res = v;
        s.label = Fmt("x%g", v);
        add(s);
    }
    {
        Setting s = base;
        s.knob = "skipping";
        s.skipping = false;
        s.label = "off";
        add(s);
    }
    {
        Setting s = base;
        s.knob = "trilinear";
        s.hw_trilinear = true;
        s.label = "8-bit";
        add(s);
    }
    const std::vector<int> qs =
        quick ? std::vector<int>{50, 75, 85, 95} : std::vector<int>{50, 75, 85, 90, 95, 100};
    for (int q : qs) {
        Setting s = base;
        s.knob = "encoder";
        s.jpeg_quality = q;
        s.label = "q" + std::to_string(q);
        add(s);
    }
    // The quality levels as the daemon uses them: interactive frames go out as JPEG 85.
    {
        Setting s;
        s.knob = "level";
        s.quality = Quality::kInteractive;
        s.step_vox = s.et = s.res = 0;
        s.jpeg_quality = 85;
        s.hw_trilinear = cuda;
        s.label = "interactive";
        add(s);
        Setting t;
        t.knob = "level";
        t.quality = Quality::kStill;
        t.step_vox = t.et = t.res = 0;
        t.hw_trilinear = cuda;
        t.label = "still";
        add(t);
        // DVR: both levels with pre-integration forced off and on (auto picks it for sharp
        // TFs): the remedy against plain post-classification.
        if (c.composite) {
            for (const Setting& level : {s, t}) {
                for (Preintegration p : {Preintegration::kOff, Preintegration::kOn}) {
                    Setting u = level;
                    u.knob = "pre-integration";
                    u.preint = p;
                    u.label = std::string(level.quality == Quality::kStill ? "S " : "I ") +
                              (p == Preintegration::kOn ? "pre" : "post");
                    add(u);
                }
            }
        }
    }
    // Candidates for the quality levels: the still level with a finer step and/or a later early
    // termination, the interactive level with a coarser step, a finer resolution or ET 0.99.
    {
        struct C {
            const char* label;
            double step, et, res;
            int jpeg;
        };
        const C cands[] = {
            {"S 1/4 .99", 0.25, 0.99, 1, 0},      {"S 1/4 .999", 0.25, 0.999, 1, 0},
            {"S 1/2 .999", 0.5, 0.999, 1, 0},     {"I 1 x.5 .99", 1, 0.99, 0.5, 85},
            {"I 2 x.5 .95", 2, 0.95, 0.5, 85},    {"I 1 x.75 .95", 1, 0.95, 0.75, 85},
            {"I 1/2 x.5 .95", 0.5, 0.95, 0.5, 85}};
        for (const C& k : cands) {
            if (!c.composite && k.et != 0.99 && k.et != 0.95) continue;  // ET only matters for DVR
            Setting s = base;
            s.knob = "candidate";
            s.step_vox = k.step;
            s.et = k.et;
            s.res = k.res;
            s.jpeg_quality = k.jpeg;
            s.label = k.label;
            add(s);
        }
    }
    // Combinations of the three main knobs (the quality levels move them together).
    const std::vector<double> gsteps =
        quick ? std::vector<double>{2, 1} : std::vector<double>{2, 1, 0.5, 0.25};
    const std::vector<double> gres =
        quick ? std::vector<double>{0.5, 0.75} : std::vector<double>{0.25, 0.5, 0.75};
    const std::vector<double> gets =
        c.composite && !quick ? std::vector<double>{0.95, 0.99} : std::vector<double>{0.95};
    for (double st : gsteps)
        for (double r : gres)
            for (double e : gets) {
                Setting s = base;
                s.knob = "grid";
                s.step_vox = st;
                s.res = r;
                s.et = e;
                s.label = step_label(st) + "/x" + Fmt("%g", r);
                add(s);
                if (!quick) {
                    s.jpeg_quality = 85;
                    s.label += "/q85";
                    add(s);
                }
            }
    return out;
}

class Bench {
  public:
    Bench(Renderer& r, bool is_cuda, int threads, int frames, std::filesystem::path images)
        : r_(r),
          cuda_(is_cuda),
          threads_(threads),
          frames_(frames),
          ref_(threads),
          images_(std::move(images)) {}

    CaseResult Run(const bench::Case& c, int width, int height, bool quick) {
        CaseResult res;
        res.c = c;
        res.c.base.width = width;
        res.c.base.height = height;
        const Volume& v = *c.base.volume;
        res.native_bytes = v.ByteCount();
        const auto range = Grid(c.base.volume)->ValueRange(v);
        res.tf_class = ClassifyTransferFunction(c.base.tf, range[1] - range[0]);
        res.grid_bytes = Grid(c.base.volume)->minmax.size() * sizeof(float);
        const double min_spacing = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});

        // Reference, and the reference at half its step. Where halving still changes the image
        // by more than kConvergedRmse (8-bit levels), the finer one becomes the reference and is
        // checked again, down to 1/32 of the reference quality's step.
        Scene ref = res.c.base;
        ref.settings.quality = Quality::kReference;
        double ref_step = ResolveQuality(ref).step_mm;
        ref.settings.step_mm = ref_step;
        auto t0 = Clock::now();
        ImageF ref_f = ref_.RenderLinear(ref);
        res.conv.ref_ms = Ms(t0, Clock::now());
        for (int halvings = 0;; ++halvings) {
            Scene half = ref;
            half.settings.step_mm = ref_step / 2;
            const auto t1 = Clock::now();
            ImageF half_f = ref_.RenderLinear(half);
            res.conv.half_ms = Ms(t1, Clock::now());
            res.conv.ref_step_mm = ref_step;
            res.conv.half_step_mm = ref_step / 2;
            res.conv.f = CompareImagesF(ref_f, half_f);
            res.conv.max_diff_f = MaxDiff(ref_f, half_f);
            res.conv.b8 = CompareImages(ToImage(ref_f), ToImage(half_f));
            res.conv.p99 = PercentileError(ToImage(ref_f), ToImage(half_f), 0.99);
            res.conv.halvings = halvings;
            if (res.conv.f.rmse <= kConvergedRmse || halvings == 5) break;
            ref = half;
            ref_step /= 2;
            ref_f = std::move(half_f);
            res.conv.ref_ms = res.conv.half_ms;
        }
        const Image ref8 = ToImage(ref_f);
        if (c.sphere_radius_mm > 0) res.conv.closed_form_alpha_err = SphereCheck(ref, ref_f, c);
        if (!images_.empty()) {
            WriteFile(images_ / (c.scene + "_" + c.mode + "_reference.png"), EncodePng(ref8));
        }

        cache_.clear();
        for (const Setting& s : SettingsFor(c, quick, cuda_)) {
            Scene sc = res.c.base;
            sc.settings.quality = s.quality;
            sc.settings.step_mm = s.step_vox > 0 ? s.step_vox * min_spacing : 0;
            sc.settings.early_termination = s.et;
            sc.settings.resolution_scale = s.res;
            sc.settings.empty_space_skipping = s.skipping;
            sc.settings.hardware_trilinear = cuda_ ? s.hw_trilinear : false;
            sc.settings.preintegration = s.preint;
            const QualityParams q = ResolveQuality(sc);
            const bool preint = ResolvePreintegration(sc, Grid(c.base.volume)->ValueRange(v));
            const RenderKey key{q.step_mm,  q.early_termination, q.resolution_scale,
                                s.skipping, s.hw_trilinear,      static_cast<int>(s.quality),
                                preint};
            auto it = cache_.find(key);
            if (it == cache_.end()) {
                it = cache_.emplace(key, RenderTimed(sc, s.hw_trilinear && !cuda_)).first;
            }
            const Rendered& rd = it->second;
            Row row;
            row.s = s;
            row.step_mm = q.step_mm;
            row.et = q.early_termination;
            row.res = q.resolution_scale;
            row.render_w = rd.stats.render_width;
            row.render_h = rd.stats.render_height;
            row.samples = rd.stats.samples;
            row.skipped = rd.stats.skipped;
            row.preint = preint;
            std::vector<double> frame, enc;
            Image shown = rd.img;
            for (std::size_t f = 0; f < rd.render_ms.size(); ++f) {
                const auto e0 = Clock::now();
                const std::vector<std::uint8_t> bytes =
                    s.jpeg_quality > 0 ? EncodeJpeg(rd.img, s.jpeg_quality) : EncodePng(rd.img);
                const double e = Ms(e0, Clock::now());
                enc.push_back(e);
                frame.push_back(rd.render_ms[f] + e);
                row.bytes = bytes.size();
                if (f == 0 && s.jpeg_quality > 0) shown = DecodeJpeg(bytes.data(), bytes.size());
            }
            row.median_ms = Median(frame);
            row.p90_ms = Percentile(frame, 0.9);
            row.render_ms = Median(rd.render_ms);
            row.encode_ms = Median(enc);
            row.d = CompareImages(shown, ref8);
            row.p99_error = PercentileError(shown, ref8, 0.99);
            if (!images_.empty() && s.knob == "level") {
                WriteFile(images_ / (c.scene + "_" + c.mode + "_" + s.label + ".png"),
                          EncodePng(shown));
            }
            res.rows.push_back(row);
        }
        MarkPareto(&res.rows);
        return res;
    }

  private:
    std::shared_ptr<BlockGrid> Grid(const std::shared_ptr<const Volume>& v) {
        auto it = grids_.find(v.get());
        if (it == grids_.end())
            it = grids_.emplace(v.get(), std::make_shared<BlockGrid>(BlockGrid::Build(*v))).first;
        return it->second;
    }

    Image RenderOnce(const Scene& s, bool emulate, RenderStats* st) {
        if (!emulate) return r_.Render(s, st);
        const auto a = Clock::now();
        const ImageF f = bench::RenderFiltered(
            s, s.settings.empty_space_skipping ? Grid(s.volume).get() : nullptr,
            bench::Filter::kFixed8Round, threads_, st);
        Image img = ToImage(f);
        if (img.width != s.width || img.height != s.height)
            img = ResizeBilinear(img, s.width, s.height);
        st->render_ms = Ms(a, Clock::now());
        return img;
    }

    Rendered RenderTimed(const Scene& s, bool emulate) {
        Rendered out;
        out.img = RenderOnce(s, emulate, &out.stats);  // warm-up (caches, first touch)
        for (int f = 0; f < frames_; ++f) {
            RenderStats st;
            const auto a = Clock::now();
            const Image img = RenderOnce(s, emulate, &st);
            out.render_ms.push_back(Ms(a, Clock::now()));
            if (img.rgba != out.img.rgba) {
                Fail(ErrorCode::kInternal, "bench: the same request gave different pixels.");
            }
        }
        return out;
    }

    // Max |alpha - closed form| of the sphere phantom's reference, away from the rim.
    static double SphereCheck(const Scene& s, const ImageF& f, const bench::Case& c) {
        const double R = c.sphere_radius_mm, sigma = c.sphere_sigma;
        const double px = 2 * s.camera.parallel_scale / s.height;
        double worst = 0;
        for (int y = 0; y < s.height; ++y)
            for (int x = 0; x < s.width; ++x) {
                const double dx = (x + 0.5 - s.width / 2.0) * px,
                             dz = (s.height / 2.0 - y - 0.5) * px;
                const double d2 = dx * dx + dz * dz;
                if (d2 > (R - 1.5) * (R - 1.5)) continue;
                const double expected = 1 - std::exp(-sigma * 2 * std::sqrt(R * R - d2));
                worst = std::max(worst, std::abs(f.Pixel(x, y)[3] - expected));
            }
        return worst;
    }

    static void MarkPareto(std::vector<Row>* rows) {
        for (Row& a : *rows) {
            bool dominated = false;
            for (const Row& b : *rows) {
                if (&a == &b) continue;
                if (b.median_ms <= a.median_ms && b.Rmse() <= a.Rmse() &&
                    (b.median_ms < a.median_ms || b.Rmse() < a.Rmse())) {
                    dominated = true;
                    break;
                }
            }
            a.pareto = !dominated;
        }
    }

    Renderer& r_;
    bool cuda_;
    int threads_, frames_;
    CpuRenderer ref_;
    std::map<RenderKey, Rendered> cache_;
    std::map<const Volume*, std::shared_ptr<BlockGrid>> grids_;
    std::filesystem::path images_;
};

// ---- output ---------------------------------------------------------------------------------

const char* TrilinearName(const Row& r, bool cuda) {
    if (!r.s.hw_trilinear) return "software";
    return cuda ? "hardware" : "8-bit-weights-emulated";
}

void WriteCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all,
              const std::string& backend, const std::string& device, int frames, bool cuda) {
    std::ofstream o(path);
    o << "backend,device,scene,volume,preset,tf_class,width,height,blend_mode,knob,setting,quality,"
         "step_mm,"
         "step_voxels,early_termination,skipping,trilinear,classification,resolution_scale,"
         "render_width,"
         "render_height,encoder,jpeg_quality,frames,median_ms,p90_ms,render_ms_median,"
         "encode_ms_median,samples,skipped,psnr_db,ssim,max_abs_error,p99_abs_error,mean_abs_error,"
         "rmse,encoded_bytes,pareto\n";
    auto q = [](const std::string& s) {
        std::string r = "\"";
        for (char ch : s) r += ch == '"' ? std::string("\"\"") : std::string(1, ch);
        return r + "\"";
    };
    for (const CaseResult& cr : all) {
        const Volume& v = *cr.c.base.volume;
        const double ms = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
        const std::string vol = std::to_string(v.dims[0]) + "x" + std::to_string(v.dims[1]) + "x" +
                                std::to_string(v.dims[2]) + " " + ScalarTypeName(v.type);
        for (const Row& r : cr.rows) {
            o << backend << "," << q(device) << "," << q(cr.c.scene) << "," << q(vol) << ","
              << q(cr.c.preset) << "," << (cr.tf_class == TfClass::kSharp ? "sharp" : "smooth")
              << "," << cr.c.base.width << "," << cr.c.base.height << "," << cr.c.mode << ","
              << r.s.knob << "," << q(r.s.label) << "," << QualityName(r.s.quality) << ","
              << r.step_mm << "," << r.step_mm / ms << "," << r.et << ","
              << (r.s.skipping ? "on" : "off") << "," << TrilinearName(r, cuda) << ","
              << (r.preint ? "pre-integrated" : "post") << "," << r.res << "," << r.render_w << ","
              << r.render_h << "," << (r.s.jpeg_quality > 0 ? "jpeg" : "png") << ","
              << r.s.jpeg_quality << "," << frames << "," << Fmt("%.3f", r.median_ms) << ","
              << Fmt("%.3f", r.p90_ms) << "," << Fmt("%.3f", r.render_ms) << ","
              << Fmt("%.3f", r.encode_ms) << "," << r.samples << "," << r.skipped << ","
              << (std::isfinite(r.d.psnr_db) ? Fmt("%.3f", r.d.psnr_db) : std::string("inf")) << ","
              << Fmt("%.5f", r.d.ssim) << "," << r.d.max_abs_error << "," << r.p99_error << ","
              << Fmt("%.4f", r.d.mean_abs_error) << "," << Fmt("%.4f", r.d.rmse) << "," << r.bytes
              << "," << (r.pareto ? 1 : 0) << "\n";
        }
    }
}

std::string PsnrOf(double rmse) { return Fmt("%.0f dB", 20 * std::log10(255.0 / rmse)); }

void WriteSvg(const std::filesystem::path& path, const std::vector<CaseResult>& all,
              const std::string& device, int frames, bool cuda, bool quick) {
    bench::svg::Chart ch;
    ch.title = std::string("SurLens speed against accuracy") + (quick ? " (--quick)" : "");
    ch.notes = {
        "Backend: " + device + "; median of " + std::to_string(frames) +
            " frames after a warm-up, render + upscale + encode." +
            (cuda ? ""
                  : " CPU timings on a shared 2-core machine: noisy (other jobs), compare "
                    "shapes, not absolute values."),
        "Error: RMSE (8-bit levels, log) of the displayed frame against the converged reference "
        "(0.05-voxel step, double precision); right axis: the same as PSNR.",
        "Each curve moves one knob away from a base setting (1/2-voxel step, early termination "
        "0.99, full resolution, skipping on, software trilinear, PNG); labels give the knob's "
        "value (step in voxels).",
        "Grey: step/resolution combinations (early termination 0.95). Cyan: candidates for the "
        "levels (S step,ET = still; unlabelled = interactive variants).",
        "Diamonds: the daemon's quality levels as they are today (interactive frames are sent as "
        "JPEG 85). Pink (DVR): the levels with pre-integration forced off (post) and on (pre)."};
    ch.x_label = "frame time, ms (log)";
    ch.y_label = "RMSE vs reference, 8-bit levels (log)";
    ch.y2_label = "PSNR";
    ch.y2_of = [](double v) { return PsnrOf(v); };
    ch.columns = 3;
    const std::vector<std::pair<std::string, std::string>> knobs = {
        {"step", "#1f77b4"},    {"early-termination", "#d62728"}, {"resolution", "#2ca02c"},
        {"encoder", "#9467bd"}, {"skipping", "#ff7f0e"},          {"trilinear", "#8c564b"},
        {"grid", "#9a9a9a"},    {"candidate", "#17becf"},         {"pre-integration", "#e377c2"}};
    const std::map<std::string, std::string> names = {
        {"candidate", "quality-level candidates"},
        {"step", "step (voxels)"},
        {"early-termination", "early termination"},
        {"resolution", "resolution scale"},
        {"encoder", "JPEG quality"},
        {"skipping", "empty-space skipping off"},
        {"trilinear", cuda ? "hardware trilinear" : "8-bit-weight trilinear (emulated)"},
        {"grid", "step x resolution"},
        {"pre-integration", "levels, pre-integration off/on"}};
    for (const CaseResult& cr : all) {
        bench::svg::Panel p;
        const Volume& v = *cr.c.base.volume;
        p.title = cr.c.scene + " / " + cr.c.mode + " / " + cr.c.preset;
        p.subtitle = cr.c.about + "; " + std::to_string(cr.c.base.width) + "x" +
                     std::to_string(cr.c.base.height) + " px";
        (void)v;
        for (const auto& [knob, colour] : knobs) {
            bench::svg::Series s;
            s.name = names.at(knob);
            s.colour = colour;
            s.connect = knob != "grid" && knob != "skipping" && knob != "trilinear" &&
                        knob != "candidate" && knob != "pre-integration";
            for (const Row& r : cr.rows) {
                if (r.s.knob != knob) continue;
                // Interactive candidates sit among the grid points: their labels would only
                // cover those (they are in the CSV and the summary's tables).
                const bool quiet = knob == "candidate" && r.s.label[0] == 'I';
                s.points.push_back({r.median_ms, r.Rmse(), quiet ? std::string() : r.s.label});
            }
            if (!s.points.empty()) p.series.push_back(s);
        }
        for (const Row& r : cr.rows) {
            if (r.pareto) p.front.push_back({r.median_ms, r.Rmse(), ""});
            if (r.s.knob == "level")
                p.callouts.push_back({{r.median_ms, r.Rmse(), ""},
                                      r.s.label,
                                      r.s.label == "still" ? "#006d2c" : "#b35806"});
        }
        ch.panels.push_back(p);
    }
    std::ofstream(path) << bench::svg::Render(ch);
}

std::string Summary(const std::vector<CaseResult>& all, const std::string& device,
                    const std::string& command, int frames, bool cuda) {
    std::ostringstream o;
    const std::time_t now = std::time(nullptr);
    char date[32];
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    o << "# surlens-bench summary\n\nCommand: `" << command << "` (" << date
      << ")\n\nBackend: " << device << "; " << frames
      << " timed frames per setting after a warm-up."
      << (cuda ? "\n" : " CPU timings: a shared 2-core machine, noisy.\n");

    o << "\n## Reference convergence\n\nThe reference (CPU, double precision, early termination "
         "0.9999, 65536-entry table, no jitter) against itself at half its step; the step starts "
         "at 0.05 voxel and is halved while that changes the image by more than "
      << kConvergedRmse
      << " RMSE (8-bit levels), at most 5 times. Converged: the change is below the smallest "
         "error (RMSE and max) of any setting measured.\n\n| scene | mode | px | reference step "
         "mm (voxels) | halvings | ref ms | max diff ref vs half (float, 8-bit levels) | RMSE ref "
         "vs half | smallest RMSE of any setting | smallest max err of any setting | converged | "
         "sphere: max alpha err vs closed form |\n|---|---|---|---|---|---|---|---|---|---|---|"
         "---|\n";
    for (const CaseResult& cr : all) {
        double best = 1e30;
        int best_max = 256;
        for (const Row& r : cr.rows) {
            best = std::min(best, r.d.rmse);
            best_max = std::min(best_max, r.d.max_abs_error);
        }
        const Volume& v = *cr.c.base.volume;
        const double ms = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
        const bool ok_rmse = cr.conv.f.rmse < best;
        const bool ok_max = cr.conv.max_diff_f < best_max;
        o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << cr.c.base.width << " | "
          << Fmt("%.4g", cr.conv.ref_step_mm) << " (" << Fmt("%.4g", cr.conv.ref_step_mm / ms)
          << ") | " << cr.conv.halvings << " | " << Fmt("%.0f", cr.conv.ref_ms) << " | "
          << Fmt("%.3f", cr.conv.max_diff_f) << " | " << Fmt("%.4f", cr.conv.f.rmse) << " | "
          << Fmt("%.3f", best) << " | " << best_max << " | "
          << (ok_rmse && ok_max ? "yes"
              : ok_rmse         ? "RMSE yes, max NO"
                                : "NO")
          << " | "
          << (cr.conv.closed_form_alpha_err >= 0 ? Fmt("%.5f", cr.conv.closed_form_alpha_err)
                                                 : std::string(""))
          << " |\n";
    }

    o << "\n## Quality levels as they are (displayed frame against the reference)\n\n| scene | "
         "mode | level | step mm | ET | res | encoder | median ms | p90 ms | samples | PSNR dB "
         "| SSIM | max err | p99 err | mean err | bytes |\n|---|---|---|---|---|---|---|---|---|"
         "---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all)
        for (const Row& r : cr.rows) {
            if (r.s.knob != "level") continue;
            o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << r.s.label << " | "
              << Fmt("%.3f", r.step_mm) << " | " << r.et << " | " << r.res << " | "
              << (r.s.jpeg_quality ? "JPEG " + std::to_string(r.s.jpeg_quality) : "PNG") << " | "
              << Fmt("%.1f", r.median_ms) << " | " << Fmt("%.1f", r.p90_ms) << " | " << r.samples
              << " | " << Fmt("%.2f", r.d.psnr_db) << " | " << Fmt("%.4f", r.d.ssim) << " | "
              << r.d.max_abs_error << " | " << r.p99_error << " | "
              << Fmt("%.3f", r.d.mean_abs_error) << " | " << r.bytes << " |\n";
        }

    o << "\n## Pre-integration against post-classification (DVR, at the levels)\n\n| scene | "
         "TF class | level | post: samples | ms | PSNR dB | p99 | max | pre-integrated: samples "
         "| ms | PSNR dB | p99 | max |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        for (const char* lv : {"I", "S"}) {
            const Row* post = nullptr;
            const Row* pre = nullptr;
            for (const Row& r : cr.rows) {
                if (r.s.knob != "pre-integration" || r.s.label[0] != lv[0]) continue;
                (r.s.preint == Preintegration::kOn ? pre : post) = &r;
            }
            if (!post || !pre) continue;
            auto cols = [&](const Row* r) {
                return std::to_string(r->samples) + " | " + Fmt("%.1f", r->median_ms) + " | " +
                       Fmt("%.2f", r->d.psnr_db) + " | " + Fmt("%.0f", r->p99_error) + " | " +
                       std::to_string(r->d.max_abs_error);
            };
            o << "| " << cr.c.scene << " | "
              << (cr.tf_class == TfClass::kSharp ? "sharp" : "smooth") << " | "
              << (lv[0] == 'I' ? "interactive" : "still") << " | " << cols(post) << " | "
              << cols(pre) << " |\n";
        }
    }

    o << "\n## Pareto fronts (time, RMSE)\n\n| scene | mode | knob | setting | step vox | ET | "
         "res | encoder | median ms | samples | PSNR dB | SSIM | max err |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const Volume& v = *cr.c.base.volume;
        const double ms = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
        std::vector<const Row*> f;
        for (const Row& r : cr.rows)
            if (r.pareto) f.push_back(&r);
        std::sort(f.begin(), f.end(),
                  [](const Row* a, const Row* b) { return a->median_ms < b->median_ms; });
        for (const Row* r : f) {
            o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << r->s.knob << " | "
              << r->s.label << " | " << Fmt("%.3g", r->step_mm / ms) << " | " << r->et << " | "
              << r->res << " | "
              << (r->s.jpeg_quality ? "JPEG " + std::to_string(r->s.jpeg_quality) : "PNG") << " | "
              << Fmt("%.1f", r->median_ms) << " | " << r->samples << " | "
              << Fmt("%.2f", r->d.psnr_db) << " | " << Fmt("%.4f", r->d.ssim) << " | "
              << r->d.max_abs_error << " |\n";
        }
    }

    o << "\n## Costs\n\n| scene | mode | native voxel bytes | host bytes (voxels + block grid) | "
         "host/native | samples skipped by empty-space skipping (still) | samples saved by early "
         "termination 0.99 vs 1.0 | saved by 0.95 vs 1.0 | pixels rendered / shown "
         "(interactive) |\n|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const Row* still = nullptr;
        const Row* et1 = nullptr;
        const Row* et95 = nullptr;
        const Row* et99 = nullptr;
        const Row* inter = nullptr;
        for (const Row& r : cr.rows) {
            if (r.s.knob == "level" && r.s.label == "still") still = &r;
            if (r.s.knob == "level" && r.s.label == "interactive") inter = &r;
            if (r.s.knob == "early-termination" && r.et == 1.0) et1 = &r;
            if (r.s.knob == "early-termination" && r.et == 0.95) et95 = &r;
            if (r.s.knob == "early-termination" && r.et == 0.99) et99 = &r;
        }
        const std::uint64_t host = cr.native_bytes + cr.grid_bytes;
        o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << cr.native_bytes << " | " << host
          << " | " << Fmt("%.4f", static_cast<double>(host) / static_cast<double>(cr.native_bytes))
          << " | ";
        if (still && still->samples + still->skipped > 0)
            o << Fmt("%.1f %%", 100.0 * static_cast<double>(still->skipped) /
                                    static_cast<double>(still->samples + still->skipped));
        o << " | ";
        if (et99 && et1 && et1->samples > 0)
            o << Fmt("%.1f %%", 100.0 * (1.0 - static_cast<double>(et99->samples) /
                                                   static_cast<double>(et1->samples)));
        else
            o << "n/a";
        o << " | ";
        if (et95 && et1 && et1->samples > 0)
            o << Fmt("%.1f %%", 100.0 * (1.0 - static_cast<double>(et95->samples) /
                                                   static_cast<double>(et1->samples)));
        else
            o << "n/a";
        o << " | ";
        if (inter)
            o << inter->render_w << "x" << inter->render_h << " / " << cr.c.base.width << "x"
              << cr.c.base.height << " = "
              << Fmt("%.2f", static_cast<double>(inter->render_w) * inter->render_h /
                                 (static_cast<double>(cr.c.base.width) * cr.c.base.height));
        o << " |\n";
    }

    // Calibration rows: worst case per level, blend mode and TF class over the scenes (what
    // renderer/calibration.cpp holds); the reference's rows are its own convergence.
    o << "\n## Calibration (worst over the scenes measured, per level, blend mode and TF class)\n\n"
         "| level | mode | TF class | p99 abs error (8-bit) | max abs error | mean abs error | min "
         "PSNR dB | min SSIM | scenes |\n|---|---|---|---|---|---|---|---|---|\n";
    struct Agg {
        double p99 = 0, max = 0, mean = 0, psnr = 1e9, ssim = 1;
        std::set<std::string> scenes;
        void Add(double p, double m, double me, double ps, double ss, const std::string& sc) {
            p99 = std::max(p99, p);
            max = std::max(max, m);
            mean = std::max(mean, me);
            psnr = std::min(psnr, ps);
            ssim = std::min(ssim, ss);
            scenes.insert(sc);
        }
    };
    std::map<std::tuple<int, int, int>, Agg> cal;  // quality, mode, tf class
    for (const CaseResult& cr : all) {
        BlendMode m = BlendMode::kComposite;
        ParseBlendMode(cr.c.mode, &m);
        const int tfc = static_cast<int>(cr.tf_class);
        for (const Row& r : cr.rows)
            if (r.s.knob == "level")
                cal[{static_cast<int>(r.s.quality), static_cast<int>(m), tfc}].Add(
                    r.p99_error, r.d.max_abs_error, r.d.mean_abs_error, r.d.psnr_db, r.d.ssim,
                    cr.c.scene);
        cal[{static_cast<int>(Quality::kReference), static_cast<int>(m), tfc}].Add(
            cr.conv.p99, cr.conv.max_diff_f, cr.conv.f.mean_abs_error,
            std::min(cr.conv.f.psnr_db, 99.0), cr.conv.f.ssim, cr.c.scene);
    }
    std::string code;
    const char* modes[] = {"kComposite", "kMip", "kMinip", "kAverage", "kIsosurface"};
    const char* levels[] = {"kInteractive", "kStill", "kReference"};
    for (const auto& [k, g] : cal) {
        const auto [q, m, t] = k;
        std::string sc;
        for (const auto& x : g.scenes) sc += (sc.empty() ? "" : ", ") + x;
        o << "| " << QualityName(static_cast<Quality>(q)) << " | "
          << BlendModeName(static_cast<BlendMode>(m)) << " | " << (t ? "sharp" : "smooth") << " | "
          << Fmt("%.0f", g.p99) << " | " << Fmt("%.0f", g.max) << " | " << Fmt("%.3f", g.mean)
          << " | " << Fmt("%.2f", g.psnr) << " | " << Fmt("%.4f", g.ssim) << " | " << sc << " |\n";
        code += std::string("    {Quality::") + levels[q] + ", BlendMode::" + modes[m] +
                ", TfClass::" + (t ? "kSharp" : "kSmooth") + ", " + Fmt("%.0f", g.p99) + ", " +
                Fmt("%.0f", g.max) + ", " + Fmt("%.3f", g.mean) + ", " + Fmt("%.2f", g.psnr) +
                ", " + Fmt("%.4f", g.ssim) + "},  // " + sc + "\n";
    }
    o << "\nAs C++ rows for renderer/calibration.cpp ({level, mode, TF class, p99, max, mean, "
         "PSNR, SSIM}):\n\n```\n"
      << code << "```\n";

    // The Pareto choice, mechanically: still = the fewest samples among full-resolution lossless
    // settings with PSNR >= 45 dB and p99 <= 3 levels; interactive = the best PSNR among settings
    // with a step of at most one voxel (thin vessels stay visible) within the current
    // interactive level's samples (x 1.1), and within twice that.
    o << "\n## Pareto choice per scene\n\nStill: fewest samples among full-resolution PNG "
         "settings with PSNR >= 45 dB and p99 <= 3 levels. Interactive: best PSNR among settings "
         "with step <= 1 voxel (JPEG 85 or PNG) within 1.1x the current interactive level's "
         "samples, and within 2x.\n\n| scene | mode | still choice | samples | PSNR | p99 | "
         "interactive, same budget | samples | PSNR | p99 | interactive, 2x budget | samples | "
         "PSNR | p99 |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const Volume& v = *cr.c.base.volume;
        const double ms = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
        const Row* inter = nullptr;
        for (const Row& r : cr.rows)
            if (r.s.knob == "level" && r.s.quality == Quality::kInteractive) inter = &r;
        const Row* s_best = nullptr;
        const Row* i_same = nullptr;
        const Row* i_double = nullptr;
        for (const Row& r : cr.rows) {
            if (r.res == 1.0 && r.s.jpeg_quality == 0 && (cuda || !r.s.hw_trilinear) &&
                r.s.skipping && r.d.psnr_db >= 45 && r.p99_error <= 3 &&
                (!s_best || r.samples < s_best->samples))
                s_best = &r;
            const bool ok = inter && r.step_mm / ms <= 1.0001 && (cuda || !r.s.hw_trilinear) &&
                            r.s.skipping && (r.s.jpeg_quality == 0 || r.s.jpeg_quality == 85);
            if (ok && static_cast<double>(r.samples) <= 1.1 * static_cast<double>(inter->samples) &&
                (!i_same || r.d.psnr_db > i_same->d.psnr_db))
                i_same = &r;
            if (ok && static_cast<double>(r.samples) <= 2.0 * static_cast<double>(inter->samples) &&
                (!i_double || r.d.psnr_db > i_double->d.psnr_db))
                i_double = &r;
        }
        auto describe = [&](const Row* r) {
            if (!r) return std::string("none | | |");
            return r->s.knob + " " + r->s.label + " (step " + Fmt("%.3g", r->step_mm / ms) +
                   " vox, ET " + Fmt("%g", r->et) + ", res " + Fmt("%g", r->res) +
                   (r->s.jpeg_quality ? ", JPEG " + std::to_string(r->s.jpeg_quality) : ", PNG") +
                   ") | " + std::to_string(r->samples) + " | " + Fmt("%.2f", r->d.psnr_db) + " | " +
                   Fmt("%.0f", r->p99_error);
        };
        o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << describe(s_best) << " | "
          << describe(i_same) << " | " << describe(i_double) << " |\n";
    }
    return o.str();
}

void WriteOtherCsvs(const std::filesystem::path& dir, const std::vector<CaseResult>& all) {
    std::ofstream c(dir / "convergence.csv");
    c << "scene,blend_mode,width,height,ref_step_mm,half_step_mm,ref_ms,half_ms,max_err_float,"
         "rmse_float,psnr_float,max_err_8bit,p99_8bit,halvings,closed_form_alpha_err\n";
    for (const CaseResult& cr : all) {
        c << cr.c.scene << "," << cr.c.mode << "," << cr.c.base.width << "," << cr.c.base.height
          << "," << cr.conv.ref_step_mm << "," << cr.conv.half_step_mm << ","
          << Fmt("%.1f", cr.conv.ref_ms) << "," << Fmt("%.1f", cr.conv.half_ms) << ","
          << Fmt("%.4f", cr.conv.max_diff_f) << "," << Fmt("%.5f", cr.conv.f.rmse) << ","
          << (std::isfinite(cr.conv.f.psnr_db) ? Fmt("%.2f", cr.conv.f.psnr_db) : "inf") << ","
          << cr.conv.b8.max_abs_error << "," << cr.conv.p99 << "," << cr.conv.halvings << ","
          << cr.conv.closed_form_alpha_err << "\n";
    }
    std::ofstream k(dir / "costs.csv");
    k << "scene,blend_mode,native_voxel_bytes,block_grid_bytes,host_bytes,still_samples,"
         "still_skipped,et1_samples,interactive_render_pixels,shown_pixels\n";
    for (const CaseResult& cr : all) {
        std::uint64_t ss = 0, sk = 0, e1 = 0, ip = 0;
        for (const Row& r : cr.rows) {
            if (r.s.knob == "level" && r.s.label == "still") {
                ss = r.samples;
                sk = r.skipped;
            }
            if (r.s.knob == "level" && r.s.label == "interactive")
                ip = static_cast<std::uint64_t>(r.render_w) * r.render_h;
            if (r.s.knob == "early-termination" && r.et == 1.0) e1 = r.samples;
        }
        k << cr.c.scene << "," << cr.c.mode << "," << cr.native_bytes << "," << cr.grid_bytes << ","
          << cr.native_bytes + cr.grid_bytes << "," << ss << "," << sk << "," << e1 << "," << ip
          << "," << static_cast<std::uint64_t>(cr.c.base.width) * cr.c.base.height << "\n";
    }
}

int Usage(const char* argv0) {
    std::fprintf(stderr,
                 "usage: %s [--scene NAME|PATH]... [--backend cpu|cuda] --out DIR [--quick]\n"
                 "          [--data DIR] [--size N] [--frames N] [--threads N] [--images]\n"
                 "  NAME: colin1mm colin05mm ct-bone ct-soft big512 sphere vessel all\n",
                 argv0);
    return 2;
}

}  // namespace

int main(int argc, char** argv) {
    Args a;
    std::string command = "surlens-bench";
    for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];
    for (int i = 1; i < argc; ++i) {
        const std::string k = argv[i];
        const bool has = i + 1 < argc;
        if (k == "--scene" && has)
            a.scenes.push_back(argv[++i]);
        else if (k == "--backend" && has)
            a.backend = argv[++i];
        else if (k == "--out" && has)
            a.out = argv[++i];
        else if (k == "--data" && has)
            a.data = argv[++i];
        else if (k == "--quick")
            a.quick = true;
        else if (k == "--images")
            a.images = true;
        else if ((k == "--size" || k == "--frames" || k == "--threads") && has) {
            const std::string val = argv[++i];
            char* end = nullptr;
            const long n = std::strtol(val.c_str(), &end, 10);
            if (!end || *end || n < 0 || n > 8192) {
                std::fprintf(stderr, "error: %s %s is not a number in 0..8192\n", k.c_str(),
                             val.c_str());
                return 2;
            }
            (k == "--size" ? a.size : k == "--frames" ? a.frames : a.threads) = static_cast<int>(n);
        } else
            return Usage(argv[0]);
    }
    if (a.out.empty()) return Usage(argv[0]);
    Backend backend;
    if (!ParseBackend(a.backend, &backend) || backend == Backend::kAuto) {
        std::fprintf(stderr, "error: --backend must be cpu or cuda, not '%s'\n", a.backend.c_str());
        return 2;
    }
    if (a.scenes.empty() || (a.scenes.size() == 1 && a.scenes[0] == "all"))
        a.scenes = bench::SceneNames();
    const int size = a.size > 0 ? a.size : (a.quick ? 128 : 512);
    const int frames = a.frames > 0 ? a.frames : (a.quick ? 3 : 20);
    if (size < 8) {
        std::fprintf(stderr, "error: --size must be at least 8\n");
        return 2;
    }
    try {
        std::unique_ptr<Renderer> renderer;
        std::string why;
        try {
            renderer = backend == Backend::kCpu ? CreateCpuRenderer(a.threads)
                                                : CreateRenderer(Backend::kCuda, &why);
        } catch (const Error& e) {
            std::fprintf(stderr,
                         "error: --backend %s is not available: %s\n"
                         "       (build with CUDA on a machine with a GPU, or use --backend "
                         "cpu)\n",
                         a.backend.c_str(), e.what());
            return 3;
        }
        const bool cuda = backend == Backend::kCuda;
        const std::string device = renderer->Name() + (cuda ? std::string() : " on " + CpuModel());
        std::filesystem::create_directories(a.out);
        std::fprintf(stderr, "surlens-bench: %s, %dx%d px, %d frames%s\n", device.c_str(), size,
                     size, frames, a.quick ? ", quick" : "");
        const int threads =
            a.threads > 0 ? a.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
        std::filesystem::path images;
        if (a.images) {
            images = a.out / "images";
            std::filesystem::create_directories(images);
        }
        Bench b(*renderer, cuda, threads, frames, images);
        std::vector<CaseResult> results;
        for (const std::string& name : a.scenes) {
            const auto t0 = Clock::now();
            const std::vector<bench::Case> cases = bench::MakeCases(name, a.data, a.quick);
            std::fprintf(stderr, "  %s: %zu case(s), loaded in %.1f s\n", name.c_str(),
                         cases.size(), Ms(t0, Clock::now()) / 1000);
            for (const bench::Case& c : cases) {
                const auto t1 = Clock::now();
                results.push_back(b.Run(c, size, size, a.quick));
                std::fprintf(stderr, "    %s/%s: %zu settings in %.1f s\n", c.scene.c_str(),
                             c.mode.c_str(), results.back().rows.size(),
                             Ms(t1, Clock::now()) / 1000);
            }
        }
        WriteCsv(a.out / "results.csv", results, a.backend, device, frames, cuda);
        WriteSvg(a.out / "speed_accuracy.svg", results, device, frames, cuda, a.quick);
        WriteOtherCsvs(a.out, results);
        const std::string summary = Summary(results, device, command, frames, cuda);
        std::ofstream(a.out / "summary.md") << summary;
        std::fputs(summary.c_str(), stdout);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
