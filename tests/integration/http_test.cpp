// The daemon over HTTP: the static web client, /healthz, /metrics, and the /ws WebSocket protocol
// of docs/PROTOCOL.md, with a real Beast client.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <numeric>
#include <thread>

#include "renderer/image.h"
#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("http_") + info->name();
}

std::string UpdateJson(std::uint64_t id, const pb::Scene& scene) {
    pb::ClientMessage m;
    m.mutable_update()->set_update_id(id);
    *m.mutable_update()->mutable_scene() = scene;
    return ToJson(m);
}

// Connects, checks the hello, returns the client.
std::unique_ptr<WsClient> Connect(const Daemon& d, const std::string& origin = "") {
    auto ws = std::make_unique<WsClient>();
    std::string err;
    EXPECT_TRUE(ws->Connect(d.http_port(), origin, "", &err)) << err;
    auto hello = ws->Read();
    EXPECT_TRUE(hello && !hello->binary);
    auto m = ParseServerMessage(hello ? hello->data : "");
    EXPECT_TRUE(m && m->has_hello()) << (hello ? hello->data : "");
    return ws;
}

TEST(Http, ServesTheWebClientFromTheRepository) {
    const fs::path index = fs::path(SURLENS_SOURCE_DIR) / "web-client" / "index.html";
    if (!fs::exists(index)) GTEST_SKIP() << "web-client/index.html is not written yet";
    Daemon d(TestName());  // no --web-root: the default finds the repository's web-client/
    auto r = HttpRequest(d.http_port(), "/");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_EQ(r->body, ReadFile(index));
    EXPECT_EQ(r->headers["content-type"], "text/html; charset=utf-8");
}

TEST(Http, StaticFilesMimeTypesEtagsAndNoTraversal) {
    const fs::path web = Scratch(TestName()) / "web";
    fs::create_directories(web / "js");
    fs::create_directories(web / "sub");
    std::ofstream(web / "index.html") << "<!doctype html><title>SurLens</title>";
    std::ofstream(web / "js" / "app.js") << "console.log('surlens');";
    std::ofstream(web / "style.css") << "body{}";
    std::ofstream(web / "sub" / "index.html") << "sub";
    std::ofstream(web / ".secret") << "hidden";
    std::ofstream(web.parent_path() / "outside.txt") << "outside";
    DaemonOptions o;
    o.args = {"--web-root", web.string()};
    Daemon d(TestName(), o);

    auto r = HttpRequest(d.http_port(), "/");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_EQ(r->body, "<!doctype html><title>SurLens</title>");
    EXPECT_EQ(r->headers["content-type"], "text/html; charset=utf-8");
    EXPECT_EQ(r->headers["cache-control"], "no-cache");
    const std::string etag = r->headers["etag"];
    ASSERT_FALSE(etag.empty());
    auto again = HttpRequest(d.http_port(), "/index.html", "GET", {{"If-None-Match", etag}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304);
    EXPECT_TRUE(again->body.empty());

    r = HttpRequest(d.http_port(), "/js/app.js?v=3");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_EQ(r->headers["content-type"], "text/javascript; charset=utf-8");
    EXPECT_EQ(HttpRequest(d.http_port(), "/style.css")->headers["content-type"],
              "text/css; charset=utf-8");
    EXPECT_EQ(HttpRequest(d.http_port(), "/sub/")->body, "sub");
    auto head = HttpRequest(d.http_port(), "/js/app.js", "HEAD");
    ASSERT_TRUE(head);
    EXPECT_EQ(head->status, 200);
    EXPECT_EQ(head->headers["content-length"], "23");

    for (const char* bad :
         {"/../outside.txt", "/%2e%2e/outside.txt", "/js/..%2f..%2foutside.txt", "/.secret",
          "/js/%2e%2e/%2e%2e/outside.txt", "/nothing.html", "/%00index.html"}) {
        auto res = HttpRequest(d.http_port(), bad);
        ASSERT_TRUE(res) << bad;
        EXPECT_EQ(res->status, 404) << bad;
        EXPECT_EQ(res->body.find("outside"), std::string::npos) << bad;
    }
    EXPECT_EQ(HttpRequest(d.http_port(), "/", "POST")->status, 405);
    EXPECT_EQ(HttpRequest(d.http_port(), "/ws")->status, 426);
}

TEST(Http, HealthzAndMetrics) {
    Daemon d(TestName());
    auto h = HttpRequest(d.http_port(), "/healthz");
    ASSERT_TRUE(h);
    EXPECT_EQ(h->status, 200);
    EXPECT_EQ(h->headers["content-type"], "application/json");
    EXPECT_NE(h->body.find("\"status\":\"ok\""), std::string::npos) << h->body;
    EXPECT_TRUE(h->body.find("\"backend\":\"cpu") != std::string::npos ||
                h->body.find("\"backend\":\"cuda") != std::string::npos)
        << h->body;
    EXPECT_NE(h->body.find("\"volumes\":0"), std::string::npos) << h->body;

    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 64, 64);
    pb::Frame f;
    ASSERT_TRUE(d.Renders()->Render(Ctx(60s).get(), req, &f).ok());
    pb::GetVolumeRequest get;
    get.set_id(std::string(64, '0'));
    pb::VolumeInfo out;
    EXPECT_EQ(d.Volumes()->GetVolume(Ctx().get(), get, &out).error_code(),
              grpc::StatusCode::NOT_FOUND);

    EXPECT_NE(HttpRequest(d.http_port(), "/healthz")->body.find("\"volumes\":1"),
              std::string::npos);
    auto m = HttpRequest(d.http_port(), "/metrics");
    ASSERT_TRUE(m);
    EXPECT_EQ(m->status, 200);
    EXPECT_NE(m->headers["content-type"].find("text/plain"), std::string::npos);
    const std::string& t = m->body;
    EXPECT_EQ(MetricValue(t, "surlens_frames_total{quality=\"still\"}"), 1.0);
    EXPECT_EQ(MetricValue(t, "surlens_frames_total{quality=\"interactive\"}"), 0.0);
    EXPECT_EQ(MetricValue(t, "surlens_frame_render_ms_count"), 1.0);
    EXPECT_GT(MetricValue(t, "surlens_frame_render_ms_sum").value_or(0), 0);
    EXPECT_EQ(MetricValue(t, "surlens_frame_render_ms_bucket{le=\"+Inf\"}"), 1.0);
    EXPECT_GT(MetricValue(t, "surlens_bytes_sent_total").value_or(0),
              static_cast<double>(f.image().size()));
    EXPECT_EQ(MetricValue(t, "surlens_sessions_active"), 0.0);
    EXPECT_EQ(MetricValue(t, "surlens_volumes_loaded"), 1.0);
    // 0 on the CPU backend; the volume cache's bytes on CUDA.
    EXPECT_GE(MetricValue(t, "surlens_gpu_memory_bytes").value_or(-1), 0.0);
    EXPECT_EQ(MetricValue(t, "surlens_errors_total{code=\"NOT_FOUND\"}"), 1.0);
    EXPECT_NE(t.find("# TYPE surlens_frame_render_ms histogram"), std::string::npos);
}

TEST(Http, WebSocketHelloLoadUpdateAndStill) {
    Daemon d(TestName());
    auto ws = Connect(d);
    // sessions_active counts the socket.
    EXPECT_EQ(MetricValue(HttpRequest(d.http_port(), "/metrics")->body, "surlens_sessions_active"),
              1.0);

    ws->SendText(R"({"loadVolume": {"path": "mricron/ch2.nii.gz"}})");
    std::vector<std::string> stages;
    std::string id;
    auto vol = ReadUntil(*ws, [&](const WsClient::Message& m) {
        auto sm = ParseServerMessage(m.data);
        if (sm && sm->has_progress()) stages.push_back(sm->progress().stage());
        if (sm && sm->has_volume()) id = sm->volume().id();
        return sm && sm->has_volume();
    });
    ASSERT_TRUE(vol);
    ASSERT_EQ(id.size(), 64u);
    EXPECT_EQ(stages, (std::vector<std::string>{"reading", "storing", "done"}));
    EXPECT_EQ(ParseServerMessage(vol->data)->volume().histogram().counts_size(), 256);

    ws->SendText(UpdateJson(7, SmallScene(id, 160, 120)));
    auto first = ReadUntil(*ws, [](const WsClient::Message& m) { return m.binary; });
    ASSERT_TRUE(first);
    auto f1 = ParseWsFrame(first->data);
    ASSERT_TRUE(f1);
    EXPECT_EQ(f1->header.update_id(), 7u);
    EXPECT_EQ(f1->header.pane(), "3d");
    EXPECT_EQ(f1->header.format(), pb::IMAGE_FORMAT_JPEG);
    EXPECT_EQ(f1->header.stats().quality(), pb::QUALITY_INTERACTIVE);
    EXPECT_TRUE(f1->header.image().empty());  // the image travels after the header
    const Image jpg =
        DecodeJpeg(reinterpret_cast<const std::uint8_t*>(f1->image.data()), f1->image.size());
    EXPECT_EQ(jpg.width, 160);
    EXPECT_EQ(jpg.height, 120);

    // No more updates: a lossless still of the same scene follows (on a slow, loaded machine
    // after a full-resolution first pass, FrameStats.preview).
    std::optional<WsFrame> f2;
    while (auto second = ReadUntil(
               *ws, [](const WsClient::Message& m) { return m.binary; }, 10s)) {
        f2 = ParseWsFrame(second->data);
        ASSERT_TRUE(f2);
        if (!f2->header.stats().preview()) break;
        EXPECT_EQ(f2->header.update_id(), 7u);
        EXPECT_EQ(f2->header.stats().render_width(), 160);
    }
    ASSERT_TRUE(f2);
    EXPECT_EQ(f2->header.update_id(), 7u);
    EXPECT_EQ(f2->header.stats().quality(), pb::QUALITY_STILL);
    EXPECT_EQ(f2->header.format(), pb::IMAGE_FORMAT_PNG);
    EXPECT_GT(f2->header.sequence(), f1->header.sequence());
    const Image png =
        DecodePng(reinterpret_cast<const std::uint8_t*>(f2->image.data()), f2->image.size());
    EXPECT_EQ(png.width, 160);
    EXPECT_EQ(png.height, 120);
    // And nothing after it.
    EXPECT_FALSE(ReadUntil(
        *ws, [](const WsClient::Message& m) { return m.binary; }, 600ms));

    ws->SendText(R"({"listVolumes": {}})");
    auto list = ReadUntil(*ws, [](const WsClient::Message& m) {
        auto sm = ParseServerMessage(m.data);
        return sm && sm->has_volumes();
    });
    ASSERT_TRUE(list);
    EXPECT_EQ(ParseServerMessage(list->data)->volumes().volumes(0).id(), id);
}

// An empty store still answers listVolumes with a (empty) volumes list, not with an empty
// message a client cannot tell from nothing.
TEST(Http, WebSocketListVolumesOfAnEmptyStoreSaysSo) {
    Daemon d(TestName());
    auto ws = Connect(d);
    ws->SendText(R"({"listVolumes": {}})");
    auto list = ReadUntil(*ws, [](const WsClient::Message& m) {
        auto sm = ParseServerMessage(m.data);
        return !m.binary && sm && !sm->has_hello();
    });
    ASSERT_TRUE(list);
    const auto sm = ParseServerMessage(list->data);
    ASSERT_TRUE(sm->has_volumes()) << list->data;
    EXPECT_EQ(sm->volumes().volumes_size(), 0);
}

TEST(Http, WebSocketErrorsCarryTheUpdateId) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto ws = Connect(d);
    auto next_error = [&]() -> std::optional<pb::ErrorReply> {
        auto m = ReadUntil(*ws, [](const WsClient::Message& msg) {
            auto sm = ParseServerMessage(msg.data);
            return !msg.binary && sm && sm->has_error();
        });
        if (!m) return std::nullopt;
        return ParseServerMessage(m->data)->error();
    };

    ws->SendText(UpdateJson(41, SmallScene(info.id(), 100000, 64)));
    auto e = next_error();
    ASSERT_TRUE(e);
    EXPECT_EQ(e->code(), "INVALID_ARGUMENT");
    EXPECT_EQ(e->update_id(), 41u);
    EXPECT_NE(e->message().find("width"), std::string::npos) << e->message();

    ws->SendText(UpdateJson(42, SmallScene(std::string(64, 'a'), 64, 64)));
    e = next_error();
    ASSERT_TRUE(e);
    EXPECT_EQ(e->code(), "NOT_FOUND");
    EXPECT_EQ(e->update_id(), 42u);

    // Found only while rendering: an unknown preset.
    pb::Scene bad = SmallScene(info.id(), 64, 64);
    bad.mutable_transfer_function()->set_preset("No-Such-Preset");
    ws->SendText(UpdateJson(43, bad));
    e = next_error();
    ASSERT_TRUE(e);
    EXPECT_EQ(e->code(), "NOT_FOUND");
    EXPECT_EQ(e->update_id(), 43u);

    ws->SendText("{not json");
    e = next_error();
    ASSERT_TRUE(e);
    EXPECT_EQ(e->code(), "INVALID_ARGUMENT");

    // The session stays usable after errors.
    ws->SendText(UpdateJson(44, SmallScene(info.id(), 64, 64)));
    auto frame = ReadUntil(*ws, [](const WsClient::Message& m) { return m.binary; });
    ASSERT_TRUE(frame);
    EXPECT_EQ(ParseWsFrame(frame->data)->header.update_id(), 44u);
}

TEST(Http, WebSocketOriginCheck) {
    DaemonOptions o;
    o.args = {"--allow-origin", "https://viewer.example"};
    Daemon d(TestName(), o);
    {
        WsClient ws;
        std::string err;
        EXPECT_FALSE(ws.Connect(d.http_port(), "https://evil.example", "", &err));
        EXPECT_NE(err.find("403"), std::string::npos) << err;
    }
    {
        WsClient ws;
        std::string err;
        EXPECT_FALSE(ws.Connect(d.http_port(), "http://127.0.0.1:1", "", &err)) << "other port";
    }
    Connect(d, "http://127.0.0.1:" + std::to_string(d.http_port()));  // same host
    Connect(d, "https://viewer.example");                             // allowed by flag
    Connect(d);                                                       // no Origin: not a browser
}

TEST(Http, WebSocketFloodIsCoalesced) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto ws = Connect(d);
    constexpr int kUpdates = 50;
    for (int i = 1; i <= kUpdates; ++i) {
        pb::Scene s = SmallScene(info.id(), 128, 128);
        s.mutable_transfer_function()->set_shift(i);
        ws->SendText(UpdateJson(static_cast<std::uint64_t>(i), s));
    }
    std::vector<WsFrame> frames;
    while (auto m = ReadUntil(
               *ws, [](const WsClient::Message& msg) { return msg.binary; }, 3s)) {
        frames.push_back(*ParseWsFrame(m->data));
        if (frames.back().header.stats().quality() == pb::QUALITY_STILL) break;
    }
    ASSERT_FALSE(frames.empty());
    EXPECT_LT(frames.size(), static_cast<std::size_t>(kUpdates) / 2);
    EXPECT_EQ(frames.back().header.stats().quality(), pb::QUALITY_STILL);
    EXPECT_EQ(frames.back().header.update_id(), static_cast<std::uint64_t>(kUpdates));
    for (std::size_t i = 1; i < frames.size(); ++i) {
        EXPECT_GE(frames[i].header.update_id(), frames[i - 1].header.update_id());
    }
}

TEST(Http, WebSocketUpdateRateIsLimited) {
    DaemonOptions o;
    o.args = {"--max-update-rate", "5", "--still-delay-ms", "300"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto ws = Connect(d);
    constexpr int kUpdates = 50;
    for (int i = 1; i <= kUpdates; ++i) {  // 50 updates over about a second
        pb::Scene s = SmallScene(info.id(), 64, 64);
        s.mutable_camera()->set_view_angle_deg(20 + i % 10);
        ws->SendText(UpdateJson(static_cast<std::uint64_t>(i), s));
        std::this_thread::sleep_for(20ms);
    }
    int interactive = 0;
    std::optional<WsFrame> still;
    while (auto m = ReadUntil(
               *ws, [](const WsClient::Message& msg) { return msg.binary; }, 5s)) {
        auto f = ParseWsFrame(m->data);
        ASSERT_TRUE(f);
        if (f->header.stats().quality() == pb::QUALITY_STILL) {
            still = f;
            break;
        }
        ++interactive;
    }
    // ~1 s at 5 renders per second; the excess is coalesced, not refused.
    EXPECT_GE(interactive, 3);
    EXPECT_LE(interactive, 8);
    ASSERT_TRUE(still);
    EXPECT_EQ(still->header.update_id(), static_cast<std::uint64_t>(kUpdates));
    const std::string metrics = HttpRequest(d.http_port(), "/metrics")->body;
    EXPECT_GE(MetricValue(metrics, "surlens_scene_updates_coalesced_total").value_or(0), 40);
    EXPECT_EQ(MetricValue(metrics, "surlens_errors_total{code=\"RESOURCE_EXHAUSTED\"}"),
              std::nullopt);
}

TEST(Http, WebSocketSessionLimit) {
    DaemonOptions o;
    o.args = {"--max-sessions", "1"};
    Daemon d(TestName(), o);
    auto first = Connect(d);
    WsClient second;
    ASSERT_TRUE(second.Connect(d.http_port()));
    auto m = second.Read();
    ASSERT_TRUE(m);
    auto sm = ParseServerMessage(m->data);
    ASSERT_TRUE(sm && sm->has_error()) << m->data;
    EXPECT_EQ(sm->error().code(), "RESOURCE_EXHAUSTED");
    EXPECT_NE(sm->error().message().find("--max-sessions"), std::string::npos);
    EXPECT_FALSE(second.Read(5s).has_value());
    EXPECT_TRUE(second.Closed());
    first.reset();  // closing the first frees the slot
    std::unique_ptr<WsClient> third;
    for (int i = 0; i < 100; ++i) {
        if (MetricValue(HttpRequest(d.http_port(), "/metrics")->body, "surlens_sessions_active") ==
            0.0) {
            break;
        }
        std::this_thread::sleep_for(20ms);
    }
    third = Connect(d);
}

TEST(Http, WebSocketSlicePanes) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto ws = Connect(d);
    auto slice = [&](const char* pane, pb::SliceOrientation o, std::uint64_t id, double z) {
        pb::ClientMessage m;
        pb::SliceRequest* s = m.mutable_slice();
        s->set_volume_id(info.id());
        s->set_pane(pane);
        s->set_orientation(o);
        s->set_width(96);
        s->set_height(80);
        s->set_update_id(id);
        if (z != 0) s->mutable_centre()->set_z(z);
        ws->SendText(ToJson(m));
    };
    slice("axial", pb::SLICE_ORIENTATION_AXIAL, 1, 0);
    slice("coronal", pb::SLICE_ORIENTATION_CORONAL, 2, 0);
    std::map<std::string, WsFrame> got;
    while (got.size() < 2) {
        auto m = ReadUntil(*ws, [](const WsClient::Message& msg) { return msg.binary; });
        ASSERT_TRUE(m);
        auto f = ParseWsFrame(m->data);
        ASSERT_TRUE(f);
        got[f->header.pane()] = *f;
    }
    ASSERT_TRUE(got.count("axial") && got.count("coronal"));
    EXPECT_EQ(got["axial"].header.update_id(), 1u);
    EXPECT_EQ(got["coronal"].header.update_id(), 2u);
    const Image axial = DecodePng(reinterpret_cast<const std::uint8_t*>(got["axial"].image.data()),
                                  got["axial"].image.size());
    EXPECT_EQ(axial.width, 96);
    EXPECT_EQ(axial.height, 80);
    EXPECT_EQ(got["axial"].header.format(), pb::IMAGE_FORMAT_PNG);

    // Scrolling through the axial pane: latest wins, the last position is always shown.
    for (int i = 1; i <= 30; ++i) slice("axial", pb::SLICE_ORIENTATION_AXIAL, 100 + i, -40 + i);
    std::vector<std::uint64_t> ids;
    while (auto m = ReadUntil(
               *ws, [](const WsClient::Message& msg) { return msg.binary; }, 1500ms)) {
        ids.push_back(ParseWsFrame(m->data)->header.update_id());
        if (ids.back() == 130) break;
    }
    ASSERT_FALSE(ids.empty());
    EXPECT_EQ(ids.back(), 130u);
    EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));

    // A bad slice: an error naming the field, with its update id.
    pb::ClientMessage m;
    m.mutable_slice()->set_volume_id(info.id());
    m.mutable_slice()->set_width(20000);
    m.mutable_slice()->set_update_id(9);
    ws->SendText(ToJson(m));
    auto err = ReadUntil(*ws, [](const WsClient::Message& msg) {
        auto sm = ParseServerMessage(msg.data);
        return !msg.binary && sm && sm->has_error();
    });
    ASSERT_TRUE(err);
    EXPECT_EQ(ParseServerMessage(err->data)->error().update_id(), 9u);
    EXPECT_NE(ParseServerMessage(err->data)->error().message().find("slice.width"),
              std::string::npos);
}

TEST(Http, WebSocketMessageSizeIsBounded) {
    Daemon d(TestName());
    auto ws = Connect(d);
    ws->SendText("{\"listVolumes\": {}, \"pad\": \"" + std::string(2u << 20, 'x') + "\"}");
    EXPECT_FALSE(ws->Read(5s).has_value());
    EXPECT_TRUE(ws->Closed());
    // The session counts the error as it closes: the client may see the close first.
    std::optional<double> counted;
    for (int i = 0; i < 100 && !counted; ++i) {
        if (i > 0) std::this_thread::sleep_for(50ms);
        counted = MetricValue(HttpRequest(d.http_port(), "/metrics")->body,
                              "surlens_errors_total{code=\"RESOURCE_EXHAUSTED\"}");
    }
    EXPECT_EQ(counted, 1.0);
}

// Update -> interactive frame latency at 512x512 on this machine's CPU backend: one update at a
// time, each waiting for its frame.
TEST(Http, WebSocketLatencyAt512) {
    DaemonOptions o;
    o.args = {"--still-delay-ms", "60000"};  // no still frames in the measurement
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto ws = Connect(d);
    std::vector<double> ms, render_ms, encode_ms, server_ms;
    constexpr int kSamples = 30;
    for (int i = 1; i <= kSamples; ++i) {
        pb::Scene s = SmallScene(info.id(), 512, 512);
        s.mutable_camera()->set_view_angle_deg(20 + i % 10);
        const auto t0 = std::chrono::steady_clock::now();
        ws->SendText(UpdateJson(static_cast<std::uint64_t>(i), s));
        auto m = ReadUntil(*ws, [](const WsClient::Message& msg) { return msg.binary; });
        ASSERT_TRUE(m);
        const double dt =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        auto f = ParseWsFrame(m->data);
        ASSERT_TRUE(f);
        ASSERT_EQ(f->header.update_id(), static_cast<std::uint64_t>(i));
        ASSERT_EQ(f->header.width(), 512);
        ms.push_back(dt);
        render_ms.push_back(f->header.stats().render_ms());
        encode_ms.push_back(f->header.stats().encode_ms());
        server_ms.push_back(f->header.stats().total_ms());
        std::this_thread::sleep_for(20ms);  // stay under --max-update-rate
    }
    auto pct = [](std::vector<double> v, double p) {
        std::sort(v.begin(), v.end());
        return v[std::min(v.size() - 1,
                          static_cast<std::size_t>(p * static_cast<double>(v.size())))];
    };
    const double p50 = pct(ms, 0.5), p99 = pct(ms, 0.99);
    std::cout << "ws update->frame latency at 512x512 (interactive JPEG, " << kSamples
              << " samples): p50 " << p50 << " ms, p99 " << p99 << " ms; server total p50 "
              << pct(server_ms, 0.5) << " ms (render " << pct(render_ms, 0.5) << ", encode "
              << pct(encode_ms, 0.5) << ")\n";
    RecordProperty("latency_p50_ms", std::to_string(p50));
    RecordProperty("latency_p99_ms", std::to_string(p99));
    EXPECT_LT(p50, 5000);
}

}  // namespace
}  // namespace surlens::itest
