#include "renderer/image.h"

#include <spng.h>
#include <turbojpeg.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <system_error>

#include "renderer/error.h"

namespace surlens {
namespace {

// PNG encoding trades size for speed: frames are encoded while a user waits. The "Up" filter on
// every row with zlib's run-length strategy (matches at distance 1 only) was both the fastest and
// smaller than spng's default Z_FILTERED strategy on 1024x1024 rendered frames (about 25% less
// time, 18% fewer bytes at level 1; the adaptive filter choice costs twice the time for 5% fewer
// bytes). Z_RLE ignores the level beyond 0; it is set to 1 for clarity.
constexpr int kPngCompressionLevel = 1;
constexpr int kPngFilterChoice = SPNG_FILTER_CHOICE_UP;
constexpr int kPngStrategyRle = Z_RLE;  // spng takes the zlib constant

// DEFLATE cannot expand by more than 1032:1 (a 258-byte match costs at least two bits), so a PNG
// whose decompressed scanlines exceed this many bytes per byte of file cannot be valid.
constexpr std::uint64_t kMaxDeflateRatio = 1032;

// Baseline Huffman JPEG spends at least about two bits per 8x8 block of each component (at most
// 256 pixels per byte); a header that claims more than this many pixels per byte of data is
// refused before its output is allocated. (Extreme progressive or arithmetic-coded files of flat
// content could exceed it; the decoders are for our own encodes, tests and tools.)
constexpr std::uint64_t kMaxJpegPixelsPerByte = 1024;

// A per-thread JPEG output buffer larger than this is freed after use instead of kept.
constexpr unsigned long kMaxCachedJpegBuffer = 64ul << 20;

bool SizeInBounds(int width, int height) {
    return width >= 1 && height >= 1 && width <= kMaxImageDimension && height <= kMaxImageDimension;
}

std::size_t Bytes4(int width, int height) {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 4;
}

void CheckImage(const Image& img, const char* what) {
    CheckImageSize(img.width, img.height, what);
    if (img.rgba.size() != Bytes4(img.width, img.height)) {
        Fail(ErrorCode::kInvalidArgument, std::string(what) + ": the image holds " +
                                              std::to_string(img.rgba.size()) +
                                              " bytes, not width x height x 4.");
    }
}

void CheckImage(const ImageF& img, const char* what) {
    CheckImageSize(img.width, img.height, what);
    if (img.rgba.size() != Bytes4(img.width, img.height)) {
        Fail(ErrorCode::kInvalidArgument, std::string(what) + ": the float image holds " +
                                              std::to_string(img.rgba.size()) +
                                              " values, not width x height x 4.");
    }
}

// ---------------------------------------------------------------------------------------------
// PNG

struct SpngCtxDeleter {
    void operator()(spng_ctx* ctx) const { spng_ctx_free(ctx); }
};
using SpngCtx = std::unique_ptr<spng_ctx, SpngCtxDeleter>;

[[noreturn]] void FailSpngEncode(int err) {
    Fail(ErrorCode::kInternal,
         std::string("EncodePng: libspng failed (") + spng_strerror(err) + ").");
}

[[noreturn]] void FailPngData(const std::string& why) {
    Fail(ErrorCode::kInvalidArgument, "PNG data: " + why);
}

std::uint64_t PngChannels(std::uint8_t color_type) {
    switch (color_type) {
        case SPNG_COLOR_TYPE_GRAYSCALE:
        case SPNG_COLOR_TYPE_INDEXED:
            return 1;
        case SPNG_COLOR_TYPE_GRAYSCALE_ALPHA:
            return 2;
        case SPNG_COLOR_TYPE_TRUECOLOR:
            return 3;
        case SPNG_COLOR_TYPE_TRUECOLOR_ALPHA:
            return 4;
        default:
            return 0;
    }
}

// ---------------------------------------------------------------------------------------------
// JPEG

// One TurboJPEG compressor and its output buffer per thread, created on first use.
struct JpegCompressor {
    tjhandle handle = nullptr;
    unsigned char* buffer = nullptr;
    unsigned long capacity = 0;

    JpegCompressor() : handle(tjInitCompress()) {}
    ~JpegCompressor() {
        if (buffer) tjFree(buffer);
        if (handle) tjDestroy(handle);
    }
    void ResetHandle() {
        if (handle) tjDestroy(handle);
        handle = nullptr;
    }
    JpegCompressor(const JpegCompressor&) = delete;
    JpegCompressor& operator=(const JpegCompressor&) = delete;
};

// A handle that failed is dropped (Reset) and made afresh on the next call: after an error
// inside libjpeg, TurboJPEG 2.1 leaves the handle mid-stream and the next header read fails.
struct JpegDecompressor {
    tjhandle handle = nullptr;
    JpegDecompressor() : handle(tjInitDecompress()) {}
    ~JpegDecompressor() { Reset(); }
    void Reset() {
        if (handle) tjDestroy(handle);
        handle = nullptr;
    }
    JpegDecompressor(const JpegDecompressor&) = delete;
    JpegDecompressor& operator=(const JpegDecompressor&) = delete;
};

// ---------------------------------------------------------------------------------------------
// Metrics

constexpr int kSsimRadius = 5;  // 11x11 window
constexpr int kSsimTaps = 2 * kSsimRadius + 1;
constexpr double kSsimSigma = 1.5;
constexpr double kSsimC1 = (0.01 * 255.0) * (0.01 * 255.0);
constexpr double kSsimC2 = (0.03 * 255.0) * (0.03 * 255.0);

std::array<double, kSsimTaps> GaussianWindow() {
    std::array<double, kSsimTaps> g{};
    double sum = 0;
    for (int k = 0; k < kSsimTaps; ++k) {
        const double d = k - kSsimRadius;
        g[k] = std::exp(-d * d / (2 * kSsimSigma * kSsimSigma));
        sum += g[k];
    }
    for (double& v : g) v /= sum;
    return g;
}

// Per-position 1-D weights of the Gaussian truncated to [0, n) and renormalised; in the interior
// these are the plain window. weights[i * kSsimTaps + k] multiplies sample i + k - kSsimRadius.
std::vector<double> TruncatedWeights(int n, const std::array<double, kSsimTaps>& g) {
    std::vector<double> w(static_cast<std::size_t>(n) * kSsimTaps, 0.0);
    for (int i = 0; i < n; ++i) {
        double sum = 0;
        for (int k = 0; k < kSsimTaps; ++k) {
            const int j = i + k - kSsimRadius;
            if (j >= 0 && j < n) sum += g[k];
        }
        for (int k = 0; k < kSsimTaps; ++k) {
            const int j = i + k - kSsimRadius;
            if (j >= 0 && j < n) w[static_cast<std::size_t>(i) * kSsimTaps + k] = g[k] / sum;
        }
    }
    return w;
}

// One row of the horizontal Gaussian pass over columns [x_begin, x_end). With `valid` every
// column's window lies inside the row (plain weights, vectorised); otherwise the per-column
// truncated weights apply.
void HorizontalFilter(const double* src, double* out, int width, int x_begin, int x_end, bool valid,
                      const std::vector<double>& wx, const std::array<double, kSsimTaps>& g) {
    if (valid) {
        for (int x = x_begin; x < x_end; ++x) out[x] = 0;
        for (int k = 0; k < kSsimTaps; ++k) {
            const double gk = g[k];
            const double* s = src + (k - kSsimRadius);
            for (int x = x_begin; x < x_end; ++x) out[x] += gk * s[x];
        }
        return;
    }
    for (int x = x_begin; x < x_end; ++x) {
        const double* wk = &wx[static_cast<std::size_t>(x) * kSsimTaps];
        const int k0 = std::max(0, kSsimRadius - x);
        const int k1 = std::min(kSsimTaps, width - x + kSsimRadius);
        double sum = 0;
        for (int k = k0; k < k1; ++k) sum += wk[k] * src[x + k - kSsimRadius];
        out[x] = sum;
    }
}

// Metrics over two images given as a function that writes the R, G, B values (0..255 scale) of
// row y of image `which` (0 = a, 1 = b) into a width * 3 array of doubles.
template <typename RowRgb>
ImageDiff Compare(int width, int height, RowRgb row_rgb, bool round_max_error) {
    const std::size_t w = static_cast<std::size_t>(width);
    std::vector<double> rgb_a(w * 3), rgb_b(w * 3);

    // Horizontally filtered moments of the last kSsimTaps rows (ring buffer indexed by row %
    // kSsimTaps): mean a, mean b, a^2, b^2, ab.
    constexpr int kMoments = 5;
    std::vector<double> ring(static_cast<std::size_t>(kMoments) * kSsimTaps * w);
    auto ring_row = [&](int moment, int row) {
        return ring.data() + (static_cast<std::size_t>(moment) * kSsimTaps +
                              static_cast<std::size_t>(row % kSsimTaps)) *
                                 w;
    };
    const auto g = GaussianWindow();
    const std::vector<double> wx = TruncatedWeights(width, g);
    const std::vector<double> wy = TruncatedWeights(height, g);
    std::vector<double> ya(w), yb(w), a2(w), b2(w), ab(w);
    // SSIM is averaged over the "valid" positions (full window inside) where they exist.
    const bool valid_x = width >= kSsimTaps, valid_y = height >= kSsimTaps;
    const int x_begin = valid_x ? kSsimRadius : 0, x_end = valid_x ? width - kSsimRadius : width;
    const int y_begin = valid_y ? kSsimRadius : 0, y_end = valid_y ? height - kSsimRadius : height;
    std::vector<double> acc(static_cast<std::size_t>(kMoments) * w);  // vertical sums per moment

    double sum_sq = 0, sum_abs = 0, max_abs = 0;
    auto filter_row = [&](int y) {
        row_rgb(0, y, rgb_a.data());
        row_rgb(1, y, rgb_b.data());
        for (std::size_t x = 0; x < w; ++x) {
            const double* pa = &rgb_a[x * 3];
            const double* pb = &rgb_b[x * 3];
            for (int c = 0; c < 3; ++c) {
                const double d = std::abs(pa[c] - pb[c]);
                sum_sq += d * d;
                sum_abs += d;
                max_abs = std::max(max_abs, d);
            }
            ya[x] = 0.299 * pa[0] + 0.587 * pa[1] + 0.114 * pa[2];
            yb[x] = 0.299 * pb[0] + 0.587 * pb[1] + 0.114 * pb[2];
        }
        for (std::size_t x = 0; x < w; ++x) {
            a2[x] = ya[x] * ya[x];
            b2[x] = yb[x] * yb[x];
            ab[x] = ya[x] * yb[x];
        }
        const double* sources[kMoments] = {ya.data(), yb.data(), a2.data(), b2.data(), ab.data()};
        for (int m = 0; m < kMoments; ++m) {
            HorizontalFilter(sources[m], ring_row(m, y), width, x_begin, x_end, valid_x, wx, g);
        }
    };

    double ssim_sum = 0;
    int filtered = 0;  // rows [0, filtered) have gone through filter_row
    for (int y = 0; y < height; ++y) {
        const int need = std::min(height, y + kSsimRadius + 1);
        while (filtered < need) filter_row(filtered++);
        if (y < y_begin || y >= y_end) continue;
        // Vertical pass, a whole row at a time (vectorises): weighted sum of the window's rows.
        const double* wk = &wy[static_cast<std::size_t>(y) * kSsimTaps];
        const int k0 = std::max(0, kSsimRadius - y);
        const int k1 = std::min(kSsimTaps, height - y + kSsimRadius);
        std::fill(acc.begin(), acc.end(), 0.0);
        double* mu_a = acc.data();
        double* mu_b = mu_a + w;
        double* ea2 = mu_b + w;
        double* eb2 = ea2 + w;
        double* eab = eb2 + w;
        for (int k = k0; k < k1; ++k) {
            const int r = y + k - kSsimRadius;
            const double wt = wk[k];
            const double* h0 = ring_row(0, r);
            const double* h1 = ring_row(1, r);
            const double* h2 = ring_row(2, r);
            const double* h3 = ring_row(3, r);
            const double* h4 = ring_row(4, r);
            for (int x = x_begin; x < x_end; ++x) {
                mu_a[x] += wt * h0[x];
                mu_b[x] += wt * h1[x];
                ea2[x] += wt * h2[x];
                eb2[x] += wt * h3[x];
                eab[x] += wt * h4[x];
            }
        }
        double row_sum = 0;
        for (int x = x_begin; x < x_end; ++x) {
            const double ma = mu_a[x], mb = mu_b[x];
            const double var_a = ea2[x] - ma * ma;
            const double var_b = eb2[x] - mb * mb;
            const double cov = eab[x] - ma * mb;
            row_sum += ((2 * ma * mb + kSsimC1) * (2 * cov + kSsimC2)) /
                       ((ma * ma + mb * mb + kSsimC1) * (var_a + var_b + kSsimC2));
        }
        ssim_sum += row_sum;
    }

    const double n = 3.0 * static_cast<double>(width) * static_cast<double>(height);
    const double positions =
        static_cast<double>(x_end - x_begin) * static_cast<double>(y_end - y_begin);
    ImageDiff diff;
    const double mse = sum_sq / n;
    diff.psnr_db =
        mse == 0 ? std::numeric_limits<double>::infinity() : 10.0 * std::log10(255.0 * 255.0 / mse);
    diff.rmse = std::sqrt(mse);
    diff.mean_abs_error = sum_abs / n;
    diff.max_abs_error =
        static_cast<int>(round_max_error ? std::lround(max_abs) : static_cast<long>(max_abs));
    diff.ssim = ssim_sum / positions;
    return diff;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

void CheckImageSize(int width, int height, const char* what) {
    if (!SizeInBounds(width, height)) {
        Fail(ErrorCode::kInvalidArgument,
             std::string(what) + ": image size " + std::to_string(width) + " x " +
                 std::to_string(height) + " is outside 1.." + std::to_string(kMaxImageDimension) +
                 " pixels per side.");
    }
}

Image::Image(int w, int h) {
    CheckImageSize(w, h, "Image");
    width = w;
    height = h;
    rgba.assign(Bytes4(w, h), 0);
}

void Image::Fill(std::uint8_t r, std::uint8_t g, std::uint8_t b, std::uint8_t a) {
    for (std::size_t i = 0; i + 3 < rgba.size(); i += 4) {
        rgba[i] = r;
        rgba[i + 1] = g;
        rgba[i + 2] = b;
        rgba[i + 3] = a;
    }
}

bool Image::Valid() const {
    return SizeInBounds(width, height) && rgba.size() == Bytes4(width, height);
}

ImageF::ImageF(int w, int h) {
    CheckImageSize(w, h, "ImageF");
    width = w;
    height = h;
    rgba.assign(Bytes4(w, h), 0.0f);
}

bool ImageF::Valid() const {
    return SizeInBounds(width, height) && rgba.size() == Bytes4(width, height);
}

// ---------------------------------------------------------------------------------------------

std::vector<std::uint8_t> EncodePng(const Image& img, bool with_alpha) {
    CheckImage(img, "EncodePng");
    SpngCtx ctx(spng_ctx_new(SPNG_CTX_ENCODER));
    if (!ctx) Fail(ErrorCode::kResourceExhausted, "EncodePng: out of memory.");

    spng_ihdr ihdr{};
    ihdr.width = static_cast<std::uint32_t>(img.width);
    ihdr.height = static_cast<std::uint32_t>(img.height);
    ihdr.bit_depth = 8;
    ihdr.color_type = with_alpha ? SPNG_COLOR_TYPE_TRUECOLOR_ALPHA : SPNG_COLOR_TYPE_TRUECOLOR;
    int err = spng_set_ihdr(ctx.get(), &ihdr);
    if (!err) err = spng_set_option(ctx.get(), SPNG_ENCODE_TO_BUFFER, 1);
    if (!err) err = spng_set_option(ctx.get(), SPNG_IMG_COMPRESSION_LEVEL, kPngCompressionLevel);
    if (!err) err = spng_set_option(ctx.get(), SPNG_FILTER_CHOICE, kPngFilterChoice);
    if (!err) err = spng_set_option(ctx.get(), SPNG_IMG_COMPRESSION_STRATEGY, kPngStrategyRle);
    if (err) FailSpngEncode(err);

    // Rows go in one at a time so that RGB output needs one packed row, not a copy of the image.
    err = spng_encode_image(ctx.get(), nullptr, 0, SPNG_FMT_PNG,
                            SPNG_ENCODE_PROGRESSIVE | SPNG_ENCODE_FINALIZE);
    if (err) FailSpngEncode(err);
    const std::size_t w = static_cast<std::size_t>(img.width);
    std::vector<std::uint8_t> packed(with_alpha ? 0 : w * 3);
    for (int y = 0; y < img.height; ++y) {
        const std::uint8_t* src = img.Row(y);
        const void* row = src;
        std::size_t len = w * 4;
        if (!with_alpha) {
            std::uint8_t* dst = packed.data();
            for (std::size_t x = 0; x < w; ++x) {
                dst[x * 3] = src[x * 4];
                dst[x * 3 + 1] = src[x * 4 + 1];
                dst[x * 3 + 2] = src[x * 4 + 2];
            }
            row = dst;
            len = w * 3;
        }
        err = spng_encode_row(ctx.get(), row, len);
        // The last row returns SPNG_EOI: the image is complete (and finalised).
        if (err == SPNG_EOI && y == img.height - 1) break;
        if (err) FailSpngEncode(err);
    }

    std::size_t png_size = 0;
    err = 0;
    void* png = spng_get_png_buffer(ctx.get(), &png_size, &err);
    if (!png || err) FailSpngEncode(err ? err : SPNG_EINTERNAL);
    const auto* bytes = static_cast<const std::uint8_t*>(png);
    std::vector<std::uint8_t> out(bytes, bytes + png_size);
    std::free(png);
    return out;
}

Image DecodePng(const std::uint8_t* data, std::size_t size) {
    if (!data || size == 0) FailPngData("no data.");
    SpngCtx ctx(spng_ctx_new(0));
    if (!ctx) Fail(ErrorCode::kResourceExhausted, "DecodePng: out of memory.");
    // Ancillary chunks (text, ICC profiles) are bounded too; the caches hold decompressed text.
    int err = spng_set_image_limits(ctx.get(), kMaxImageDimension, kMaxImageDimension);
    if (!err) err = spng_set_chunk_limits(ctx.get(), 16u << 20, 64u << 20);
    if (!err) err = spng_set_png_buffer(ctx.get(), data, size);
    if (err) Fail(ErrorCode::kInternal, std::string("DecodePng: ") + spng_strerror(err) + ".");

    spng_ihdr ihdr{};
    err = spng_get_ihdr(ctx.get(), &ihdr);
    if (err == SPNG_EUSER_WIDTH || err == SPNG_EUSER_HEIGHT) {
        FailPngData("the image is larger than " + std::to_string(kMaxImageDimension) +
                    " pixels per side.");
    }
    if (err) FailPngData(std::string("the header is invalid (") + spng_strerror(err) + ").");
    const int width = static_cast<int>(ihdr.width), height = static_cast<int>(ihdr.height);
    CheckImageSize(width, height, "PNG data");

    // Refuse a header claiming more scanline bytes than the compressed data could produce.
    const std::uint64_t bits_per_pixel = PngChannels(ihdr.color_type) * ihdr.bit_depth;
    const std::uint64_t raw_bytes =
        static_cast<std::uint64_t>(height) *
        (1 + (static_cast<std::uint64_t>(width) * bits_per_pixel + 7) / 8);
    if (bits_per_pixel == 0 || raw_bytes > kMaxDeflateRatio * size + 1024) {
        FailPngData("the header claims " + std::to_string(width) + " x " + std::to_string(height) +
                    " pixels, more than " + std::to_string(size) + " bytes can hold.");
    }

    std::size_t out_size = 0;
    err = spng_decoded_image_size(ctx.get(), SPNG_FMT_RGBA8, &out_size);
    if (err || out_size != Bytes4(width, height)) {
        FailPngData(std::string("the image cannot be decoded to RGBA (") +
                    spng_strerror(err ? err : SPNG_EFMT) + ").");
    }
    Image img(width, height);
    err = spng_decode_image(ctx.get(), img.rgba.data(), img.rgba.size(), SPNG_FMT_RGBA8,
                            SPNG_DECODE_TRNS);
    if (err)
        FailPngData(std::string("the data is corrupt or truncated (") + spng_strerror(err) + ").");
    // Read on to IEND: a file cut after its image data is still a truncated file.
    err = spng_decode_chunks(ctx.get());
    if (err) {
        FailPngData(std::string("the data after the image is corrupt or truncated (") +
                    spng_strerror(err) + ").");
    }
    return img;
}

// ---------------------------------------------------------------------------------------------

std::vector<std::uint8_t> EncodeJpeg(const Image& img, int quality) {
    CheckImage(img, "EncodeJpeg");
    if (quality < 1 || quality > 100) {
        Fail(ErrorCode::kInvalidArgument,
             "EncodeJpeg: quality " + std::to_string(quality) + " is outside 1..100.");
    }
    thread_local JpegCompressor tj;
    if (!tj.handle) {
        tj.handle = tjInitCompress();
        if (!tj.handle) Fail(ErrorCode::kInternal, "EncodeJpeg: TurboJPEG cannot be initialised.");
    }
    const int subsamp = quality >= 90 ? TJSAMP_444 : TJSAMP_420;
    // The worst-case size, so TurboJPEG never has to reallocate (TJFLAG_NOREALLOC).
    const unsigned long needed = tjBufSize(img.width, img.height, subsamp);
    if (needed == static_cast<unsigned long>(-1) || needed > static_cast<unsigned long>(INT_MAX)) {
        Fail(ErrorCode::kResourceExhausted,
             "EncodeJpeg: the image is too large for a JPEG buffer.");
    }
    if (tj.capacity < needed) {
        if (tj.buffer) tjFree(tj.buffer);
        tj.capacity = 0;
        tj.buffer = tjAlloc(static_cast<int>(needed));
        if (!tj.buffer) Fail(ErrorCode::kResourceExhausted, "EncodeJpeg: out of memory.");
        tj.capacity = needed;
    }
    unsigned long jpeg_size = tj.capacity;
    const int rc =
        tjCompress2(tj.handle, img.rgba.data(), img.width, img.width * 4, img.height, TJPF_RGBA,
                    &tj.buffer, &jpeg_size, subsamp, quality, TJFLAG_NOREALLOC);
    std::vector<std::uint8_t> out;
    std::string error;
    if (rc == 0) {
        out.assign(tj.buffer, tj.buffer + jpeg_size);
    } else {
        error = tjGetErrorStr2(tj.handle);
        tj.ResetHandle();
    }
    if (tj.capacity > kMaxCachedJpegBuffer) {  // do not keep a huge buffer per thread
        tjFree(tj.buffer);
        tj.buffer = nullptr;
        tj.capacity = 0;
    }
    if (rc != 0) Fail(ErrorCode::kInternal, "EncodeJpeg: TurboJPEG failed (" + error + ").");
    return out;
}

Image DecodeJpeg(const std::uint8_t* data, std::size_t size) {
    if (!data || size == 0) Fail(ErrorCode::kInvalidArgument, "JPEG data: no data.");
    if (size > std::numeric_limits<unsigned long>::max() / 2) {
        Fail(ErrorCode::kInvalidArgument, "JPEG data: the data is too large.");
    }
    thread_local JpegDecompressor tj;
    if (!tj.handle) {
        tj.handle = tjInitDecompress();
        if (!tj.handle) Fail(ErrorCode::kInternal, "DecodeJpeg: TurboJPEG cannot be initialised.");
    }
    int width = 0, height = 0, subsamp = 0, colorspace = 0;
    if (tjDecompressHeader3(tj.handle, data, static_cast<unsigned long>(size), &width, &height,
                            &subsamp, &colorspace) != 0) {
        const std::string why = tjGetErrorStr2(tj.handle);
        tj.Reset();
        Fail(ErrorCode::kInvalidArgument, "JPEG data: the header is invalid (" + why + ").");
    }
    CheckImageSize(width, height, "JPEG data");
    const std::uint64_t pixels =
        static_cast<std::uint64_t>(width) * static_cast<std::uint64_t>(height);
    if (pixels > kMaxJpegPixelsPerByte * size + 65536) {
        Fail(ErrorCode::kInvalidArgument, "JPEG data: the header claims " + std::to_string(width) +
                                              " x " + std::to_string(height) +
                                              " pixels, more than " + std::to_string(size) +
                                              " bytes can hold.");
    }
    Image img(width, height);
    // Warnings (premature end of data, corrupt segments) are errors; progressive scans limited.
    if (tjDecompress2(tj.handle, data, static_cast<unsigned long>(size), img.rgba.data(), width,
                      width * 4, height, TJPF_RGBA,
                      TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS) != 0) {
        const std::string why = tjGetErrorStr2(tj.handle);
        tj.Reset();
        Fail(ErrorCode::kInvalidArgument,
             "JPEG data: the data is corrupt or truncated (" + why + ").");
    }
    return img;
}

// ---------------------------------------------------------------------------------------------

void WriteFile(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
    if (path.filename().empty()) {
        Fail(ErrorCode::kInvalidArgument, path.string() + ": the path names no file.");
    }
    if (!fs::is_directory(parent, ec)) {
        Fail(ErrorCode::kNotFound, path.string() + ": the folder does not exist.");
    }
    if (fs::is_directory(path, ec)) {
        Fail(ErrorCode::kInvalidArgument, path.string() + ": is a folder, not a file.");
    }
    static std::atomic<unsigned> counter{0};
    fs::path tmp = path;
    tmp += ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) {
            Fail(ErrorCode::kInvalidArgument,
                 path.string() + ": the file cannot be created (permissions?).");
        }
        out.write(reinterpret_cast<const char*>(bytes.data()),
                  static_cast<std::streamsize>(bytes.size()));
        out.close();  // flushes; a failure here is a failed write too
        if (!out) {
            fs::remove(tmp, ec);
            Fail(ErrorCode::kResourceExhausted,
                 path.string() + ": the file could not be written completely (disk full?).");
        }
    }
    fs::rename(tmp, path, ec);
    if (ec) {
        std::error_code ignored;
        fs::remove(tmp, ignored);
        Fail(ErrorCode::kInvalidArgument,
             path.string() + ": the file cannot be replaced (" + ec.message() + ").");
    }
}

// ---------------------------------------------------------------------------------------------

Image ResizeBilinear(const Image& src, int width, int height) {
    CheckImage(src, "ResizeBilinear source");
    CheckImageSize(width, height, "ResizeBilinear target");
    Image dst(width, height);

    // Source coordinate of each target column: first tap, second tap, weight of the second.
    struct Tap {
        int i0, i1;
        float t;
    };
    auto taps = [](int src_n, int dst_n) {
        std::vector<Tap> out(static_cast<std::size_t>(dst_n));
        const double scale = static_cast<double>(src_n) / dst_n;
        for (int i = 0; i < dst_n; ++i) {
            double s = (i + 0.5) * scale - 0.5;
            s = std::clamp(s, 0.0, static_cast<double>(src_n - 1));
            const int i0 = std::min(static_cast<int>(s), src_n - 1);
            out[static_cast<std::size_t>(i)] = {i0, std::min(i0 + 1, src_n - 1),
                                                static_cast<float>(s - i0)};
        }
        return out;
    };
    const std::vector<Tap> tx = taps(src.width, width);
    const std::vector<Tap> ty = taps(src.height, height);

    // Horizontally resampled source rows, cached in the slot of their parity: a target row reads
    // rows i0 and i0 + 1 (or i0 twice at the edge), which never share a slot, and target rows
    // walk the source rows in order, so each source row is resampled about once.
    const std::size_t row_values = static_cast<std::size_t>(width) * 4;
    std::vector<float> cache(2 * row_values);
    std::array<int, 2> cached_row = {-1, -1};
    auto horizontal = [&](int sy) -> const float* {
        const int slot = sy & 1;
        float* out = cache.data() + static_cast<std::size_t>(slot) * row_values;
        if (cached_row[slot] == sy) return out;
        cached_row[slot] = sy;
        const std::uint8_t* row = src.Row(sy);
        for (int x = 0; x < width; ++x) {
            const Tap& t = tx[static_cast<std::size_t>(x)];
            const std::uint8_t* p0 = row + static_cast<std::size_t>(t.i0) * 4;
            const std::uint8_t* p1 = row + static_cast<std::size_t>(t.i1) * 4;
            float* o = out + static_cast<std::size_t>(x) * 4;
            for (int c = 0; c < 4; ++c) {
                const float a = p0[c], b = p1[c];
                o[c] = a + (b - a) * t.t;
            }
        }
        return out;
    };

    for (int y = 0; y < height; ++y) {
        const Tap& t = ty[static_cast<std::size_t>(y)];
        const float* r0 = horizontal(t.i0);
        const float* r1 = horizontal(t.i1);
        std::uint8_t* out = dst.Row(y);
        for (std::size_t i = 0; i < row_values; ++i) {
            const float v = r0[i] + (r1[i] - r0[i]) * t.t;
            out[i] = static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f) + 0.5f);
        }
    }
    return dst;
}

Image ToImage(const ImageF& f) {
    CheckImage(f, "ToImage");
    Image img(f.width, f.height);
    const std::size_t n = f.rgba.size();
    for (std::size_t i = 0; i < n; ++i) {
        const float v = f.rgba[i];
        std::uint8_t q = 0;
        if (v >= 1.0f) {
            q = 255;
        } else if (v > 0.0f) {  // false for NaN
            q = static_cast<std::uint8_t>(v * 255.0f + 0.5f);
        }
        img.rgba[i] = q;
    }
    return img;
}

// ---------------------------------------------------------------------------------------------

ImageDiff CompareImages(const Image& a, const Image& b) {
    CheckImage(a, "CompareImages");
    CheckImage(b, "CompareImages");
    if (a.width != b.width || a.height != b.height) {
        Fail(ErrorCode::kInvalidArgument,
             "CompareImages: the images differ in size (" + std::to_string(a.width) + " x " +
                 std::to_string(a.height) + " and " + std::to_string(b.width) + " x " +
                 std::to_string(b.height) + ").");
    }
    auto row_rgb = [&](int which, int y, double* out) {
        const std::uint8_t* row = (which == 0 ? a : b).Row(y);
        for (int x = 0; x < a.width; ++x) {
            out[x * 3] = row[x * 4];
            out[x * 3 + 1] = row[x * 4 + 1];
            out[x * 3 + 2] = row[x * 4 + 2];
        }
    };
    return Compare(a.width, a.height, row_rgb, false);
}

ImageDiff CompareImagesF(const ImageF& a, const ImageF& b) {
    CheckImage(a, "CompareImagesF");
    CheckImage(b, "CompareImagesF");
    if (a.width != b.width || a.height != b.height) {
        Fail(ErrorCode::kInvalidArgument,
             "CompareImagesF: the images differ in size (" + std::to_string(a.width) + " x " +
                 std::to_string(a.height) + " and " + std::to_string(b.width) + " x " +
                 std::to_string(b.height) + ").");
    }
    for (const ImageF* img : {&a, &b}) {
        for (std::size_t i = 0; i < img->rgba.size(); i += 4) {
            if (!std::isfinite(img->rgba[i]) || !std::isfinite(img->rgba[i + 1]) ||
                !std::isfinite(img->rgba[i + 2])) {
                Fail(ErrorCode::kInvalidArgument,
                     "CompareImagesF: the images hold a value that is not finite (NaN or "
                     "infinity).");
            }
        }
    }
    auto row_rgb = [&](int which, int y, double* out) {
        const ImageF& img = which == 0 ? a : b;
        const float* row = img.Pixel(0, y);
        for (int x = 0; x < img.width; ++x) {
            out[x * 3] = 255.0 * row[x * 4];
            out[x * 3 + 1] = 255.0 * row[x * 4 + 1];
            out[x * 3 + 2] = 255.0 * row[x * 4 + 2];
        }
    };
    return Compare(a.width, a.height, row_rgb, true);
}

double PercentileError(const Image& a, const Image& b, double p) {
    std::vector<std::uint64_t> hist(256, 0);
    const std::size_t n = std::min(a.PixelCount(), b.PixelCount());
    for (std::size_t i = 0; i < n; ++i) {
        int m = 0;
        for (int c = 0; c < 3; ++c)
            m = std::max(m, std::abs(a.rgba[i * 4 + c] - b.rgba[i * 4 + c]));
        ++hist[static_cast<std::size_t>(m)];
    }
    const double target = p * static_cast<double>(n);
    double acc = 0;
    for (int e = 0; e < 256; ++e) {
        acc += static_cast<double>(hist[static_cast<std::size_t>(e)]);
        if (acc >= target) return e;
    }
    return 255;
}

}  // namespace surlens
