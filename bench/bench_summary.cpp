#include "bench/bench_summary.h"

#include <algorithm>
#include <cstdint>
#include <ctime>
#include <map>
#include <ostream>
#include <set>
#include <sstream>
#include <tuple>

#include "bench/bench_common.h"
#include "renderer/scene.h"
#include "renderer/volume.h"

namespace surlens::gridbench {
namespace {

// The reference against itself at half its step, and whether it is converged.
void ConvergenceSection(std::ostream& o, const std::vector<CaseResult>& all) {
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
        const double ms = MinSpacing(*cr.c.base.volume);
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
}

// The daemon's quality levels as they are.
void LevelsSection(std::ostream& o, const std::vector<CaseResult>& all) {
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
}

// DVR at the levels: pre-integrated against post-classification.
void PreintegrationSection(std::ostream& o, const std::vector<CaseResult>& all) {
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
}

// Each case's Pareto front, fastest first.
void FrontsSection(std::ostream& o, const std::vector<CaseResult>& all) {
    o << "\n## Pareto fronts (time, RMSE)\n\n| scene | mode | knob | setting | step vox | ET | "
         "res | encoder | median ms | samples | PSNR dB | SSIM | max err |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const double ms = MinSpacing(*cr.c.base.volume);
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
}

// Bytes, skipped and saved samples, rendered pixels.
void CostsSection(std::ostream& o, const std::vector<CaseResult>& all) {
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
        // Samples saved by early termination at `et`, against none (ET 1).
        const auto saved = [&](const Row* et) {
            if (!et || !et1 || et1->samples == 0) return std::string("n/a");
            return Fmt("%.1f %%", 100.0 * (1.0 - static_cast<double>(et->samples) /
                                                     static_cast<double>(et1->samples)));
        };
        o << saved(et99) << " | " << saved(et95) << " | ";
        if (inter)
            o << inter->render_w << "x" << inter->render_h << " / " << cr.c.base.width << "x"
              << cr.c.base.height << " = "
              << Fmt("%.2f", static_cast<double>(inter->render_w) * inter->render_h /
                                 (static_cast<double>(cr.c.base.width) * cr.c.base.height));
        o << " |\n";
    }
}

// Calibration rows: worst case per level, blend mode and TF class over the scenes (what
// renderer/calibration.cpp holds); the reference's rows are its own convergence.
void CalibrationSection(std::ostream& o, const std::vector<CaseResult>& all) {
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
}

// The Pareto choice, mechanically: still = the fewest samples among full-resolution lossless
// settings with PSNR >= 45 dB and p99 <= 3 levels; interactive = the best PSNR among settings
// with a step of at most one voxel (thin vessels stay visible) within the current
// interactive level's samples (x 1.1), and within twice that.
void ParetoChoiceSection(std::ostream& o, const std::vector<CaseResult>& all, bool cuda) {
    o << "\n## Pareto choice per scene\n\nStill: fewest samples among full-resolution PNG "
         "settings with PSNR >= 45 dB and p99 <= 3 levels. Interactive: best PSNR among settings "
         "with step <= 1 voxel (JPEG 85 or PNG) within 1.1x the current interactive level's "
         "samples, and within 2x.\n\n| scene | mode | still choice | samples | PSNR | p99 | "
         "interactive, same budget | samples | PSNR | p99 | interactive, 2x budget | samples | "
         "PSNR | p99 |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const double ms = MinSpacing(*cr.c.base.volume);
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
}

bool Delivered(const Row& r) {
    const TargetError& t = *r.s.target;
    return t.metric == ErrorMetric::kPsnrDb ? r.d.psnr_db >= t.value : r.p99_error <= t.value;
}

// Each case at the settings its error targets picked: what was delivered against what was asked.
void TargetsSection(std::ostream& o, const std::vector<CaseResult>& all) {
    o << "\n## Error targets (displayed frame against the reference)\n\n"
         "Each target picks the cheapest setting that the backend's calibration "
         "(renderer/calibration_targets.cpp) says meets it for this blend mode, TF class and "
         "encoder. Verdict: met (delivered), MISSED (the calibration said met, the frame is "
         "not), unreachable (no calibrated setting meets it; the most accurate was used).\n\n"
         "| scene | mode | preset | TF class | target | step vox | ET | res | pre | calibrated "
         "PSNR / p99 | delivered PSNR / p99 | ms | still level ms | verdict |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CaseResult& cr : all) {
        const Row* still = nullptr;
        for (const Row& r : cr.rows)
            if (r.s.knob == "level") still = &r;
        for (const Row& r : cr.rows) {
            if (r.s.knob != "target") continue;
            const TargetSetting& k = r.s.choice.setting;
            const char* verdict =
                !r.s.choice.met ? "unreachable" : (Delivered(r) ? "met" : "**MISSED**");
            o << "| " << cr.c.scene << " | " << cr.c.mode << " | " << cr.c.preset << " | "
              << (cr.tf_class == TfClass::kSharp ? "sharp" : "smooth") << " | " << r.s.label
              << " | " << Fmt("%g", k.step_vox) << " | " << Fmt("%g", k.early_termination) << " | "
              << Fmt("%g", k.resolution_scale) << " | " << (k.preintegration ? "on" : "off")
              << " | " << Fmt("%.2f", k.error.psnr_db) << " / " << Fmt("%g", k.error.p99_error)
              << " | " << Fmt("%.2f", r.d.psnr_db) << " / " << Fmt("%g", r.p99_error) << " | "
              << Fmt("%.1f", r.median_ms) << " | "
              << (still ? Fmt("%.1f", still->median_ms) : std::string("-")) << " | " << verdict
              << " |\n";
        }
    }
}

}  // namespace

int MissedTargets(const std::vector<CaseResult>& all) {
    int n = 0;
    for (const CaseResult& cr : all)
        for (const Row& r : cr.rows)
            if (r.s.knob == "target" && r.s.choice.met && !Delivered(r)) ++n;
    return n;
}

std::string Summary(const std::vector<CaseResult>& all, const std::string& device,
                    const std::string& command, int frames, bool cuda, bool targets) {
    std::ostringstream o;
    const std::time_t now = std::time(nullptr);
    char date[32];
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    o << "# surlens-bench summary\n\nCommand: `" << command << "` (" << date
      << ")\n\nBackend: " << device << "; " << frames
      << " timed frames per setting after a warm-up."
      << (cuda ? "\n" : " CPU timings: a shared 2-core machine, noisy.\n");
    ConvergenceSection(o, all);
    if (targets) {
        TargetsSection(o, all);
        return o.str();
    }
    LevelsSection(o, all);
    PreintegrationSection(o, all);
    FrontsSection(o, all);
    CostsSection(o, all);
    CalibrationSection(o, all);
    ParetoChoiceSection(o, all, cuda);
    return o.str();
}

}  // namespace surlens::gridbench
