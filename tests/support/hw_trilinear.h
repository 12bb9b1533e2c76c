// GPU hardware trilinear filtering emulated on the CPU, and a CPU pixel loop over the shared core
// with any sampler, for the speed/accuracy bench and the stability tests.
//
// The CUDA backend's hardware path (cuda/cuda_renderer.cu, HardwareSampler) reads a texture with
// cudaFilterModeLinear. The CUDA C++ Programming Guide (texture fetching, linear filtering) says
// the interpolation weights are "stored in 9-bit fixed point format with 8 bits of fractional
// value": the fraction of the position within a cell is quantised to multiples of 1/256 before the
// (exact) blend of the eight texels. Fixed8TrilinearSampler does exactly that on the host; with
// kRound the fraction is rounded to the nearest 1/256, with kTruncate it is truncated (the guide
// does not say which; both are measured). The hardware path has no IndexGradient, so the core
// takes central differences of filtered samples, as it does here.
#pragma once

#include <algorithm>
#include <cstdint>
#include <thread>
#include <vector>

#include "renderer/core/march.h"
#include "renderer/core/sampler.h"
#include "renderer/frame_plan.h"
#include "renderer/image.h"
#include "renderer/renderer.h"

namespace surlens::bench {

enum class WeightRounding { kRound, kTruncate };

template <typename S, typename T>
struct Fixed8TrilinearSampler {
    const S* data;
    int nx, ny, nz;
    WeightRounding rounding = WeightRounding::kRound;

    T Voxel(int i, int j, int k) const {
        i = core::Clamp(i, 0, nx - 1);
        j = core::Clamp(j, 0, ny - 1);
        k = core::Clamp(k, 0, nz - 1);
        return static_cast<T>(
            data[i + static_cast<std::int64_t>(nx) * (j + static_cast<std::int64_t>(ny) * k)]);
    }

    // Fraction in [0, 1] quantised to 8 fractional bits.
    T Weight(T f) const {
        const T q = rounding == WeightRounding::kRound ? core::Floor(f * T(256) + T(0.5))
                                                       : core::Floor(f * T(256));
        return q * (T(1) / T(256));
    }

    // Clamp-to-edge addressing: texel indices are clamped, positions are not (as the texture unit).
    T Sample(core::V3<T> p) const {
        const T fx0 = core::Floor(p.x), fy0 = core::Floor(p.y), fz0 = core::Floor(p.z);
        const int i = static_cast<int>(fx0), j = static_cast<int>(fy0), k = static_cast<int>(fz0);
        const T fx = Weight(p.x - fx0), fy = Weight(p.y - fy0), fz = Weight(p.z - fz0);
        const T c000 = Voxel(i, j, k), c100 = Voxel(i + 1, j, k);
        const T c010 = Voxel(i, j + 1, k), c110 = Voxel(i + 1, j + 1, k);
        const T c001 = Voxel(i, j, k + 1), c101 = Voxel(i + 1, j, k + 1);
        const T c011 = Voxel(i, j + 1, k + 1), c111 = Voxel(i + 1, j + 1, k + 1);
        const T c00 = c000 + (c100 - c000) * fx, c10 = c010 + (c110 - c010) * fx;
        const T c01 = c001 + (c101 - c001) * fx, c11 = c011 + (c111 - c011) * fx;
        const T c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
        return c0 + (c1 - c0) * fz;
    }

    T Nearest(core::V3<T> p) const {
        return Voxel(static_cast<int>(core::Floor(p.x + T(0.5))),
                     static_cast<int>(core::Floor(p.y + T(0.5))),
                     static_cast<int>(core::Floor(p.z + T(0.5))));
    }
};

// Every pixel of P through core::RenderPixel with `sampler`, rows split over `threads` threads.
template <typename T, class Sampler>
ImageF RenderWithSampler(const core::FrameParams<T>& P, const Sampler& sampler, int threads,
                         std::uint64_t* samples = nullptr, std::uint64_t* skipped = nullptr) {
    ImageF out(P.width, P.height);
    const int n = std::max(1, std::min(threads, P.height));
    std::vector<std::uint64_t> sam(static_cast<std::size_t>(n), 0),
        skp(static_cast<std::size_t>(n), 0);
    auto work = [&](int t) {
        for (int y = t; y < P.height; y += n) {
            for (int x = 0; x < P.width; ++x) {
                const core::RayResult<T> r =
                    core::RenderPixel(P, sampler, core::NoLabels<T>{}, x, y);
                float* px = out.Pixel(x, y);
                px[0] = static_cast<float>(r.rgba.x);
                px[1] = static_cast<float>(r.rgba.y);
                px[2] = static_cast<float>(r.rgba.z);
                px[3] = static_cast<float>(r.rgba.w);
                sam[static_cast<std::size_t>(t)] += r.samples;
                skp[static_cast<std::size_t>(t)] += r.skipped;
            }
        }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < n; ++t) pool.emplace_back(work, t);
    work(0);
    for (auto& th : pool) th.join();
    std::uint64_t a = 0, b = 0;
    for (int t = 0; t < n; ++t) {
        a += sam[static_cast<std::size_t>(t)];
        b += skp[static_cast<std::size_t>(t)];
    }
    if (samples) *samples = a;
    if (skipped) *skipped = b;
    return out;
}

// Which trilinear filter RenderFiltered uses: the CPU backend's (software, exact in float) or
// the texture unit's (8-bit weights, rounded or truncated).
enum class Filter { kSoftware, kFixed8Round, kFixed8Truncate };

// The scene in float precision through `filter`, at render resolution in linear float. `grid` as
// for BuildFramePlan (null: no skipping). With Filter::kSoftware this is the CPU backend's image
// (up to floating-point contraction differences between builds).
template <typename S>
ImageF RenderFilteredTyped(const Scene& scene, const BlockGrid* grid, Filter filter, int threads,
                           RenderStats* stats) {
    FramePlan<float> plan;
    BuildFramePlan(scene, scene.camera, grid, &plan);
    const Volume& v = *scene.volume;
    const int nx = plan.params.geom.nx, ny = plan.params.geom.ny, nz = plan.params.geom.nz;
    std::uint64_t samples = 0, skipped = 0;
    ImageF f;
    if (filter == Filter::kSoftware) {
        const core::GridSampler<S, float> sampler{v.As<S>(), nx, ny, nz};
        f = RenderWithSampler(plan.params, sampler, threads, &samples, &skipped);
    } else {
        const Fixed8TrilinearSampler<S, float> sampler{
            v.As<S>(), nx, ny, nz,
            filter == Filter::kFixed8Round ? WeightRounding::kRound : WeightRounding::kTruncate};
        f = RenderWithSampler(plan.params, sampler, threads, &samples, &skipped);
    }
    if (stats) {
        stats->samples = samples;
        stats->skipped = skipped;
        stats->step_mm = plan.quality.step_mm;
        stats->render_width = plan.render_width;
        stats->render_height = plan.render_height;
        stats->quality = scene.settings.quality;
        stats->backend = filter == Filter::kSoftware ? "cpu (software trilinear, bench loop)"
                                                     : "cpu (8-bit-weight trilinear, emulated)";
    }
    return f;
}

inline ImageF RenderFiltered(const Scene& scene, const BlockGrid* grid, Filter filter, int threads,
                             RenderStats* stats = nullptr) {
    ValidateScene(scene);
    switch (scene.volume->type) {
        case ScalarType::kU8:
            return RenderFilteredTyped<std::uint8_t>(scene, grid, filter, threads, stats);
        case ScalarType::kI8:
            return RenderFilteredTyped<std::int8_t>(scene, grid, filter, threads, stats);
        case ScalarType::kU16:
            return RenderFilteredTyped<std::uint16_t>(scene, grid, filter, threads, stats);
        case ScalarType::kI16:
            return RenderFilteredTyped<std::int16_t>(scene, grid, filter, threads, stats);
        case ScalarType::kU32:
            return RenderFilteredTyped<std::uint32_t>(scene, grid, filter, threads, stats);
        case ScalarType::kI32:
            return RenderFilteredTyped<std::int32_t>(scene, grid, filter, threads, stats);
        case ScalarType::kF32:
            return RenderFilteredTyped<float>(scene, grid, filter, threads, stats);
        case ScalarType::kF64:
            return RenderFilteredTyped<double>(scene, grid, filter, threads, stats);
    }
    return {};
}

}  // namespace surlens::bench
