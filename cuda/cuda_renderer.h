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
};

class CudaRendererApi : public Renderer {
  public:
    virtual DeviceMemoryStats MemoryStats() = 0;
    // Uploads (or finds) the volume; returns its device bytes. Throws kResourceExhausted when it
    // cannot fit the budget even after evicting idle volumes.
    virtual std::uint64_t Upload(const std::shared_ptr<const Volume>& volume) = 0;
};

std::unique_ptr<CudaRendererApi> CreateCudaRenderer(const CudaOptions& options = {});

}  // namespace surlens::cuda
