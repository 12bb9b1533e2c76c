// Raw reader and image-stack reader on real data: Colin27 (ch2.nii.gz) written here as raw files
// and as folders of PNG (libspng), JPEG (TurboJPEG) and TIFF (libtiff) slices, plus 16-bit PNG and
// big-endian TIFF slices written by hand by tests/fixtures/convert_volume.py; read back and
// compared voxel for voxel. Malformed inputs are each refused with their message.
#include <gtest/gtest.h>
#include <spng.h>
#include <tiffio.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "tests/ch2_raw.h"
#include "tests/prerequisites.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

namespace fs = std::filesystem;
using io::ReadImageStack;
using io::ReadRaw;

using test::Ch2;
using test::LoadCh2;

void WriteFile(const fs::path& p, const void* data, std::size_t n) {
    std::ofstream out(p, std::ios::binary);
    out.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
}

template <typename Fn>
void ExpectError(Fn fn, ErrorCode code, const std::vector<std::string>& parts) {
    try {
        const Volume v = fn();
        ADD_FAILURE() << "read as " << v.dims[0] << "x" << v.dims[1] << "x" << v.dims[2];
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), code) << e.what();
        for (const auto& p : parts) {
            EXPECT_NE(std::string(e.what()).find(p), std::string::npos)
                << "message '" << e.what() << "' lacks '" << p << "'";
        }
    }
}

class Scratch : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = test::ScratchDir(std::string("rawstack_") +
                                ::testing::UnitTest::GetInstance()->current_test_info()->name());
    }
    void TearDown() override { fs::remove_all(dir_); }
    fs::path dir_;
};

// ---- Raw ---------------------------------------------------------------------------------------

using RawTest = Scratch;

TEST_F(RawTest, U8ExactSizeIsCh2) {
    const Ch2& c = LoadCh2();
    WriteFile(dir_ / "ch2.raw", c.voxels.data(), c.voxels.size());
    io::RawHeader h;
    h.dims = c.dims;
    const Volume v = ReadRaw(dir_ / "ch2.raw", h, {});
    EXPECT_EQ(v.dims, (Dims3{181, 217, 181}));
    EXPECT_TRUE(v.data == c.voxels);
    EXPECT_TRUE(v.warnings.empty());
    EXPECT_EQ(v.axes[0], (Vec3d{1, 0, 0}));
    EXPECT_EQ(v.axes[2], (Vec3d{0, 0, 1}));
}

TEST_F(RawTest, U16BigEndianWithOffsetAndGeometry) {
    const Ch2& c = LoadCh2();
    std::vector<std::uint8_t> bytes(512, 0x1f);  // junk header bytes, gzip-like on purpose
    bytes[1] = 0x8b;
    for (std::uint8_t x : c.voxels) {
        const unsigned v = x * 250u + 3u;
        bytes.push_back(static_cast<std::uint8_t>(v >> 8));
        bytes.push_back(static_cast<std::uint8_t>(v & 255));
    }
    WriteFile(dir_ / "ch2_be.img", bytes.data(), bytes.size());
    io::RawHeader h;
    h.dims = c.dims;
    h.type = ScalarType::kU16;
    h.spacing = {0.5, 0.75, 1.25};
    h.origin = {-10, 20, 30.5};
    h.big_endian = true;
    h.offset = 512;
    const Volume v = ReadRaw(dir_ / "ch2_be.img", h, {});
    ASSERT_EQ(v.type, ScalarType::kU16);
    std::size_t bad = 0;
    for (std::size_t n = 0; n < c.voxels.size(); ++n)
        bad += v.StoredAt(n) != c.voxels[n] * 250.0 + 3;
    EXPECT_EQ(bad, 0u);
    EXPECT_EQ(v.spacing, (Vec3d{0.5, 0.75, 1.25}));
    const Vec3d p = v.IndexToLps(2, 4, 2);
    EXPECT_DOUBLE_EQ(p[0], -9);
    EXPECT_DOUBLE_EQ(p[1], 23);
    EXPECT_DOUBLE_EQ(p[2], 33);
    EXPECT_TRUE(v.warnings.empty());
}

TEST_F(RawTest, F32LittleEndian) {
    const Ch2& c = LoadCh2();
    std::vector<float> f(c.voxels.size());
    for (std::size_t n = 0; n < f.size(); ++n) f[n] = c.voxels[n] * 0.5f + 0.25f;
    WriteFile(dir_ / "f.raw", f.data(), f.size() * 4);
    io::RawHeader h;
    h.dims = c.dims;
    h.type = ScalarType::kF32;
    const Volume v = ReadRaw(dir_ / "f.raw", h, {});
    EXPECT_EQ(std::memcmp(v.data.data(), f.data(), f.size() * 4), 0);
}

TEST_F(RawTest, TrailingBytesWarn) {
    std::vector<std::uint8_t> b(30, 7);
    WriteFile(dir_ / "t.raw", b.data(), b.size());
    io::RawHeader h;
    h.dims = {4, 3, 2};
    const Volume v = ReadRaw(dir_ / "t.raw", h, {});
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_NE(v.warnings[0].find("6 trailing bytes"), std::string::npos) << v.warnings[0];
}

TEST_F(RawTest, RefusesTruncatedOversizedAndBadHeaders) {
    std::vector<std::uint8_t> b(20, 7);
    WriteFile(dir_ / "s.raw", b.data(), b.size());
    io::RawHeader h;
    h.dims = {4, 3, 2};
    const fs::path p = dir_ / "s.raw";
    ExpectError([&] { return ReadRaw(p, h, {}); }, ErrorCode::kInvalidArgument,
                {"s.raw", "truncated", "holds 20 bytes", "need 24"});
    io::RawHeader off = h;
    off.dims = {1, 1, 1};
    off.offset = 1000;
    ExpectError([&] { return ReadRaw(p, off, {}); }, ErrorCode::kInvalidArgument,
                {"s.raw", "offset 1000", "past the end"});
    io::RawHeader big = h;
    big.dims = {60000, 60000, 3000};
    ExpectError([&] { return ReadRaw(p, big, {}); }, ErrorCode::kResourceExhausted,
                {"s.raw", "voxels", "limit"});
    io::RawHeader zero = h;
    zero.dims = {4, 0, 2};
    ExpectError([&] { return ReadRaw(p, zero, {}); }, ErrorCode::kInvalidArgument,
                {"s.raw", "dimension 1 is 0"});
    io::RawHeader neg = h;
    neg.dims = {4, 3, -2};
    ExpectError([&] { return ReadRaw(p, neg, {}); }, ErrorCode::kInvalidArgument,
                {"s.raw", "dimension 2 is -2"});
    io::RawHeader sp = h;
    sp.dims = {1, 1, 1};
    sp.spacing = {1, 0, 1};
    ExpectError([&] { return ReadRaw(p, sp, {}); }, ErrorCode::kInvalidArgument,
                {"s.raw", "spacing", "positive"});
    ExpectError([&] { return ReadRaw(dir_ / "none.raw", h, {}); }, ErrorCode::kNotFound,
                {"none.raw"});
    ExpectError([&] { return ReadRaw(dir_, h, {}); }, ErrorCode::kInvalidArgument, {"folder"});
}

// ---- Slice writers -----------------------------------------------------------------------------

// color_type 0 = grey, 2 = RGB, 6 = RGBA; 16-bit samples in host order (spng's SPNG_FMT_PNG).
void WritePng(const fs::path& p, const void* img, std::size_t bytes, std::uint32_t w,
              std::uint32_t h, std::uint8_t depth, std::uint8_t color_type) {
    spng_ctx* ctx = spng_ctx_new(SPNG_CTX_ENCODER);
    ASSERT_NE(ctx, nullptr);
    spng_set_option(ctx, SPNG_ENCODE_TO_BUFFER, 1);
    spng_ihdr ihdr{w, h, depth, color_type, 0, 0, 0};
    ASSERT_EQ(spng_set_ihdr(ctx, &ihdr), 0);
    ASSERT_EQ(spng_encode_image(ctx, img, bytes, SPNG_FMT_PNG, SPNG_ENCODE_FINALIZE), 0);
    std::size_t n = 0;
    int err = 0;
    void* buf = spng_get_png_buffer(ctx, &n, &err);
    ASSERT_EQ(err, 0);
    WriteFile(p, buf, n);
    std::free(buf);
    spng_ctx_free(ctx);
}

void WriteJpeg(const fs::path& p, const std::uint8_t* img, int w, int h, bool rgb) {
    tjhandle tj = tjInitCompress();
    ASSERT_NE(tj, nullptr);
    unsigned char* buf = nullptr;
    unsigned long n = 0;
    ASSERT_EQ(tjCompress2(tj, img, w, 0, h, rgb ? TJPF_RGB : TJPF_GRAY, &buf, &n,
                          rgb ? TJSAMP_444 : TJSAMP_GRAY, 100, 0),
              0)
        << tjGetErrorStr2(tj);
    WriteFile(p, buf, n);
    tjFree(buf);
    tjDestroy(tj);
}

struct TiffOptions {
    std::uint16_t bits = 8;
    std::uint16_t format = SAMPLEFORMAT_UINT;
    std::uint16_t compression = COMPRESSION_ADOBE_DEFLATE;
    std::uint16_t photometric = PHOTOMETRIC_MINISBLACK;
    std::uint16_t samples = 1;
    bool tiled = false;
};

void WriteTiff(const fs::path& p, const void* img, std::uint32_t w, std::uint32_t h,
               const TiffOptions& o) {
    TIFF* tif = TIFFOpen(p.c_str(), "w");
    ASSERT_NE(tif, nullptr);
    TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, w);
    TIFFSetField(tif, TIFFTAG_IMAGELENGTH, h);
    TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, o.bits);
    TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, o.samples);
    TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, o.format);
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, o.photometric);
    TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(tif, TIFFTAG_COMPRESSION, o.compression);
    const std::size_t px = o.bits / 8u * o.samples;
    const auto* src = static_cast<const std::uint8_t*>(img);
    if (o.tiled) {
        const std::uint32_t t = 16;
        TIFFSetField(tif, TIFFTAG_TILEWIDTH, t);
        TIFFSetField(tif, TIFFTAG_TILELENGTH, t);
        std::vector<std::uint8_t> tile(t * t * px);
        for (std::uint32_t y0 = 0; y0 < h; y0 += t) {
            for (std::uint32_t x0 = 0; x0 < w; x0 += t) {
                std::fill(tile.begin(), tile.end(), 0);
                for (std::uint32_t y = y0; y < std::min(h, y0 + t); ++y) {
                    const std::size_t cols = std::min(w, x0 + t) - x0;
                    std::memcpy(tile.data() + (y - y0) * t * px, src + (y * w + x0) * px,
                                cols * px);
                }
                ASSERT_GE(TIFFWriteTile(tif, tile.data(), x0, y0, 0, 0), 0);
            }
        }
    } else {
        TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, 16u);
        std::vector<std::uint8_t> row(w * px);
        for (std::uint32_t y = 0; y < h; ++y) {
            std::memcpy(row.data(), src + y * w * px, row.size());
            ASSERT_GE(TIFFWriteScanline(tif, row.data(), y, 0), 0);
        }
    }
    TIFFClose(tif);
}

// ---- Stacks of ch2's axial slices ---------------------------------------------------------------

class StackTest : public Scratch {
  protected:
    // Writes ch2's 181 slices with `write(path, k)` under names slice1..slice181 (no zero padding,
    // so plain string order would be wrong), with varied case, plus files to ignore.
    fs::path WriteStack(const std::string& name, const std::string& ext,
                        const std::function<void(const fs::path&, std::int64_t)>& write) {
        const fs::path folder = dir_ / name;
        fs::create_directories(folder);
        const Ch2& c = LoadCh2();
        for (std::int64_t k = 0; k < c.dims[2]; ++k) {
            const std::string prefix = k % 3 == 0 ? "slice" : k % 3 == 1 ? "Slice" : "SLICE";
            std::string e = ext;
            if (k % 2) std::transform(e.begin(), e.end(), e.begin(), ::toupper);
            write(folder / (prefix + std::to_string(k + 1) + "." + e), k);
        }
        std::ofstream(folder / "README.txt") << "not a slice\n";
        std::ofstream(folder / ("._slice5." + ext)) << "macOS resource fork, not an image";
        fs::create_directories(folder / ("subfolder." + ext));
        return folder;
    }
    static io::StackOptions Spacing() {
        io::StackOptions s;
        s.spacing = {0.5, 0.6, 2.5};
        return s;
    }
    static void CheckGeometry(const Volume& v) {
        EXPECT_EQ(v.dims, (Dims3{181, 217, 181}));
        EXPECT_EQ(v.spacing, (Vec3d{0.5, 0.6, 2.5}));
        EXPECT_EQ(v.origin, (Vec3d{0, 0, 0}));
        EXPECT_EQ(v.axes[0], (Vec3d{1, 0, 0}));
        EXPECT_EQ(v.axes[1], (Vec3d{0, 1, 0}));
        EXPECT_EQ(v.axes[2], (Vec3d{0, 0, 1}));
    }
};

TEST_F(StackTest, Png8BitInNaturalOrder) {
    const Ch2& c = LoadCh2();
    const auto folder = WriteStack("png8", "png", [&](const fs::path& p, std::int64_t k) {
        WritePng(p, c.Slice(k), c.Plane(), 181, 217, 8, 0);
    });
    EXPECT_TRUE(io::LooksLikeImageStack(folder));
    const Volume v = ReadImageStack(folder, Spacing(), {});
    CheckGeometry(v);
    EXPECT_EQ(v.type, ScalarType::kU8);
    EXPECT_TRUE(v.data == c.voxels);
    EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
    EXPECT_NE(v.description.find("181 PNG slices"), std::string::npos) << v.description;
}

TEST_F(StackTest, Png16Bit) {
    const Ch2& c = LoadCh2();
    const auto folder = WriteStack("png16", "png", [&](const fs::path& p, std::int64_t k) {
        std::vector<std::uint16_t> s(c.Plane());
        for (std::size_t n = 0; n < s.size(); ++n)
            s[n] = static_cast<std::uint16_t>(c.Slice(k)[n] * 250 + 3);
        WritePng(p, s.data(), s.size() * 2, 181, 217, 16, 0);
    });
    const Volume v = ReadImageStack(folder, Spacing(), {});
    CheckGeometry(v);
    ASSERT_EQ(v.type, ScalarType::kU16);
    std::size_t bad = 0;
    for (std::size_t n = 0; n < c.voxels.size(); ++n)
        bad += v.StoredAt(n) != c.voxels[n] * 250.0 + 3;
    EXPECT_EQ(bad, 0u);
}

TEST_F(StackTest, RgbPngOfGreyIsExactWithAWarning) {
    const Ch2& c = LoadCh2();
    const auto folder = WriteStack("rgb", "png", [&](const fs::path& p, std::int64_t k) {
        std::vector<std::uint8_t> s(c.Plane() * 3);
        for (std::size_t n = 0; n < c.Plane(); ++n)
            s[3 * n] = s[3 * n + 1] = s[3 * n + 2] = c.Slice(k)[n];
        WritePng(p, s.data(), s.size(), 181, 217, 8, 2);
    });
    const Volume v = ReadImageStack(folder, Spacing(), {});
    EXPECT_TRUE(v.data == c.voxels);
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_NE(v.warnings[0].find("181 of 181 slices are colour"), std::string::npos);
}

TEST_F(StackTest, ColourToLuminanceUsesRec601) {
    // One RGBA pixel per colour: Y = 0.299 R + 0.587 G + 0.114 B, rounded; alpha ignored.
    const std::uint8_t rgba[] = {200, 100, 50, 7, 255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 255, 0};
    fs::create_directories(dir_ / "c");
    WritePng(dir_ / "c" / "a.png", rgba, sizeof(rgba), 4, 1, 8, 6);
    const Volume v = ReadImageStack(dir_ / "c", {}, {});
    EXPECT_EQ(v.dims, (Dims3{4, 1, 1}));
    EXPECT_EQ(v.data, (std::vector<std::uint8_t>{124, 76, 150, 29}));
    ASSERT_EQ(v.warnings.size(), 2u);
    EXPECT_NE(v.warnings[1].find("alpha"), std::string::npos);
    // 16-bit colour.
    const std::uint16_t rgb16[] = {60000, 30000, 1000, 0, 0, 0, 65535, 65535};
    WritePng(dir_ / "c" / "a.png", rgb16, sizeof(rgb16), 2, 1, 16, 6);
    const Volume w = ReadImageStack(dir_ / "c", {}, {});
    ASSERT_EQ(w.type, ScalarType::kU16);
    EXPECT_EQ(w.StoredAt(0), 35664);  // (299*60000 + 587*30000 + 114*1000 + 500) / 1000
    EXPECT_EQ(w.StoredAt(1), 7471);   // (114*65535 + 500) / 1000
}

TEST_F(StackTest, JpegQuality100IsCloseToTheSource) {
    const Ch2& c = LoadCh2();
    const auto grey = WriteStack("jpg", "jpg", [&](const fs::path& p, std::int64_t k) {
        WriteJpeg(p, c.Slice(k), 181, 217, false);
    });
    const auto colour = WriteStack("jpeg", "jpeg", [&](const fs::path& p, std::int64_t k) {
        std::vector<std::uint8_t> s(c.Plane() * 3);
        for (std::size_t n = 0; n < c.Plane(); ++n)
            s[3 * n] = s[3 * n + 1] = s[3 * n + 2] = c.Slice(k)[n];
        WriteJpeg(p, s.data(), 181, 217, true);
    });
    for (const auto& folder : {grey, colour}) {
        SCOPED_TRACE(folder.filename().string());
        const Volume v = ReadImageStack(folder, Spacing(), {});
        CheckGeometry(v);
        ASSERT_EQ(v.type, ScalarType::kU8);
        int max_err = 0;
        double sum = 0;
        for (std::size_t n = 0; n < c.voxels.size(); ++n) {
            const int e = std::abs(int{v.data[n]} - int{c.voxels[n]});
            max_err = std::max(max_err, e);
            sum += e;
        }
        const double mean = sum / static_cast<double>(c.voxels.size());
        std::printf("%s: JPEG q100 max |error| %d, mean |error| %.4f\n", folder.filename().c_str(),
                    max_err, mean);
        EXPECT_LE(max_err, 4);
        EXPECT_LT(mean, 0.5);
        EXPECT_EQ(v.warnings.size(), folder == colour ? 1u : 0u);
    }
}

TEST_F(StackTest, Tiff8And16BitStripsAndTiles) {
    const Ch2& c = LoadCh2();
    const auto t8 = WriteStack("tif8", "tif", [&](const fs::path& p, std::int64_t k) {
        WriteTiff(p, c.Slice(k), 181, 217, {});
    });
    const Volume v8 = ReadImageStack(t8, Spacing(), {});
    CheckGeometry(v8);
    EXPECT_TRUE(v8.data == c.voxels);
    EXPECT_TRUE(v8.warnings.empty());
    for (const bool tiled : {false, true}) {
        SCOPED_TRACE(tiled ? "tiled" : "strips");
        const auto t16 =
            WriteStack(tiled ? "tile16" : "tif16", "tiff", [&](const fs::path& p, std::int64_t k) {
                std::vector<std::uint16_t> s(c.Plane());
                for (std::size_t n = 0; n < s.size(); ++n) {
                    s[n] = static_cast<std::uint16_t>(c.Slice(k)[n] * 250 + 3);
                }
                TiffOptions o;
                o.bits = 16;
                o.compression = COMPRESSION_LZW;
                o.tiled = tiled;
                WriteTiff(p, s.data(), 181, 217, o);
            });
        const Volume v = ReadImageStack(t16, Spacing(), {});
        CheckGeometry(v);
        ASSERT_EQ(v.type, ScalarType::kU16);
        std::size_t bad = 0;
        for (std::size_t n = 0; n < c.voxels.size(); ++n)
            bad += v.StoredAt(n) != c.voxels[n] * 250.0 + 3;
        EXPECT_EQ(bad, 0u);
    }
}

TEST_F(StackTest, TiffFloatSignedAndMinIsWhite) {
    const Ch2& c = LoadCh2();
    const std::uint8_t* s = c.Slice(90);
    fs::create_directories(dir_ / "f");
    std::vector<float> f(c.Plane());
    for (std::size_t n = 0; n < f.size(); ++n) f[n] = s[n] * 0.5f + 0.25f;
    TiffOptions o;
    o.bits = 32;
    o.format = SAMPLEFORMAT_IEEEFP;
    WriteTiff(dir_ / "f" / "x.tif", f.data(), 181, 217, o);
    const Volume vf = ReadImageStack(dir_ / "f", {}, {});
    ASSERT_EQ(vf.type, ScalarType::kF32);
    EXPECT_EQ(std::memcmp(vf.data.data(), f.data(), f.size() * 4), 0);

    fs::create_directories(dir_ / "i");
    std::vector<std::int16_t> i16(c.Plane());
    for (std::size_t n = 0; n < i16.size(); ++n) i16[n] = static_cast<std::int16_t>(s[n] * 7 - 300);
    o.bits = 16;
    o.format = SAMPLEFORMAT_INT;
    WriteTiff(dir_ / "i" / "x.tif", i16.data(), 181, 217, o);
    const Volume vi = ReadImageStack(dir_ / "i", {}, {});
    ASSERT_EQ(vi.type, ScalarType::kI16);
    EXPECT_EQ(vi.StoredAt(0), s[0] * 7 - 300);
    EXPECT_EQ(std::memcmp(vi.data.data(), i16.data(), i16.size() * 2), 0);

    fs::create_directories(dir_ / "w");
    TiffOptions w;
    w.photometric = PHOTOMETRIC_MINISWHITE;
    WriteTiff(dir_ / "w" / "x.tif", s, 181, 217, w);
    const Volume vw = ReadImageStack(dir_ / "w", {}, {});
    std::size_t bad = 0;
    for (std::size_t n = 0; n < c.Plane(); ++n) bad += vw.data[n] != 255 - s[n];
    EXPECT_EQ(bad, 0u);
    ASSERT_EQ(vw.warnings.size(), 1u);
    EXPECT_NE(vw.warnings[0].find("min-is-white"), std::string::npos);
}

TEST_F(StackTest, MixedFormatsOfOneSizeStack) {
    const Ch2& c = LoadCh2();
    fs::create_directories(dir_ / "m");
    WritePng(dir_ / "m" / "s1.png", c.Slice(10), c.Plane(), 181, 217, 8, 0);
    WriteTiff(dir_ / "m" / "s2.tif", c.Slice(11), 181, 217, {});
    WritePng(dir_ / "m" / "s10.png", c.Slice(12), c.Plane(), 181, 217, 8, 0);
    const Volume v = ReadImageStack(dir_ / "m", {}, {});
    ASSERT_EQ(v.dims[2], 3);
    EXPECT_TRUE(std::equal(v.data.begin(), v.data.end(), c.Slice(10)));
}

// Written by hand in convert_volume.py: 16-bit PNG (big-endian samples per the PNG spec) and
// big-endian ("MM") uncompressed TIFF, names Slice1..Slice20, and a notes.txt to ignore.
TEST_F(StackTest, HandWrittenPng16AndBigEndianTiff) {
    ASSERT_TRUE(test::Have({test::kPython, test::kNumpy}));
    const std::string cmd =
        "/usr/bin/python3 '" SURLENS_SOURCE_DIR "/tests/fixtures/convert_volume.py' '" +
        test::DataPath("mricron/ch2.nii.gz").string() + "' '" + dir_.string() + "' --stack";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const Ch2& c = LoadCh2();
    for (const char* kind : {"stack_png16", "stack_tiff16be"}) {
        SCOPED_TRACE(kind);
        const Volume v = ReadImageStack(dir_ / kind, {}, {});
        // CROP in convert_volume.py: z 30..49, y 40..74, x 50..79.
        ASSERT_EQ(v.dims, (Dims3{30, 35, 20}));
        ASSERT_EQ(v.type, ScalarType::kU16);
        std::size_t bad = 0;
        for (std::int64_t k = 0; k < 20; ++k) {
            for (std::int64_t j = 0; j < 35; ++j) {
                for (std::int64_t i = 0; i < 30; ++i) {
                    const double src = c.voxels[static_cast<std::size_t>(
                        (i + 50) + c.dims[0] * ((j + 40) + c.dims[1] * (k + 30)))];
                    bad += v.ValueAt(i, j, k) != src * 250 + 3;
                }
            }
        }
        EXPECT_EQ(bad, 0u);
        EXPECT_TRUE(v.warnings.empty());
    }
}

TEST_F(StackTest, RefusesMismatchedSlices) {
    const Ch2& c = LoadCh2();
    fs::create_directories(dir_ / "size");
    WritePng(dir_ / "size" / "a1.png", c.Slice(0), c.Plane(), 181, 217, 8, 0);
    WritePng(dir_ / "size" / "a2.png", c.Slice(0), 100 * 100, 100, 100, 8, 0);
    ExpectError([&] { return ReadImageStack(dir_ / "size", {}, {}); }, ErrorCode::kInvalidArgument,
                {"a2.png", "100x100", "a1.png", "181x217", "same size"});
    fs::create_directories(dir_ / "depth");
    std::vector<std::uint16_t> s16(c.Plane(), 1000);
    WritePng(dir_ / "depth" / "a1.png", c.Slice(0), c.Plane(), 181, 217, 8, 0);
    WritePng(dir_ / "depth" / "a2.png", s16.data(), s16.size() * 2, 181, 217, 16, 0);
    ExpectError([&] { return ReadImageStack(dir_ / "depth", {}, {}); }, ErrorCode::kInvalidArgument,
                {"a2.png", "u16", "bit depth"});
}

TEST_F(StackTest, RefusesEmptyFoldersAndBadFolders) {
    fs::create_directories(dir_ / "empty");
    ExpectError([&] { return ReadImageStack(dir_ / "empty", {}, {}); }, ErrorCode::kInvalidArgument,
                {"empty", "no PNG, JPEG or TIFF"});
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "empty"));
    fs::create_directories(dir_ / "text");
    std::ofstream(dir_ / "text" / "a.txt") << "x";
    ExpectError([&] { return ReadImageStack(dir_ / "text", {}, {}); }, ErrorCode::kInvalidArgument,
                {"text", "no PNG"});
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "text"));
    ExpectError([&] { return ReadImageStack(dir_ / "nope", {}, {}); }, ErrorCode::kNotFound,
                {"nope"});
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "nope"));
    std::ofstream(dir_ / "file.png") << "x";
    ExpectError([&] { return ReadImageStack(dir_ / "file.png", {}, {}); },
                ErrorCode::kInvalidArgument, {"not a folder"});
    io::StackOptions bad;
    bad.spacing = {1, 1, 0};
    ExpectError([&] { return ReadImageStack(dir_ / "text", bad, {}); }, ErrorCode::kInvalidArgument,
                {"spacing", "positive"});
}

TEST_F(StackTest, RefusesCorruptSlicesNamingTheFile) {
    const Ch2& c = LoadCh2();
    auto cut = [&](const fs::path& p, std::size_t keep) {
        std::ifstream in(p, std::ios::binary);
        std::string s(std::istreambuf_iterator<char>(in), {});
        in.close();
        std::ofstream(p, std::ios::binary | std::ios::trunc) << s.substr(0, keep);
        return s.size();
    };
    for (const char* ext : {"png", "jpg", "tif"}) {
        SCOPED_TRACE(ext);
        const fs::path folder = dir_ / ext;
        fs::create_directories(folder);
        for (int k = 1; k <= 3; ++k) {
            std::string file_name = "s";
            file_name += std::to_string(k);
            file_name += '.';
            file_name += ext;
            const fs::path p = folder / file_name;
            if (std::string(ext) == "png") WritePng(p, c.Slice(80 + k), c.Plane(), 181, 217, 8, 0);
            if (std::string(ext) == "jpg") WriteJpeg(p, c.Slice(80 + k), 181, 217, false);
            if (std::string(ext) == "tif") {
                TiffOptions o;
                o.compression = COMPRESSION_NONE;
                WriteTiff(p, c.Slice(80 + k), 181, 217, o);
            }
        }
        const fs::path victim = folder / (std::string("s2.") + ext);
        const std::size_t size = fs::file_size(victim);
        // TIFF keeps its directory at the end: cut the pixel data by overwriting instead.
        if (std::string(ext) == "tif") {
            std::fstream f(victim, std::ios::binary | std::ios::in | std::ios::out);
            f.seekp(4);
            const std::uint32_t far = 0x7ffffff0u;  // first directory far past the end
            f.write(reinterpret_cast<const char*>(&far), 4);
        } else {
            cut(victim, size / 2);
        }
        ExpectError([&] { return ReadImageStack(folder, {}, {}); }, ErrorCode::kInvalidArgument,
                    {"s2."});
        std::ofstream(folder / (std::string("s2.") + ext), std::ios::trunc) << "garbage";
        ExpectError([&] { return ReadImageStack(folder, {}, {}); }, ErrorCode::kInvalidArgument,
                    {"s2."});
    }
}

// CRC-32 (ISO-HDLC, PNG's) of `n` bytes.
std::uint32_t Crc32(const unsigned char* p, std::size_t n) {
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) {
        c ^= p[i];
        for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
}

// A header that claims far more pixels than its file can hold (found by fuzzing: a 40-byte PNG
// claiming 36096x87 made the reader allocate 1.6 GB for two slices) is refused before the volume
// is allocated, for each format, naming the file.
TEST_F(StackTest, RefusesHeadersThatClaimMoreThanTheFileHolds) {
    const Ch2& c = LoadCh2();
    const auto read = [](const fs::path& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const auto put = [](std::string& s, std::size_t at, std::uint32_t v, int bytes) {
        for (int b = 0; b < bytes; ++b) {
            s[at + static_cast<std::size_t>(b)] = static_cast<char>(v >> (8 * (bytes - 1 - b)));
        }
    };
    {
        const fs::path folder = dir_ / "claim-png";
        fs::create_directories(folder);
        const fs::path p = folder / "s1.png";
        WritePng(p, c.Slice(80), c.Plane(), 181, 217, 8, 0);
        std::string s = read(p);
        put(s, 16, 60000, 4);  // IHDR width
        put(s, 20, 60000, 4);  // height
        const auto* ihdr = reinterpret_cast<const unsigned char*>(s.data()) + 12;
        put(s, 29, Crc32(ihdr, 17), 4);  // the chunk's CRC, so that only the claim is wrong
        std::ofstream(p, std::ios::binary | std::ios::trunc) << s;
        ExpectError([&] { return ReadImageStack(folder, {}, {}); }, ErrorCode::kInvalidArgument,
                    {"s1.png", "60000x60000", "truncated or corrupt"});
    }
    {
        const fs::path folder = dir_ / "claim-jpg";
        fs::create_directories(folder);
        const fs::path p = folder / "s1.jpg";
        WriteJpeg(p, c.Slice(80), 181, 217, false);
        std::string s = read(p);
        const std::size_t sof = s.find("\xFF\xC0");
        ASSERT_NE(sof, std::string::npos);
        put(s, sof + 5, 60000, 2);  // height
        put(s, sof + 7, 60000, 2);  // width
        std::ofstream(p, std::ios::binary | std::ios::trunc) << s;
        ExpectError([&] { return ReadImageStack(folder, {}, {}); }, ErrorCode::kInvalidArgument,
                    {"s1.jpg", "60000x60000", "truncated or corrupt"});
    }
    {
        const fs::path folder = dir_ / "claim-tif";
        fs::create_directories(folder);
        const fs::path p = folder / "s1.tif";
        TIFF* tif = TIFFOpen(p.c_str(), "w");
        ASSERT_NE(tif, nullptr);
        TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, 60000u);
        TIFFSetField(tif, TIFFTAG_IMAGELENGTH, 60000u);
        TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 8);
        TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
        TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
        TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
        TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, 60000u);
        std::vector<unsigned char> row(64, 7);
        ASSERT_GE(TIFFWriteRawStrip(tif, 0, row.data(), static_cast<tmsize_t>(row.size())), 0);
        TIFFClose(tif);
        ExpectError([&] { return ReadImageStack(folder, {}, {}); }, ErrorCode::kInvalidArgument,
                    {"s1.tif", "60000x60000", "truncated or corrupt"});
    }
}

TEST_F(StackTest, LooksLikeImageStackNeedsImagesAndNoDicom) {
    const Ch2& c = LoadCh2();
    fs::create_directories(dir_ / "d");
    WritePng(dir_ / "d" / "a.png", c.Slice(0), c.Plane(), 181, 217, 8, 0);
    EXPECT_TRUE(io::LooksLikeImageStack(dir_ / "d"));
    std::ofstream(dir_ / "d" / "IM0001.DCM") << "x";
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "d"));
    fs::remove(dir_ / "d" / "IM0001.DCM");
    std::ofstream(dir_ / "d" / "DICOMDIR") << "x";
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "d"));
    fs::remove(dir_ / "d" / "DICOMDIR");
    EXPECT_TRUE(io::LooksLikeImageStack(dir_ / "d"));
    EXPECT_FALSE(io::LooksLikeImageStack(dir_ / "d" / "a.png"));  // a file, not a folder
}

}  // namespace
}  // namespace surlens
