// The renderer interface shared by the CPU and CUDA backends.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "renderer/image.h"
#include "renderer/scene.h"

namespace surlens {

namespace mesh {
struct Mesh;
struct ExtractOptions;
}  // namespace mesh

struct RenderStats {
    double render_ms = 0;
    double kernel_ms = 0;       // GPU: the render kernels alone (CUDA events)
    double skip_grid_ms = 0;    // GPU: rebuilding the skip grid's visibility for this frame's TF
    std::uint64_t samples = 0;  // samples classified
    std::uint64_t skipped = 0;  // samples skipped by empty-space skipping
    double step_mm = 0;
    Quality quality = Quality::kStill;
    int render_width = 0, render_height = 0;  // before upscaling to the viewport
    std::string backend;
};

// How a frame leaves the renderer.
struct EncodeOptions {
    bool png = true;        // lossless still; false: JPEG
    int jpeg_quality = 85;  // 1..100 (>= 90: 4:4:4 chroma, else 4:2:0, on every encoder)
};

struct EncodedFrame {
    std::vector<std::uint8_t> bytes;
    int width = 0, height = 0;
    bool png = true;
    double encode_ms = 0;
    std::string encoder;  // "png (libspng)", "jpeg (libjpeg-turbo)", "jpeg (nvJPEG)"
};

// The host encoders (renderer/image), what every backend falls back to.
EncodedFrame EncodeOnHost(const Image& img, const EncodeOptions& options);

enum class Backend { kAuto, kCpu, kCuda };
bool ParseBackend(const std::string& s, Backend* b);

class Renderer {
  public:
    virtual ~Renderer() = default;
    // "cpu (2 threads)", "cuda (NVIDIA H100 80GB HBM3)", ...
    virtual std::string Name() const = 0;
    // kCpu or kCuda: which calibration its frames' error estimates and targets come from.
    virtual Backend Kind() const = 0;
    // Renders the scene at its viewport size. Thread-safe: concurrent calls are allowed.
    virtual Image Render(const Scene& scene, RenderStats* stats = nullptr) = 0;
    // Renders and encodes. The default renders, then encodes on the host; the CUDA backend keeps
    // the frame on the GPU and encodes it there (nvJPEG) where it can.
    virtual EncodedFrame RenderEncoded(const Scene& scene, const EncodeOptions& options,
                                       RenderStats* stats = nullptr);
    // The isosurface of a volume (renderer/mesh/mesh.h: same options, errors and conventions).
    // The default runs mesh::ExtractIsosurface on the CPU; the CUDA backend extracts on the GPU.
    virtual mesh::Mesh ExtractIsosurface(const std::shared_ptr<const Volume>& volume,
                                         const mesh::ExtractOptions& options);
    // Device memory its resident volumes hold, in bytes (0: the CPU backend holds none); for
    // /metrics, so that no caller needs to know which backend it has.
    virtual std::uint64_t DeviceMemoryUsed() { return 0; }
};

// The CPU backend on `threads` worker threads (0: all cores).
std::unique_ptr<Renderer> CreateCpuRenderer(int threads = 0);

// kAuto: CUDA when built with it and a device is present, else CPU. kCuda without a device throws
// kUnavailable. `why` (optional) receives one line saying what was chosen and why.
std::unique_ptr<Renderer> CreateRenderer(Backend backend, std::string* why = nullptr);

}  // namespace surlens
