// surlens-bench: renders one case at its grid of settings and measures each displayed frame
// against the converged reference.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "bench/bench_results.h"
#include "renderer/cpu_renderer.h"
#include "renderer/frame_plan.h"
#include "renderer/renderer.h"

namespace surlens::gridbench {

class Bench {
  public:
    // `frames`: timed frames per setting after a warm-up. `images`: where the reference and the
    // quality levels' frames go as PNG; empty: nowhere.
    Bench(Renderer& r, bool is_cuda, int threads, int frames, std::filesystem::path images);

    // `targets`: the error-target settings (TargetSettings) instead of the grid.
    CaseResult Run(const bench::Case& c, int width, int height, bool quick, bool targets);

  private:
    // What makes two settings render the same image.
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

    // Fills res->conv and returns the converged reference in 8 bits.
    Image Reference(CaseResult* res);
    // One setting of case `c` (its width and height set), against the reference `ref8`.
    Row Measure(const bench::Case& c, const Setting& s, const Image& ref8);

    std::shared_ptr<BlockGrid> Grid(const std::shared_ptr<const Volume>& v);
    Image RenderOnce(const Scene& s, bool emulate, RenderStats* st);
    Rendered RenderTimed(const Scene& s, bool emulate);

    Renderer& r_;
    bool cuda_;
    int threads_, frames_;
    CpuRenderer ref_;
    std::map<RenderKey, Rendered> cache_;
    std::map<const Volume*, std::shared_ptr<BlockGrid>> grids_;
    std::filesystem::path images_;
};

// Every case of each scene name (or volume path) in `scenes` at size x size pixels, with the
// progress on stderr.
std::vector<CaseResult> RunScenes(Bench& b, const std::vector<std::string>& scenes,
                                  const std::filesystem::path& data, int size, bool quick,
                                  bool targets);

}  // namespace surlens::gridbench
