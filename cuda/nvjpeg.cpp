#include "cuda/nvjpeg.h"

#include <dlfcn.h>

#include <cstdlib>
#include <cstring>

#include "renderer/error.h"

namespace surlens::cuda {

namespace {

// nvjpeg.h's values (stable since CUDA 10).
constexpr int kStatusSuccess = 0;
constexpr int kInputRgbInterleaved = 5;  // NVJPEG_INPUT_RGBI
constexpr int kChroma444 = 0;            // NVJPEG_CSS_444
constexpr int kChroma420 = 2;            // NVJPEG_CSS_420

}  // namespace

NvJpeg& NvJpeg::Get() {
    static NvJpeg instance;
    return instance;
}

NvJpeg::NvJpeg() {
    const char* env = std::getenv("SURLENS_NVJPEG");
    if (env && (std::strcmp(env, "off") == 0 || std::strcmp(env, "0") == 0)) {
        describe_ = "nvJPEG off (SURLENS_NVJPEG=off)";
        return;
    }
    const char* names[] = {"libnvjpeg.so.13",
                           "libnvjpeg.so.12",
                           "libnvjpeg.so.11",
                           "libnvjpeg.so",
                           "/usr/local/cuda/lib64/libnvjpeg.so.13",
                           "/usr/local/cuda/lib64/libnvjpeg.so.12",
                           "/usr/local/cuda/lib64/libnvjpeg.so"};
    const char* loaded = nullptr;
    for (const char* n : names) {
        lib_ = dlopen(n, RTLD_NOW | RTLD_LOCAL);
        if (lib_) {
            loaded = n;
            break;
        }
    }
    if (!lib_) {
        describe_ = "nvJPEG not found (libnvjpeg.so); JPEG on the host";
        return;
    }
    bool ok = true;
    auto sym = [&](auto* fn, const char* name) {
        void* p = dlsym(lib_, name);
        if (!p) ok = false;
        std::memcpy(fn, &p, sizeof(p));
    };
    sym(&create_simple_, "nvjpegCreateSimple");
    sym(&state_create_, "nvjpegEncoderStateCreate");
    sym(&state_destroy_, "nvjpegEncoderStateDestroy");
    sym(&params_create_, "nvjpegEncoderParamsCreate");
    sym(&params_destroy_, "nvjpegEncoderParamsDestroy");
    sym(&set_quality_, "nvjpegEncoderParamsSetQuality");
    sym(&set_sampling_, "nvjpegEncoderParamsSetSamplingFactors");
    sym(&encode_image_, "nvjpegEncodeImage");
    sym(&retrieve_, "nvjpegEncodeRetrieveBitstream");
    if (!ok) {
        describe_ = std::string(loaded) + " lacks the encoder entry points; JPEG on the host";
        return;
    }
    void* h = nullptr;
    if (create_simple_(&h) != kStatusSuccess || !h) {
        describe_ = std::string(loaded) + ": nvjpegCreateSimple failed; JPEG on the host";
        return;
    }
    handle_ = h;
    describe_ = std::string("nvJPEG (") + loaded + ")";
}

NvJpeg::Encoder::Encoder(cudaStream_t stream) : stream_(stream) {
    NvJpeg& nj = Get();
    if (!nj.Available()) Fail(ErrorCode::kInternal, "nvJPEG is not available.");
    if (nj.state_create_(nj.handle_, &state_, stream) != kStatusSuccess ||
        nj.params_create_(nj.handle_, &params_, stream) != kStatusSuccess) {
        if (state_) nj.state_destroy_(state_);
        Fail(ErrorCode::kInternal, "nvJPEG: cannot create an encoder.");
    }
}

NvJpeg::Encoder::~Encoder() {
    NvJpeg& nj = Get();
    if (params_) nj.params_destroy_(params_);
    if (state_) nj.state_destroy_(state_);
}

std::vector<std::uint8_t> NvJpeg::Encoder::Encode(const std::uint8_t* d_rgb, int width, int height,
                                                  int quality) {
    NvJpeg& nj = Get();
    auto check = [](Status s, const char* what) {
        if (s != kStatusSuccess) {
            Fail(ErrorCode::kInternal,
                 std::string("nvJPEG: ") + what + " failed (status " + std::to_string(s) + ").");
        }
    };
    check(nj.set_quality_(params_, quality, stream_), "set quality");
    check(nj.set_sampling_(params_, quality >= 90 ? kChroma444 : kChroma420, stream_),
          "set chroma subsampling");
    Image img{};
    img.channel[0] = const_cast<unsigned char*>(d_rgb);
    img.pitch[0] = static_cast<std::size_t>(width) * 3;
    check(nj.encode_image_(nj.handle_, state_, params_, &img, kInputRgbInterleaved, width, height,
                           stream_),
          "encode");
    std::size_t length = 0;
    check(nj.retrieve_(nj.handle_, state_, nullptr, &length, stream_), "size the bitstream");
    if (cudaStreamSynchronize(stream_) != cudaSuccess) {
        cudaGetLastError();
        Fail(ErrorCode::kInternal, "nvJPEG: the encode did not finish.");
    }
    std::vector<std::uint8_t> out(length);
    check(nj.retrieve_(nj.handle_, state_, out.data(), &length, stream_), "read the bitstream");
    if (cudaStreamSynchronize(stream_) != cudaSuccess) {
        cudaGetLastError();
        Fail(ErrorCode::kInternal, "nvJPEG: reading the bitstream did not finish.");
    }
    out.resize(length);
    return out;
}

}  // namespace surlens::cuda
