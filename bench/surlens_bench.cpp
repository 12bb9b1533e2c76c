// The speed/accuracy benchmark. Renders each scene at a grid of settings, compares every displayed
// frame (after upscaling and encoding, what a viewer gets) with a converged reference, and writes
//   DIR/results.csv         one row per setting (timings, samples, PSNR/SSIM/max error, bytes)
//   DIR/speed_accuracy.svg  frame time against error, one curve per knob, Pareto front marked
//   DIR/convergence.csv     the reference against itself at half its step (is it converged?)
//   DIR/costs.csv           what each scene costs: host bytes, skipped samples, pixels
//   DIR/summary.md          the same as markdown tables (also printed)
//
//   surlens-bench [--scene NAME|PATH]... [--backend cpu|cuda] --out DIR [--quick]
//                 [--data DIR] [--size N] [--frames N] [--threads N] [--images] [--targets]
//
// NAME is one of colin1mm, colin05mm, ct-bone, ct-soft, big512, sphere, vessel, or all (the
// default); PATH is any volume file or DICOM folder the readers accept. The reference is always
// rendered by the CPU backend at Quality::kReference (0.05-voxel step, double precision,
// early termination 0.9999, 65536-entry table, no jitter), whatever backend is measured.
//
// The files: bench_options (the command line), bench_settings (the grid of settings),
// bench_run (reference, rendering and timing), bench_metrics (error and timing statistics),
// bench_output (the CSV files and the chart), bench_summary (summary.md).
#include <algorithm>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "bench/bench_options.h"
#include "bench/bench_output.h"
#include "bench/bench_run.h"
#include "bench/bench_summary.h"
#include "renderer/cores.h"
#include "renderer/error.h"
#include "renderer/renderer.h"

using namespace surlens;
using namespace surlens::gridbench;

namespace {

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

// The measured backend; null (the reason printed) where it is not available.
std::unique_ptr<Renderer> MakeRenderer(const Args& a) {
    std::string why;
    try {
        return a.cuda ? CreateRenderer(Backend::kCuda, &why) : CreateCpuRenderer(a.threads);
    } catch (const Error& e) {
        std::fprintf(stderr,
                     "error: --backend %s is not available: %s\n"
                     "       (build with CUDA on a machine with a GPU, or use --backend "
                     "cpu)\n",
                     a.backend.c_str(), e.what());
        return nullptr;
    }
}

}  // namespace

int main(int argc, char** argv) {
    Args a;
    if (!ParseArgs(argc, argv, &a)) return 2;
    try {
        const std::unique_ptr<Renderer> renderer = MakeRenderer(a);
        if (!renderer) return 3;
        const std::string device =
            renderer->Name() + (a.cuda ? std::string() : " on " + CpuModel());
        std::filesystem::create_directories(a.out);
        std::fprintf(stderr, "surlens-bench: %s, %dx%d px, %d frames%s\n", device.c_str(), a.size,
                     a.size, a.frames, a.quick ? ", quick" : "");
        const int threads = a.threads > 0 ? a.threads : UsableCoreCount();
        std::filesystem::path images;
        if (a.images) {
            images = a.out / "images";
            std::filesystem::create_directories(images);
        }
        Bench b(*renderer, a.cuda, threads, a.frames, images);
        const std::vector<CaseResult> results =
            RunScenes(b, a.scenes, a.data, a.size, a.quick, a.targets);
        WriteResultsCsv(a.out / "results.csv", results, a.backend, device, a.frames, a.cuda);
        WriteSvg(a.out / "speed_accuracy.svg", results, device, a.frames, a.cuda, a.quick);
        WriteConvergenceCsv(a.out / "convergence.csv", results);
        WriteCostsCsv(a.out / "costs.csv", results);
        const std::string summary =
            Summary(results, device, a.command, a.frames, a.cuda, a.targets);
        std::ofstream(a.out / "summary.md") << summary;
        std::fputs(summary.c_str(), stdout);
        if (a.targets && MissedTargets(results) > 0) {
            std::fprintf(stderr, "surlens-bench: %d error target(s) missed\n",
                         MissedTargets(results));
            return 4;
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
