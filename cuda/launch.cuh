// Kernel launches: one place computes grid sizes and checks the launch. Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <cstdint>
#include <string>
#include <utility>

#include "cuda/cuda_check.h"

namespace surlens::cuda {

struct LaunchShape {
    dim3 grid, block;
};

// One thread per element of n, `threads` per block.
inline LaunchShape Linear(std::uint64_t n, unsigned threads = 256) {
    return {dim3(static_cast<unsigned>((n + threads - 1) / threads)), dim3(threads)};
}

// One thread per pixel of a w × h image, in bw × bh tiles.
inline LaunchShape Tiled(int w, int h, unsigned bw, unsigned bh) {
    return {
        dim3((static_cast<unsigned>(w) + bw - 1) / bw, (static_cast<unsigned>(h) + bh - 1) / bh),
        dim3(bw, bh)};
}

// Queues `kernel` on `stream`; a launch error throws "<context>: launch <what>: …".
template <typename... Params, typename... Args>
void Launch(void (*kernel)(Params...), LaunchShape shape, cudaStream_t stream, const char* context,
            const char* what, Args&&... args) {
    kernel<<<shape.grid, shape.block, 0, stream>>>(std::forward<Args>(args)...);
    const cudaError_t e = cudaGetLastError();
    if (e != cudaSuccess) {
        const std::string message = std::string("launch ") + what;
        CheckCuda(e, context, message.c_str());
    }
}

}  // namespace surlens::cuda
