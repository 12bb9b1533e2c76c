// The CUDA backend: the shared core (renderer/core) in kernels, volumes as 3-D textures at native
// precision within a device-memory budget. Host-only header: no CUDA types leak out.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "renderer/renderer.h"

namespace surlens::cuda {

// True when a CUDA device is usable; `description` gets its name, or why there is none.
bool DevicePresent(std::string* description);

struct CudaOptions {
    int device = 0;
    // Device bytes the volume cache may hold; 0: 85 % of the memory free at start-up.
    std::uint64_t memory_budget_bytes = 0;
};

struct DeviceMemoryStats {
    std::uint64_t budget = 0;
    std::uint64_t used = 0;  // bytes held by cached volumes (arrays + skip grids)
    int volumes = 0;
    std::uint64_t device_total = 0;
    std::uint64_t device_free = 0;
    // Where the last upload's time went (host skip grid, device allocation, the copy in slabs).
    double last_grid_ms = 0, last_alloc_ms = 0, last_copy_ms = 0;
};

// Where the time of one GPU mesh extraction went.
struct GpuMeshTimings {
    bool on_gpu = false;     // false: the lattice was too large and the CPU extractor ran
    double classify_ms = 0;  // inside flags, per-sample vertex and per-cell triangle counts
    double scan_ms = 0;      // prefix sums (CUB)
    double emit_ms = 0;      // vertex positions and triangles
    double download_ms = 0;  // mesh to the host
    double normals_ms = 0;   // host: area-weighted vertex normals
    double total_ms = 0;
    std::uint64_t device_bytes = 0;  // scratch and output on the GPU, at the peak
};

class CudaRendererApi : public Renderer {
  public:
    Backend Kind() const override { return Backend::kCuda; }
    // Which JPEG encoder frames use: "nvJPEG (libnvjpeg.so.12)", or why the host encodes.
    virtual std::string JpegEncoder() const = 0;
    // ExtractIsosurface with the time it took.
    virtual mesh::Mesh ExtractIsosurfaceTimed(const std::shared_ptr<const Volume>& volume,
                                              const mesh::ExtractOptions& options,
                                              GpuMeshTimings* timings) = 0;
    virtual DeviceMemoryStats MemoryStats() = 0;
    // Uploads (or finds) the volume; returns its device bytes. Throws kResourceExhausted when it
    // cannot fit the budget even after evicting idle volumes.
    virtual std::uint64_t Upload(const std::shared_ptr<const Volume>& volume) = 0;
};

std::unique_ptr<CudaRendererApi> CreateCudaRenderer(const CudaOptions& options = {});

}  // namespace surlens::cuda
