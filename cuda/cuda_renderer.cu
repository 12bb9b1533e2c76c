// The CUDA backend: the renderer. Kernels call renderer/core (the same MarchRay as the CPU,
// render_kernels.cuh); volumes live in the device-volume cache (volume_cache.h) and each render
// takes a pooled frame context (frame_context.h).
#include <cuda_runtime.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <memory>
#include <mutex>
#include <vector>

#include "cuda/cuda_check.h"
#include "cuda/cuda_mesh.h"
#include "cuda/cuda_renderer.h"
#include "cuda/frame_context.h"
#include "cuda/launch.cuh"
#include "cuda/nvjpeg.h"
#include "cuda/render_kernels.cuh"
#include "cuda/volume_cache.h"
#include "renderer/core/march.h"
#include "renderer/core/sampler.h"
#include "renderer/error.h"
#include "renderer/frame_plan.h"
#include "renderer/mesh/marching_tables.h"

namespace surlens::cuda {

namespace {

void Check(cudaError_t e, const char* what) { CheckCuda(e, "CUDA", what); }

class CudaRenderer final : public CudaRendererApi {
  public:
    explicit CudaRenderer(const CudaOptions& o) {
        Check(cudaSetDevice(o.device), "select device");
        cudaDeviceProp prop{};
        Check(cudaGetDeviceProperties(&prop, o.device), "device properties");
        name_ = std::string("cuda (") + prop.name + ")";
        std::size_t free = 0, total = 0;
        Check(cudaMemGetInfo(&free, &total), "memory info");
        const std::uint64_t budget =
            o.memory_budget_bytes ? o.memory_budget_bytes
                                  : static_cast<std::uint64_t>(0.85 * static_cast<double>(free));
        volumes_ = std::make_unique<DeviceVolumeCache>(budget, prop.maxTexture3D);
    }

    std::string Name() const override { return name_; }

    std::uint64_t DeviceMemoryUsed() override { return MemoryStats().used; }

    DeviceMemoryStats MemoryStats() override { return volumes_->Stats(); }

    std::uint64_t Upload(const std::shared_ptr<const Volume>& v) override {
        const DeviceVolumeCache::Lease lease(volumes_.get(), v);
        return lease.get()->bytes;
    }

    Image Render(const Scene& scene, RenderStats* stats) override {
        DeviceFrame f = RenderOnDevice(scene, stats);
        FrameContext& c = *f.main.ctx;
        const std::size_t n = static_cast<std::size_t>(f.width) * f.height;
        Check(
            cudaMemcpyAsync(c.h_frame.get(), f.rgba, n * 4, cudaMemcpyDeviceToHost, c.stream.get()),
            "download frame");
        Sync(c.stream.get(), "download frame");
        Image img(f.width, f.height);
        std::memcpy(img.rgba.data(), c.h_frame.get(), n * 4);
        f.Done();
        return img;
    }

    EncodedFrame RenderEncoded(const Scene& scene, const EncodeOptions& options,
                               RenderStats* stats) override {
        if (options.png || !NvJpeg::Get().Available()) {
            return EncodeOnHost(Render(scene, stats), options);
        }
        DeviceFrame f = RenderOnDevice(scene, stats);
        FrameContext& c = *f.main.ctx;
        const auto t0 = std::chrono::steady_clock::now();
        const int n = f.width * f.height;
        Launch(ToRgb8, Linear(n), c.stream.get(), "CUDA", "RGB conversion", f.rgba, c.d_rgb.get(),
               n);
        if (!c.jpeg) c.jpeg = std::make_unique<NvJpeg::Encoder>(c.stream.get());
        EncodedFrame out;
        out.bytes = c.jpeg->Encode(c.d_rgb.get(), f.width, f.height, options.jpeg_quality);
        out.width = f.width;
        out.height = f.height;
        out.png = false;
        out.encoder = "jpeg (nvJPEG)";
        out.encode_ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        f.Done();
        return out;
    }

    mesh::Mesh ExtractIsosurface(const std::shared_ptr<const Volume>& volume,
                                 const mesh::ExtractOptions& options) override {
        return ExtractIsosurfaceTimed(volume, options, nullptr);
    }

    mesh::Mesh ExtractIsosurfaceTimed(const std::shared_ptr<const Volume>& volume,
                                      const mesh::ExtractOptions& options,
                                      GpuMeshTimings* timings) override {
        if (timings) *timings = GpuMeshTimings{};
        const mesh::CropBox box = mesh::ResolveExtraction(*volume, options);
        std::uint64_t samples = 1;
        for (int a = 0; a < 3; ++a)
            samples *= static_cast<std::uint64_t>(box.hi[a] - box.lo[a] + 3);
        if (samples > kMaxGpuMeshSamples) {
            const auto t0 = std::chrono::steady_clock::now();
            mesh::Mesh m = mesh::ExtractIsosurface(*volume, options);
            if (timings) {
                timings->total_ms =
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count();
            }
            return m;
        }
        const DeviceVolumeCache::Lease lease(volumes_.get(), volume);
        return ExtractOnDevice(lease.get()->array.get(), *volume, options, box, timings);
    }

    std::string JpegEncoder() const override { return NvJpeg::Get().Describe(); }

  private:
    template <typename T, class S, class L>
    static void LaunchRender(const core::FrameParams<T>& P, const S& s, const L& l, float4* out,
                             Counters* c, cudaStream_t stream) {
        Launch(RenderKernel<T, S, L>, Tiled(P.width, P.height, 16, 8), stream, "CUDA",
               "render kernel", P, s, l, out, c);
    }

    template <typename T, typename Texel, class L>
    void Dispatch(const Scene& scene, const DeviceVolume& dv, const core::FrameParams<T>& P,
                  const L& labels, float4* out, Counters* c, cudaStream_t stream) {
        const SoftwareSampler<T, Texel> soft{dv.point_tex.get(), dv.scale, P.geom.nx, P.geom.ny,
                                             P.geom.nz};
        if (scene.labels_only) {
            LaunchRender(P, core::NearestSampler<SoftwareSampler<T, Texel>>{soft},
                         core::NoLabels<T>{}, out, c, stream);
        } else if (scene.settings.hardware_trilinear && dv.linear_tex && std::is_same_v<T, float>) {
            LaunchRender(P, HardwareSampler<T>{dv.linear_tex.get(), dv.scale}, labels, out, c,
                         stream);
        } else {
            LaunchRender(P, soft, labels, out, c, stream);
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

    // A pooled FrameContext, handed back when the lease ends unless a CUDA error left it in
    // an unknown state (then it is destroyed).
    struct ContextLease {
        CudaRenderer* owner = nullptr;
        std::unique_ptr<FrameContext> ctx;
        bool healthy = false;
        ContextLease() = default;
        explicit ContextLease(CudaRenderer* r) : owner(r), ctx(r->TakeContext()) {}
        ContextLease(ContextLease&&) = default;
        ContextLease& operator=(ContextLease&&) = default;
        ~ContextLease() {
            if (ctx && healthy) owner->GiveContext(std::move(ctx));
        }
    };
    // A finished frame at viewport size in device memory, with what it still holds.
    struct DeviceFrame {
        ContextLease main, other;             // other: the right eye of a stereo pair
        DeviceVolumeCache::Lease volumes[2];  // the volume and its label overlay
        uchar4* rgba = nullptr;
        int width = 0, height = 0;
        void Done() {
            main.healthy = true;
            if (other.ctx) other.healthy = true;
        }
    };

    static void Sync(cudaStream_t stream, const char* what) {
        const cudaError_t e = cudaStreamSynchronize(stream);
        if (e != cudaSuccess) {
            cudaGetLastError();
            Fail(ErrorCode::kInternal, std::string("CUDA: ") + what + ": " + cudaGetErrorString(e));
        }
    }

    // Renders the scene into device memory at viewport size: each eye at render size, the
    // anaglyph, the upscale. Stats are complete when it returns (the streams are synchronized).
    DeviceFrame RenderOnDevice(const Scene& scene, RenderStats* stats) {
        ValidateScene(scene);
        if (stats) *stats = RenderStats{};
        const auto start = std::chrono::steady_clock::now();
        DeviceFrame f;
        f.volumes[0] = DeviceVolumeCache::Lease(volumes_.get(), scene.volume);
        if (scene.labels && !scene.labels_only)
            f.volumes[1] = DeviceVolumeCache::Lease(volumes_.get(), scene.labels);
        f.main = ContextLease(this);
        FrameContext& c = *f.main.ctx;
        int w = 0, h = 0;
        if (scene.settings.stereo_anaglyph) {
            const auto eyes = StereoEyes(scene.camera, scene.settings.eye_separation_mm);
            f.other = ContextLease(this);
            RenderEye(scene, eyes.first, f, c, &w, &h);
            RenderEye(scene, eyes.second, f, *f.other.ctx, &w, &h);
            Sync(f.other.ctx->stream.get(), "render right eye");
            const int n = w * h;
            Launch(AnaglyphKernel, Linear(n), c.stream.get(), "CUDA", "anaglyph", c.d_out8.get(),
                   f.other.ctx->d_out8.get(), n);
        } else {
            RenderEye(scene, scene.camera, f, c, &w, &h);
        }
        c.ReserveView(static_cast<std::size_t>(scene.width) * scene.height);
        if (w != scene.width || h != scene.height) {
            Launch(ResizeKernel, Tiled(scene.width, scene.height, 16, 16), c.stream.get(), "CUDA",
                   "resize", c.d_out8.get(), w, h, c.d_view.get(), scene.width, scene.height);
            f.rgba = c.d_view.get();
        } else {
            f.rgba = c.d_out8.get();
        }
        f.width = scene.width;
        f.height = scene.height;
        Sync(c.stream.get(), "render");
        if (stats) {
            for (FrameContext* fc : {f.main.ctx.get(), f.other.ctx.get()}) {
                if (!fc) continue;
                float ms = 0;
                cudaEventElapsedTime(&ms, fc->e0.get(), fc->e1.get());
                stats->kernel_ms += ms;
                if (fc->ev1_recorded) {
                    cudaEventElapsedTime(&ms, fc->ev0.get(), fc->ev1.get());
                    stats->skip_grid_ms += ms;
                }
                stats->samples += fc->h_counters.get()->samples;
                stats->skipped += fc->h_counters.get()->skipped;
            }
            const QualityParams q = ResolveQuality(scene);
            stats->step_mm = q.step_mm;
            stats->quality = scene.settings.quality;
            stats->render_width = w;
            stats->render_height = h;
            stats->backend = name_;
            stats->render_ms =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                    .count();
        }
        return f;
    }

    // Queues one eye on `c`'s stream: tables, skip-grid visibility, the render kernel, the 8-bit
    // conversion into c.d_out8 and the counters' download. *w, *h: the render size.
    void RenderEye(const Scene& scene, const Camera& camera, DeviceFrame& f, FrameContext& c,
                   int* w, int* h) {
        DeviceVolume* dv = f.volumes[0].get();
        DeviceVolume* lv = f.volumes[1].get();
        if (ResolveQuality(scene).double_precision) {
            RenderPlanned<double>(scene, camera, dv, lv, c, w, h);
        } else {
            RenderPlanned<float>(scene, camera, dv, lv, c, w, h);
        }
    }

    template <typename T>
    void RenderPlanned(const Scene& scene, const Camera& camera, DeviceVolume* dv, DeviceVolume* lv,
                       FrameContext& c, int* w, int* h) {
        FramePlan<T> plan;
        BuildFramePlan(scene, camera, &dv->grid, &plan, /*host_visibility=*/false);
        core::FrameParams<T> P = plan.params;
        const std::size_t n = static_cast<std::size_t>(P.width) * P.height;
        const int blocks = dv->grid.bx * dv->grid.by * dv->grid.bz;
        TablePacker pack;
        const std::size_t o_tf = pack.Add(plan.tf_table);
        const std::size_t o_alpha = pack.Add(plan.alpha_step);
        const std::size_t o_grad = pack.Add(plan.grad_table);
        const std::size_t o_labels = pack.Add(plan.label_table);
        const std::size_t o_next = pack.Add(plan.next_visible);
        const std::size_t o_preint = pack.Add(plan.preint_table);
        c.Reserve(std::max<std::size_t>(pack.size, 16), n, static_cast<std::size_t>(blocks));
        pack.CopyTo(c.h_tables.get());
        cudaStream_t stream = c.stream.get();
        std::uint8_t* const tables = c.d_tables.get();
        Check(cudaMemcpyAsync(tables, c.h_tables.get(), pack.size, cudaMemcpyHostToDevice, stream),
              "upload frame tables");
        P.tf.rgba = reinterpret_cast<const core::V4<float>*>(tables + o_tf);
        P.tf.alpha_step = reinterpret_cast<const float*>(tables + o_alpha);
        if (P.grad_opacity.a) {
            P.grad_opacity.a = reinterpret_cast<const float*>(tables + o_grad);
        }
        if (P.labels.rgba) {
            P.labels.rgba = reinterpret_cast<const core::V4<float>*>(tables + o_labels);
        }
        if (P.preint.table) {
            P.preint.table = reinterpret_cast<const core::V4<float>*>(tables + o_preint);
        }
        if (P.skip.minmax) P.skip.minmax = dv->minmax.get();
        c.ev1_recorded = false;
        if (plan.needs_visibility) {
            // The skip grid's visibility for this TF, on the GPU (the host never walks the grid).
            cudaEventRecord(c.ev0.get(), stream);
            Launch(VisibilityKernel, Linear(static_cast<std::uint64_t>(blocks)), stream, "CUDA",
                   "skip-grid visibility", dv->minmax.get(), blocks, P.blend, P.tf,
                   reinterpret_cast<const int*>(tables + o_next), static_cast<float>(P.iso_value),
                   c.d_visible.get());
            cudaEventRecord(c.ev1.get(), stream);
            c.ev1_recorded = true;
            P.skip.visible = c.d_visible.get();
        }
        Check(cudaMemsetAsync(c.d_counters.get(), 0, sizeof(Counters), stream), "clear counters");
        cudaEventRecord(c.e0.get(), stream);
        if (lv && !scene.labels_only) {
            const SoftwareSampler<T, float> lab{lv->point_tex.get(), lv->scale, P.geom.nx,
                                                P.geom.ny, P.geom.nz};
            DispatchType(scene, *dv, P, lab, c.d_out.get(), c.d_counters.get(), stream);
        } else {
            DispatchType(scene, *dv, P, core::NoLabels<T>{}, c.d_out.get(), c.d_counters.get(),
                         stream);
        }
        cudaEventRecord(c.e1.get(), stream);
        Launch(ToRgba8, Linear(n), stream, "CUDA", "conversion", c.d_out.get(), c.d_out8.get(),
               static_cast<int>(n));
        Check(cudaMemcpyAsync(c.h_counters.get(), c.d_counters.get(), sizeof(Counters),
                              cudaMemcpyDeviceToHost, stream),
              "download counters");
        *w = P.width;
        *h = P.height;
    }

    std::string name_;
    std::unique_ptr<DeviceVolumeCache> volumes_;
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
