// nvJPEG, loaded at run time. The build machines have no nvJPEG headers or library; the GPU
// machines ship libnvjpeg with their CUDA installation. So the few entry points the encoder needs
// are declared here with their documented C ABI (opaque handles, enums as int) and resolved with
// dlopen/dlsym; when the library is missing the backend encodes on the host (libjpeg-turbo).
// Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace surlens::cuda {

class NvJpeg {
  public:
    // The process-wide instance; Available() is false when the library did not load (or
    // SURLENS_NVJPEG=off), and Describe() says which library or why not.
    static NvJpeg& Get();
    bool Available() const { return handle_ != nullptr; }
    const std::string& Describe() const { return describe_; }

    // One encoder per stream (nvJPEG encoder state is bound to its stream); not thread-safe, so
    // each FrameContext owns one.
    class Encoder {
      public:
        explicit Encoder(cudaStream_t stream);
        ~Encoder();
        Encoder(const Encoder&) = delete;
        Encoder& operator=(const Encoder&) = delete;
        // Encodes interleaved RGB (pitch width * 3) in device memory on the encoder's stream.
        // Chroma 4:4:4 at quality >= 90, else 4:2:0 (the host encoder's rule). Throws kInternal.
        std::vector<std::uint8_t> Encode(const std::uint8_t* d_rgb, int width, int height,
                                         int quality);

      private:
        cudaStream_t stream_;
        void* state_ = nullptr;
        void* params_ = nullptr;
    };

  private:
    NvJpeg();
    friend class Encoder;
    using Status = int;
    struct Image {
        unsigned char* channel[4];
        std::size_t pitch[4];
    };
    void* lib_ = nullptr;
    void* handle_ = nullptr;
    std::string describe_;
    Status (*create_simple_)(void**) = nullptr;
    Status (*state_create_)(void*, void**, cudaStream_t) = nullptr;
    Status (*state_destroy_)(void*) = nullptr;
    Status (*params_create_)(void*, void**, cudaStream_t) = nullptr;
    Status (*params_destroy_)(void*) = nullptr;
    Status (*set_quality_)(void*, const int, cudaStream_t) = nullptr;
    Status (*set_sampling_)(void*, int, cudaStream_t) = nullptr;
    Status (*encode_image_)(void*, void*, void*, const Image*, int, int, int,
                            cudaStream_t) = nullptr;
    Status (*retrieve_)(void*, void*, unsigned char*, std::size_t*, cudaStream_t) = nullptr;
};

}  // namespace surlens::cuda
