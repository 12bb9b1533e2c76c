// Per-render resources of the CUDA renderer, pooled by it: a stream and its timing events,
// device buffers for the frame tables, the skip grid's visibility and the frame at render and at
// viewport size, pinned host memory for the table upload and the frame download, and (where
// nvJPEG loaded) a JPEG encoder bound to the stream. Grown as needed, never shrunk; not copyable.
// Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <utility>
#include <vector>

#include "cuda/device_memory.h"
#include "cuda/nvjpeg.h"

namespace surlens::cuda {

// Samples taken and skipped by one render kernel, summed on the device.
struct Counters {
    unsigned long long samples;
    unsigned long long skipped;
};

struct FrameContext {
    StreamHandle stream = MakeStream("CUDA");
    EventHandle e0 = MakeEvent("CUDA"), e1 = MakeEvent("CUDA");    // the render kernel
    EventHandle ev0 = MakeEvent("CUDA"), ev1 = MakeEvent("CUDA");  // the visibility kernel
    DeviceBuffer<std::uint8_t> d_tables;
    PinnedBuffer<std::uint8_t> h_tables;
    DeviceBuffer<std::uint8_t> d_visible;
    DeviceBuffer<float4> d_out;
    DeviceBuffer<uchar4> d_out8;
    DeviceBuffer<uchar4> d_view;       // the frame at viewport size
    DeviceBuffer<std::uint8_t> d_rgb;  // interleaved RGB for nvJPEG
    PinnedBuffer<uchar4> h_frame;
    DeviceBuffer<Counters> d_counters;
    PinnedBuffer<Counters> h_counters;
    bool ev1_recorded = false;  // the visibility kernel ran (its events ev0, ev1 are set)
    std::unique_ptr<NvJpeg::Encoder> jpeg;  // destroyed first, while its stream lives

    FrameContext() {
        d_counters.Reserve(1, "allocate counters");
        h_counters.Reserve(1, "allocate pinned counters");
    }
    ~FrameContext() { cudaStreamSynchronize(stream.get()); }
    FrameContext(const FrameContext&) = delete;
    FrameContext& operator=(const FrameContext&) = delete;

    void Reserve(std::size_t table_bytes, std::size_t pixels, std::size_t blocks) {
        d_tables.Reserve(table_bytes, "allocate frame tables");
        h_tables.Reserve(table_bytes, "allocate pinned frame tables");
        d_visible.Reserve(std::max<std::size_t>(blocks, 1), "allocate skip grid");
        d_out.Reserve(pixels, "allocate frame buffer");
        d_out8.Reserve(pixels, "allocate frame buffer");
    }
    void ReserveView(std::size_t pixels) {
        d_view.Reserve(pixels, "allocate frame buffer");
        d_rgb.Reserve(pixels * 3, "allocate frame buffer");
        h_frame.Reserve(pixels, "allocate pinned frame");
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

}  // namespace surlens::cuda
