#include "bench/bench_output.h"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <utility>

#include "bench/bench_common.h"
#include "bench/svg.h"
#include "renderer/volume.h"

namespace surlens::gridbench {
namespace {

const char* TrilinearName(const Row& r, bool cuda) {
    if (!r.s.hw_trilinear) return "software";
    return cuda ? "hardware" : "8-bit-weights-emulated";
}

std::string PsnrOf(double rmse) { return Fmt("%.0f dB", 20 * std::log10(255.0 / rmse)); }

}  // namespace

void WriteResultsCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all,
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
        const double ms = MinSpacing(v);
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
        "0.99, full resolution, skipping on, software trilinear, PNG).",
        "Labels: the Pareto front (ringed) only, the knob's value (step in voxels), where they do "
        "not overlap; hover over any point for its setting, time and error.",
        "Grey: step/resolution combinations (early termination 0.95). Cyan: candidates for the "
        "levels (S step,ET = still; I = interactive variants).",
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
        p.title = cr.c.scene + " / " + cr.c.mode + " / " + cr.c.preset;
        p.subtitle = cr.c.about + "; " + std::to_string(cr.c.base.width) + "x" +
                     std::to_string(cr.c.base.height) + " px";
        for (const auto& [knob, colour] : knobs) {
            bench::svg::Series s;
            s.name = names.at(knob);
            s.colour = colour;
            s.connect = knob != "grid" && knob != "skipping" && knob != "trilinear" &&
                        knob != "candidate" && knob != "pre-integration";
            for (const Row& r : cr.rows) {
                if (r.s.knob != knob) continue;
                // Dozens of settings share a panel: text only on the front, the rest on hover.
                const std::string hover = s.name + " " + r.s.label + ": " +
                                          Fmt("%.3g ms", r.median_ms) + ", RMSE " +
                                          Fmt("%.3g", r.Rmse()) + " (" + PsnrOf(r.Rmse()) + ")";
                s.points.push_back(
                    {r.median_ms, r.Rmse(), r.pareto ? r.s.label : std::string(), hover});
            }
            if (!s.points.empty()) p.series.push_back(s);
        }
        for (const Row& r : cr.rows) {
            if (r.pareto) p.front.push_back({r.median_ms, r.Rmse(), "", ""});
            if (r.s.knob == "level")
                p.callouts.push_back({{r.median_ms, r.Rmse(), "", ""},
                                      r.s.label,
                                      r.s.label == "still" ? "#006d2c" : "#b35806"});
        }
        ch.panels.push_back(p);
    }
    std::ofstream(path) << bench::svg::Render(ch);
}

void WriteConvergenceCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all) {
    std::ofstream c(path);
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
}

void WriteCostsCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all) {
    std::ofstream k(path);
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

}  // namespace surlens::gridbench
