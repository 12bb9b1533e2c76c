// CUDA errors as surlens::Error, for every file of the CUDA backend. Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <string>

#include "renderer/error.h"

namespace surlens::cuda {

// Throws for an error: out of device memory is kResourceExhausted, anything else kInternal, with
// "<context>: <what>: <CUDA's message>". Clears CUDA's last-error state, so the next call of this
// thread does not see the same error again and the process keeps serving.
inline void CheckCuda(cudaError_t e, const char* context, const char* what) {
    if (e == cudaSuccess) return;
    cudaGetLastError();
    const ErrorCode code =
        e == cudaErrorMemoryAllocation ? ErrorCode::kResourceExhausted : ErrorCode::kInternal;
    Fail(code, std::string(context) + ": " + what + ": " + cudaGetErrorString(e));
}

}  // namespace surlens::cuda
