// The CUDA backend. Kernels call renderer/core (the same MarchRay as the CPU); this file supplies
// texture samplers, the device-volume cache with its memory budget, and the pixel loop.
//
// Device volume layout: one cudaArray per volume at native precision
//   u8/i8/u16/i16  normalized-integer channel; texture objects with linear filtering (hardware
//                  trilinear) and point filtering (software trilinear), both clamp-to-edge
//   u32/i32        32-bit integer channel, point filtering only (software trilinear)
//   f32            float channel, linear and point
//   f64            converted to f32 on upload (textures have no double channel)
// plus the per-volume block min/max grid (float2 per 8^3 block) in linear memory.
#include <cuda_runtime.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <list>
#include <mutex>
#include <vector>

#include "cuda/cuda_renderer.h"
#include "renderer/core/march.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"

namespace surlens::cuda {

namespace {

void Check(cudaError_t e, const char* what) {
    if (e != cudaSuccess) {
        const ErrorCode code =
            e == cudaErrorMemoryAllocation ? ErrorCode::kResourceExhausted : ErrorCode::kInternal;
        Fail(code, std::string("CUDA: ") + what + ": " + cudaGetErrorString(e));
    }
}

// Samplers over a 3-D texture. Index coordinates have voxel centres at integers; textures at +0.5.
template <typename T>
struct HardwareSampler {
    cudaTextureObject_t tex;  // linear filtering, normalized or float reads
    float scale;              // texture value -> stored units
    __device__ __forceinline__ T Sample(core::V3<T> p) const {
        return static_cast<T>(tex3D<float>(tex, static_cast<float>(p.x) + 0.5f,
                                           static_cast<float>(p.y) + 0.5f,
                                           static_cast<float>(p.z) + 0.5f) *
                              scale);
    }
};

// Software trilinear with the CPU's formula, from point-filtered texels.
template <typename T, typename Texel>
struct SoftwareSampler {
    cudaTextureObject_t tex;  // point filtering
    float scale;
    int nx, ny, nz;
    __device__ __forceinline__ T Voxel(int i, int j, int k) const {
        return static_cast<T>(static_cast<float>(tex3D<Texel>(tex, i + 0.5f, j + 0.5f, k + 0.5f)) *
                              scale);
    }
    __device__ __forceinline__ T Sample(core::V3<T> p) const {
        const T x = core::Clamp(p.x, T(0), static_cast<T>(nx - 1));
        const T y = core::Clamp(p.y, T(0), static_cast<T>(ny - 1));
        const T z = core::Clamp(p.z, T(0), static_cast<T>(nz - 1));
        const int i = core::Min(static_cast<int>(x), core::Max(nx - 2, 0));
        const int j = core::Min(static_cast<int>(y), core::Max(ny - 2, 0));
        const int k = core::Min(static_cast<int>(z), core::Max(nz - 2, 0));
        const T fx = x - static_cast<T>(i), fy = y - static_cast<T>(j), fz = z - static_cast<T>(k);
        const T c000 = Voxel(i, j, k), c100 = Voxel(i + 1, j, k), c010 = Voxel(i, j + 1, k),
                c110 = Voxel(i + 1, j + 1, k);
        const T c001 = Voxel(i, j, k + 1), c101 = Voxel(i + 1, j, k + 1),
                c011 = Voxel(i, j + 1, k + 1), c111 = Voxel(i + 1, j + 1, k + 1);
        const T c00 = c000 + (c100 - c000) * fx, c10 = c010 + (c110 - c010) * fx;
        const T c01 = c001 + (c101 - c001) * fx, c11 = c011 + (c111 - c011) * fx;
        const T c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
        return c0 + (c1 - c0) * fz;
    }
    __device__ __forceinline__ T Nearest(core::V3<T> p) const {
        return Voxel(static_cast<int>(core::Floor(p.x + T(0.5))),
                     static_cast<int>(core::Floor(p.y + T(0.5))),
                     static_cast<int>(core::Floor(p.z + T(0.5))));
    }
};

template <typename Base>
struct NearestOf {
    Base base;
    template <typename V>
    __device__ __forceinline__ auto Sample(V p) const {
        return base.Nearest(p);
    }
};

template <typename T>
struct NoLabels {
    __device__ __forceinline__ T Nearest(core::V3<T>) const { return T(0); }
};

struct Counters {
    unsigned long long samples;
    unsigned long long skipped;
};

template <typename T, class S, class L>
__global__ void RenderKernel(const core::FrameParams<T> P, const S sampler, const L labels,
                             float4* out, Counters* counters) {
    const int x = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    const int y = static_cast<int>(blockIdx.y * blockDim.y + threadIdx.y);
    unsigned long long samples = 0, skipped = 0;
    if (x < P.width && y < P.height) {
        const core::RayResult<T> r = core::RenderPixel(P, sampler, labels, x, y);
        out[static_cast<size_t>(y) * P.width + x] =
            make_float4(static_cast<float>(r.rgba.x), static_cast<float>(r.rgba.y),
                        static_cast<float>(r.rgba.z), static_cast<float>(r.rgba.w));
        samples = r.samples;
        skipped = r.skipped;
    }
    // One atomic per warp.
    for (int o = 16; o > 0; o >>= 1) {
        samples += __shfl_down_sync(0xffffffffu, samples, o);
        skipped += __shfl_down_sync(0xffffffffu, skipped, o);
    }
    if ((threadIdx.x + threadIdx.y * blockDim.x) % 32 == 0) {
        atomicAdd(&counters->samples, samples);
        atomicAdd(&counters->skipped, skipped);
    }
}

__device__ __forceinline__ unsigned char To8(float v) {
    v = v != v ? 0.f : fminf(fmaxf(v, 0.f), 1.f);
    return static_cast<unsigned char>(__float2int_rn(v * 255.f));
}

__global__ void ToRgba8(const float4* in, uchar4* out, int n) {
    const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    if (i < n) {
        const float4 v = in[i];
        out[i] = make_uchar4(To8(v.x), To8(v.y), To8(v.z), To8(v.w));
    }
}

// ---------------------------------------------------------------------------------------------
// Device volumes

struct DeviceVolume {
    std::weak_ptr<const Volume> source;
    const Volume* key = nullptr;
    ScalarType type = ScalarType::kU8;
    cudaArray_t array = nullptr;
    cudaTextureObject_t linear_tex = 0;  // 0 where the channel cannot filter
    cudaTextureObject_t point_tex = 0;
    float scale = 1.f;  // texture value -> stored value
    BlockGrid grid;
    float* d_minmax = nullptr;
    std::uint64_t bytes = 0;
    std::uint64_t last_use = 0;
    int in_use = 0;

    void Release() {
        if (linear_tex) cudaDestroyTextureObject(linear_tex);
        if (point_tex) cudaDestroyTextureObject(point_tex);
        if (array) cudaFreeArray(array);
        if (d_minmax) cudaFree(d_minmax);
        linear_tex = point_tex = 0;
        array = nullptr;
        d_minmax = nullptr;
    }
};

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

cudaTextureObject_t MakeTexture(cudaArray_t array, bool linear, bool normalized) {
    cudaResourceDesc res{};
    res.resType = cudaResourceTypeArray;
    res.res.array.array = array;
    cudaTextureDesc td{};
    td.addressMode[0] = td.addressMode[1] = td.addressMode[2] = cudaAddressModeClamp;
    td.filterMode = linear ? cudaFilterModeLinear : cudaFilterModePoint;
    td.readMode = normalized ? cudaReadModeNormalizedFloat : cudaReadModeElementType;
    td.normalizedCoords = 0;
    cudaTextureObject_t tex = 0;
    Check(cudaCreateTextureObject(&tex, &res, &td, nullptr), "create texture");
    return tex;
}

// Per-render resources, pooled: a stream, device buffers for the frame tables and the output,
// pinned host memory for the table upload and the frame download. Grown as needed, never shrunk.
struct FrameContext {
    cudaStream_t stream = nullptr;
    cudaEvent_t e0 = nullptr, e1 = nullptr;
    std::uint8_t* d_tables = nullptr;
    std::uint8_t* h_tables = nullptr;
    std::size_t tables_cap = 0;
    float4* d_out = nullptr;
    uchar4* d_out8 = nullptr;
    uchar4* h_frame = nullptr;
    std::size_t pixels_cap = 0;
    Counters* d_counters = nullptr;
    Counters* h_counters = nullptr;

    FrameContext() {
        Check(cudaStreamCreateWithFlags(&stream, cudaStreamNonBlocking), "create stream");
        Check(cudaEventCreate(&e0), "create event");
        Check(cudaEventCreate(&e1), "create event");
        Check(cudaMalloc(&d_counters, sizeof(Counters)), "allocate counters");
        Check(cudaMallocHost(&h_counters, sizeof(Counters)), "allocate pinned counters");
    }
    ~FrameContext() {
        cudaStreamSynchronize(stream);
        cudaFree(d_tables);
        cudaFreeHost(h_tables);
        cudaFree(d_out);
        cudaFree(d_out8);
        cudaFreeHost(h_frame);
        cudaFree(d_counters);
        cudaFreeHost(h_counters);
        cudaEventDestroy(e0);
        cudaEventDestroy(e1);
        cudaStreamDestroy(stream);
    }
    void Reserve(std::size_t table_bytes, std::size_t pixels) {
        if (table_bytes > tables_cap) {
            cudaFree(d_tables);
            cudaFreeHost(h_tables);
            d_tables = h_tables = nullptr;
            tables_cap = 0;
            Check(cudaMalloc(&d_tables, table_bytes), "allocate frame tables");
            Check(cudaMallocHost(&h_tables, table_bytes), "allocate pinned frame tables");
            tables_cap = table_bytes;
        }
        if (pixels > pixels_cap) {
            cudaFree(d_out);
            cudaFree(d_out8);
            cudaFreeHost(h_frame);
            d_out = nullptr;
            d_out8 = nullptr;
            h_frame = nullptr;
            pixels_cap = 0;
            Check(cudaMalloc(&d_out, pixels * sizeof(float4)), "allocate frame buffer");
            Check(cudaMalloc(&d_out8, pixels * sizeof(uchar4)), "allocate frame buffer");
            Check(cudaMallocHost(&h_frame, pixels * sizeof(uchar4)), "allocate pinned frame");
            pixels_cap = pixels;
        }
    }
};

// Packs host vectors into one staging buffer (16-byte aligned pieces) for a single upload.
struct TablePacker {
    std::vector<std::pair<const void*, std::size_t>> pieces;
    std::size_t size = 0;
    std::size_t Add(const void* data, std::size_t bytes) {
        const std::size_t offset = size;
        pieces.emplace_back(data, bytes);
        size += (bytes + 15) & ~static_cast<std::size_t>(15);
        return offset;
    }
    template <typename U>
    std::size_t Add(const std::vector<U>& v) {
        return Add(v.data(), v.size() * sizeof(U));
    }
    void CopyTo(std::uint8_t* dst) const {
        std::size_t offset = 0;
        for (const auto& [p, n] : pieces) {
            if (n) std::memcpy(dst + offset, p, n);
            offset += (n + 15) & ~static_cast<std::size_t>(15);
        }
    }
};

class CudaRenderer final : public CudaRendererApi {
  public:
    explicit CudaRenderer(const CudaOptions& o) : options_(o) {
        Check(cudaSetDevice(o.device), "select device");
        cudaDeviceProp prop{};
        Check(cudaGetDeviceProperties(&prop, o.device), "device properties");
        name_ = std::string("cuda (") + prop.name + ")";
        std::size_t free = 0, total = 0;
        Check(cudaMemGetInfo(&free, &total), "memory info");
        budget_ = o.memory_budget_bytes
                      ? o.memory_budget_bytes
                      : static_cast<std::uint64_t>(0.85 * static_cast<double>(free));
        max_3d_[0] = prop.maxTexture3D[0];
        max_3d_[1] = prop.maxTexture3D[1];
        max_3d_[2] = prop.maxTexture3D[2];
    }
    ~CudaRenderer() override {
        for (auto& v : cache_) v.Release();
    }

    std::string Name() const override { return name_; }

    DeviceMemoryStats MemoryStats() override {
        std::lock_guard<std::mutex> lock(mutex_);
        DeviceMemoryStats s;
        s.budget = budget_;
        s.used = used_;
        s.volumes = static_cast<int>(cache_.size());
        std::size_t free = 0, total = 0;
        cudaMemGetInfo(&free, &total);
        s.device_free = free;
        s.device_total = total;
        return s;
    }

    std::uint64_t Upload(const std::shared_ptr<const Volume>& v) override {
        DeviceVolume* dv = Acquire(v);
        const std::uint64_t b = dv->bytes;
        ReleaseUse(dv);
        return b;
    }

    Image Render(const Scene& scene, RenderStats* stats) override {
        ValidateScene(scene);
        if (stats) *stats = RenderStats{};
        const auto start = std::chrono::steady_clock::now();
        Image img;
        if (scene.settings.stereo_anaglyph) {
            double sep = scene.settings.eye_separation_mm;
            if (!(sep > 0)) {
                const Vec3d& a = scene.camera.position;
                const Vec3d& b = scene.camera.focal_point;
                sep = std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                                (a[2] - b[2]) * (a[2] - b[2])) /
                      30.0;
            }
            const auto eyes = StereoEyes(scene.camera, sep);
            const Image left = RenderEye(scene, eyes.first, stats);
            const Image right = RenderEye(scene, eyes.second, stats);
            img = Image(left.width, left.height);
            for (std::size_t i = 0; i < left.PixelCount(); ++i) {
                core::AnaglyphPixel(&left.rgba[i * 4], &right.rgba[i * 4], &img.rgba[i * 4]);
            }
        } else {
            img = RenderEye(scene, scene.camera, stats);
        }
        if (img.width != scene.width || img.height != scene.height)
            img = ResizeBilinear(img, scene.width, scene.height);
        if (stats) {
            stats->render_ms =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                    .count();
            stats->backend = name_;
        }
        return img;
    }

  private:
    // Finds or uploads the volume and marks it in use (not evictable) until ReleaseUse.
    DeviceVolume* Acquire(const std::shared_ptr<const Volume>& v) {
        std::lock_guard<std::mutex> lock(mutex_);
        ++clock_;
        for (auto it = cache_.begin(); it != cache_.end();) {
            if (it->source.expired() && it->in_use == 0) {
                used_ -= it->bytes;
                it->Release();
                it = cache_.erase(it);
            } else {
                ++it;
            }
        }
        for (auto& dv : cache_) {
            if (dv.key == v.get() && dv.source.lock() == v) {
                dv.last_use = clock_;
                ++dv.in_use;
                return &dv;
            }
        }
        for (int a = 0; a < 3; ++a) {
            if (v->dims[a] > max_3d_[a]) {
                Fail(ErrorCode::kResourceExhausted,
                     "the volume's axis " + std::to_string(a) + " has " +
                         std::to_string(v->dims[a]) +
                         " voxels, over this GPU's 3-D texture limit of " +
                         std::to_string(max_3d_[a]) + ".");
            }
        }
        const ChannelInfo ch = ChannelFor(v->type);
        const std::uint64_t texels = v->VoxelCount();
        BlockGrid grid = BlockGrid::Build(*v);
        const std::uint64_t need = texels * ch.texel_bytes + grid.minmax.size() * sizeof(float);
        // Evict idle volumes, least recently used first, until it fits.
        while (used_ + need > budget_) {
            auto victim = cache_.end();
            for (auto it = cache_.begin(); it != cache_.end(); ++it) {
                if (it->in_use == 0 && (victim == cache_.end() || it->last_use < victim->last_use))
                    victim = it;
            }
            if (victim == cache_.end()) break;
            used_ -= victim->bytes;
            victim->Release();
            cache_.erase(victim);
        }
        if (used_ + need > budget_) {
            Fail(ErrorCode::kResourceExhausted,
                 "the volume needs " + std::to_string(need >> 20) +
                     " MiB of GPU memory; the budget is " + std::to_string(budget_ >> 20) +
                     " MiB with " + std::to_string(used_ >> 20) + " MiB held by volumes in use.");
        }
        DeviceVolume dv;
        dv.source = v;
        dv.key = v.get();
        dv.type = v->type;
        dv.scale = ch.normalized ? ch.scale : 1.f;
        const cudaExtent extent =
            make_cudaExtent(static_cast<size_t>(v->dims[0]), static_cast<size_t>(v->dims[1]),
                            static_cast<size_t>(v->dims[2]));
        cudaError_t e = cudaMalloc3DArray(&dv.array, &ch.desc, extent);
        if (e != cudaSuccess) {
            cudaGetLastError();
            Fail(ErrorCode::kResourceExhausted,
                 std::string("the GPU could not hold the volume: ") + cudaGetErrorString(e));
        }
        try {
            std::vector<float> converted;
            const void* src = v->data.data();
            if (v->type == ScalarType::kF64) {
                converted.resize(texels);
                const double* d = v->As<double>();
                for (std::uint64_t i = 0; i < texels; ++i) converted[i] = static_cast<float>(d[i]);
                src = converted.data();
            }
            cudaMemcpy3DParms cp{};
            cp.srcPtr = make_cudaPitchedPtr(
                const_cast<void*>(src), static_cast<size_t>(v->dims[0]) * ch.texel_bytes,
                static_cast<size_t>(v->dims[0]), static_cast<size_t>(v->dims[1]));
            cp.dstArray = dv.array;
            cp.extent = extent;
            cp.kind = cudaMemcpyHostToDevice;
            Check(cudaMemcpy3D(&cp), "upload volume");
            if (ch.filterable) dv.linear_tex = MakeTexture(dv.array, true, ch.normalized);
            dv.point_tex = MakeTexture(dv.array, false, ch.normalized);
            Check(cudaMalloc(&dv.d_minmax, grid.minmax.size() * sizeof(float)),
                  "allocate skip grid");
            Check(cudaMemcpy(dv.d_minmax, grid.minmax.data(), grid.minmax.size() * sizeof(float),
                             cudaMemcpyHostToDevice),
                  "upload skip grid");
        } catch (...) {
            dv.Release();
            throw;
        }
        dv.grid = std::move(grid);
        dv.bytes = need;
        dv.last_use = clock_;
        dv.in_use = 1;
        used_ += need;
        cache_.push_back(std::move(dv));
        return &cache_.back();
    }

    void ReleaseUse(DeviceVolume* dv) {
        std::lock_guard<std::mutex> lock(mutex_);
        --dv->in_use;
    }

    template <typename T, class S, class L>
    void Launch(const core::FrameParams<T>& P, const S& s, const L& l, float4* out, Counters* c,
                cudaStream_t stream) {
        const dim3 block(16, 8);
        const dim3 grid_dim((P.width + 15) / 16, (P.height + 7) / 8);
        RenderKernel<T, S, L><<<grid_dim, block, 0, stream>>>(P, s, l, out, c);
        Check(cudaGetLastError(), "launch render kernel");
    }

    template <typename T, typename Texel, class L>
    void Dispatch(const Scene& scene, const DeviceVolume& dv, const core::FrameParams<T>& P,
                  const L& labels, float4* out, Counters* c, cudaStream_t stream) {
        const SoftwareSampler<T, Texel> soft{dv.point_tex, dv.scale, P.geom.nx, P.geom.ny,
                                             P.geom.nz};
        if (scene.labels_only) {
            Launch(P, NearestOf<SoftwareSampler<T, Texel>>{soft}, NoLabels<T>{}, out, c, stream);
        } else if (scene.settings.hardware_trilinear && dv.linear_tex && std::is_same_v<T, float>) {
            Launch(P, HardwareSampler<T>{dv.linear_tex, dv.scale}, labels, out, c, stream);
        } else {
            Launch(P, soft, labels, out, c, stream);
        }
    }

    template <typename T, class L>
    void DispatchType(const Scene& scene, const DeviceVolume& dv, const core::FrameParams<T>& P,
                      const L& labels, float4* out, Counters* c, cudaStream_t stream) {
        // Normalized channels read as float; integer channels by their element type.
        switch (dv.type) {
            case ScalarType::kU8:
            case ScalarType::kI8:
            case ScalarType::kU16:
            case ScalarType::kI16:
            case ScalarType::kF32:
            case ScalarType::kF64:
                Dispatch<T, float>(scene, dv, P, labels, out, c, stream);
                break;
            case ScalarType::kU32:
                Dispatch<T, unsigned int>(scene, dv, P, labels, out, c, stream);
                break;
            case ScalarType::kI32:
                Dispatch<T, int>(scene, dv, P, labels, out, c, stream);
                break;
        }
    }

    std::unique_ptr<FrameContext> TakeContext() {
        {
            std::lock_guard<std::mutex> lock(context_mutex_);
            if (!contexts_.empty()) {
                auto c = std::move(contexts_.back());
                contexts_.pop_back();
                return c;
            }
        }
        return std::make_unique<FrameContext>();
    }
    void GiveContext(std::unique_ptr<FrameContext> c) {
        std::lock_guard<std::mutex> lock(context_mutex_);
        if (contexts_.size() < 8) contexts_.push_back(std::move(c));
    }

    template <typename T>
    Image RenderPlanned(const Scene& scene, const Camera& camera, DeviceVolume* dv, DeviceVolume* lv, RenderStats* stats) {
        FramePlan<T> plan;
        BuildFramePlan(scene, camera, &dv->grid, &plan);
        core::FrameParams<T> P = plan.params;
        const std::size_t n = static_cast<std::size_t>(P.width) * P.height;
        TablePacker pack;
        const std::size_t o_tf = pack.Add(plan.tf_table);
        const std::size_t o_alpha = pack.Add(plan.alpha_step);
        const std::size_t o_grad = pack.Add(plan.grad_table);
        const std::size_t o_labels = pack.Add(plan.label_table);
        const std::size_t o_visible = pack.Add(plan.visible);
        std::unique_ptr<FrameContext> ctx = TakeContext();
        FrameContext& c = *ctx;
        c.Reserve(std::max<std::size_t>(pack.size, 16), n);
        pack.CopyTo(c.h_tables);
        cudaStream_t stream = c.stream;
        Check(cudaMemcpyAsync(c.d_tables, c.h_tables, pack.size, cudaMemcpyHostToDevice, stream), "upload frame tables");
        P.tf.rgba = reinterpret_cast<const core::V4<float>*>(c.d_tables + o_tf);
        P.tf.alpha_step = reinterpret_cast<const float*>(c.d_tables + o_alpha);
        if (P.grad_opacity.a) P.grad_opacity.a = reinterpret_cast<const float*>(c.d_tables + o_grad);
        if (P.labels.rgba) P.labels.rgba = reinterpret_cast<const core::V4<float>*>(c.d_tables + o_labels);
        if (P.skip.visible) P.skip.visible = c.d_tables + o_visible;
        if (P.skip.minmax) P.skip.minmax = dv->d_minmax;
        Check(cudaMemsetAsync(c.d_counters, 0, sizeof(Counters), stream), "clear counters");
        cudaEventRecord(c.e0, stream);
        if (lv && !scene.labels_only) {
            const SoftwareSampler<T, float> lab{lv->point_tex, lv->scale, P.geom.nx, P.geom.ny, P.geom.nz};
            DispatchType(scene, *dv, P, lab, c.d_out, c.d_counters, stream);
        } else {
            DispatchType(scene, *dv, P, NoLabels<T>{}, c.d_out, c.d_counters, stream);
        }
        cudaEventRecord(c.e1, stream);
        ToRgba8<<<static_cast<unsigned>((n + 255) / 256), 256, 0, stream>>>(c.d_out, c.d_out8, static_cast<int>(n));
        Check(cudaGetLastError(), "launch conversion");
        Check(cudaMemcpyAsync(c.h_frame, c.d_out8, n * 4, cudaMemcpyDeviceToHost, stream), "download frame");
        Check(cudaMemcpyAsync(c.h_counters, c.d_counters, sizeof(Counters), cudaMemcpyDeviceToHost, stream), "download counters");
        const cudaError_t done = cudaStreamSynchronize(stream);
        if (done != cudaSuccess) {
            cudaGetLastError();
            Fail(ErrorCode::kInternal, std::string("CUDA: render: ") + cudaGetErrorString(done));  // context dropped
        }
        float kernel_ms = 0;
        cudaEventElapsedTime(&kernel_ms, c.e0, c.e1);
        Image img(P.width, P.height);
        std::memcpy(img.rgba.data(), c.h_frame, n * 4);
        if (stats) {
            stats->kernel_ms += kernel_ms;
            stats->samples += c.h_counters->samples;
            stats->skipped += c.h_counters->skipped;
            stats->step_mm = plan.quality.step_mm;
            stats->quality = scene.settings.quality;
            stats->render_width = P.width;
            stats->render_height = P.height;
        }
        GiveContext(std::move(ctx));
        return img;
    }

    Image RenderEye(const Scene& scene, const Camera& camera, RenderStats* stats) {
        DeviceVolume* dv = Acquire(scene.volume);
        DeviceVolume* lv = nullptr;
        try {
            if (scene.labels && !scene.labels_only) lv = Acquire(scene.labels);
            const QualityParams q = ResolveQuality(scene);
            Image img = q.double_precision ? RenderPlanned<double>(scene, camera, dv, lv, stats)
                                           : RenderPlanned<float>(scene, camera, dv, lv, stats);
            if (lv) ReleaseUse(lv);
            ReleaseUse(dv);
            return img;
        } catch (...) {
            if (lv) ReleaseUse(lv);
            ReleaseUse(dv);
            throw;
        }
    }

    CudaOptions options_;
    std::string name_;
    std::mutex mutex_;
    std::list<DeviceVolume> cache_;
    std::uint64_t budget_ = 0, used_ = 0, clock_ = 0;
    int max_3d_[3] = {0, 0, 0};
    std::mutex context_mutex_;
    std::vector<std::unique_ptr<FrameContext>> contexts_;
};

}  // namespace

bool DevicePresent(std::string* description) {
    int count = 0;
    const cudaError_t e = cudaGetDeviceCount(&count);
    if (e != cudaSuccess || count == 0) {
        if (description) *description = e != cudaSuccess ? cudaGetErrorString(e) : "no CUDA device";
        cudaGetLastError();
        return false;
    }
    cudaDeviceProp prop{};
    if (cudaGetDeviceProperties(&prop, 0) != cudaSuccess) {
        if (description) *description = "the CUDA device cannot be queried";
        return false;
    }
    if (description) *description = prop.name;
    return true;
}

std::unique_ptr<CudaRendererApi> CreateCudaRenderer(const CudaOptions& options) {
    return std::make_unique<CudaRenderer>(options);
}

}  // namespace surlens::cuda
