// Tests of renderer/image: PNG/JPEG round trips and refusals, bilinear resizing, float
// conversion, and the PSNR/SSIM metrics against closed forms and an independent reference.
#include "renderer/image.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "renderer/error.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

using Bytes = std::vector<std::uint8_t>;

// Deterministic pseudo-random bytes (a 64-bit LCG), so failures reproduce.
class Lcg {
  public:
    explicit Lcg(std::uint64_t seed)
        : state_(seed * 6364136223846793005ull + 1442695040888963407ull) {}
    std::uint32_t Next() {
        state_ = state_ * 6364136223846793005ull + 1442695040888963407ull;
        return static_cast<std::uint32_t>(state_ >> 33);
    }
    std::uint8_t Byte() { return static_cast<std::uint8_t>(Next() & 0xFF); }

  private:
    std::uint64_t state_;
};

std::uint8_t Clamp8(int v) { return static_cast<std::uint8_t>(std::clamp(v, 0, 255)); }

Image NoiseImage(int w, int h, std::uint64_t seed) {
    Image img(w, h);
    Lcg rng(seed);
    for (auto& v : img.rgba) v = rng.Byte();
    return img;
}

// A smooth, render-like image: shaded disc on a gradient, opaque.
Image SmoothImage(int w, int h) {
    Image img(w, h);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const double u = (x + 0.5) / w - 0.5, v = (y + 0.5) / h - 0.5;
            const double r2 = u * u + v * v;
            std::uint8_t* p = img.Pixel(x, y);
            if (r2 < 0.16) {
                const double shade = std::sqrt(1 - r2 / 0.16);
                p[0] = Clamp8(static_cast<int>(230 * shade + 20 * std::sin(20 * u)));
                p[1] = Clamp8(static_cast<int>(180 * shade + 30 * std::cos(15 * v)));
                p[2] = Clamp8(static_cast<int>(140 * shade));
            } else {
                p[0] = Clamp8(static_cast<int>(40 + 60 * u));
                p[1] = Clamp8(static_cast<int>(40 + 60 * v));
                p[2] = 60;
            }
            p[3] = 255;
        }
    }
    return img;
}

// The pattern pair that tests/unit reference values were computed for, with an independent
// direct (non-separable) NumPy implementation of the same SSIM definition.
void ReferencePair(int w, int h, Image& a, Image& b) {
    a = Image(w, h);
    b = Image(w, h);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            for (int c = 0; c < 3; ++c) {
                const int v = (x * x * 3 + y * 7 + c * 50 + ((x * y) % 17) * 5) % 256;
                a.Pixel(x, y)[c] = static_cast<std::uint8_t>(v);
                b.Pixel(x, y)[c] = Clamp8(v + ((x * 37 + y * 91 + c * 13) % 41) - 20);
            }
            a.Pixel(x, y)[3] = 255;
            b.Pixel(x, y)[3] = static_cast<std::uint8_t>(x * 7);  // alpha must not matter
        }
    }
}

Image AddNoise(const Image& src, int amplitude, std::uint64_t seed) {
    Image out = src;
    Lcg rng(seed);
    for (std::size_t i = 0; i < out.rgba.size(); ++i) {
        if (i % 4 == 3) continue;
        const int n = static_cast<int>(rng.Next() % static_cast<std::uint32_t>(2 * amplitude + 1)) -
                      amplitude;
        out.rgba[i] = Clamp8(out.rgba[i] + n);
    }
    return out;
}

void ExpectInvalid(const std::function<void()>& fn, const std::string& what) {
    try {
        fn();
        ADD_FAILURE() << what << ": no error was thrown";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << what << ": " << e.what();
        EXPECT_GT(std::string(e.what()).size(), 10u) << what;
    }
}

std::uint32_t Crc32(const std::uint8_t* data, std::size_t n) {
    std::uint32_t crc = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) {
        crc ^= data[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

std::uint32_t ReadBe32(const Bytes& b, std::size_t at) {
    return (std::uint32_t{b[at]} << 24) | (std::uint32_t{b[at + 1]} << 16) |
           (std::uint32_t{b[at + 2]} << 8) | std::uint32_t{b[at + 3]};
}

void WriteBe32(Bytes& b, std::size_t at, std::uint32_t v) {
    b[at] = static_cast<std::uint8_t>(v >> 24);
    b[at + 1] = static_cast<std::uint8_t>(v >> 16);
    b[at + 2] = static_cast<std::uint8_t>(v >> 8);
    b[at + 3] = static_cast<std::uint8_t>(v);
}

// Offset of the first chunk of `type` in a PNG (its length field), or 0.
std::size_t FindPngChunk(const Bytes& png, const char* type) {
    std::size_t at = 8;
    while (at + 12 <= png.size()) {
        const std::uint32_t len = ReadBe32(png, at);
        if (std::equal(type, type + 4, png.begin() + static_cast<std::ptrdiff_t>(at + 4)))
            return at;
        at += 12 + len;
    }
    return 0;
}

void FixPngCrc(Bytes& png, std::size_t chunk) {
    const std::uint32_t len = ReadBe32(png, chunk);
    WriteBe32(png, chunk + 8 + len, Crc32(png.data() + chunk + 4, 4 + len));
}

// PNG with the IHDR size rewritten (CRC fixed), so only the claimed size is wrong.
Bytes PngClaiming(std::uint32_t w, std::uint32_t h) {
    Bytes png = EncodePng(NoiseImage(4, 4, 1));
    const std::size_t ihdr = FindPngChunk(png, "IHDR");
    EXPECT_EQ(ihdr, 8u);
    WriteBe32(png, ihdr + 8, w);
    WriteBe32(png, ihdr + 12, h);
    FixPngCrc(png, ihdr);
    return png;
}

// Offset of the SOF0 marker of a JPEG, found by walking the marker segments; 0 when absent.
std::size_t FindSof0(const Bytes& jpg) {
    std::size_t i = 2;
    while (i + 12 < jpg.size() && jpg[i] == 0xFF) {
        if (jpg[i + 1] == 0xC0) return i;
        if (jpg[i + 1] == 0xDA) break;  // start of scan: no SOF0 before it
        i += 2 + ((std::size_t{jpg[i + 2]} << 8) | jpg[i + 3]);
    }
    return 0;
}

// JPEG with the SOF0 size rewritten.
Bytes JpegClaiming(std::uint16_t w, std::uint16_t h) {
    Bytes jpg = EncodeJpeg(SmoothImage(16, 16), 80);
    const std::size_t i = FindSof0(jpg);
    EXPECT_GT(i, 0u) << "no SOF0 marker in the encoded JPEG";
    if (i == 0) return jpg;
    jpg[i + 5] = static_cast<std::uint8_t>(h >> 8);
    jpg[i + 6] = static_cast<std::uint8_t>(h);
    jpg[i + 7] = static_cast<std::uint8_t>(w >> 8);
    jpg[i + 8] = static_cast<std::uint8_t>(w);
    return jpg;
}

Image Decode(const Bytes& png) { return DecodePng(png.data(), png.size()); }
Image DecodeJ(const Bytes& jpg) { return DecodeJpeg(jpg.data(), jpg.size()); }

ImageF ToFloat(const Image& img) {
    ImageF f(img.width, img.height);
    for (std::size_t i = 0; i < img.rgba.size(); ++i) f.rgba[i] = img.rgba[i] / 255.0f;
    return f;
}

// ---------------------------------------------------------------------------------------------
// Image basics and sizes

TEST(Image, ConstructionAndAccess) {
    Image img(3, 2);
    EXPECT_EQ(img.rgba.size(), 24u);
    EXPECT_TRUE(img.Valid());
    EXPECT_TRUE(
        std::all_of(img.rgba.begin(), img.rgba.end(), [](std::uint8_t v) { return v == 0; }));
    img.Pixel(2, 1)[0] = 7;
    EXPECT_EQ(img.rgba[(1 * 3 + 2) * 4], 7);
    EXPECT_EQ(img.Row(1), img.rgba.data() + 12);
    img.Fill(1, 2, 3, 4);
    EXPECT_EQ(img.Pixel(1, 1)[0], 1);
    EXPECT_EQ(img.Pixel(1, 1)[3], 4);
    EXPECT_FALSE(Image().Valid());
    Image broken(2, 2);
    broken.rgba.pop_back();
    EXPECT_FALSE(broken.Valid());
}

TEST(Image, SizesOutsideBoundsRefused) {
    ExpectInvalid([] { Image(0, 5); }, "width 0");
    ExpectInvalid([] { Image(5, 0); }, "height 0");
    ExpectInvalid([] { Image(-1, 5); }, "negative width");
    ExpectInvalid([] { Image(kMaxImageDimension + 1, 1); }, "width 16385");
    ExpectInvalid([] { Image(1, kMaxImageDimension + 1); }, "height 16385");
    ExpectInvalid([] { ImageF(0, 1); }, "ImageF width 0");
    ExpectInvalid([] { ImageF(1, kMaxImageDimension + 1); }, "ImageF height 16385");
    EXPECT_NO_THROW(Image(kMaxImageDimension, 1));
    EXPECT_NO_THROW(Image(1, kMaxImageDimension));

    const Image ok = NoiseImage(8, 8, 3);
    ExpectInvalid([&] { ResizeBilinear(ok, 0, 8); }, "resize to width 0");
    ExpectInvalid([&] { ResizeBilinear(ok, 8, kMaxImageDimension + 1); }, "resize to 16385");

    Image broken = ok;
    broken.rgba.resize(10);
    ExpectInvalid([&] { EncodePng(broken); }, "PNG of a short buffer");
    ExpectInvalid([&] { EncodeJpeg(broken, 80); }, "JPEG of a short buffer");
    ExpectInvalid([&] { ResizeBilinear(broken, 4, 4); }, "resize of a short buffer");
    ExpectInvalid([&] { CompareImages(broken, ok); }, "compare a short buffer");
    Image unsized;
    ExpectInvalid([&] { EncodePng(unsized); }, "PNG of an empty image");
    ExpectInvalid([&] { CompareImages(ok, NoiseImage(8, 9, 3)); }, "compare different sizes");
    ExpectInvalid([&] { CompareImagesF(ImageF(2, 2), ImageF(3, 2)); }, "compareF different sizes");
    ExpectInvalid([&] { EncodeJpeg(ok, 0); }, "JPEG quality 0");
    ExpectInvalid([&] { EncodeJpeg(ok, 101); }, "JPEG quality 101");
    ImageF fbroken(2, 2);
    fbroken.rgba.push_back(0);
    ExpectInvalid([&] { ToImage(fbroken); }, "ToImage of a long buffer");
}

// ---------------------------------------------------------------------------------------------
// PNG

TEST(Png, RoundTripRgbIsExactAndOpaque) {
    for (auto [w, h] : {std::pair{1, 1}, {17, 5}, {1, 300}, {256, 256}, {333, 7}}) {
        const Image src = NoiseImage(w, h, static_cast<std::uint64_t>(w * 1000 + h));
        const Bytes png = EncodePng(src);
        ASSERT_GT(png.size(), 8u);
        EXPECT_EQ(png[1], 'P');
        EXPECT_EQ(png[25], 2) << "colour type truecolour (RGB)";
        const Image back = Decode(png);
        ASSERT_EQ(back.width, w);
        ASSERT_EQ(back.height, h);
        for (std::size_t i = 0; i < src.rgba.size(); i += 4) {
            ASSERT_EQ(back.rgba[i], src.rgba[i]) << i;
            ASSERT_EQ(back.rgba[i + 1], src.rgba[i + 1]) << i;
            ASSERT_EQ(back.rgba[i + 2], src.rgba[i + 2]) << i;
            ASSERT_EQ(back.rgba[i + 3], 255) << i;
        }
    }
}

TEST(Png, RoundTripRgbaIsExact) {
    for (auto [w, h] : {std::pair{1, 1}, {31, 9}, {200, 150}}) {
        const Image src = NoiseImage(w, h, static_cast<std::uint64_t>(w + h));
        const Bytes png = EncodePng(src, /*with_alpha=*/true);
        EXPECT_EQ(png[25], 6) << "colour type truecolour + alpha";
        const Image back = Decode(png);
        EXPECT_EQ(back.width, w);
        EXPECT_EQ(back.height, h);
        EXPECT_EQ(back.rgba, src.rgba);
    }
    const Image smooth = SmoothImage(512, 384);
    EXPECT_EQ(Decode(EncodePng(smooth, true)).rgba, smooth.rgba);
    // A smooth frame compresses well even at the fast setting.
    EXPECT_LT(EncodePng(smooth).size(), smooth.PixelCount() * 3 / 4);
}

TEST(Png, LargestWidthRoundTrips) {
    const Image src = NoiseImage(kMaxImageDimension, 2, 9);
    EXPECT_EQ(Decode(EncodePng(src, true)).rgba, src.rgba);
}

TEST(Png, CorruptDataRefused) {
    const Bytes good = EncodePng(NoiseImage(64, 48, 5));
    ASSERT_NO_THROW(Decode(good));

    ExpectInvalid([] { DecodePng(nullptr, 0); }, "no data");
    const Bytes garbage = [] {
        Bytes b(1000);
        Lcg rng(77);
        for (auto& v : b) v = rng.Byte();
        return b;
    }();
    ExpectInvalid([&] { Decode(garbage); }, "random bytes");
    ExpectInvalid([&] { Decode(Bytes(good.begin(), good.begin() + 8)); }, "signature only");
    ExpectInvalid([&] { Decode(Bytes(good.begin(), good.begin() + 20)); }, "cut inside IHDR");
    ExpectInvalid([&] { Decode(Bytes(good.begin(), good.begin() + good.size() / 2)); },
                  "truncated at half");
    ExpectInvalid([&] { Decode(Bytes(good.begin(), good.end() - 12)); }, "IEND missing");

    const std::size_t idat = FindPngChunk(good, "IDAT");
    ASSERT_GT(idat, 0u);
    Bytes flipped = good;
    flipped[idat + 8 + 20] ^= 0x5A;
    ExpectInvalid([&] { Decode(flipped); }, "IDAT byte flipped (CRC mismatch)");
    FixPngCrc(flipped, idat);
    ExpectInvalid([&] { Decode(flipped); }, "IDAT byte flipped, CRC fixed (zlib stream corrupt)");

    Bytes bad_depth = good;
    bad_depth[24] = 7;  // bit depth 7 does not exist
    FixPngCrc(bad_depth, 8);
    ExpectInvalid([&] { Decode(bad_depth); }, "bit depth 7");
}

TEST(Png, ClaimedSizesRefused) {
    ExpectInvalid([] { Decode(PngClaiming(kMaxImageDimension + 1, 4)); }, "width 16385");
    ExpectInvalid([] { Decode(PngClaiming(4, 100000)); }, "height 100000");
    ExpectInvalid([] { Decode(PngClaiming(0, 4)); }, "width 0");
    // Within the size bound but far more than ~100 bytes of data can inflate to: refused before
    // a gigabyte is allocated.
    ExpectInvalid([] { Decode(PngClaiming(16000, 16000)); }, "16000 x 16000 from a tiny file");
    // Plausible size, wrong for the data: the decoder finds the stream too short.
    ExpectInvalid([] { Decode(PngClaiming(8, 8)); }, "8 x 8 claimed for 4 x 4 data");
}

// ---------------------------------------------------------------------------------------------
// JPEG

TEST(Jpeg, RoundTripWithinPsnrBoundAtQuality90) {
    const Image src = SmoothImage(320, 240);
    const Bytes jpg = EncodeJpeg(src, 90);
    ASSERT_GT(jpg.size(), 4u);
    EXPECT_EQ(jpg[0], 0xFF);
    EXPECT_EQ(jpg[1], 0xD8);
    const Image back = DecodeJ(jpg);
    ASSERT_EQ(back.width, 320);
    ASSERT_EQ(back.height, 240);
    for (std::size_t i = 3; i < back.rgba.size(); i += 4) ASSERT_EQ(back.rgba[i], 255);
    const ImageDiff d = CompareImages(src, back);
    EXPECT_GT(d.psnr_db, 38.0);
    EXPECT_GT(d.ssim, 0.97);
    EXPECT_LT(jpg.size(), src.PixelCount() * 3 / 4);
}

TEST(Jpeg, QualityIsMonotone) {
    const Image src = AddNoise(SmoothImage(256, 256), 6, 11);
    double last_psnr = 0, last_ssim = 0;
    std::size_t last_size = 0;
    for (int q : {10, 30, 50, 70, 89, 90, 95, 100}) {
        const Bytes jpg = EncodeJpeg(src, q);
        const ImageDiff d = CompareImages(src, DecodeJ(jpg));
        EXPECT_GT(d.psnr_db, last_psnr) << "quality " << q;
        EXPECT_GT(d.ssim, last_ssim) << "quality " << q;
        EXPECT_GT(jpg.size(), last_size) << "quality " << q;
        last_psnr = d.psnr_db;
        last_ssim = d.ssim;
        last_size = jpg.size();
    }
    EXPECT_GT(last_psnr, 45.0);  // quality 100, 4:4:4
}

TEST(Jpeg, ChromaSubsamplingSwitchesAt90) {
    // Sampling factors of the first component in SOF0: 0x22 = 4:2:0, 0x11 = 4:4:4.
    auto luma_sampling = [](const Bytes& jpg) -> int {
        const std::size_t i = FindSof0(jpg);
        return i == 0 ? -1 : jpg[i + 11];
    };
    const Image src = SmoothImage(64, 64);
    EXPECT_EQ(luma_sampling(EncodeJpeg(src, 89)), 0x22);
    EXPECT_EQ(luma_sampling(EncodeJpeg(src, 90)), 0x11);
    EXPECT_EQ(luma_sampling(EncodeJpeg(src, 100)), 0x11);
    EXPECT_EQ(luma_sampling(EncodeJpeg(src, 1)), 0x22);
}

TEST(Jpeg, OddSizesAndBufferReuse) {
    // Large, small, large again through the same per-thread compressor.
    for (auto [w, h] : {std::pair{1000, 700}, {1, 1}, {13, 7}, {7, 13}, {1000, 700}}) {
        const Image src = SmoothImage(w, h);
        const Image back = DecodeJ(EncodeJpeg(src, 85));
        EXPECT_EQ(back.width, w);
        EXPECT_EQ(back.height, h);
        // Tiny images are nearly all edge, so their bound is looser.
        EXPECT_GT(CompareImages(src, back).psnr_db, w >= 100 ? 35.0 : 20.0) << w << "x" << h;
    }
}

TEST(Jpeg, ThreadsEncodeIndependently) {
    const Image a = SmoothImage(300, 200), b = AddNoise(SmoothImage(200, 300), 20, 4);
    const Bytes ja = EncodeJpeg(a, 75), jb = EncodeJpeg(b, 95);
    std::array<bool, 2> same = {false, false};
    std::thread t1([&] {
        bool ok = true;
        for (int i = 0; i < 20; ++i) ok = ok && EncodeJpeg(a, 75) == ja;
        same[0] = ok;
    });
    std::thread t2([&] {
        bool ok = true;
        for (int i = 0; i < 20; ++i) ok = ok && EncodeJpeg(b, 95) == jb;
        same[1] = ok;
    });
    t1.join();
    t2.join();
    EXPECT_TRUE(same[0]);
    EXPECT_TRUE(same[1]);
}

TEST(Jpeg, CorruptDataRefused) {
    const Bytes good = EncodeJpeg(SmoothImage(96, 64), 80);
    ASSERT_NO_THROW(DecodeJ(good));
    ExpectInvalid([] { DecodeJpeg(nullptr, 0); }, "no data");
    Bytes garbage(2000);
    Lcg rng(5);
    for (auto& v : garbage) v = rng.Byte();
    ExpectInvalid([&] { DecodeJ(garbage); }, "random bytes");
    Bytes soi_garbage = garbage;
    soi_garbage[0] = 0xFF;
    soi_garbage[1] = 0xD8;
    ExpectInvalid([&] { DecodeJ(soi_garbage); }, "SOI then garbage");
    ExpectInvalid([&] { DecodeJ(Bytes(good.begin(), good.begin() + 2)); }, "SOI only");
    ExpectInvalid([&] { DecodeJ(Bytes(good.begin(), good.begin() + good.size() / 2)); },
                  "truncated at half");
    // A PNG is not a JPEG, and the other way round.
    const Bytes png = EncodePng(SmoothImage(8, 8));
    ExpectInvalid([&] { DecodeJ(png); }, "PNG given to the JPEG decoder");
    ExpectInvalid([&] { Decode(good); }, "JPEG given to the PNG decoder");
}

TEST(Jpeg, DecoderRecoversAfterEachRefusal) {
    // The per-thread decompressor must be usable after any failure (TurboJPEG leaves a failed
    // handle mid-stream; a shuffled test order caught this).
    const Bytes good = EncodeJpeg(SmoothImage(40, 24), 80);
    const Image expected = DecodeJ(good);
    Bytes garbage_after_soi(500, 0x55);
    garbage_after_soi[0] = 0xFF;
    garbage_after_soi[1] = 0xD8;
    const std::vector<Bytes> bad = {JpegClaiming(16, 0), JpegClaiming(20000, 16),
                                    Bytes(good.begin(), good.begin() + good.size() / 2),
                                    garbage_after_soi, Bytes(good.begin(), good.begin() + 3)};
    for (std::size_t i = 0; i < bad.size(); ++i) {
        ExpectInvalid([&] { DecodeJ(bad[i]); }, "bad input " + std::to_string(i));
        Image again;
        ASSERT_NO_THROW(again = DecodeJ(good)) << "after bad input " << i;
        EXPECT_EQ(again.rgba, expected.rgba) << "after bad input " << i;
    }
}

TEST(Jpeg, ClaimedSizesRefused) {
    ExpectInvalid([] { DecodeJ(JpegClaiming(20000, 16)); }, "width 20000");
    ExpectInvalid([] { DecodeJ(JpegClaiming(16, 0)); }, "height 0");
    ExpectInvalid([] { DecodeJ(JpegClaiming(16000, 16000)); }, "16000 x 16000 from a tiny file");
}

// ---------------------------------------------------------------------------------------------
// Files

TEST(WriteFile, WritesReplacesAndRefuses) {
    const auto dir = test::ScratchDir("image_write_file");
    const auto path = dir / "frame.png";
    const Bytes png = EncodePng(SmoothImage(40, 30));
    WriteFile(path, png);
    auto read = [](const std::filesystem::path& p) {
        std::ifstream in(p, std::ios::binary);
        return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    };
    EXPECT_EQ(read(path), png);
    const Bytes small = {1, 2, 3};
    WriteFile(path, small);
    EXPECT_EQ(read(path), small);
    WriteFile(path, Bytes{});
    EXPECT_EQ(std::filesystem::file_size(path), 0u);
    // Nothing but the file itself is left in the folder.
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                            std::filesystem::directory_iterator()),
              1);

    try {
        WriteFile(dir / "missing" / "frame.png", png);
        ADD_FAILURE() << "no error for a missing folder";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kNotFound) << e.what();
    }
    ExpectInvalid([&] { WriteFile(dir, png); }, "path is a folder");
}

// ---------------------------------------------------------------------------------------------
// Resize

TEST(Resize, ConstantImageStaysConstant) {
    Image src(37, 23);
    src.Fill(200, 13, 0, 255);
    for (auto [w, h] : {std::pair{37, 23}, {100, 50}, {74, 46}, {5, 3}, {1, 1}, {1000, 7}}) {
        const Image dst = ResizeBilinear(src, w, h);
        ASSERT_EQ(dst.width, w);
        ASSERT_EQ(dst.height, h);
        for (std::size_t i = 0; i < dst.rgba.size(); i += 4) {
            ASSERT_EQ(dst.rgba[i], 200);
            ASSERT_EQ(dst.rgba[i + 1], 13);
            ASSERT_EQ(dst.rgba[i + 2], 0);
            ASSERT_EQ(dst.rgba[i + 3], 255);
        }
    }
}

TEST(Resize, SameSizeIsIdentity) {
    const Image src = NoiseImage(45, 31, 8);
    EXPECT_EQ(ResizeBilinear(src, 45, 31).rgba, src.rgba);
}

TEST(Resize, LinearRampUpscaledTwiceIsExactInside) {
    // value 4x; target x maps to source x/2 - 0.25, so the exact value is 2x - 1.
    Image src(64, 3);
    for (int y = 0; y < 3; ++y) {
        for (int x = 0; x < 64; ++x) {
            std::uint8_t* p = src.Pixel(x, y);
            p[0] = static_cast<std::uint8_t>(4 * x);
            p[1] = static_cast<std::uint8_t>(252 - 4 * x);
            p[2] = 77;
            p[3] = static_cast<std::uint8_t>(2 * x);
        }
    }
    const Image dst = ResizeBilinear(src, 128, 6);
    for (int y = 0; y < 6; ++y) {
        for (int x = 1; x < 127; ++x) {
            const std::uint8_t* p = dst.Pixel(x, y);
            ASSERT_EQ(p[0], 2 * x - 1) << x;
            ASSERT_EQ(p[1], 252 - (2 * x - 1)) << x;
            ASSERT_EQ(p[2], 77) << x;
        }
        // Edges clamp to the border pixels.
        EXPECT_EQ(dst.Pixel(0, y)[0], 0);
        EXPECT_EQ(dst.Pixel(127, y)[0], 252);
    }
    // Alpha 2x: exact 2 * (x/2 - 0.25) = x - 0.5, rounded half up.
    EXPECT_EQ(dst.Pixel(10, 2)[3], 10);
}

TEST(Resize, LinearRampDownscaledTwiceIsExact) {
    // Target x samples source 2x + 0.5: value 4 * (2x + 0.5) = 8x + 2, with no clamping.
    Image src(64, 64);
    for (int y = 0; y < 64; ++y) {
        for (int x = 0; x < 64; ++x) {
            std::uint8_t* p = src.Pixel(x, y);
            p[0] = static_cast<std::uint8_t>(4 * x);
            p[1] = static_cast<std::uint8_t>(4 * y);
            p[2] = static_cast<std::uint8_t>(2 * x + 2 * y);
            p[3] = 255;
        }
    }
    const Image dst = ResizeBilinear(src, 32, 32);
    for (int y = 0; y < 32; ++y) {
        for (int x = 0; x < 32; ++x) {
            const std::uint8_t* p = dst.Pixel(x, y);
            ASSERT_EQ(p[0], 8 * x + 2);
            ASSERT_EQ(p[1], 8 * y + 2);
            ASSERT_EQ(p[2], 4 * x + 4 * y + 2);
        }
    }
}

TEST(Resize, PlaneRampAnyScaleWithinRounding) {
    // v = 2x + 3y is reproduced by bilinear interpolation; only rounding separates the result
    // from the exact value wherever the source coordinate needs no clamping.
    Image src(40, 30);
    for (int y = 0; y < 30; ++y) {
        for (int x = 0; x < 40; ++x) {
            src.Pixel(x, y)[0] = static_cast<std::uint8_t>(2 * x + 3 * y);
            src.Pixel(x, y)[3] = 255;
        }
    }
    for (auto [w, h] : {std::pair{100, 75}, {57, 41}, {23, 17}}) {
        const Image dst = ResizeBilinear(src, w, h);
        int checked = 0;
        for (int y = 0; y < h; ++y) {
            const double sy = (y + 0.5) * 30.0 / h - 0.5;
            if (sy < 0 || sy > 29) continue;
            for (int x = 0; x < w; ++x) {
                const double sx = (x + 0.5) * 40.0 / w - 0.5;
                if (sx < 0 || sx > 39) continue;
                const double exact = 2 * sx + 3 * sy;
                ASSERT_LE(std::abs(dst.Pixel(x, y)[0] - exact), 0.5 + 1e-3)
                    << w << "x" << h << " at " << x << "," << y;
                ++checked;
            }
        }
        EXPECT_GT(checked, w * h / 2);
    }
}

// ---------------------------------------------------------------------------------------------
// Float images

TEST(ToImage, RoundsClampsAndKeepsAlpha) {
    ImageF f(4, 1);
    const std::array<float, 16> values = {
        0.0f,         1.0f,       0.5f,
        0.25f,  // 0, 255, 128, 64
        0.4f / 255,   0.6f / 255, 254.4f / 255,
        1.0f,  // 0, 1, 254, 255
        -0.5f,        1.5f,       std::nanf(""),
        0.0f,  // clamped, NaN -> 0
        100.0f / 255, 3.0f / 255, std::numeric_limits<float>::infinity(),
        0.5f};
    std::copy(values.begin(), values.end(), f.rgba.begin());
    const Image img = ToImage(f);
    const std::array<int, 16> expected = {0, 255, 128, 64, 0,   1, 254, 255,
                                          0, 255, 0,   0,  100, 3, 255, 128};
    for (std::size_t i = 0; i < 16; ++i) EXPECT_EQ(img.rgba[i], expected[i]) << i;
    // Every 8-bit value survives the trip through float.
    Image all(256, 1);
    for (int x = 0; x < 256; ++x) {
        for (int c = 0; c < 4; ++c) all.Pixel(x, 0)[c] = static_cast<std::uint8_t>(x);
    }
    EXPECT_EQ(ToImage(ToFloat(all)).rgba, all.rgba);
}

// ---------------------------------------------------------------------------------------------
// Metrics

TEST(Metrics, IdenticalImages) {
    const Image a = NoiseImage(50, 40, 2);
    const ImageDiff d = CompareImages(a, a);
    EXPECT_TRUE(std::isinf(d.psnr_db));
    EXPECT_GT(d.psnr_db, 0);
    EXPECT_DOUBLE_EQ(d.ssim, 1.0);
    EXPECT_EQ(d.max_abs_error, 0);
    EXPECT_EQ(d.mean_abs_error, 0.0);
    EXPECT_EQ(d.rmse, 0.0);
    // Small images use the truncated window; identical is still exactly 1.
    const Image s = NoiseImage(3, 2, 4);
    EXPECT_DOUBLE_EQ(CompareImages(s, s).ssim, 1.0);
    const ImageF f = ToFloat(a);
    const ImageDiff df = CompareImagesF(f, f);
    EXPECT_TRUE(std::isinf(df.psnr_db));
    EXPECT_DOUBLE_EQ(df.ssim, 1.0);
}

TEST(Metrics, AlphaIsIgnored) {
    const Image a = NoiseImage(20, 20, 6);
    Image b = a;
    for (std::size_t i = 3; i < b.rgba.size(); i += 4)
        b.rgba[i] = static_cast<std::uint8_t>(~b.rgba[i]);
    const ImageDiff d = CompareImages(a, b);
    EXPECT_TRUE(std::isinf(d.psnr_db));
    EXPECT_DOUBLE_EQ(d.ssim, 1.0);
}

TEST(Metrics, SinglePixelOffByOneClosedForm) {
    for (auto [w, h] : {std::pair{16, 16}, {1, 1}, {100, 3}}) {
        Image a(w, h);
        a.Fill(100, 100, 100, 255);
        Image b = a;
        b.Pixel(w / 2, h / 2)[1] = 101;
        const double n = 3.0 * w * h;
        const ImageDiff d = CompareImages(a, b);
        // MSE = 1 / n, so PSNR = 10 log10(255^2 n).
        EXPECT_NEAR(d.psnr_db, 10.0 * std::log10(255.0 * 255.0 * n), 1e-9) << w << "x" << h;
        EXPECT_EQ(d.max_abs_error, 1);
        EXPECT_NEAR(d.mean_abs_error, 1.0 / n, 1e-15);
        EXPECT_NEAR(d.rmse, std::sqrt(1.0 / n), 1e-15);
        EXPECT_LT(d.ssim, 1.0);
        EXPECT_GT(d.ssim, 0.99);
    }
    // 16 x 16: 10 log10(65025 * 768) = 76.9844... dB.
    Image a(16, 16), b(16, 16);
    b.Pixel(3, 4)[0] = 1;
    EXPECT_NEAR(CompareImages(a, b).psnr_db, 76.98442, 1e-4);
}

TEST(Metrics, ConstantImagesSsimClosedForm) {
    // No variance anywhere: SSIM = (2 c1 c2 + C1) / (c1^2 + c2^2 + C1), C1 = (0.01 * 255)^2,
    // for the valid-region path (40 x 30) and the truncated-window path (6 x 5) alike.
    const double C1 = (0.01 * 255) * (0.01 * 255);
    for (auto [w, h] : {std::pair{40, 30}, {6, 5}}) {
        for (auto [c1, c2] : {std::pair{100, 110}, {10, 30}, {0, 255}, {200, 201}}) {
            Image a(w, h), b(w, h);
            a.Fill(static_cast<std::uint8_t>(c1), static_cast<std::uint8_t>(c1),
                   static_cast<std::uint8_t>(c1), 255);
            b.Fill(static_cast<std::uint8_t>(c2), static_cast<std::uint8_t>(c2),
                   static_cast<std::uint8_t>(c2), 255);
            const double expected = (2.0 * c1 * c2 + C1) / (double(c1) * c1 + double(c2) * c2 + C1);
            EXPECT_NEAR(CompareImages(a, b).ssim, expected, 1e-9) << c1 << " vs " << c2;
            const double diff = std::abs(c1 - c2);
            EXPECT_NEAR(CompareImages(a, b).psnr_db, 20 * std::log10(255.0 / diff), 1e-9);
        }
    }
}

TEST(Metrics, MatchesIndependentReference) {
    // Values from a direct 2-D NumPy evaluation of the documented definition (Gaussian 11x11,
    // sigma 1.5, valid region / truncated window) on ReferencePair.
    struct Case {
        int w, h;
        double ssim, psnr, mae;
    };
    for (const Case& c : {Case{40, 30, 0.9922660119707558, 26.849845867587476, 9.973888888888888},
                          Case{8, 30, 0.9873855038913459, 26.77422172452072, 10.07638888888889},
                          Case{6, 5, 0.9813389493310296, 26.898096188095725, 9.822222222222223}}) {
        Image a, b;
        ReferencePair(c.w, c.h, a, b);
        const ImageDiff d = CompareImages(a, b);
        EXPECT_NEAR(d.ssim, c.ssim, 1e-10) << c.w << "x" << c.h;
        EXPECT_NEAR(d.psnr_db, c.psnr, 1e-9) << c.w << "x" << c.h;
        EXPECT_NEAR(d.mean_abs_error, c.mae, 1e-12) << c.w << "x" << c.h;
        EXPECT_EQ(d.max_abs_error, 20);
    }
}

TEST(Metrics, SsimIsSymmetric) {
    const Image a = SmoothImage(64, 48);
    const Image b = AddNoise(a, 25, 3);
    const ImageDiff ab = CompareImages(a, b), ba = CompareImages(b, a);
    EXPECT_DOUBLE_EQ(ab.ssim, ba.ssim);
    EXPECT_DOUBLE_EQ(ab.psnr_db, ba.psnr_db);
    EXPECT_EQ(ab.max_abs_error, ba.max_abs_error);
    Image s, t;
    ReferencePair(7, 9, s, t);
    EXPECT_DOUBLE_EQ(CompareImages(s, t).ssim, CompareImages(t, s).ssim);
}

TEST(Metrics, SsimAndPsnrDecreaseWithNoise) {
    const Image clean = SmoothImage(128, 96);
    double last_ssim = 1.0, last_psnr = std::numeric_limits<double>::infinity();
    for (int amplitude : {1, 3, 8, 20, 50, 120}) {
        const ImageDiff d = CompareImages(clean, AddNoise(clean, amplitude, 99));
        EXPECT_LT(d.ssim, last_ssim) << "noise " << amplitude;
        EXPECT_LT(d.psnr_db, last_psnr) << "noise " << amplitude;
        EXPECT_LE(d.max_abs_error, amplitude);
        EXPECT_GE(d.ssim, -1.0);
        last_ssim = d.ssim;
        last_psnr = d.psnr_db;
    }
    EXPECT_LT(last_ssim, 0.5);
}

TEST(Metrics, FloatMetricsMatchEightBit) {
    Image a, b;
    ReferencePair(40, 30, a, b);
    const ImageDiff d8 = CompareImages(a, b);
    const ImageDiff df = CompareImagesF(ToFloat(a), ToFloat(b));
    EXPECT_NEAR(df.psnr_db, d8.psnr_db, 1e-4);
    EXPECT_NEAR(df.ssim, d8.ssim, 1e-6);
    EXPECT_NEAR(df.mean_abs_error, d8.mean_abs_error, 1e-4);
    EXPECT_EQ(df.max_abs_error, d8.max_abs_error);

    // A float error of 1.3/255 on one value: max rounds to 1, PSNR from the unrounded error.
    ImageF f(10, 10), g(10, 10);
    g.Pixel(4, 5)[2] = 1.3f / 255;
    const ImageDiff d = CompareImagesF(f, g);
    EXPECT_EQ(d.max_abs_error, 1);
    EXPECT_NEAR(d.psnr_db, 10 * std::log10(255.0 * 255.0 * 300 / (1.3 * 1.3)), 1e-4);

    g.Pixel(1, 1)[0] = std::nanf("");
    ExpectInvalid([&] { CompareImagesF(f, g); }, "NaN in a float image");
    g.Pixel(1, 1)[0] = 0;
    g.Pixel(1, 1)[3] = std::nanf("");  // alpha is not compared, so not checked either
    EXPECT_NO_THROW(CompareImagesF(f, g));
}

}  // namespace
}  // namespace surlens
