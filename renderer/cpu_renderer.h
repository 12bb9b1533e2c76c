// The CPU backend: the shared core over 16x16 pixel tiles on all cores. Exact enough to be the
// reference: Quality::kReference marches in double precision with a fine step.
#pragma once

#include <map>
#include <memory>
#include <mutex>

#include "renderer/frame_plan.h"
#include "renderer/renderer.h"
#include "renderer/thread_pool.h"

namespace surlens {

class CpuRenderer final : public Renderer {
  public:
    explicit CpuRenderer(int threads = 0);
    std::string Name() const override;
    Backend Kind() const override { return Backend::kCpu; }
    Image Render(const Scene& scene, RenderStats* stats = nullptr) override;
    // The frame at render resolution in linear float (no stereo, no upscaling).
    ImageF RenderLinear(const Scene& scene, RenderStats* stats = nullptr);

  private:
    struct VolumeCache {
        std::weak_ptr<const Volume> volume;
        std::shared_ptr<BlockGrid> grid;
        std::shared_ptr<std::vector<std::uint16_t>> labels16;  // label volumes as u16
    };
    std::shared_ptr<BlockGrid> GridFor(const std::shared_ptr<const Volume>& v);
    std::shared_ptr<std::vector<std::uint16_t>> LabelsFor(const std::shared_ptr<const Volume>& v);
    ImageF RenderEye(const Scene& scene, const Camera& camera, RenderStats* stats);

    ThreadPool pool_;
    std::mutex cache_mutex_;
    std::map<const Volume*, VolumeCache> cache_;
};

}  // namespace surlens
