// The render backend's device code: texture samplers for renderer/core's MarchRay and the
// per-pixel kernels (render, 8-bit conversion, skip-grid visibility, anaglyph, upscale, RGB for
// nvJPEG). Included by cuda_renderer.cu alone. Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <cstdint>

#include "cuda/frame_context.h"
#include "renderer/core/march.h"

namespace surlens::cuda {
namespace {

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

// The skip grid's visibility under this frame's transfer function, from the same core function
// the CPU backend runs on the host.
__global__ void VisibilityKernel(const float* minmax, int blocks, int blend, core::TfView tf,
                                 const int* next_visible, float iso, std::uint8_t* visible) {
    const int b = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    if (b < blocks) visible[b] = core::BlockVisible(minmax, b, blend, tf, next_visible, iso);
}

// Red-cyan anaglyph of two eyes, in place over the left eye.
__global__ void AnaglyphKernel(uchar4* left, const uchar4* right, int n) {
    const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    if (i < n) {
        uchar4 l = left[i];
        const uchar4 r = right[i];
        std::uint8_t lp[4] = {l.x, l.y, l.z, l.w}, rp[4] = {r.x, r.y, r.z, r.w}, o[4];
        core::AnaglyphPixel(lp, rp, o);
        left[i] = make_uchar4(o[0], o[1], o[2], o[3]);
    }
}

// Bilinear upscale to the viewport with the host's ResizeBilinear taps (renderer/image.cpp):
// sample (i + 0.5) * src / dst - 0.5, clamped; rows first, then columns, rounded.
struct Tap {
    int i0, i1;
    float t;
};
__device__ __forceinline__ Tap TapFor(int i, int src_n, int dst_n) {
    const double scale = static_cast<double>(src_n) / dst_n;
    double s = (i + 0.5) * scale - 0.5;
    s = fmin(fmax(s, 0.0), static_cast<double>(src_n - 1));
    const int i0 = min(static_cast<int>(s), src_n - 1);
    return {i0, min(i0 + 1, src_n - 1), static_cast<float>(s - i0)};
}
__device__ __forceinline__ float Lerp(float a, float b, float t) {
    return __fadd_rn(a, __fmul_rn(__fsub_rn(b, a), t));  // no FMA: the host's rounding
}
__global__ void ResizeKernel(const uchar4* src, int sw, int sh, uchar4* dst, int dw, int dh) {
    const int x = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    const int y = static_cast<int>(blockIdx.y * blockDim.y + threadIdx.y);
    if (x >= dw || y >= dh) return;
    const Tap tx = TapFor(x, sw, dw), ty = TapFor(y, sh, dh);
    const uchar4 a0 = src[static_cast<size_t>(ty.i0) * sw + tx.i0];
    const uchar4 b0 = src[static_cast<size_t>(ty.i0) * sw + tx.i1];
    const uchar4 a1 = src[static_cast<size_t>(ty.i1) * sw + tx.i0];
    const uchar4 b1 = src[static_cast<size_t>(ty.i1) * sw + tx.i1];
    auto channel = [&](unsigned char p0, unsigned char q0, unsigned char p1, unsigned char q1) {
        const float h0 = Lerp(p0, q0, tx.t), h1 = Lerp(p1, q1, tx.t);
        const float v = Lerp(h0, h1, ty.t);
        return static_cast<unsigned char>(__fadd_rn(fminf(fmaxf(v, 0.f), 255.f), 0.5f));
    };
    dst[static_cast<size_t>(y) * dw + x] =
        make_uchar4(channel(a0.x, b0.x, a1.x, b1.x), channel(a0.y, b0.y, a1.y, b1.y),
                    channel(a0.z, b0.z, a1.z, b1.z), channel(a0.w, b0.w, a1.w, b1.w));
}

// Interleaved RGB for nvJPEG (alpha dropped, as the host JPEG encoder does).
__global__ void ToRgb8(const uchar4* in, std::uint8_t* out, int n) {
    const int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x);
    if (i < n) {
        const uchar4 v = in[i];
        out[3 * i] = v.x;
        out[3 * i + 1] = v.y;
        out[3 * i + 2] = v.z;
    }
}

}  // namespace
}  // namespace surlens::cuda
