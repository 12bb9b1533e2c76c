// Run-time backend choice. Built as its own library (surlens_backends) above renderer/ and cuda/,
// so that the plain-C++ renderer never depends on the CUDA backend; SURLENS_WITH_CUDA is set when
// cuda/ is built.
#include "renderer/error.h"
#include "renderer/renderer.h"

#if SURLENS_WITH_CUDA
#include "cuda/cuda_renderer.h"
#endif

namespace surlens {

std::unique_ptr<Renderer> CreateRenderer(Backend backend, std::string* why) {
    auto say = [why](const std::string& s) {
        if (why) *why = s;
    };
    if (backend == Backend::kCpu) {
        auto r = CreateCpuRenderer();
        say("backend: " + r->Name() + " (asked for cpu)");
        return r;
    }
#if SURLENS_WITH_CUDA
    std::string device;
    if (cuda::DevicePresent(&device)) {
        auto r = cuda::CreateCudaRenderer();
        say("backend: " + r->Name() + " (CUDA device found; JPEG: " + r->JpegEncoder() + ")");
        return r;
    }
    if (backend == Backend::kCuda) {
        Fail(ErrorCode::kUnavailable,
             "the CUDA backend was asked for but no CUDA device is usable (" + device + ").");
    }
    auto r = CreateCpuRenderer();
    say("backend: " + r->Name() + " (no CUDA device: " + device + ")");
    return r;
#else
    if (backend == Backend::kCuda) {
        Fail(ErrorCode::kUnavailable,
             "the CUDA backend was asked for but this build has no CUDA support.");
    }
    auto r = CreateCpuRenderer();
    say("backend: " + r->Name() + " (built without CUDA)");
    return r;
#endif
}

}  // namespace surlens
