#include "bench/bench_options.h"

#include <cstdio>
#include <cstdlib>

#include "renderer/renderer.h"
#include "tests/support/scenes.h"

namespace surlens::gridbench {
namespace {

bool Usage(const char* argv0) {
    std::fprintf(stderr,
                 "usage: %s [--scene NAME|PATH]... [--backend cpu|cuda] --out DIR [--quick]\n"
                 "          [--data DIR] [--size N] [--frames N] [--threads N] [--images]\n"
                 "          [--targets]\n"
                 "  NAME: colin1mm colin05mm ct-bone ct-soft big512 sphere vessel all\n"
                 "        (held out of the calibration: macaque ct-side, or heldout)\n"
                 "  --targets: instead of the grid, render each case at the settings that\n"
                 "        error targets pick; exit status 4 when one the calibration says is\n"
                 "        met is not delivered. The default scenes are then the held-out ones.\n",
                 argv0);
    return false;
}

}  // namespace

bool ParseArgs(int argc, char** argv, Args* a) {
    a->command = "surlens-bench";
    for (int i = 1; i < argc; ++i) a->command += std::string(" ") + argv[i];
    for (int i = 1; i < argc; ++i) {
        const std::string k = argv[i];
        const bool has = i + 1 < argc;
        if (k == "--scene" && has)
            a->scenes.push_back(argv[++i]);
        else if (k == "--backend" && has)
            a->backend = argv[++i];
        else if (k == "--out" && has)
            a->out = argv[++i];
        else if (k == "--data" && has)
            a->data = argv[++i];
        else if (k == "--quick")
            a->quick = true;
        else if (k == "--images")
            a->images = true;
        else if (k == "--targets")
            a->targets = true;
        else if ((k == "--size" || k == "--frames" || k == "--threads") && has) {
            const std::string val = argv[++i];
            char* end = nullptr;
            const long n = std::strtol(val.c_str(), &end, 10);
            if (!end || *end || n < 0 || n > 8192) {
                std::fprintf(stderr, "error: %s %s is not a number in 0..8192\n", k.c_str(),
                             val.c_str());
                return false;
            }
            (k == "--size"     ? a->size
             : k == "--frames" ? a->frames
                               : a->threads) = static_cast<int>(n);
        } else
            return Usage(argv[0]);
    }
    if (a->out.empty()) return Usage(argv[0]);
    Backend backend;
    if (!ParseBackend(a->backend, &backend) || backend == Backend::kAuto) {
        std::fprintf(stderr, "error: --backend must be cpu or cuda, not '%s'\n",
                     a->backend.c_str());
        return false;
    }
    a->cuda = backend == Backend::kCuda;
    if (a->scenes.size() == 1 && a->scenes[0] == "all") a->scenes = bench::SceneNames();
    if ((a->scenes.empty() && a->targets) || (a->scenes.size() == 1 && a->scenes[0] == "heldout"))
        a->scenes = bench::HeldOutSceneNames();
    if (a->scenes.empty()) a->scenes = bench::SceneNames();
    if (a->size == 0) a->size = a->quick ? 128 : 512;
    if (a->frames == 0) a->frames = a->quick ? 3 : 20;
    if (a->size < 8) {
        std::fprintf(stderr, "error: --size must be at least 8\n");
        return false;
    }
    return true;
}

}  // namespace surlens::gridbench
