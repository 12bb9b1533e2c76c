// A folder of 2-D slices (PNG via libspng, JPEG via TurboJPEG, TIFF via libtiff) stacked into a
// volume in natural sort order (slice2 before slice10, case-insensitive).
//
// Slices must all have the same size and sample type: 8-bit (u8), 16-bit (u16, or i16 for signed
// TIFF) or 32-bit (TIFF u32/i32/f32) greyscale. Colour slices are converted to luminance with
// Rec. 601 weights (Y = 0.299 R + 0.587 G + 0.114 B, exact for grey stored as RGB) and a warning:
// slices exported from viewers are often greyscale saved as RGB, and refusing them helps no one.
// Alpha channels are dropped with a warning. Files of other extensions and hidden files (".name",
// e.g. macOS "._slice1.png") are ignored. Geometry: identity axes, origin 0, spacing from
// StackOptions; row 0 of each image is j = 0, slice n is k = n.
#include <spng.h>
#include <tiffio.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kMaxFolderEntries = 1u << 20;
constexpr std::uint64_t kMaxCompressedSlice = 2ull << 30;  // bytes of one JPEG file

enum class Kind { kNone, kPng, kJpeg, kTiff };

Kind KindOf(const fs::path& p) {
    const std::string name = p.filename().string();
    if (name.empty() || name[0] == '.') return Kind::kNone;
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext == ".png") return Kind::kPng;
    if (ext == ".jpg" || ext == ".jpeg") return Kind::kJpeg;
    if (ext == ".tif" || ext == ".tiff") return Kind::kTiff;
    return Kind::kNone;
}

const char* KindName(Kind k) {
    switch (k) {
        case Kind::kPng:
            return "PNG";
        case Kind::kJpeg:
            return "JPEG";
        case Kind::kTiff:
            return "TIFF";
        case Kind::kNone:
            break;
    }
    return "?";
}

bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// Natural order: digit runs compare by value, other characters case-insensitively.
int NaturalCompare(const std::string& a, const std::string& b) {
    std::size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        if (IsDigit(a[i]) && IsDigit(b[j])) {
            std::size_t si = i, sj = j;
            while (si < a.size() && a[si] == '0') ++si;
            while (sj < b.size() && b[sj] == '0') ++sj;
            std::size_t ei = si, ej = sj;
            while (ei < a.size() && IsDigit(a[ei])) ++ei;
            while (ej < b.size() && IsDigit(b[ej])) ++ej;
            if (ei - si != ej - sj) return ei - si < ej - sj ? -1 : 1;
            const int c = a.compare(si, ei - si, b, sj, ej - sj);
            if (c != 0) return c < 0 ? -1 : 1;
            i = ei;
            j = ej;
            continue;
        }
        const int ca = std::tolower(static_cast<unsigned char>(a[i]));
        const int cb = std::tolower(static_cast<unsigned char>(b[j]));
        if (ca != cb) return ca < cb ? -1 : 1;
        ++i;
        ++j;
    }
    const std::size_t ra = a.size() - i, rb = b.size() - j;
    if (ra != rb) return ra < rb ? -1 : 1;
    return a.compare(b) < 0 ? -1 : (a == b ? 0 : 1);
}

struct SliceInfo {
    std::int64_t width = 0;
    std::int64_t height = 0;
    ScalarType type = ScalarType::kU8;
    bool colour = false;
    bool alpha = false;
};

[[noreturn]] void Bad(const std::string& file, const std::string& what) {
    Fail(ErrorCode::kInvalidArgument, file + ": " + what);
}

std::uint64_t FileBytes(const fs::path& path, const std::string& name) {
    std::error_code ec;
    const std::uint64_t size = fs::file_size(path, ec);
    if (ec) Bad(name, "the file cannot be read.");
    return size;
}

// A header may claim any size within the limits; the volume is allocated from the headers before
// any slice is decoded, so a header whose image cannot fit in its file is refused first: a file
// of `file_bytes` holds at most `per_byte` units (bytes of raw samples, or pixels) per byte of its
// codec's stream (deflate: 1032; a Huffman-coded JPEG block costs at least one bit, so 512 pixels
// per byte), with room for headers.
void CheckClaim(const std::string& name, std::int64_t width, std::int64_t height,
                std::uint64_t claimed, std::uint64_t file_bytes, std::uint64_t per_byte,
                const char* codec) {
    if (claimed / per_byte <= file_bytes + 4096) return;
    Bad(name, "the header claims a " + std::to_string(width) + "x" + std::to_string(height) +
                  " image, more than a file of " + std::to_string(file_bytes) + " bytes can hold " +
                  codec + ": the file is truncated or corrupt.");
}

// Whether a JPEG stream's frame is arithmetic-coded (SOF9-11, SOF13-15), whose blocks can cost
// far less than a bit each.
bool ArithmeticJpeg(const std::vector<unsigned char>& b) {
    std::size_t i = 2;  // after SOI
    while (i + 4 <= b.size()) {
        if (b[i] != 0xFF) return false;
        const unsigned char m = b[i + 1];
        if (m == 0xFF) {
            ++i;
            continue;
        }
        if (m == 0xC9 || m == 0xCA || m == 0xCB || m == 0xCD || m == 0xCE || m == 0xCF) return true;
        if ((m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) || m == 0xDA) {
            return false;  // a Huffman frame, or a scan before any frame
        }
        if (m == 0x01 || (m >= 0xD0 && m <= 0xD8)) {
            i += 2;
            continue;
        }
        i += 2 + ((static_cast<std::size_t>(b[i + 2]) << 8) | b[i + 3]);
    }
    return false;
}

// Bytes of raw samples, filter bytes included, of a PNG image as its header describes it.
std::uint64_t PngRawBytes(const spng_ihdr& h) {
    std::uint64_t channels = 1;
    if (h.color_type == SPNG_COLOR_TYPE_TRUECOLOR) channels = 3;
    if (h.color_type == SPNG_COLOR_TYPE_GRAYSCALE_ALPHA) channels = 2;
    if (h.color_type == SPNG_COLOR_TYPE_TRUECOLOR_ALPHA) channels = 4;
    const std::uint64_t row_bits = std::uint64_t{h.width} * channels * h.bit_depth;
    return std::uint64_t{h.height} * ((row_bits + 7) / 8 + 1);
}

// The most raw bytes one byte of a TIFF strip can expand to, by compression.
std::uint64_t TiffBytesPerByte(std::uint16_t compression) {
    switch (compression) {
        case COMPRESSION_NONE:
            return 1;
        case COMPRESSION_PACKBITS:
            return 64;  // a 2-byte run of 128
        case COMPRESSION_LZW:
            return 2731;  // a 12-bit code of up to 4096 bytes
        case COMPRESSION_ADOBE_DEFLATE:
        case COMPRESSION_DEFLATE:
            return 1032;
        default:
            return 4096;  // other codecs: a generous bound that still stops a tiny file's claim
    }
}

template <typename T>
T Luma(T r, T g, T b) {
    const std::uint64_t y = (299ull * r + 587ull * g + 114ull * b + 500ull) / 1000ull;
    return static_cast<T>(y);
}

// A C library's handle, freed by `Free` when its owner is destroyed: also when the owner's
// constructor throws after taking it (a bad header), which a destructor of the owner would not do.
template <typename T, typename Free>
class Owned {
  public:
    Owned() = default;
    Owned(const Owned&) = delete;
    Owned& operator=(const Owned&) = delete;
    ~Owned() {
        if (p_) Free{}(p_);
    }
    Owned& operator=(T* p) {
        if (p_) Free{}(p_);
        p_ = p;
        return *this;
    }
    operator T*() const { return p_; }

  private:
    T* p_ = nullptr;
};

struct CloseFile {
    void operator()(std::FILE* f) const { std::fclose(f); }
};
struct FreeSpng {
    void operator()(spng_ctx* c) const { spng_ctx_free(c); }
};
struct DestroyTurboJpeg {
    void operator()(void* h) const { tjDestroy(h); }
};
struct CloseTiff {
    void operator()(TIFF* t) const { TIFFClose(t); }
};

// ---- PNG ---------------------------------------------------------------------------------------

class Png {
  public:
    Png(const fs::path& path, const std::string& name, const ReadLimits& limits) : name_(name) {
        file_ = std::fopen(path.c_str(), "rb");
        if (!file_) Bad(name, "the file cannot be opened.");
        ctx_ = spng_ctx_new(0);
        if (!ctx_) Fail(ErrorCode::kInternal, name + ": libspng could not start.");
        const auto lim = static_cast<std::uint32_t>(
            std::min<std::int64_t>(limits.max_dim, std::numeric_limits<std::int32_t>::max()));
        spng_set_image_limits(ctx_, lim, lim);
        spng_set_chunk_limits(ctx_, 64u << 20, 64u << 20);
        Check(spng_set_png_file(ctx_, file_));
        Check(spng_get_ihdr(ctx_, &ihdr_));
        CheckClaim(name, ihdr_.width, ihdr_.height, PngRawBytes(ihdr_), FileBytes(path, name), 1032,
                   "as deflate");
    }
    Png(const Png&) = delete;
    Png& operator=(const Png&) = delete;

    SliceInfo Info() const {
        SliceInfo s;
        s.width = ihdr_.width;
        s.height = ihdr_.height;
        s.type = ihdr_.bit_depth == 16 ? ScalarType::kU16 : ScalarType::kU8;
        s.colour = ihdr_.color_type == SPNG_COLOR_TYPE_TRUECOLOR ||
                   ihdr_.color_type == SPNG_COLOR_TYPE_TRUECOLOR_ALPHA ||
                   ihdr_.color_type == SPNG_COLOR_TYPE_INDEXED;
        s.alpha = ihdr_.color_type == SPNG_COLOR_TYPE_GRAYSCALE_ALPHA ||
                  ihdr_.color_type == SPNG_COLOR_TYPE_TRUECOLOR_ALPHA;
        return s;
    }

    // Decodes into dst: width * height samples of Info().type.
    void Decode(std::uint8_t* dst) {
        const SliceInfo s = Info();
        const std::size_t pixels =
            static_cast<std::size_t>(s.width) * static_cast<std::size_t>(s.height);
        const bool wide = s.type == ScalarType::kU16;
        int fmt = SPNG_FMT_PNG;
        std::size_t channels = 1;
        if (s.colour) {
            fmt = wide ? SPNG_FMT_RGBA16 : SPNG_FMT_RGB8;
            channels = wide ? 4 : 3;
        } else if (s.alpha) {
            channels = 2;  // native grey + alpha
        } else if (ihdr_.bit_depth < 8) {
            fmt = SPNG_FMT_G8;
        }
        std::size_t size = 0;
        Check(spng_decoded_image_size(ctx_, fmt, &size));
        const std::size_t elem = wide ? 2 : 1;
        if (size != pixels * channels * elem)
            Bad(name_, "libspng reported an unexpected image size.");
        if (channels == 1) {
            Check(spng_decode_image(ctx_, dst, size, fmt, 0));
            return;
        }
        std::vector<std::uint8_t> buf(size);
        Check(spng_decode_image(ctx_, buf.data(), size, fmt, 0));
        if (wide) {
            std::vector<std::uint16_t> v(pixels * channels);
            std::memcpy(v.data(), buf.data(), size);
            auto* out = reinterpret_cast<std::uint16_t*>(dst);
            for (std::size_t p = 0; p < pixels; ++p) {
                const std::uint16_t* px = v.data() + p * channels;
                const std::uint16_t y = s.colour ? Luma<std::uint16_t>(px[0], px[1], px[2]) : px[0];
                std::memcpy(out + p, &y, 2);
            }
        } else {
            for (std::size_t p = 0; p < pixels; ++p) {
                const std::uint8_t* px = buf.data() + p * channels;
                dst[p] = s.colour ? Luma<std::uint8_t>(px[0], px[1], px[2]) : px[0];
            }
        }
    }

  private:
    void Check(int rc) const {
        if (rc != 0)
            Bad(name_, std::string("the PNG image cannot be read (") + spng_strerror(rc) + ").");
    }
    std::string name_;
    Owned<std::FILE, CloseFile> file_;  // declared first: the context reads it until it is freed
    Owned<spng_ctx, FreeSpng> ctx_;
    spng_ihdr ihdr_{};
};

// ---- JPEG --------------------------------------------------------------------------------------

class Jpeg {
  public:
    Jpeg(const fs::path& path, const std::string& name, const ReadLimits& limits) : name_(name) {
        const std::uint64_t size = FileBytes(path, name);
        if (size > kMaxCompressedSlice) Bad(name, "the JPEG file is larger than 2 GiB.");
        if (size < 4) Bad(name, "the JPEG file is truncated.");
        bytes_.resize(static_cast<std::size_t>(size));
        std::FILE* f = std::fopen(path.c_str(), "rb");
        if (!f) Bad(name, "the file cannot be opened.");
        const std::size_t got = std::fread(bytes_.data(), 1, bytes_.size(), f);
        std::fclose(f);
        if (got != bytes_.size()) Bad(name, "the file cannot be read.");
        tj_ = tjInitDecompress();
        if (!tj_) Fail(ErrorCode::kInternal, name + ": TurboJPEG could not start.");
        int w = 0, h = 0, subsamp = 0, cs = 0;
        if (tjDecompressHeader3(tj_, bytes_.data(), static_cast<unsigned long>(bytes_.size()), &w,
                                &h, &subsamp, &cs) != 0) {
            Error("the JPEG header cannot be read");
        }
        if (w < 1 || h < 1 || w > limits.max_dim || h > limits.max_dim) {
            Bad(name, "the JPEG image is " + std::to_string(w) + "x" + std::to_string(h) +
                          ", outside the allowed size.");
        }
        if (cs == TJCS_CMYK || cs == TJCS_YCCK) Bad(name, "CMYK JPEG images are not supported.");
        const bool arithmetic = ArithmeticJpeg(bytes_);
        CheckClaim(name, w, h, static_cast<std::uint64_t>(w) * static_cast<std::uint64_t>(h), size,
                   arithmetic ? 32768 : 512,
                   arithmetic ? "as arithmetic-coded JPEG" : "as Huffman-coded JPEG");
        info_.width = w;
        info_.height = h;
        info_.colour = cs != TJCS_GRAY;
    }
    Jpeg(const Jpeg&) = delete;
    Jpeg& operator=(const Jpeg&) = delete;
    SliceInfo Info() const { return info_; }
    // Colour JPEGs decode straight to luminance: TJPF_GRAY keeps the Y channel (Rec. 601).
    void Decode(std::uint8_t* dst) {
        if (tjDecompress2(tj_, bytes_.data(), static_cast<unsigned long>(bytes_.size()), dst,
                          static_cast<int>(info_.width), 0, static_cast<int>(info_.height),
                          TJPF_GRAY, TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS) != 0) {
            Error("the JPEG image is corrupt or truncated");
        }
    }

  private:
    [[noreturn]] void Error(const char* what) {
        const char* msg = tjGetErrorStr2(tj_);
        Bad(name_, std::string(what) + " (" + (msg ? msg : "") + ").");
    }
    std::string name_;
    std::vector<unsigned char> bytes_;
    Owned<void, DestroyTurboJpeg> tj_;
    SliceInfo info_;
};

// ---- TIFF --------------------------------------------------------------------------------------

int TiffError(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
    auto* msg = static_cast<std::string*>(user);
    if (msg->empty()) {
        char buf[512];
        std::vsnprintf(buf, sizeof(buf), fmt, ap);
        *msg = (module ? std::string(module) + ": " : std::string()) + buf;
    }
    return 1;  // handled: keep libtiff from printing
}

int TiffWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

class Tiff {
  public:
    Tiff(const fs::path& path, const std::string& name, const ReadLimits& limits) : name_(name) {
        TIFFOpenOptions* opts = TIFFOpenOptionsAlloc();
        if (!opts) Fail(ErrorCode::kInternal, name + ": libtiff could not start.");
        TIFFOpenOptionsSetErrorHandlerExtR(opts, TiffError, &error_);
        TIFFOpenOptionsSetWarningHandlerExtR(opts, TiffWarning, nullptr);
        TIFFOpenOptionsSetMaxSingleMemAlloc(opts, 1 << 30);
        tif_ = TIFFOpenExt(path.c_str(), "r", opts);
        TIFFOpenOptionsFree(opts);
        if (!tif_) Failed("the file is not a readable TIFF image");
        std::uint32_t w = 0, h = 0;
        std::uint16_t bps = 1, spp = 1, fmt = SAMPLEFORMAT_UINT, photo = PHOTOMETRIC_MINISBLACK,
                      planar = PLANARCONFIG_CONTIG;
        if (!TIFFGetField(tif_, TIFFTAG_IMAGEWIDTH, &w) ||
            !TIFFGetField(tif_, TIFFTAG_IMAGELENGTH, &h)) {
            Failed("the TIFF image has no width or height");
        }
        TIFFGetFieldDefaulted(tif_, TIFFTAG_BITSPERSAMPLE, &bps);
        TIFFGetFieldDefaulted(tif_, TIFFTAG_SAMPLESPERPIXEL, &spp);
        TIFFGetFieldDefaulted(tif_, TIFFTAG_SAMPLEFORMAT, &fmt);
        TIFFGetFieldDefaulted(tif_, TIFFTAG_PLANARCONFIG, &planar);
        if (!TIFFGetField(tif_, TIFFTAG_PHOTOMETRIC, &photo)) photo = PHOTOMETRIC_MINISBLACK;
        if (w < 1 || h < 1 || w > limits.max_dim || h > limits.max_dim) {
            Bad(name, "the TIFF image is " + std::to_string(w) + "x" + std::to_string(h) +
                          ", outside the allowed size.");
        }
        std::uint16_t compression = COMPRESSION_NONE;
        TIFFGetFieldDefaulted(tif_, TIFFTAG_COMPRESSION, &compression);
        CheckClaim(name, w, h, std::uint64_t{w} * h * spp * ((bps + 7u) / 8u),
                   FileBytes(path, name), TiffBytesPerByte(compression), "in its compression");
        info_.width = w;
        info_.height = h;
        spp_ = spp;
        if (photo == PHOTOMETRIC_RGB) {
            if (spp < 3) Bad(name, "the RGB TIFF image has fewer than 3 samples per pixel.");
            info_.colour = true;
            info_.alpha = spp > 3;
        } else if (photo == PHOTOMETRIC_MINISBLACK || photo == PHOTOMETRIC_MINISWHITE) {
            invert_ = photo == PHOTOMETRIC_MINISWHITE;
            info_.alpha = spp > 1;
        } else {
            Bad(name, "the TIFF photometric interpretation " + std::to_string(photo) +
                          " is not supported; use greyscale or RGB.");
        }
        if (spp > 1 && planar != PLANARCONFIG_CONTIG) {
            Bad(name, "TIFF images with separate colour planes are not supported.");
        }
        if (spp > 8) Bad(name, "the TIFF image has " + std::to_string(spp) + " samples per pixel.");
        if (info_.colour && !(fmt == SAMPLEFORMAT_UINT && (bps == 8 || bps == 16))) {
            Bad(name, "colour TIFF images must have 8 or 16 unsigned bits per sample.");
        }
        if (bps == 8 && fmt == SAMPLEFORMAT_UINT)
            info_.type = ScalarType::kU8;
        else if (bps == 8 && fmt == SAMPLEFORMAT_INT)
            info_.type = ScalarType::kI8;
        else if (bps == 16 && fmt == SAMPLEFORMAT_UINT)
            info_.type = ScalarType::kU16;
        else if (bps == 16 && fmt == SAMPLEFORMAT_INT)
            info_.type = ScalarType::kI16;
        else if (bps == 32 && fmt == SAMPLEFORMAT_UINT)
            info_.type = ScalarType::kU32;
        else if (bps == 32 && fmt == SAMPLEFORMAT_INT)
            info_.type = ScalarType::kI32;
        else if (bps == 32 && fmt == SAMPLEFORMAT_IEEEFP)
            info_.type = ScalarType::kF32;
        else {
            Bad(name, "TIFF samples of " + std::to_string(bps) + " bits (format " +
                          std::to_string(fmt) + ") are not supported; use 8, 16 or 32 bits.");
        }
        if (invert_ && info_.type != ScalarType::kU8 && info_.type != ScalarType::kU16) {
            Bad(name, "inverted (min-is-white) TIFF images must be 8- or 16-bit unsigned.");
        }
    }
    Tiff(const Tiff&) = delete;
    Tiff& operator=(const Tiff&) = delete;
    SliceInfo Info() const { return info_; }
    bool inverted() const { return invert_; }

    void Decode(std::uint8_t* dst) {
        const std::size_t elem = ScalarSize(info_.type);
        const std::size_t px_bytes = elem * spp_;
        const auto w = static_cast<std::size_t>(info_.width);
        const auto h = static_cast<std::size_t>(info_.height);
        if (TIFFIsTiled(tif_)) {
            std::uint32_t tw = 0, th = 0;
            if (!TIFFGetField(tif_, TIFFTAG_TILEWIDTH, &tw) ||
                !TIFFGetField(tif_, TIFFTAG_TILELENGTH, &th) || tw == 0 || th == 0) {
                Failed("the TIFF tiles have no size");
            }
            const tmsize_t tile_size = TIFFTileSize(tif_);
            if (tile_size <= 0 ||
                static_cast<std::uint64_t>(tile_size) < std::uint64_t{tw} * th * px_bytes) {
                Failed("the TIFF tile size is invalid");
            }
            std::vector<std::uint8_t> tile(static_cast<std::size_t>(tile_size));
            for (std::uint32_t y0 = 0; y0 < h; y0 += th) {
                for (std::uint32_t x0 = 0; x0 < w; x0 += tw) {
                    if (TIFFReadTile(tif_, tile.data(), x0, y0, 0, 0) < 0) {
                        Failed("a TIFF tile is corrupt or truncated");
                    }
                    const std::size_t cols = std::min<std::size_t>(tw, w - x0);
                    for (std::size_t y = y0; y < std::min<std::size_t>(h, y0 + std::size_t{th});
                         ++y) {
                        Convert(tile.data() + (y - y0) * tw * px_bytes, cols,
                                dst + (y * w + x0) * elem);
                    }
                }
            }
        } else {
            const tmsize_t line_size = TIFFScanlineSize(tif_);
            if (line_size <= 0 || static_cast<std::uint64_t>(line_size) < w * px_bytes) {
                Failed("the TIFF scanline size is invalid");
            }
            std::vector<std::uint8_t> line(static_cast<std::size_t>(line_size));
            for (std::uint32_t y = 0; y < h; ++y) {
                if (TIFFReadScanline(tif_, line.data(), y, 0) < 0) {
                    Failed("the TIFF image data is corrupt or truncated");
                }
                Convert(line.data(), w, dst + y * w * elem);
            }
        }
    }

  private:
    template <typename T>
    void ConvertT(const std::uint8_t* src, std::size_t count, std::uint8_t* dst) const {
        for (std::size_t x = 0; x < count; ++x) {
            T px[3];
            std::memcpy(px, src + x * spp_ * sizeof(T), sizeof(T) * (info_.colour ? 3 : 1));
            T v = px[0];
            if constexpr (std::is_integral_v<T> && std::is_unsigned_v<T>) {
                if (info_.colour) v = Luma<T>(px[0], px[1], px[2]);
                if (invert_) v = static_cast<T>(std::numeric_limits<T>::max() - v);
            }
            std::memcpy(dst + x * sizeof(T), &v, sizeof(T));
        }
    }
    void Convert(const std::uint8_t* src, std::size_t count, std::uint8_t* dst) const {
        if (spp_ == 1 && !invert_) {
            std::memcpy(dst, src, count * ScalarSize(info_.type));
            return;
        }
        switch (info_.type) {
            case ScalarType::kU8:
                ConvertT<std::uint8_t>(src, count, dst);
                break;
            case ScalarType::kI8:
                ConvertT<std::int8_t>(src, count, dst);
                break;
            case ScalarType::kU16:
                ConvertT<std::uint16_t>(src, count, dst);
                break;
            case ScalarType::kI16:
                ConvertT<std::int16_t>(src, count, dst);
                break;
            case ScalarType::kU32:
                ConvertT<std::uint32_t>(src, count, dst);
                break;
            case ScalarType::kI32:
                ConvertT<std::int32_t>(src, count, dst);
                break;
            case ScalarType::kF32:
                ConvertT<float>(src, count, dst);
                break;
            case ScalarType::kF64:
                ConvertT<double>(src, count, dst);
                break;
        }
    }
    [[noreturn]] void Failed(const char* what) const {
        Bad(name_, std::string(what) + (error_.empty() ? "" : " (" + error_ + ")") + ".");
    }
    std::string name_;
    std::string error_;
    Owned<TIFF, CloseTiff> tif_;
    SliceInfo info_;
    std::size_t spp_ = 1;
    bool invert_ = false;
};

struct Slice {
    fs::path path;
    std::string name;
    Kind kind = Kind::kNone;
};

std::vector<Slice> ListSlices(const fs::path& folder) {
    std::vector<Slice> slices;
    std::error_code ec;
    fs::directory_iterator it(folder, ec);
    if (ec) Bad(folder.string(), "the folder cannot be listed (" + ec.message() + ").");
    std::size_t seen = 0;
    for (; it != fs::directory_iterator(); it.increment(ec)) {
        if (ec) Bad(folder.string(), "the folder cannot be listed (" + ec.message() + ").");
        if (++seen > kMaxFolderEntries) Bad(folder.string(), "the folder holds too many files.");
        const Kind k = KindOf(it->path());
        if (k == Kind::kNone) continue;
        std::error_code ec2;
        if (!it->is_regular_file(ec2)) continue;
        slices.push_back({it->path(), it->path().filename().string(), k});
    }
    std::sort(slices.begin(), slices.end(),
              [](const Slice& a, const Slice& b) { return NaturalCompare(a.name, b.name) < 0; });
    return slices;
}

}  // namespace

Volume ReadImageStack(const fs::path& folder, const StackOptions& stack,
                      const ReadOptions& options) {
    const std::string what =
        folder.filename().empty() ? folder.string() : folder.filename().string();
    std::error_code ec;
    if (!fs::exists(folder, ec)) Fail(ErrorCode::kNotFound, folder.string() + ": no such folder.");
    if (!fs::is_directory(folder, ec)) Bad(folder.string(), "is not a folder of image slices.");
    for (int a = 0; a < 3; ++a) {
        if (!(stack.spacing[a] > 0) || !std::isfinite(stack.spacing[a])) {
            Bad(what, "the stack spacing along axis " + std::to_string(a) + " is " +
                          std::to_string(stack.spacing[a]) + "; it must be positive.");
        }
    }
    const std::vector<Slice> slices = ListSlices(folder);
    if (slices.empty()) {
        Bad(folder.string(), "the folder holds no PNG, JPEG or TIFF slices.");
    }
    if (static_cast<std::int64_t>(slices.size()) > options.limits.max_dim) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": the folder holds " + std::to_string(slices.size()) +
                 " slices, over the limit of " + std::to_string(options.limits.max_dim) + ".");
    }

    auto info_of = [&](const Slice& s) {
        switch (s.kind) {
            case Kind::kPng:
                return Png(s.path, s.name, options.limits).Info();
            case Kind::kJpeg:
                return Jpeg(s.path, s.name, options.limits).Info();
            default:
                return Tiff(s.path, s.name, options.limits).Info();
        }
    };
    // Check every header before allocating the volume.
    const SliceInfo first = info_of(slices[0]);
    std::size_t colour = 0, alpha = 0;
    for (const Slice& s : slices) {
        const SliceInfo i = &s == &slices[0] ? first : info_of(s);
        if (i.width != first.width || i.height != first.height) {
            Bad(s.name, "the slice is " + std::to_string(i.width) + "x" + std::to_string(i.height) +
                            " but " + slices[0].name + " is " + std::to_string(first.width) + "x" +
                            std::to_string(first.height) + "; all slices must be the same size.");
        }
        if (i.type != first.type) {
            Bad(s.name, std::string("the slice holds ") + ScalarTypeName(i.type) + " samples but " +
                            slices[0].name + " holds " + ScalarTypeName(first.type) +
                            "; all slices must have the same bit depth.");
        }
        colour += i.colour;
        alpha += i.alpha;
    }

    Volume vol;
    vol.dims = {first.width, first.height, static_cast<std::int64_t>(slices.size())};
    vol.type = first.type;
    vol.spacing = stack.spacing;
    const std::uint64_t bytes = CheckedVoxelBytes(vol.dims, vol.type, options.limits, what);
    vol.data.resize(static_cast<std::size_t>(bytes));
    const std::size_t slice_bytes = static_cast<std::size_t>(bytes / slices.size());
    std::size_t inverted = 0;
    for (std::size_t k = 0; k < slices.size(); ++k) {
        const Slice& s = slices[k];
        std::uint8_t* dst = vol.data.data() + k * slice_bytes;
        SliceInfo i;
        if (s.kind == Kind::kPng) {
            Png png(s.path, s.name, options.limits);
            i = png.Info();
            if (i.width == first.width && i.height == first.height && i.type == first.type) {
                png.Decode(dst);
            }
        } else if (s.kind == Kind::kJpeg) {
            Jpeg jpeg(s.path, s.name, options.limits);
            i = jpeg.Info();
            if (i.width == first.width && i.height == first.height && i.type == first.type) {
                jpeg.Decode(dst);
            }
        } else {
            Tiff tiff(s.path, s.name, options.limits);
            i = tiff.Info();
            inverted += tiff.inverted();
            if (i.width == first.width && i.height == first.height && i.type == first.type) {
                tiff.Decode(dst);
            }
        }
        // The file changed between the two passes.
        if (i.width != first.width || i.height != first.height || i.type != first.type) {
            Bad(s.name, "the slice changed while the stack was read.");
        }
    }
    if (colour) {
        vol.warnings.push_back(what + ": " + std::to_string(colour) + " of " +
                               std::to_string(slices.size()) +
                               " slices are colour images; they were converted to luminance "
                               "(Rec. 601 weights).");
    }
    if (alpha) {
        vol.warnings.push_back(what + ": the alpha channel of " + std::to_string(alpha) +
                               " slices was ignored.");
    }
    if (inverted) {
        vol.warnings.push_back(what + ": " + std::to_string(inverted) +
                               " min-is-white TIFF slices were inverted.");
    }
    vol.description = "image stack of " + std::to_string(slices.size()) + " " +
                      KindName(slices[0].kind) + " slices in " + what;
    vol.Validate(what);
    return vol;
}

bool LooksLikeImageStack(const fs::path& folder) {
    std::error_code ec;
    fs::directory_iterator it(folder, ec);
    if (ec) return false;
    bool images = false;
    std::size_t seen = 0;
    for (; it != fs::directory_iterator(); it.increment(ec)) {
        if (ec || ++seen > kMaxFolderEntries) return false;
        const fs::path& p = it->path();
        std::string name = p.filename().string();
        std::transform(name.begin(), name.end(), name.begin(),
                       [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
        if (name == "dicomdir") return false;
        if (name.size() > 4 && name.compare(name.size() - 4, 4, ".dcm") == 0) return false;
        if (KindOf(p) != Kind::kNone) {
            std::error_code ec2;
            if (it->is_regular_file(ec2)) images = true;
        }
    }
    return images;
}

}  // namespace surlens::io
