// The device-volume cache: one 3-D array per volume at native precision (see the layout below)
// with its texture objects and its skip grid, within a device-memory budget, evicting idle
// volumes least recently used first. Thread-safe. Internal to cuda/.
//
// Device volume layout: one cudaArray per volume at native precision
//   u8/i8/u16/i16  normalized-integer channel; texture objects with linear filtering (hardware
//                  trilinear) and point filtering (software trilinear), both clamp-to-edge
//   u32/i32        32-bit integer channel, point filtering only (software trilinear)
//   f32            float channel, linear and point
//   f64            converted to f32 on upload (textures have no double channel)
// plus the per-volume block min/max grid (float2 per 8^3 block) in linear memory.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <utility>

#include "cuda/cuda_renderer.h"
#include "cuda/device_memory.h"
#include "renderer/frame_plan.h"
#include "renderer/volume.h"

namespace surlens::cuda {

struct DeviceVolume {
    std::weak_ptr<const Volume> source;
    const Volume* key = nullptr;
    ScalarType type = ScalarType::kU8;
    // Set by the upload, read-only once ready.
    ArrayHandle array;
    TextureHandle linear_tex;  // empty where the channel cannot filter
    TextureHandle point_tex;
    float scale = 1.f;  // texture value -> stored value
    BlockGrid grid;
    DeviceBuffer<float> minmax;  // grid.minmax on the device
    // The cache's bookkeeping, under its lock.
    std::uint64_t bytes = 0;
    std::uint64_t last_use = 0;
    int in_use = 0;
    bool ready = false;  // false while its upload runs outside the cache's lock
};

class DeviceVolumeCache {
  public:
    // budget: device bytes the cache may hold; max_3d: the device's 3-D texture size per axis.
    DeviceVolumeCache(std::uint64_t budget, const int max_3d[3]);

    // Finds or uploads the volume and marks it in use (not evictable) until Release. Throws
    // kResourceExhausted when it cannot fit the budget even after evicting idle volumes.
    DeviceVolume* Acquire(const std::shared_ptr<const Volume>& v);
    void Release(DeviceVolume* dv);
    DeviceMemoryStats Stats();

    // A device volume held in use while kernels may read it.
    class Lease {
      public:
        Lease() = default;
        Lease(DeviceVolumeCache* cache, const std::shared_ptr<const Volume>& v)
            : cache_(cache), dv_(cache->Acquire(v)) {}
        Lease(const Lease&) = delete;
        Lease& operator=(const Lease&) = delete;
        Lease(Lease&& o) noexcept : cache_(o.cache_), dv_(std::exchange(o.dv_, nullptr)) {}
        Lease& operator=(Lease&& o) noexcept {
            std::swap(cache_, o.cache_);
            std::swap(dv_, o.dv_);
            return *this;
        }
        ~Lease() {
            if (dv_) cache_->Release(dv_);
        }
        DeviceVolume* get() const { return dv_; }

      private:
        DeviceVolumeCache* cache_ = nullptr;
        DeviceVolume* dv_ = nullptr;
    };

  private:
    // Device bytes of a volume's skip grid (2 floats per block, as BlockGrid::Build makes it).
    static std::uint64_t SkipGridBytes(const Volume& v);
    // Under the lock: drops entries whose volume is gone, then finds `v` (waiting while another
    // thread uploads it) and marks it in use; null when it is not cached.
    DeviceVolume* FindLocked(const std::shared_ptr<const Volume>& v,
                             std::unique_lock<std::mutex>& lock);
    // Under the lock: evicts idle volumes until `need` more bytes fit the budget, or throws.
    void MakeRoomLocked(std::uint64_t need);
    struct UploadTimes {
        double grid_ms = 0, alloc_ms = 0, copy_ms = 0;
    };
    // Uploads `v` into the reserved entry's resources, outside the lock.
    static UploadTimes UploadInto(const Volume& v, DeviceVolume* dv);

    std::mutex mutex_;
    std::list<DeviceVolume> cache_;
    std::condition_variable uploaded_;  // an upload was published or dropped
    std::uint64_t budget_ = 0, used_ = 0, clock_ = 0;
    int max_3d_[3] = {0, 0, 0};
    UploadTimes last_upload_;
};

}  // namespace surlens::cuda
