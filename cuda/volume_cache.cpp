#include "cuda/volume_cache.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <string>
#include <vector>

#include "renderer/error.h"

namespace surlens::cuda {

namespace {

void Check(cudaError_t e, const char* what) { CheckCuda(e, "CUDA", what); }

struct ChannelInfo {
    cudaChannelFormatDesc desc;
    bool normalized;
    bool filterable;
    float scale;
    std::size_t texel_bytes;
};

ChannelInfo ChannelFor(ScalarType t) {
    switch (t) {
        case ScalarType::kU8:
            return {cudaCreateChannelDesc<unsigned char>(), true, true, 255.f, 1};
        case ScalarType::kI8:
            return {cudaCreateChannelDesc<signed char>(), true, true, 127.f, 1};
        case ScalarType::kU16:
            return {cudaCreateChannelDesc<unsigned short>(), true, true, 65535.f, 2};
        case ScalarType::kI16:
            return {cudaCreateChannelDesc<short>(), true, true, 32767.f, 2};
        case ScalarType::kU32:
            return {cudaCreateChannelDesc<unsigned int>(), false, false, 1.f, 4};
        case ScalarType::kI32:
            return {cudaCreateChannelDesc<int>(), false, false, 1.f, 4};
        case ScalarType::kF32:
        case ScalarType::kF64:
            return {cudaCreateChannelDesc<float>(), false, true, 1.f, 4};
    }
    return {cudaCreateChannelDesc<unsigned char>(), true, true, 255.f, 1};
}

double MsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Staging for one slab of whole z-slices.
constexpr std::size_t kSlabBytes = std::size_t{32} << 20;

// Host voxels to the array in slabs of whole z-slices through two pinned staging buffers, on a
// stream of its own. One pageable cudaMemcpy3D of a 2 GiB volume, staged by the driver, held the
// render streams' work back for half a second (docs/BENCHMARKS.md); a slab's DMA takes about a
// millisecond, and the next slab is filled on the host while it runs. f64 voxels are converted to
// float slab by slab.
void CopyInSlabs(const Volume& v, const ChannelInfo& ch, cudaArray_t array) {
    const auto nx = static_cast<std::size_t>(v.dims[0]), ny = static_cast<std::size_t>(v.dims[1]),
               nz = static_cast<std::size_t>(v.dims[2]);
    const std::size_t slice = nx * ny * ch.texel_bytes;  // staged bytes per z-slice
    const std::size_t per_slab = std::max<std::size_t>(1, kSlabBytes / slice);
    PinnedBuffer<unsigned char> staging[2];
    EventHandle done[2] = {MakeEvent("CUDA", cudaEventDisableTiming),
                           MakeEvent("CUDA", cudaEventDisableTiming)};
    bool pending[2] = {false, false};
    const StreamHandle stream = MakeStream("CUDA");
    for (auto& b : staging) b.Reserve(per_slab * slice, "allocate upload staging");
    const bool f64 = v.type == ScalarType::kF64;
    for (std::size_t z0 = 0, k = 0; z0 < nz; z0 += per_slab, ++k) {
        const std::size_t b = k & 1, n = std::min(per_slab, nz - z0);
        if (pending[b]) Check(cudaEventSynchronize(done[b].get()), "upload volume");
        unsigned char* dst = staging[b].get();
        if (f64) {
            const double* src = v.As<double>() + z0 * nx * ny;
            float* out = reinterpret_cast<float*>(dst);
            for (std::size_t i = 0; i < n * nx * ny; ++i) out[i] = static_cast<float>(src[i]);
        } else {
            std::memcpy(dst, v.data.data() + z0 * slice, n * slice);
        }
        cudaMemcpy3DParms cp{};
        cp.srcPtr = make_cudaPitchedPtr(dst, nx * ch.texel_bytes, nx, ny);
        cp.dstArray = array;
        cp.dstPos = make_cudaPos(0, 0, z0);
        cp.extent = make_cudaExtent(nx, ny, n);
        cp.kind = cudaMemcpyHostToDevice;
        Check(cudaMemcpy3DAsync(&cp, stream.get()), "upload volume");
        Check(cudaEventRecord(done[b].get(), stream.get()), "upload volume");
        pending[b] = true;
    }
    Check(cudaStreamSynchronize(stream.get()), "upload volume");
}

}  // namespace

DeviceVolumeCache::DeviceVolumeCache(std::uint64_t budget, const int max_3d[3]) : budget_(budget) {
    std::copy(max_3d, max_3d + 3, max_3d_);
}

DeviceMemoryStats DeviceVolumeCache::Stats() {
    std::lock_guard<std::mutex> lock(mutex_);
    DeviceMemoryStats s;
    s.budget = budget_;
    s.used = used_;
    s.volumes = static_cast<int>(cache_.size());
    std::size_t free = 0, total = 0;
    cudaMemGetInfo(&free, &total);
    s.device_free = free;
    s.device_total = total;
    s.last_grid_ms = last_upload_.grid_ms;
    s.last_alloc_ms = last_upload_.alloc_ms;
    s.last_copy_ms = last_upload_.copy_ms;
    return s;
}

void DeviceVolumeCache::Release(DeviceVolume* dv) {
    std::lock_guard<std::mutex> lock(mutex_);
    --dv->in_use;
}

std::uint64_t DeviceVolumeCache::SkipGridBytes(const Volume& v) {
    auto blocks = [](std::int64_t n, int block) {
        return static_cast<std::uint64_t>(std::max<std::int64_t>(1, (n - 1 + block - 1) / block));
    };
    const int b = BlockGrid{}.block;
    return blocks(v.dims[0], b) * blocks(v.dims[1], b) * blocks(v.dims[2], b) * 2 * sizeof(float);
}

// The lock is held only to look up, reserve and publish: the skip grid's build and the upload run
// outside it, so renders of other volumes never wait behind an upload. A second caller for a
// volume being uploaded waits for that upload instead of starting its own.
DeviceVolume* DeviceVolumeCache::Acquire(const std::shared_ptr<const Volume>& v) {
    std::unique_lock<std::mutex> lock(mutex_);
    ++clock_;
    if (DeviceVolume* dv = FindLocked(v, lock)) return dv;
    for (int a = 0; a < 3; ++a) {
        if (v->dims[a] > max_3d_[a]) {
            Fail(ErrorCode::kResourceExhausted,
                 "the volume's axis " + std::to_string(a) + " has " + std::to_string(v->dims[a]) +
                     " voxels, over this GPU's 3-D texture limit of " + std::to_string(max_3d_[a]) +
                     ".");
        }
    }
    const std::uint64_t need =
        v->VoxelCount() * ChannelFor(v->type).texel_bytes + SkipGridBytes(*v);
    MakeRoomLocked(need);
    // Reserve: the entry holds its bytes and is in use, but nobody renders from it yet.
    cache_.emplace_back();
    const auto entry = std::prev(cache_.end());
    entry->source = v;
    entry->key = v.get();
    entry->type = v->type;
    entry->bytes = need;
    entry->last_use = clock_;
    entry->in_use = 1;
    used_ += need;
    lock.unlock();

    DeviceVolume dv;  // its resources are freed if the upload fails
    UploadTimes times;
    try {
        times = UploadInto(*v, &dv);
    } catch (...) {
        lock.lock();
        used_ -= entry->bytes;
        cache_.erase(entry);
        lock.unlock();
        uploaded_.notify_all();
        throw;
    }
    // Publish.
    lock.lock();
    entry->array = std::move(dv.array);
    entry->linear_tex = std::move(dv.linear_tex);
    entry->point_tex = std::move(dv.point_tex);
    entry->scale = dv.scale;
    entry->grid = std::move(dv.grid);
    entry->minmax = std::move(dv.minmax);
    entry->ready = true;
    last_upload_ = times;
    lock.unlock();
    uploaded_.notify_all();
    return &*entry;
}

DeviceVolume* DeviceVolumeCache::FindLocked(const std::shared_ptr<const Volume>& v,
                                            std::unique_lock<std::mutex>& lock) {
    for (auto it = cache_.begin(); it != cache_.end();) {
        if (it->source.expired() && it->in_use == 0) {
            used_ -= it->bytes;
            it = cache_.erase(it);
        } else {
            ++it;
        }
    }
    for (;;) {
        DeviceVolume* pending = nullptr;
        for (auto& dv : cache_) {
            if (dv.key == v.get() && dv.source.lock() == v) {
                if (!dv.ready) {
                    pending = &dv;
                    break;
                }
                dv.last_use = clock_;
                ++dv.in_use;
                return &dv;
            }
        }
        if (!pending) return nullptr;
        // Another thread uploads this volume: wait until it is published or dropped.
        uploaded_.wait(lock);
    }
}

void DeviceVolumeCache::MakeRoomLocked(std::uint64_t need) {
    // Evict idle volumes, least recently used first, until it fits.
    while (used_ + need > budget_) {
        auto victim = cache_.end();
        for (auto it = cache_.begin(); it != cache_.end(); ++it) {
            if (it->in_use == 0 && (victim == cache_.end() || it->last_use < victim->last_use))
                victim = it;
        }
        if (victim == cache_.end()) break;
        used_ -= victim->bytes;
        cache_.erase(victim);
    }
    if (used_ + need > budget_) {
        Fail(ErrorCode::kResourceExhausted,
             "the volume needs " + std::to_string(need >> 20) +
                 " MiB of GPU memory; the budget is " + std::to_string(budget_ >> 20) +
                 " MiB with " + std::to_string(used_ >> 20) + " MiB held by volumes in use.");
    }
}

DeviceVolumeCache::UploadTimes DeviceVolumeCache::UploadInto(const Volume& v, DeviceVolume* dv) {
    UploadTimes t;
    const ChannelInfo ch = ChannelFor(v.type);
    dv->scale = ch.normalized ? ch.scale : 1.f;
    auto t0 = std::chrono::steady_clock::now();
    dv->grid = BlockGrid::Build(v);
    t.grid_ms = MsSince(t0);
    t0 = std::chrono::steady_clock::now();
    const cudaExtent extent =
        make_cudaExtent(static_cast<size_t>(v.dims[0]), static_cast<size_t>(v.dims[1]),
                        static_cast<size_t>(v.dims[2]));
    const cudaError_t e = cudaMalloc3DArray(dv->array.out(), &ch.desc, extent);
    if (e != cudaSuccess) {
        cudaGetLastError();
        Fail(ErrorCode::kResourceExhausted,
             std::string("the GPU could not hold the volume: ") + cudaGetErrorString(e));
    }
    t.alloc_ms = MsSince(t0);
    t0 = std::chrono::steady_clock::now();
    CopyInSlabs(v, ch, dv->array.get());
    t.copy_ms = MsSince(t0);
    if (ch.filterable) dv->linear_tex = MakeTexture(dv->array.get(), true, ch.normalized, "CUDA");
    dv->point_tex = MakeTexture(dv->array.get(), false, ch.normalized, "CUDA");
    const std::size_t n = dv->grid.minmax.size();
    dv->minmax.Reserve(n, "allocate skip grid");
    Check(cudaMemcpy(dv->minmax.get(), dv->grid.minmax.data(), n * sizeof(float),
                     cudaMemcpyHostToDevice),
          "upload skip grid");
    return t;
}

}  // namespace surlens::cuda
