// H.264 frames through the real daemon (RenderSettings.format IMAGE_FORMAT_H264,
// docs/PROTOCOL.md "H.264 frames"): the WebSocket's hello offers it, a view's moving frames are
// one stream that FFmpeg's decoder reads end to end (a key frame first, every frame in order), the
// still that ends the burst is lossless PNG, a moving frame in another format makes the next H.264
// frame a key frame, gRPC Stream gets the same, and a single Render refuses it.
#include <gtest/gtest.h>

#include <thread>

#include "renderer/image.h"
#include "tests/integration/harness.h"
#include "tests/support/h264_decode.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("h264_") + info->name();
}

pb::Scene MovingScene(const std::string& id, int i, pb::ImageFormat format) {
    pb::Scene s = SmallScene(id, 320, 240);
    s.mutable_settings()->set_format(format);
    s.mutable_transfer_function()->set_shift(i * 2.0);
    return s;
}

std::string UpdateJson(std::uint64_t id, const pb::Scene& scene) {
    pb::ClientMessage m;
    m.mutable_update()->set_update_id(id);
    *m.mutable_update()->mutable_scene() = scene;
    return ToJson(m);
}

// How many frames FFmpeg's H.264 decoder gets out of an Annex B stream (-1: it failed).
int DecodedFrames(const fs::path& dir, const std::string& stream, int width, int height) {
    const auto frames = test::DecodeH264(stream, width, height, dir);
    return frames ? static_cast<int>(frames->size()) : -1;
}

// The frames of one burst of updates, up to and including the still.
std::vector<WsFrame> Burst(WsClient& ws, const std::string& id, std::uint64_t first, int updates,
                           pb::ImageFormat format) {
    for (int i = 0; i < updates; ++i) {
        ws.SendText(UpdateJson(first + static_cast<std::uint64_t>(i),
                               MovingScene(id, static_cast<int>(first) + i, format)));
        std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    std::vector<WsFrame> frames;
    while (auto m = ReadUntil(
               ws, [](const WsClient::Message& msg) { return msg.binary; }, 10s)) {
        frames.push_back(*ParseWsFrame(m->data));
        const auto& st = frames.back().header.stats();
        if (st.quality() == pb::QUALITY_STILL && !st.preview()) break;
    }
    return frames;
}

TEST(H264, WebSocketMovingFramesAreOneStreamAndTheStillIsPng) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    WsClient ws;
    std::string err;
    ASSERT_TRUE(ws.Connect(d.http_port(), "", "", &err)) << err;
    auto hello = ws.Read();
    ASSERT_TRUE(hello);
    const auto h = ParseServerMessage(hello->data);
    ASSERT_TRUE(h && h->has_hello()) << hello->data;
    ASSERT_EQ(h->hello().video_codecs_size(), 1) << hello->data;
    EXPECT_EQ(h->hello().video_codecs(0), "h264");

    const auto frames = Burst(ws, info.id(), 1, 12, pb::IMAGE_FORMAT_H264);
    ASSERT_GE(frames.size(), 3u);
    std::string stream;
    int moving = 0;
    for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
        const pb::Frame& f = frames[i].header;
        if (f.stats().preview()) continue;  // a progressive still's JPEG first pass
        EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_H264) << "frame " << i;
        EXPECT_EQ(f.key_frame(), moving == 0) << "frame " << i;
        EXPECT_EQ(f.codec().rfind("avc1.", 0), 0u) << f.codec();
        // Sent at the render's size (interactive: half the viewport), the viewer scales it.
        EXPECT_EQ(f.width(), 160);
        EXPECT_EQ(f.height(), 120);
        EXPECT_GT(f.stats().h264_crf(), 0);
        EXPECT_EQ(f.stats().jpeg_quality(), 0);
        EXPECT_EQ(f.stats().encoder().rfind("h264 (libx264", 0), 0u) << f.stats().encoder();
        stream += frames[i].image;
        ++moving;
    }
    ASSERT_GE(moving, 2);
    EXPECT_EQ(DecodedFrames(d.scratch(), stream, 160, 120), moving)
        << "every moving frame decodes, in order";
    const pb::Frame& still = frames.back().header;
    EXPECT_EQ(still.format(), pb::IMAGE_FORMAT_PNG);
    EXPECT_EQ(still.width(), 320);
    EXPECT_FALSE(still.key_frame());

    // The stream goes on across the still: the next burst's first frame predicts from the last.
    const auto next = Burst(ws, info.id(), 100, 3, pb::IMAGE_FORMAT_H264);
    ASSERT_GE(next.size(), 2u);
    EXPECT_EQ(next.front().header.format(), pb::IMAGE_FORMAT_H264);
    EXPECT_FALSE(next.front().header.key_frame());

    // A moving frame as JPEG (the client changed its mind) ends the stream: H.264 starts again
    // with a key frame.
    const auto jpeg = Burst(ws, info.id(), 200, 2, pb::IMAGE_FORMAT_JPEG);
    ASSERT_GE(jpeg.size(), 2u);
    EXPECT_EQ(jpeg.front().header.format(), pb::IMAGE_FORMAT_JPEG);
    const auto again = Burst(ws, info.id(), 300, 2, pb::IMAGE_FORMAT_H264);
    ASSERT_GE(again.size(), 2u);
    EXPECT_EQ(again.front().header.format(), pb::IMAGE_FORMAT_H264);
    EXPECT_TRUE(again.front().header.key_frame());

    // The operator's view: frames and key frames counted, one encoder held while the view lives.
    const auto metric = [&](const char* name) {
        return MetricValue(HttpRequest(d.http_port(), "/metrics")->body, name).value_or(-1);
    };
    EXPECT_GE(metric("surlens_h264_frames_total"), moving + 2);
    EXPECT_EQ(metric("surlens_h264_key_frames_total"), 2);
    EXPECT_EQ(metric("surlens_h264_encoders"), 1);
}

// Every still in two passes (--progressive-still-ms 0): the first pass is a JPEG outside the
// stream, and the stream goes on after it.
// An operator can turn it off: the hello offers nothing, and a view that asks gets JPEG.
TEST(H264, NoH264TurnsItOff) {
    DaemonOptions o;
    o.args = {"--no-h264"};
    Daemon d(TestName(), o);
    EXPECT_NE(d.Log().find("video: no H.264 (turned off by --no-h264)"), std::string::npos)
        << d.Log();
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    const auto hello = ws.Read();
    ASSERT_TRUE(hello);
    const auto h = ParseServerMessage(hello->data);
    ASSERT_TRUE(h && h->has_hello());
    EXPECT_EQ(h->hello().video_codecs_size(), 0) << hello->data;
    const auto frames = Burst(ws, info.id(), 1, 2, pb::IMAGE_FORMAT_H264);
    ASSERT_GE(frames.size(), 2u);
    EXPECT_EQ(frames.front().header.format(), pb::IMAGE_FORMAT_JPEG);
    EXPECT_EQ(frames.back().header.format(), pb::IMAGE_FORMAT_PNG);
}

TEST(H264, AClosedSessionReleasesItsEncoder) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    const auto metric = [&](const char* name) {
        return MetricValue(HttpRequest(d.http_port(), "/metrics")->body, name).value_or(-1);
    };
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        ASSERT_TRUE(ws.Read());  // hello
        ASSERT_GE(Burst(ws, info.id(), 1, 3, pb::IMAGE_FORMAT_H264).size(), 2u);
        EXPECT_EQ(metric("surlens_h264_encoders"), 1);
    }
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (metric("surlens_h264_encoders") != 0 && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(50ms);
    }
    EXPECT_EQ(metric("surlens_h264_encoders"), 0) << "the view and its encoder are gone";
}

TEST(H264, GrpcStreamGetsItAndASingleRenderRefusesIt) {
    DaemonOptions o;
    o.args = {"--progressive-still-ms", "0"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    {
        auto ctx = Ctx(120s);
        auto s = render->Stream(ctx.get());
        for (int i = 1; i <= 6; ++i) {
            pb::SceneUpdate u;
            u.set_update_id(static_cast<std::uint64_t>(i));
            *u.mutable_scene() = MovingScene(info.id(), i, pb::IMAGE_FORMAT_H264);
            ASSERT_TRUE(s->Write(u));
            std::this_thread::sleep_for(std::chrono::milliseconds(30));
        }
        // The still comes while the stream is open (at its end it would come in one pass).
        std::this_thread::sleep_for(std::chrono::milliseconds(1500));
        ASSERT_TRUE(s->WritesDone());
        std::vector<pb::Frame> frames;
        pb::Frame f;
        while (s->Read(&f)) frames.push_back(f);
        ASSERT_TRUE(s->Finish().ok());
        ASSERT_GE(frames.size(), 2u);
        std::string stream;
        int moving = 0;
        int previews = 0;
        for (const auto& fr : frames) {
            if (fr.stats().preview()) {
                EXPECT_EQ(fr.format(), pb::IMAGE_FORMAT_JPEG);
                ++previews;
                continue;
            }
            if (fr.stats().quality() != pb::QUALITY_INTERACTIVE) continue;
            EXPECT_EQ(fr.format(), pb::IMAGE_FORMAT_H264);
            EXPECT_EQ(fr.key_frame(), moving == 0);
            stream += fr.image();
            ++moving;
        }
        EXPECT_EQ(frames.back().format(), pb::IMAGE_FORMAT_PNG);
        EXPECT_EQ(previews, 1) << "the still's first pass";
        if (moving > 0) {
            EXPECT_EQ(DecodedFrames(d.scratch(), stream, 160, 120), moving);
        }
    }
    pb::RenderRequest req;
    *req.mutable_scene() = MovingScene(info.id(), 0, pb::IMAGE_FORMAT_H264);
    req.mutable_scene()->mutable_settings()->set_quality(pb::QUALITY_INTERACTIVE);
    pb::Frame out;
    auto ctx = Ctx();
    const grpc::Status st = render->Render(ctx.get(), req, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("IMAGE_FORMAT_H264"), std::string::npos)
        << st.error_message();
    // At still quality the same request is a lossless still.
    req.mutable_scene()->mutable_settings()->set_quality(pb::QUALITY_STILL);
    auto ctx2 = Ctx();
    ASSERT_TRUE(render->Render(ctx2.get(), req, &out).ok());
    EXPECT_EQ(out.format(), pb::IMAGE_FORMAT_PNG);
}

}  // namespace
}  // namespace surlens::itest
