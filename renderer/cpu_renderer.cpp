#include "renderer/cpu_renderer.h"

#include <atomic>
#include <chrono>
#include <cmath>

#include "renderer/cancel.h"
#include "renderer/core/march.h"
#include "renderer/core/sampler.h"
#include "renderer/error.h"

namespace surlens {

namespace {

constexpr int kTile = 16;

struct TileCounters {
    std::atomic<std::uint64_t> samples{0};
    std::atomic<std::uint64_t> skipped{0};
};

template <typename T, class S, class L>
void RenderTiles(ThreadPool& pool, const core::FrameParams<T>& P, const S& sampler, const L& labels,
                 ImageF* out, TileCounters* counters) {
    const int tx = (P.width + kTile - 1) / kTile, ty = (P.height + kTile - 1) / kTile;
    // Read on the calling thread (the token is thread-local there); checked before every tile.
    const CancelToken* cancel = CurrentCancelToken();
    pool.ParallelFor(tx * ty, [&](int tile) {
        if (cancel && cancel->cancelled()) throw RenderCancelled();
        const int x0 = (tile % tx) * kTile, y0 = (tile / tx) * kTile;
        const int x1 = std::min(x0 + kTile, P.width), y1 = std::min(y0 + kTile, P.height);
        std::uint64_t samples = 0, skipped = 0;
        for (int y = y0; y < y1; ++y) {
            float* row = out->rgba.data() + static_cast<std::size_t>(y) * P.width * 4;
            for (int x = x0; x < x1; ++x) {
                const core::RayResult<T> r = core::RenderPixel(P, sampler, labels, x, y);
                float* px = row + static_cast<std::size_t>(x) * 4;
                px[0] = static_cast<float>(r.rgba.x);
                px[1] = static_cast<float>(r.rgba.y);
                px[2] = static_cast<float>(r.rgba.z);
                px[3] = static_cast<float>(r.rgba.w);
                samples += r.samples;
                skipped += r.skipped;
            }
        }
        counters->samples += samples;
        counters->skipped += skipped;
    });
}

template <typename T, typename S>
void RenderTyped(ThreadPool& pool, const Scene& scene, const core::FrameParams<T>& P,
                 const std::vector<std::uint16_t>* labels16, ImageF* out, TileCounters* counters) {
    const Volume& v = *scene.volume;
    const core::GridSampler<S, T> grid{v.As<S>(), P.geom.nx, P.geom.ny, P.geom.nz};
    if (scene.labels_only) {
        const core::NearestSampler<core::GridSampler<S, T>> nearest{grid};
        RenderTiles(pool, P, nearest, core::NoLabels<T>{}, out, counters);
    } else if (labels16) {
        const core::GridSampler<std::uint16_t, T> lab{labels16->data(), P.geom.nx, P.geom.ny,
                                                      P.geom.nz};
        RenderTiles(pool, P, grid, lab, out, counters);
    } else {
        RenderTiles(pool, P, grid, core::NoLabels<T>{}, out, counters);
    }
}

template <typename T>
void RenderWithPlan(ThreadPool& pool, const Scene& scene, const core::FrameParams<T>& P,
                    const std::vector<std::uint16_t>* labels16, ImageF* out, TileCounters* c) {
    VisitScalarType(scene.volume->type, [&](auto zero) {
        RenderTyped<T, decltype(zero)>(pool, scene, P, labels16, out, c);
    });
}

template <typename S>
void ToU16(const Volume& v, std::vector<std::uint16_t>* out) {
    const S* p = v.As<S>();
    const std::uint64_t n = v.VoxelCount();
    out->resize(n);
    for (std::uint64_t i = 0; i < n; ++i) {
        const double x = static_cast<double>(p[i]) * v.slope + v.intercept;
        (*out)[i] = x >= 0 && x <= 65535 ? static_cast<std::uint16_t>(std::lround(x)) : 0;
    }
}

}  // namespace

CpuRenderer::CpuRenderer(int threads) : pool_(threads) {}

std::string CpuRenderer::Name() const {
    const int n = pool_.size();
    return "cpu (" + std::to_string(n) + (n == 1 ? " thread)" : " threads)");
}

std::shared_ptr<BlockGrid> CpuRenderer::GridFor(const std::shared_ptr<const Volume>& v) {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    for (auto it = cache_.begin(); it != cache_.end();) {
        it = it->second.volume.expired() ? cache_.erase(it) : std::next(it);
    }
    VolumeCache& c = cache_[v.get()];
    if (c.volume.lock() != v) c = VolumeCache{v, nullptr, nullptr};
    if (!c.grid) c.grid = std::make_shared<BlockGrid>(BlockGrid::Build(*v));
    return c.grid;
}

std::shared_ptr<std::vector<std::uint16_t>> CpuRenderer::LabelsFor(
    const std::shared_ptr<const Volume>& v) {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    VolumeCache& c = cache_[v.get()];
    if (c.volume.lock() != v) c = VolumeCache{v, nullptr, nullptr};
    if (!c.labels16) {
        auto out = std::make_shared<std::vector<std::uint16_t>>();
        if (IsFloatType(v->type))
            Fail(ErrorCode::kInvalidArgument, "labels: a label volume must hold integers.");
        VisitScalarType(v->type, [&](auto zero) { ToU16<decltype(zero)>(*v, out.get()); });
        c.labels16 = out;
    }
    return c.labels16;
}

ImageF CpuRenderer::RenderEye(const Scene& scene, const Camera& camera, RenderStats* stats) {
    const auto start = std::chrono::steady_clock::now();
    const std::shared_ptr<BlockGrid> grid =
        scene.settings.empty_space_skipping ? GridFor(scene.volume) : nullptr;
    std::shared_ptr<std::vector<std::uint16_t>> labels16;
    if (scene.labels && !scene.labels_only) labels16 = LabelsFor(scene.labels);
    ImageF out;
    TileCounters counters;
    const QualityParams q = ResolveQuality(scene);
    double step = 0;
    if (q.double_precision) {
        FramePlan<double> plan;
        BuildFramePlan(scene, camera, grid.get(), &plan);
        out = ImageF(plan.render_width, plan.render_height);
        RenderWithPlan(pool_, scene, plan.params, labels16.get(), &out, &counters);
        step = plan.quality.step_mm;
    } else {
        FramePlan<float> plan;
        BuildFramePlan(scene, camera, grid.get(), &plan);
        out = ImageF(plan.render_width, plan.render_height);
        RenderWithPlan(pool_, scene, plan.params, labels16.get(), &out, &counters);
        step = plan.quality.step_mm;
    }
    if (stats) {
        stats->render_ms +=
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count();
        stats->samples += counters.samples;
        stats->skipped += counters.skipped;
        stats->step_mm = step;
        stats->quality = scene.settings.quality;
        stats->render_width = out.width;
        stats->render_height = out.height;
        stats->backend = Name();
    }
    return out;
}

ImageF CpuRenderer::RenderLinear(const Scene& scene, RenderStats* stats) {
    ValidateScene(scene);
    if (stats) *stats = RenderStats{};
    return RenderEye(scene, scene.camera, stats);
}

Image CpuRenderer::Render(const Scene& scene, RenderStats* stats) {
    ValidateScene(scene);
    if (stats) *stats = RenderStats{};
    const auto start = std::chrono::steady_clock::now();
    Image img;
    if (scene.settings.stereo_anaglyph) {
        const auto eyes = StereoEyes(scene.camera, scene.settings.eye_separation_mm);
        const Image left = ToImage(RenderEye(scene, eyes.first, stats));
        const Image right = ToImage(RenderEye(scene, eyes.second, stats));
        img = Image(left.width, left.height);
        const std::size_t n = static_cast<std::size_t>(left.width) * left.height;
        for (std::size_t i = 0; i < n; ++i) {
            core::AnaglyphPixel(&left.rgba[i * 4], &right.rgba[i * 4], &img.rgba[i * 4]);
        }
    } else {
        img = ToImage(RenderEye(scene, scene.camera, stats));
    }
    if (img.width != scene.width || img.height != scene.height) {
        img = ResizeBilinear(img, scene.width, scene.height);
    }
    if (stats) {
        stats->render_ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count();
    }
    return img;
}

std::unique_ptr<Renderer> CreateCpuRenderer(int threads) {
    return std::make_unique<CpuRenderer>(threads);
}

bool ParseBackend(const std::string& s, Backend* b) {
    if (s == "auto")
        *b = Backend::kAuto;
    else if (s == "cpu")
        *b = Backend::kCpu;
    else if (s == "cuda")
        *b = Backend::kCuda;
    else
        return false;
    return true;
}

}  // namespace surlens
