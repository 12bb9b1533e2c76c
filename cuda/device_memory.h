// Owners of CUDA resources, freed on every path out: device and pinned host buffers that grow
// and never shrink, and handles (texture objects, 3-D arrays, streams, events). Move-only.
// Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <utility>

#include "cuda/cuda_check.h"

namespace surlens::cuda {

enum class MemoryKind { kDevice, kPinnedHost };

template <typename T, MemoryKind K>
class Buffer {
  public:
    Buffer() = default;
    ~Buffer() { Free(); }
    Buffer(const Buffer&) = delete;
    Buffer& operator=(const Buffer&) = delete;
    Buffer(Buffer&& o) noexcept
        : p_(std::exchange(o.p_, nullptr)), capacity_(std::exchange(o.capacity_, 0)) {}
    Buffer& operator=(Buffer&& o) noexcept {
        std::swap(p_, o.p_);
        std::swap(capacity_, o.capacity_);
        return *this;
    }

    // Room for at least n elements (the contents are not kept when it grows). Throws through
    // CheckCuda ("<context>: <what>: …") when the memory cannot be had; the buffer is then empty.
    void Reserve(std::size_t n, const char* what, const char* context = "CUDA") {
        if (n <= capacity_) return;
        Free();
        void* p = nullptr;
        const std::size_t bytes = n * sizeof(T);
        CheckCuda(K == MemoryKind::kDevice ? cudaMalloc(&p, bytes) : cudaMallocHost(&p, bytes),
                  context, what);
        p_ = static_cast<T*>(p);
        capacity_ = n;
    }
    void Free() {
        if (p_) {
            if (K == MemoryKind::kDevice) {
                cudaFree(p_);
            } else {
                cudaFreeHost(p_);
            }
        }
        p_ = nullptr;
        capacity_ = 0;
    }
    T* get() const { return p_; }
    std::size_t capacity() const { return capacity_; }

  private:
    T* p_ = nullptr;
    std::size_t capacity_ = 0;
};

template <typename T>
using DeviceBuffer = Buffer<T, MemoryKind::kDevice>;
template <typename T>
using PinnedBuffer = Buffer<T, MemoryKind::kPinnedHost>;

// One CUDA handle and the call that destroys it. Create into out(); read with get().
template <typename H, cudaError_t (*Destroy)(H)>
class Handle {
  public:
    Handle() = default;
    ~Handle() { reset(); }
    Handle(const Handle&) = delete;
    Handle& operator=(const Handle&) = delete;
    Handle(Handle&& o) noexcept : h_(std::exchange(o.h_, H{})) {}
    Handle& operator=(Handle&& o) noexcept {
        std::swap(h_, o.h_);
        return *this;
    }
    void reset() {
        if (h_) Destroy(h_);
        h_ = H{};
    }
    // The slot a create call writes into (whatever it held is destroyed first).
    H* out() {
        reset();
        return &h_;
    }
    H get() const { return h_; }
    explicit operator bool() const { return h_ != H{}; }

  private:
    H h_{};
};

using TextureHandle = Handle<cudaTextureObject_t, cudaDestroyTextureObject>;
using ArrayHandle = Handle<cudaArray_t, cudaFreeArray>;
using StreamHandle = Handle<cudaStream_t, cudaStreamDestroy>;
using EventHandle = Handle<cudaEvent_t, cudaEventDestroy>;

// A texture over a whole 3-D array, clamped at the edges, with unnormalized coordinates: linear
// or point filtering, normalized-float or element-type reads.
inline TextureHandle MakeTexture(cudaArray_t array, bool linear, bool normalized,
                                 const char* context) {
    cudaResourceDesc res{};
    res.resType = cudaResourceTypeArray;
    res.res.array.array = array;
    cudaTextureDesc td{};
    td.addressMode[0] = td.addressMode[1] = td.addressMode[2] = cudaAddressModeClamp;
    td.filterMode = linear ? cudaFilterModeLinear : cudaFilterModePoint;
    td.readMode = normalized ? cudaReadModeNormalizedFloat : cudaReadModeElementType;
    td.normalizedCoords = 0;
    TextureHandle tex;
    CheckCuda(cudaCreateTextureObject(tex.out(), &res, &td, nullptr), context, "create texture");
    return tex;
}

inline StreamHandle MakeStream(const char* context) {
    StreamHandle s;
    CheckCuda(cudaStreamCreateWithFlags(s.out(), cudaStreamNonBlocking), context, "create stream");
    return s;
}

inline EventHandle MakeEvent(const char* context, unsigned flags = cudaEventDefault) {
    EventHandle e;
    CheckCuda(cudaEventCreateWithFlags(e.out(), flags), context, "create event");
    return e;
}

}  // namespace surlens::cuda
