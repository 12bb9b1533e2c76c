// The renderer interface shared by the CPU and CUDA backends.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "renderer/image.h"
#include "renderer/scene.h"

namespace surlens {

struct RenderStats {
    double render_ms = 0;
    double kernel_ms = 0;        // GPU: the render kernels alone (CUDA events)
    std::uint64_t samples = 0;  // samples classified
    std::uint64_t skipped = 0;  // samples skipped by empty-space skipping
    double step_mm = 0;
    Quality quality = Quality::kStill;
    int render_width = 0, render_height = 0;  // before upscaling to the viewport
    std::string backend;
};

class Renderer {
  public:
    virtual ~Renderer() = default;
    // "cpu (2 threads)", "cuda (NVIDIA H100 80GB HBM3)", ...
    virtual std::string Name() const = 0;
    // Renders the scene at its viewport size. Thread-safe: concurrent calls are allowed.
    virtual Image Render(const Scene& scene, RenderStats* stats = nullptr) = 0;
};

enum class Backend { kAuto, kCpu, kCuda };
bool ParseBackend(const std::string& s, Backend* b);

// The CPU backend on `threads` worker threads (0: all cores).
std::unique_ptr<Renderer> CreateCpuRenderer(int threads = 0);

// kAuto: CUDA when built with it and a device is present, else CPU. kCuda without a device throws
// kUnavailable. `why` (optional) receives one line saying what was chosen and why.
std::unique_ptr<Renderer> CreateRenderer(Backend backend, std::string* why = nullptr);

}  // namespace surlens
