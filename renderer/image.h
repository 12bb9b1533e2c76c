// Images that leave the renderer: 8-bit RGBA frames, float reference frames, PNG/JPEG encoding,
// bilinear resizing and the accuracy metrics (PSNR, SSIM) the benchmark and the tests use.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <vector>

namespace surlens {

// Largest width or height of any image (frames, decoded files, resize targets).
inline constexpr int kMaxImageDimension = 16384;

// Throws Error kInvalidArgument unless 1 <= width, height <= kMaxImageDimension. `what` names the
// caller in the message.
void CheckImageSize(int width, int height, const char* what);

// 8-bit RGBA, rows top to bottom, tightly packed (stride = width * 4). Colour is premultiplied by
// alpha when it comes from a render (ToImage keeps the premultiplied values as they are).
struct Image {
    int width = 0, height = 0;
    std::vector<std::uint8_t> rgba;  // width * height * 4

    Image() = default;
    // A width x height image of transparent black. Sizes checked.
    Image(int w, int h);

    // Sets every pixel to (r, g, b, a).
    void Fill(std::uint8_t r, std::uint8_t g, std::uint8_t b, std::uint8_t a);

    std::size_t PixelCount() const {
        return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    }
    std::uint8_t* Row(int y) { return rgba.data() + static_cast<std::size_t>(y) * RowBytes(); }
    const std::uint8_t* Row(int y) const {
        return rgba.data() + static_cast<std::size_t>(y) * RowBytes();
    }
    std::uint8_t* Pixel(int x, int y) { return Row(y) + static_cast<std::size_t>(x) * 4; }
    const std::uint8_t* Pixel(int x, int y) const {
        return Row(y) + static_cast<std::size_t>(x) * 4;
    }
    std::size_t RowBytes() const { return static_cast<std::size_t>(width) * 4; }
    // True when the size is within bounds and rgba holds exactly width * height * 4 bytes.
    bool Valid() const;
};

// Linear float RGBA, premultiplied by alpha, nominal range 0..1; for reference renders and
// accuracy metrics. Same layout as Image.
struct ImageF {
    int width = 0, height = 0;
    std::vector<float> rgba;  // width * height * 4

    ImageF() = default;
    ImageF(int w, int h);  // zero-filled; sizes checked

    std::size_t PixelCount() const {
        return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    }
    float* Pixel(int x, int y) {
        return rgba.data() + (static_cast<std::size_t>(y) * width + x) * 4;
    }
    const float* Pixel(int x, int y) const {
        return rgba.data() + (static_cast<std::size_t>(y) * width + x) * 4;
    }
    bool Valid() const;
};

// PNG, 8 bits per channel, "Up" filter and zlib's run-length strategy (fast; see image.cpp). RGB
// (alpha dropped) unless with_alpha. Throws kInvalidArgument for an invalid image.
std::vector<std::uint8_t> EncodePng(const Image& img, bool with_alpha = false);

// Baseline JPEG through TurboJPEG (alpha ignored), quality 1..100: chroma 4:2:0 below 90, 4:4:4 at
// 90 and above. Reuses one compressor per thread.
std::vector<std::uint8_t> EncodeJpeg(const Image& img, int quality);

// Decoders for tests and tools. Any PNG colour type / bit depth becomes RGBA8 (tRNS applied,
// 16-bit reduced to 8); JPEG gives alpha 255. Corrupt or truncated data, a size outside
// 1..kMaxImageDimension, or a header claiming far more pixels than the data could hold are refused
// with Error kInvalidArgument before any pixel buffer is allocated.
Image DecodePng(const std::uint8_t* data, std::size_t size);
Image DecodeJpeg(const std::uint8_t* data, std::size_t size);

// Writes bytes to path through a temporary sibling file renamed into place, so a reader never
// sees a partial file. Throws kNotFound when the folder does not exist, kInvalidArgument when the
// file cannot be created, kResourceExhausted when the write fails (disk full).
void WriteFile(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);

// Bilinear resampling with pixel centres aligned (source x = (x + 0.5) * sw / dw - 0.5, clamped
// to the edge pixels), all four channels alike (right for premultiplied colour), rounded to
// nearest. Reproduces constant images exactly and affine ramps exactly up to rounding.
Image ResizeBilinear(const Image& src, int width, int height);

// Float to 8 bits per channel: round(clamp(v, 0, 1) * 255), NaN -> 0, alpha kept (no
// un-premultiplying, no transfer curve: values are stored as they are).
Image ToImage(const ImageF& f);

struct ImageDiff {
    double psnr_db = 0;     // 10 log10(255^2 / MSE); +infinity when MSE == 0 (identical)
    double ssim = 0;        // mean SSIM of luminance, 1 when identical
    int max_abs_error = 0;  // largest |a - b| over R, G, B (0..255; rounded for float images)
    double mean_abs_error = 0;
    double rmse = 0;
};

// Metrics over the R, G, B channels (alpha ignored); both images must have the same size
// (kInvalidArgument otherwise). SSIM is Wang et al. 2004 on luminance Y = 0.299R + 0.587G +
// 0.114B (unrounded), with an 11x11 Gaussian window (sigma 1.5, normalised), K1 = 0.01,
// K2 = 0.03, L = 255, population (biased) variances, averaged over the pixels whose full window
// lies inside the image ("valid" region, as in the authors' reference code). Images smaller than
// 11 pixels in a direction use the window truncated at the border and renormalised, averaged over
// all pixels.
ImageDiff CompareImages(const Image& a, const Image& b);

// The same on float images scaled to 0..255 (v * 255, not clamped). Non-finite values are refused
// with kInvalidArgument.
ImageDiff CompareImagesF(const ImageF& a, const ImageF& b);

// Nearest-rank percentile (p in 0..1) of the per-pixel error max(|dR|, |dG|, |dB|) in 8-bit levels,
// over the pixels both images have.
double PercentileError(const Image& a, const Image& b, double p);

}  // namespace surlens
