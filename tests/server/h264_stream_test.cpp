// The streamed view's H.264 encoder (server/h264_stream.h) on real rendered frames of Colin27,
// decoded back by FFmpeg's command-line decoder as a browser's would: one key frame first, then
// small predicted frames; a new key frame on a size change and after Reset; the RFC 6381 codec
// string from the SPS; the rate factor changed without a key frame; and the pixels decoded at
// about the quality JPEG gives.
#include "server/h264_stream.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "renderer/camera.h"
#include "renderer/error.h"
#include "renderer/image.h"
#include "renderer/renderer.h"
#include "tests/support/h264_decode.h"
#include "tests/support/scenes.h"

namespace surlens::server {
namespace {

namespace fs = std::filesystem;

// Frames of a rotation of Colin27 (MR-Default, shaded) at interactive quality, opaque over black
// as the encoder sees them.
std::vector<Image> Rotation(int width, int height, int frames) {
    static auto renderer = CreateCpuRenderer(0);
    auto cases = bench::MakeCases("colin1mm", SURLENS_DATA_DIR, true);
    Scene s = cases.at(0).base;
    s.width = width;
    s.height = height;
    s.settings.quality = Quality::kInteractive;
    s.settings.resolution_scale = 1;
    std::vector<Image> out;
    for (int i = 0; i < frames; ++i) {
        Image img = renderer->Render(s);
        for (std::size_t p = 0; p < img.PixelCount(); ++p) img.rgba[p * 4 + 3] = 255;
        out.push_back(std::move(img));
        Azimuth(s.camera, 2.0);
    }
    return out;
}

// The Annex B stream decoded by ffmpeg into RGB frames of this size (none when it fails).
std::vector<Image> Decode(const std::string& stream, int width, int height) {
    auto frames = test::DecodeH264(stream, width, height, fs::temp_directory_path());
    return frames ? std::move(*frames) : std::vector<Image>{};
}

class H264StreamTest : public ::testing::Test {
  protected:
    void SetUp() override {
        std::string why;
        if (!X264Available(&why)) FAIL() << "libx264 through FFmpeg is part of setup: " << why;
    }
};

TEST_F(H264StreamTest, AKeyFrameThenSmallPredictedFramesThatDecodeAsWellAsJpeg) {
    const auto frames = Rotation(480, 360, 12);
    H264Stream h;
    std::string stream;
    std::size_t key_bytes = 0, predicted_bytes = 0;
    for (std::size_t i = 0; i < frames.size(); ++i) {
        const H264Stream::Packet p = h.Encode(frames[i], 23);
        EXPECT_EQ(p.key, i == 0) << "frame " << i;
        EXPECT_EQ(p.crf, 23);
        EXPECT_EQ(p.codec.rfind("avc1.", 0), 0u) << p.codec;
        EXPECT_EQ(p.codec.size(), 11u) << p.codec;
        (i == 0 ? key_bytes : predicted_bytes) += p.bytes.size();
        stream.append(p.bytes.begin(), p.bytes.end());
    }
    const double mean_predicted =
        static_cast<double>(predicted_bytes) / static_cast<double>(frames.size() - 1);
    EXPECT_LT(mean_predicted, 0.6 * static_cast<double>(key_bytes))
        << "a 2-degree step predicts from the last frame";

    const auto decoded = Decode(stream, 480, 360);
    ASSERT_EQ(decoded.size(), frames.size()) << "every frame decodes, in order";
    double worst = 1e9;
    for (std::size_t i = 0; i < frames.size(); ++i) {
        worst = std::min(worst, CompareImages(decoded[i], frames[i]).psnr_db);
    }
    EXPECT_GT(worst, 35.0) << "interactive frames keep the issue's 35 dB floor";
    // The same frames as JPEG at the interactive default quality, for scale.
    const EncodedFrame jpeg = EncodeOnHost(frames.back(), {false, 85});
    EXPECT_LT(mean_predicted, static_cast<double>(jpeg.bytes.size()));
}

TEST_F(H264StreamTest, ANewSizeOrAResetStartsANewStreamAndAHigherCrfNeedsNone) {
    const auto small = Rotation(320, 240, 4);
    const auto large = Rotation(480, 360, 2);
    H264Stream h;
    EXPECT_TRUE(h.Encode(small[0], 23).key);
    const std::size_t at23 = h.Encode(small[1], 23).bytes.size();
    const H264Stream::Packet coarse = h.Encode(small[2], 40);
    EXPECT_FALSE(coarse.key) << "a new rate factor is no new stream";
    EXPECT_EQ(coarse.crf, 40);
    EXPECT_LT(coarse.bytes.size(), at23);
    EXPECT_TRUE(h.Encode(large[0], 23).key) << "a new size";
    EXPECT_FALSE(h.Encode(large[1], 23).key);
    h.Reset();
    EXPECT_FALSE(h.started());
    EXPECT_TRUE(h.Encode(small[3], 23).key) << "after Reset";

    // The decoder sees two streams glued together, each starting at its key frame: the first
    // one's frames at 320 x 240 decode.
    H264Stream again;
    std::string stream;
    for (const auto& f : small) {
        const auto bytes = again.Encode(f, 23).bytes;
        stream.append(bytes.begin(), bytes.end());
    }
    EXPECT_EQ(Decode(stream, 320, 240).size(), small.size());
}

TEST_F(H264StreamTest, OddOrTinyFramesAreRefusedAndTheNextFrameStartsAgain) {
    H264Stream h;
    try {
        h.Encode(Image(101, 64), 23);
        FAIL() << "an odd width";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("even"), std::string::npos) << e.what();
    }
    EXPECT_THROW(h.Encode(Image(8, 8), 23), Error);
    EXPECT_FALSE(h.started());
    Image ok(64, 64);
    ok.Fill(40, 80, 120, 255);
    EXPECT_TRUE(h.Encode(ok, 23).key);
}

TEST(H264CodecString, ComesFromTheFirstSps) {
    // A start code, an access unit delimiter, then an SPS of profile 100 (High), constraints 0,
    // level 31.
    const std::vector<std::uint8_t> au = {0x00, 0x00, 0x00, 0x01, 0x09, 0xf0, 0x00,
                                          0x00, 0x01, 0x67, 0x64, 0x00, 0x1f, 0xac};
    EXPECT_EQ(H264Stream::CodecString(au), "avc1.64001f");
    EXPECT_EQ(H264Stream::CodecString({0x00, 0x00, 0x01, 0x65, 0x88, 0x84, 0x00, 0x00}), "");
    EXPECT_EQ(H264Stream::CodecString({}), "");
}

TEST(H264Crf, FollowsTheLinkLadderDown) {
    EXPECT_EQ(H264CrfForJpegQuality(85), 12) << "about JPEG 85's PSNR (docs/BENCHMARKS.md)";
    EXPECT_EQ(H264CrfForJpegQuality(35), 32);
    EXPECT_GT(H264CrfForJpegQuality(55), H264CrfForJpegQuality(70));
    EXPECT_LE(H264CrfForJpegQuality(1), 51);
}

}  // namespace
}  // namespace surlens::server
