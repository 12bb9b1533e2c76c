// What a hospital's security review found (issue 13, items 10-15), each attack reproduced against
// the real daemon and then refused: unauthenticated WebSockets holding every session slot, one
// address taking all slots, an Origin check that trusted the Host header, errors that echoed
// unbounded input or the daemon's own paths, a full disk reported as a bad request, uploads
// spooled whole before their header was looked at, huge frames starving small ones, and enum
// values out of range rendered with defaults.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <fstream>
#include <regex>
#include <thread>

#include "tests/integration/harness.h"
#include "tests/prerequisites.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";
constexpr const char* kToken = "s3cret-review-token";
using Clock = std::chrono::steady_clock;

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("security_") + info->name();
}

// The first text message, parsed (nullopt when none came).
std::optional<pb::ServerMessage> FirstMessage(WsClient& ws, std::chrono::milliseconds t = 10s) {
    auto m = ReadUntil(
        ws, [](const WsClient::Message& x) { return !x.binary; }, t);
    if (!m) return std::nullopt;
    return ParseServerMessage(m->data);
}

// The next error message (skipping hellos and frames).
std::optional<pb::ServerMessage> NextError(WsClient& ws, std::chrono::milliseconds t = 30s) {
    auto m = ReadUntil(
        ws,
        [](const WsClient::Message& x) {
            if (x.binary) return false;
            auto s = ParseServerMessage(x.data);
            return s && s->has_error();
        },
        t);
    if (!m) return std::nullopt;
    return ParseServerMessage(m->data);
}

fs::path WriteToken(const std::string& name) {
    const fs::path dir = Scratch(name + "_token");
    const fs::path file = dir / "token";
    std::ofstream(file) << kToken << "\n";
    return file;
}

std::string Bearer() { return std::string("Bearer ") + kToken; }

// Until the socket closes (messages skipped); false after the timeout.
bool WaitClosed(WsClient& ws, std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
        if (!ws.Read(
                std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()))) {
            return ws.Closed();
        }
    }
    return false;
}

// One SceneUpdate on a gRPC Stream; the first frame, or the stream's status when it ended first.
grpc::Status OneStreamFrame(const Daemon& d, const std::string& volume_id, const std::string& token,
                            pb::Frame* frame) {
    auto ctx = Ctx(60s, token);
    auto stream = d.Renders()->Stream(ctx.get());
    pb::SceneUpdate u;
    u.set_update_id(1);
    *u.mutable_scene() = SmallScene(volume_id, 32, 32, pb::QUALITY_INTERACTIVE);
    stream->Write(u);
    if (stream->Read(frame)) {
        ctx->TryCancel();
        stream->Finish();
        return grpc::Status::OK;
    }
    return stream->Finish();
}

// ---------------------------------------------------------------------------------------------
// 10. Session slots

TEST(Security, UnauthenticatedWebSocketsHoldNoSessionSlots) {
    DaemonOptions o;
    o.args = {"--token-file",      WriteToken(TestName()).string(),
              "--max-sessions",    "4",
              "--hello-timeout-s", "2"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2, kToken);

    // The attack: as many WebSockets as there are slots, none of which ever sends hello.
    std::vector<std::unique_ptr<WsClient>> idle;
    for (int i = 0; i < 4; ++i) {
        auto ws = std::make_unique<WsClient>();
        std::string err;
        ASSERT_TRUE(ws->Connect(d.http_port(), "", "", &err)) << err;
        auto hello = FirstMessage(*ws);
        ASSERT_TRUE(hello && hello->has_hello());
        EXPECT_TRUE(hello->hello().token_required());
        EXPECT_FALSE(hello->hello().authenticated());
        idle.push_back(std::move(ws));
    }
    const auto attack_start = Clock::now();

    // Authenticated users still get in: a WebSocket with the header, one with hello, gRPC Stream.
    {
        WsClient ws;
        WsConnectOptions c;
        c.authorization = Bearer();
        std::string err;
        ASSERT_TRUE(ws.Connect(d.http_port(), c, &err)) << err;
        auto first = FirstMessage(ws);
        ASSERT_TRUE(first);
        EXPECT_TRUE(first->has_hello()) << "refused: " << first->error().message();
        EXPECT_TRUE(first->hello().authenticated());

        WsClient by_hello;
        ASSERT_TRUE(by_hello.Connect(d.http_port()));
        ASSERT_TRUE(FirstMessage(by_hello));  // the unauthenticated hello
        by_hello.SendText(std::string("{\"hello\": {\"token\": \"") + kToken + "\"}}");
        auto answer = FirstMessage(by_hello);
        ASSERT_TRUE(answer);
        EXPECT_TRUE(answer->has_hello()) << "refused: " << answer->error().message();
        EXPECT_TRUE(answer->hello().authenticated());

        pb::Frame f;
        const grpc::Status s = OneStreamFrame(d, info.id(), kToken, &f);
        EXPECT_TRUE(s.ok()) << s.error_code() << " " << s.error_message();
        EXPECT_EQ(f.width(), 32);
    }

    // The idle ones are told why and closed once the hello deadline passes.
    for (auto& ws : idle) {
        auto err = NextError(*ws, 15s);
        ASSERT_TRUE(err) << "an unauthenticated WebSocket stayed open";
        EXPECT_EQ(err->error().code(), "UNAUTHENTICATED");
        EXPECT_NE(err->error().message().find("--hello-timeout-s"), std::string::npos)
            << err->error().message();
        EXPECT_TRUE(WaitClosed(*ws, 10s));
        EXPECT_EQ(ws->CloseCode(), 1008);  // policy violation
        EXPECT_EQ(ws->CloseReason(), "no hello in time");
    }
    EXPECT_LT(Clock::now() - attack_start, 15s);
}

// Unauthenticated sockets hold no session slot, but one address cannot keep a flood of them open
// either: at most --max-sessions-per-address wait for their hello at once; authenticated users
// of that address, and other addresses, still get in; places free up as the waiting ones go.
TEST(Security, OneAddressCannotFloodUnauthenticatedWebSockets) {
    DaemonOptions o;
    o.args = {"--token-file",
              WriteToken(TestName()).string(),
              "--max-sessions-per-address",
              "2",
              "--hello-timeout-s",
              "2"};
    Daemon d(TestName(), o);
    std::vector<std::unique_ptr<WsClient>> idle;
    for (int i = 0; i < 2; ++i) {
        auto ws = std::make_unique<WsClient>();
        ASSERT_TRUE(ws->Connect(d.http_port()));
        auto hello = FirstMessage(*ws);
        ASSERT_TRUE(hello && hello->has_hello()) << (hello ? hello->error().message() : "");
        EXPECT_FALSE(hello->hello().authenticated());
        idle.push_back(std::move(ws));
    }
    // The attack: a third that never sends hello, from the same address.
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        auto first = FirstMessage(ws);
        ASSERT_TRUE(first);
        ASSERT_TRUE(first->has_error()) << "a third unauthenticated socket from one address waits";
        EXPECT_EQ(first->error().code(), "RESOURCE_EXHAUSTED");
        EXPECT_NE(first->error().message().find("--max-sessions-per-address"), std::string::npos)
            << first->error().message();
        EXPECT_TRUE(WaitClosed(ws, 10s));
        EXPECT_EQ(ws.CloseCode(), 1013);
        EXPECT_EQ(ws.CloseReason(), "too many connections waiting for hello from your address");
    }
    // Authenticated by the header: no hello to wait for, so it gets in.
    {
        WsClient ws;
        WsConnectOptions c;
        c.authorization = Bearer();
        std::string err;
        ASSERT_TRUE(ws.Connect(d.http_port(), c, &err)) << err;
        auto first = FirstMessage(ws);
        ASSERT_TRUE(first);
        EXPECT_TRUE(first->has_hello()) << "refused: " << first->error().message();
        EXPECT_TRUE(first->hello().authenticated());
    }
    // Another address may wait for its hello.
    {
        WsClient other;
        WsConnectOptions c;
        c.local_address = "127.0.0.2";
        std::string err;
        ASSERT_TRUE(other.Connect(d.http_port(), c, &err)) << err;
        auto hello = FirstMessage(other);
        ASSERT_TRUE(hello);
        EXPECT_TRUE(hello->has_hello()) << hello->error().message();
    }
    // One that sends its hello frees its waiting place at once.
    idle[0]->SendText(std::string("{\"hello\": {\"token\": \"") + kToken + "\"}}");
    auto answer = FirstMessage(*idle[0]);
    ASSERT_TRUE(answer && answer->has_hello());
    EXPECT_TRUE(answer->hello().authenticated());
    WsClient again;
    ASSERT_TRUE(again.Connect(d.http_port()));
    auto hello = FirstMessage(again);
    ASSERT_TRUE(hello);
    EXPECT_TRUE(hello->has_hello())
        << "the place of an authenticated socket was not freed: " << hello->error().message();
}

TEST(Security, OneAddressCannotTakeEverySessionSlot) {
    DaemonOptions o;
    o.args = {"--max-sessions", "4", "--max-sessions-per-address", "2"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);

    std::vector<std::unique_ptr<WsClient>> mine;
    for (int i = 0; i < 2; ++i) {
        auto ws = std::make_unique<WsClient>();
        ASSERT_TRUE(ws->Connect(d.http_port()));
        auto hello = FirstMessage(*ws);
        ASSERT_TRUE(hello && hello->has_hello()) << (hello ? hello->error().message() : "");
        mine.push_back(std::move(ws));
    }
    // A third from the same address is refused, with the flag named, though two slots are free.
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        auto first = FirstMessage(ws);
        ASSERT_TRUE(first);
        ASSERT_TRUE(first->has_error()) << "a third session from one address got in";
        EXPECT_EQ(first->error().code(), "RESOURCE_EXHAUSTED");
        EXPECT_NE(first->error().message().find("--max-sessions-per-address"), std::string::npos)
            << first->error().message();
        EXPECT_TRUE(WaitClosed(ws, 10s));
        EXPECT_EQ(ws.CloseCode(), 1013);  // try again later
        EXPECT_EQ(ws.CloseReason(), "too many sessions from your address");
    }
    // gRPC Stream counts against the same address.
    {
        pb::Frame f;
        const grpc::Status s = OneStreamFrame(d, info.id(), "", &f);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
        EXPECT_NE(s.error_message().find("--max-sessions-per-address"), std::string::npos)
            << s.error_message();
    }
    // Another client address still gets a slot.
    {
        WsClient other;
        WsConnectOptions c;
        c.local_address = "127.0.0.2";
        std::string err;
        ASSERT_TRUE(other.Connect(d.http_port(), c, &err)) << err;
        auto hello = FirstMessage(other);
        ASSERT_TRUE(hello);
        EXPECT_TRUE(hello->has_hello()) << hello->error().message();
    }
    // Closing one frees its place for the same address.
    mine.pop_back();
    std::this_thread::sleep_for(300ms);
    pb::Frame f;
    const grpc::Status s = OneStreamFrame(d, info.id(), "", &f);
    EXPECT_TRUE(s.ok()) << s.error_message();
}

// ---------------------------------------------------------------------------------------------
// 11. Origins

// The /ws handshake's HTTP status: 101 when upgraded, else the refusal's ("403 ...").
std::string WsStatus(int port, const std::string& origin, const std::string& host = "",
                     const fs::path& ca = {}) {
    WsClient ws;
    WsConnectOptions c;
    c.origin = origin;
    c.host = host;
    c.ca = ca;
    std::string err;
    if (ws.Connect(port, c, &err)) return "101";
    return err;
}

int ApiStatus(int port, const std::string& origin, const std::string& host = "") {
    std::map<std::string, std::string> h = {{"Origin", origin}};
    if (!host.empty()) h["Host"] = host;
    auto r = HttpPost(port, "/api/v1/volumes/nosuchvolume/mesh", R"({"isoValue": 1})", h);
    return r ? r->status : -1;
}

TEST(Security, OriginIsCheckedAgainstTheDaemonNotTheHostHeader) {
    Daemon d(TestName());
    const int port = d.http_port();
    const std::string p = std::to_string(port);

    // DNS rebinding: the page's origin and the Host header both name the attacker's domain.
    const std::string evil = "http://evil.example:" + p;
    EXPECT_EQ(WsStatus(port, evil, "evil.example:" + p).substr(0, 3), "403");
    EXPECT_EQ(ApiStatus(port, evil, "evil.example:" + p), 403);
    EXPECT_EQ(WsStatus(port, "http://evil.example:8080", "evil.example:8080").substr(0, 3), "403");
    // Another scheme, another port, an opaque origin.
    EXPECT_EQ(WsStatus(port, "https://127.0.0.1:" + p).substr(0, 3), "403");
    EXPECT_EQ(ApiStatus(port, "https://127.0.0.1:" + p), 403);
    EXPECT_EQ(WsStatus(port, "http://127.0.0.1:1").substr(0, 3), "403");
    EXPECT_EQ(WsStatus(port, "null").substr(0, 3), "403");

    // The daemon's own origins, under each loopback name, whatever Host says.
    for (const char* host : {"127.0.0.1", "localhost", "[::1]"}) {
        const std::string origin = std::string("http://") + host + ":" + p;
        EXPECT_EQ(WsStatus(port, origin), "101") << origin;
        EXPECT_EQ(WsStatus(port, origin, "evil.example:" + p), "101") << origin;
        EXPECT_EQ(ApiStatus(port, origin), 404) << origin;  // past the origin check: no volume
    }
    EXPECT_EQ(WsStatus(port, "HTTP://LOCALHOST:" + p), "101");  // case does not matter
    EXPECT_EQ(WsStatus(port, ""), "101");                       // no Origin: not a browser
}

TEST(Security, OriginSchemeFollowsTls) {
    const fs::path dir = Scratch(TestName());
    const fs::path cert = dir / "cert.pem", key = dir / "key.pem";
    ASSERT_TRUE(MakeSelfSignedCert(cert, key)) << "the openssl tool is missing (Debian: openssl)";
    DaemonOptions o;
    o.args = {"--tls-cert", cert.string(),    "--tls-key",
              key.string(), "--allow-origin", "https://viewer.example"};
    o.tls_ca = cert;
    Daemon d(TestName(), o);
    const int port = d.http_port();
    const std::string p = std::to_string(port);
    EXPECT_EQ(WsStatus(port, "https://127.0.0.1:" + p, "", cert), "101");
    EXPECT_EQ(WsStatus(port, "https://localhost:" + p, "", cert), "101");
    EXPECT_EQ(WsStatus(port, "https://viewer.example", "", cert), "101");
    EXPECT_EQ(WsStatus(port, "https://viewer.example:443", "", cert), "101");  // default port
    EXPECT_EQ(WsStatus(port, "http://127.0.0.1:" + p, "", cert).substr(0, 3), "403");
    EXPECT_EQ(WsStatus(port, "http://viewer.example", "", cert).substr(0, 3), "403");
}

// ---------------------------------------------------------------------------------------------
// 12. Error messages

TEST(Security, ErrorsDoNotEchoUnboundedInput) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);

    // A 1 MiB unknown preset over gRPC: NOT_FOUND with a short message.
    {
        pb::RenderRequest req;
        *req.mutable_scene() = SmallScene(info.id(), 32, 32);
        req.mutable_scene()->mutable_transfer_function()->set_preset(std::string(1 << 20, 'P'));
        pb::Frame f;
        const grpc::Status s = d.Renders()->Render(Ctx().get(), req, &f);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message().substr(0, 200);
        EXPECT_LE(s.error_message().size(), 1024u);
        EXPECT_NE(s.error_message().find("MR-Default"), std::string::npos);  // the valid names
    }
    // 900 KB over the WebSocket.
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        ASSERT_TRUE(FirstMessage(ws));
        pb::ClientMessage m;
        m.mutable_update()->set_update_id(7);
        *m.mutable_update()->mutable_scene() = SmallScene(info.id(), 32, 32);
        m.mutable_update()->mutable_scene()->mutable_transfer_function()->set_preset(
            std::string(900'000, 'P'));
        ws.SendText(ToJson(m));
        auto err = NextError(ws);
        ASSERT_TRUE(err);
        EXPECT_EQ(err->error().code(), "NOT_FOUND");
        EXPECT_EQ(err->error().update_id(), 7u);
        EXPECT_LE(err->error().message().size(), 1024u);
        // A long volume id and a long bad enum name are cut too.
        pb::ClientMessage g;
        g.mutable_get_volume()->set_id(std::string(500'000, 'v'));
        ws.SendText(ToJson(g));
        err = NextError(ws);
        ASSERT_TRUE(err);
        EXPECT_EQ(err->error().code(), "NOT_FOUND");
        EXPECT_LE(err->error().message().size(), 1024u);
    }
    // Long paths, a NUL in a path, a NUL in an upload's name.
    {
        pb::LoadVolumeRequest req;
        req.set_path(std::string(1 << 20, 'a'));
        pb::VolumeInfo v;
        grpc::Status s = d.Volumes()->LoadVolume(Ctx().get(), req, &v);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
        EXPECT_LE(s.error_message().size(), 1024u);
        req.set_path(std::string("mricron/ch2.nii.gz\0../../etc/passwd", 35));
        s = d.Volumes()->LoadVolume(Ctx().get(), req, &v);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
        EXPECT_NE(s.error_message().find("NUL"), std::string::npos) << s.error_message();

        auto ctx = Ctx();
        pb::VolumeInfo up;
        auto writer = d.Volumes()->UploadVolume(ctx.get(), &up);
        pb::UploadVolumeChunk c;
        c.set_file_name(std::string("scan\0.nii", 9));
        c.set_data("not an image");
        writer->Write(c);
        writer->WritesDone();
        s = writer->Finish();
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
        EXPECT_NE(s.error_message().find("NUL"), std::string::npos) << s.error_message();
    }
    // An empty upload: the reader's complaint names the client's file, not the spool file.
    {
        auto ctx = Ctx();
        pb::VolumeInfo up;
        auto writer = d.Volumes()->UploadVolume(ctx.get(), &up);
        pb::UploadVolumeChunk c;
        c.set_file_name("empty.nii");
        writer->Write(c);
        writer->WritesDone();
        const grpc::Status s = writer->Finish();
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
        EXPECT_NE(s.error_message().find("empty.nii"), std::string::npos) << s.error_message();
        EXPECT_EQ(s.error_message().find(d.state_dir().string()), std::string::npos)
            << s.error_message();
        EXPECT_FALSE(std::regex_search(s.error_message(), std::regex("[0-9a-f]{6,}-empty")))
            << s.error_message();
    }
}

TEST(Security, FullDiskDuringMeshIsResourceExhausted) {
    ASSERT_TRUE(test::Have({test::kUnshare}));
    // The daemon's temporary folder on a 256 KiB tmpfs in a private mount namespace.
    const fs::path scratch = Scratch(TestName());
    const fs::path state = scratch / "state";
    fs::create_directories(state / "tmp");
    DaemonOptions o;
    o.state_dir = state;
    o.wrapper = {"unshare",
                 "-rm",
                 "sh",
                 "-c",
                 "mount -t tmpfs -o size=256k tmpfs \"$0\" || exit 3; exec \"$@\"",
                 (state / "tmp").string()};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);

    // gRPC: RESOURCE_EXHAUSTED, no daemon paths or temporary names in the message. The crop's
    // surface is ~170 000 triangles, an 8 MB STL.
    pb::ExtractMeshRequest req;
    req.set_volume_id(info.id());
    req.set_iso_value(80);
    for (long long c : {60, 60, 60, 100, 100, 100}) req.add_crop(c);
    auto ctx = Ctx(120s);
    auto reader = d.Meshes()->ExtractMesh(ctx.get(), req);
    pb::MeshChunk chunk;
    while (reader->Read(&chunk)) {
    }
    const grpc::Status s = reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
    EXPECT_EQ(s.error_message().find('/'), std::string::npos) << s.error_message();
    EXPECT_EQ(s.error_message().find("mesh-"), std::string::npos) << s.error_message();

    // HTTP: 507.
    auto r = HttpPost(d.http_port(), "/api/v1/volumes/" + info.id() + "/mesh",
                      R"({"isoValue": 80, "crop": [60, 60, 60, 100, 100, 100]})");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 507) << r->body;
    EXPECT_NE(r->body.find("RESOURCE_EXHAUSTED"), std::string::npos) << r->body;
    EXPECT_EQ(r->body.find(state.string()), std::string::npos) << r->body;
    EXPECT_EQ(r->body.find("mesh-"), std::string::npos) << r->body;
    // The daemon goes on serving: a mesh that fits (1000 triangles, 50 KB) is made.
    EXPECT_EQ(HttpRequest(d.http_port(), "/healthz")->status, 200);
    req.set_decimate_to(1000);
    auto ctx2 = Ctx(120s);
    auto small = d.Meshes()->ExtractMesh(ctx2.get(), req);
    std::uint64_t triangles = 0;
    while (small->Read(&chunk)) {
        if (chunk.triangles()) triangles = chunk.triangles();
    }
    const grpc::Status ss = small->Finish();
    EXPECT_TRUE(ss.ok()) << ss.error_message();
    EXPECT_GT(triangles, 0u);
    EXPECT_LE(triangles, 1000u);
}

// 15 (decimateTo): the target is met where the topology allows, and the floor is reported where
// it does not.
TEST(Security, DecimationFloorIsReported) {
    Daemon d(TestName());
    const pb::VolumeInfo ch2 = LoadOrDie(*d.Volumes(), kCh2);
    const pb::VolumeInfo jhu = LoadOrDie(*d.Volumes(), "mricron/JHU-WhiteMatter-labels-2mm.nii.gz");
    auto post = [&](const std::string& id, const std::string& body) {
        auto r = HttpPost(d.http_port(), "/api/v1/volumes/" + id + "/mesh", body);
        EXPECT_TRUE(r && r->status == 200) << (r ? r->body : "no answer");
        return r.value_or(HttpResponse{});
    };
    // One surface, reachable: at most the target, no floor.
    HttpResponse met = post(ch2.id(), R"({"isoValue": 80, "crop": [60, 60, 60, 100, 100, 100],
                                          "decimateTo": 1000})");
    EXPECT_LE(std::stoull(met.headers["x-surlens-triangles"]), 1000u);
    EXPECT_EQ(met.headers.count("x-surlens-decimate-floor"), 0u);
    // Dozens of closed label surfaces cannot become 4 triangles: the floor is in the answer.
    HttpResponse floor = post(jhu.id(), R"({"isoValue": 0.5, "decimateTo": 4})");
    ASSERT_EQ(floor.headers.count("x-surlens-decimate-floor"), 1u);
    EXPECT_EQ(floor.headers["x-surlens-decimate-floor"], floor.headers["x-surlens-triangles"]);
    EXPECT_GT(std::stoull(floor.headers["x-surlens-triangles"]), 4u);
    // gRPC: the same as initial metadata.
    pb::ExtractMeshRequest req;
    req.set_volume_id(jhu.id());
    req.set_iso_value(0.5);
    req.set_decimate_to(4);
    auto ctx = Ctx(120s);
    auto reader = d.Meshes()->ExtractMesh(ctx.get(), req);
    pb::MeshChunk chunk;
    std::uint64_t triangles = 0;
    while (reader->Read(&chunk)) {
        if (chunk.triangles()) triangles = chunk.triangles();
    }
    ASSERT_TRUE(reader->Finish().ok());
    const auto& md = ctx->GetServerInitialMetadata();
    const auto it = md.find("x-surlens-decimate-floor");
    ASSERT_NE(it, md.end());
    EXPECT_EQ(std::string(it->second.data(), it->second.size()), std::to_string(triangles));
}

// ---------------------------------------------------------------------------------------------
// 13. Uploads

// Writes `chunks` chunks of `chunk_bytes` (the first named `name`, each filled by `fill`) until the
// daemon stops the stream; the number it took and the final status.
struct UploadResult {
    int written = 0;
    grpc::Status status;
};
UploadResult Upload(const Daemon& d, const std::string& name, int chunks, std::size_t chunk_bytes,
                    const std::string& first_bytes = "") {
    auto ctx = Ctx(120s);
    pb::VolumeInfo info;
    auto writer = d.Volumes()->UploadVolume(ctx.get(), &info);
    UploadResult r;
    for (int i = 0; i < chunks; ++i) {
        pb::UploadVolumeChunk c;
        if (i == 0) c.set_file_name(name);
        std::string data(chunk_bytes, 'x');
        if (i == 0) data.replace(0, first_bytes.size(), first_bytes);
        c.set_data(std::move(data));
        if (!writer->Write(c)) break;
        ++r.written;
    }
    writer->WritesDone();
    r.status = writer->Finish();
    return r;
}

TEST(Security, UploadOfNonImageBytesIsRefusedAtTheFirstChunk) {
    Daemon d(TestName());
    // 256 MiB of text named .nii: refused on its first chunk, long before the end.
    const auto t0 = Clock::now();
    const UploadResult r = Upload(d, "scan.nii", 256, 1 << 20);
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << r.status.error_message();
    EXPECT_NE(r.status.error_message().find("NIfTI"), std::string::npos)
        << r.status.error_message();
    EXPECT_NE(r.status.error_message().find("scan.nii"), std::string::npos);
    EXPECT_LT(r.written, 64) << "the daemon took " << r.written << " MiB before refusing";
    EXPECT_LT(ms, 20s);
    // The same for gzip, DICOM and a format there is no reader for.
    for (const char* name : {"scan.nii.gz", "slice.dcm", "notes.docx"}) {
        const UploadResult g = Upload(d, name, 256, 1 << 20);
        EXPECT_EQ(g.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << name;
        EXPECT_LT(g.written, 64) << name << ": " << g.written << " MiB taken";
    }
    // Nothing is left in the spool, and a real file still uploads.
    std::size_t left = 0;
    for (const auto& e : fs::directory_iterator(d.state_dir() / "tmp")) left += e.is_regular_file();
    EXPECT_EQ(left, 0u);
    const std::string bytes = ReadFile(DataDir() / "mricron/JHU-WhiteMatter-labels-2mm.nii.gz");
    const UploadResult ok = Upload(d, "JHU-2mm.nii.gz", 1, bytes.size(), bytes);
    EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
}

TEST(Security, UploadsAreBoundedInNumberAndSpoolBytes) {
    DaemonOptions o;
    o.args = {"--max-uploads", "2", "--max-upload-spool-bytes", "8M"};
    Daemon d(TestName(), o);
    const std::string gz = "\x1f\x8b";
    // Two uploads held open; a third is refused at once.
    std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
    std::vector<std::unique_ptr<grpc::ClientWriter<pb::UploadVolumeChunk>>> open;
    pb::VolumeInfo sink[2];
    for (int i = 0; i < 2; ++i) {
        ctxs.push_back(Ctx(60s));
        open.push_back(d.Volumes()->UploadVolume(ctxs.back().get(), &sink[i]));
        pb::UploadVolumeChunk c;
        c.set_file_name("held" + std::to_string(i) + ".nii.gz");
        c.set_data(gz + std::string(1 << 20, 'x'));
        ASSERT_TRUE(open.back()->Write(c));
    }
    std::this_thread::sleep_for(500ms);  // both have reached the daemon
    const UploadResult third = Upload(d, "third.nii.gz", 1, 1024, gz);
    EXPECT_EQ(third.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << third.status.error_message();
    EXPECT_NE(third.status.error_message().find("--max-uploads"), std::string::npos)
        << third.status.error_message();
    // The two held ones share the 8 MiB spool: the one that passes it is refused.
    pb::UploadVolumeChunk more;
    more.set_data(std::string(1 << 20, 'x'));
    int accepted = 0;
    for (int i = 0; i < 16; ++i) {
        if (!open[static_cast<std::size_t>(i % 2)]->Write(more)) break;
        ++accepted;
    }
    grpc::Status statuses[2];
    for (int i = 0; i < 2; ++i) {
        open[static_cast<std::size_t>(i)]->WritesDone();
        statuses[i] = open[static_cast<std::size_t>(i)]->Finish();
    }
    const bool refused = statuses[0].error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED ||
                         statuses[1].error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
    EXPECT_TRUE(refused) << accepted << " MiB more accepted: " << statuses[0].error_message()
                         << " / " << statuses[1].error_message();
    const std::string both = statuses[0].error_message() + statuses[1].error_message();
    EXPECT_NE(both.find("--max-upload-spool-bytes"), std::string::npos) << both;
    // Once they are gone, the budget is back: an upload of a real file goes through.
    const std::string bytes = ReadFile(DataDir() / "mricron/JHU-WhiteMatter-labels-2mm.nii.gz");
    const UploadResult ok = Upload(d, "JHU-2mm.nii.gz", 1, bytes.size(), bytes);
    EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
}

// ---------------------------------------------------------------------------------------------
// 14. Huge frames

// One unary Render of `scene`; its status, and the time it took in `ms`.
grpc::Status TimedRender(const Daemon& d, const pb::Scene& scene, double* ms) {
    pb::RenderRequest req;
    *req.mutable_scene() = scene;
    pb::Frame f;
    const auto t0 = Clock::now();
    const grpc::Status s = d.Renders()->Render(Ctx(300s).get(), req, &f);
    *ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return s;
}

TEST(Security, SmallRenderKeepsItsLatencyWhileHugeOnesRun) {
    Daemon d(TestName());  // the defaults: 2 render workers (CPU), --max-frame 4096x4096
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    const pb::Scene small = SmallScene(info.id(), 64, 64);
    double ms = 0, alone = 1e9;
    for (int i = 0; i < 4; ++i) {  // the first warms the daemon up
        ASSERT_TRUE(TimedRender(d, small, &ms).ok());
        if (i > 0) alone = std::min(alone, ms);
    }

    // The attack: as many huge still renders as the daemon has render workers. 1536x1536 (over
    // --large-frame-pixels, as the issue's 4096x4096 are, in a seventh of their time on the CPU).
    constexpr int kHuge = 2;
    std::atomic<int> huge_done{0};
    std::vector<std::thread> huge;
    std::vector<double> huge_ms(kHuge);
    std::vector<grpc::Status> huge_status(kHuge);
    for (int i = 0; i < kHuge; ++i) {
        huge.emplace_back([&, i] {
            huge_status[static_cast<std::size_t>(i)] = TimedRender(
                d, SmallScene(info.id(), 1536, 1536), &huge_ms[static_cast<std::size_t>(i)]);
            ++huge_done;
        });
    }
    // Both have reached the render queue.
    for (auto until = Clock::now() + 10s; Clock::now() < until;) {
        const auto m = HttpRequest(d.http_port(), "/metrics");
        if (m && MetricValue(m->body, "surlens_render_queue_jobs").value_or(0) >= kHuge) break;
        std::this_thread::sleep_for(20ms);
    }

    // A third client's small renders meanwhile.
    double worst = 0;
    for (int i = 0; i < 3; ++i) {
        const grpc::Status s = TimedRender(d, small, &ms);
        EXPECT_TRUE(s.ok()) << s.error_message();
        worst = std::max(worst, ms);
    }
    const int done_early = huge_done.load();
    for (auto& t : huge) t.join();
    for (int i = 0; i < kHuge; ++i) {
        EXPECT_TRUE(huge_status[static_cast<std::size_t>(i)].ok())
            << huge_status[static_cast<std::size_t>(i)].error_message();
    }
    // A small render waits for no huge one: the old daemon made it wait until one had finished
    // (both render workers busy, the CPU renderer running one frame's tiles at a time). Now it
    // takes a small part of a huge one's time (they share the CPU).
    const double shortest = std::min(huge_ms[0], huge_ms[1]);
    EXPECT_LT(worst, shortest / 4)
        << "64x64 alone: " << alone << " ms, beside huge renders: " << worst
        << " ms; huge renders: " << huge_ms[0] << " and " << huge_ms[1] << " ms";
    // And the small ones were measured while the huge ones ran, not after them.
    if (worst < shortest / 4) {
        EXPECT_EQ(done_early, 0) << "the huge renders took " << huge_ms[0] << " and " << huge_ms[1]
                                 << " ms: too fast to load the daemon";
    }
    std::cerr << "64x64 render alone " << alone << " ms, beside two 1536x1536: " << worst
              << " ms (those took " << huge_ms[0] << " and " << huge_ms[1] << " ms)\n";
}

// ---------------------------------------------------------------------------------------------
// 15. Enums out of range

TEST(Security, OutOfRangeEnumsAreRefused) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    struct Case {
        const char* field;
        const char* valid;  // one of the names the message lists
        std::function<void(pb::Scene*)> set;
    };
    const std::vector<Case> cases = {
        {"scene.settings.mode", "BLEND_MODE_MIP",
         [](pb::Scene* s) { s->mutable_settings()->set_mode(static_cast<pb::BlendMode>(99)); }},
        {"scene.settings.quality", "QUALITY_STILL",
         [](pb::Scene* s) { s->mutable_settings()->set_quality(static_cast<pb::Quality>(99)); }},
        {"scene.settings.format", "IMAGE_FORMAT_PNG",
         [](pb::Scene* s) { s->mutable_settings()->set_format(static_cast<pb::ImageFormat>(99)); }},
    };
    for (const auto& c : cases) {
        pb::RenderRequest req;
        *req.mutable_scene() = SmallScene(info.id(), 32, 32);
        c.set(req.mutable_scene());
        pb::Frame f;
        const grpc::Status s = d.Renders()->Render(Ctx(60s).get(), req, &f);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.field;
        EXPECT_NE(s.error_message().find(c.field), std::string::npos) << s.error_message();
        EXPECT_NE(s.error_message().find(c.valid), std::string::npos) << s.error_message();
        EXPECT_NE(s.error_message().find("99"), std::string::npos) << s.error_message();
    }

    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    ASSERT_TRUE(FirstMessage(ws));
    // A slice orientation of 99.
    pb::ClientMessage m;
    m.mutable_slice()->set_volume_id(info.id());
    m.mutable_slice()->set_pane("axial");
    m.mutable_slice()->set_update_id(5);
    m.mutable_slice()->set_orientation(static_cast<pb::SliceOrientation>(99));
    ws.SendText(ToJson(m));
    auto err = NextError(ws);
    ASSERT_TRUE(err) << "the slice was rendered";
    EXPECT_EQ(err->error().code(), "INVALID_ARGUMENT");
    EXPECT_EQ(err->error().update_id(), 5u);
    EXPECT_NE(err->error().message().find("slice.orientation"), std::string::npos)
        << err->error().message();
    EXPECT_NE(err->error().message().find("SLICE_ORIENTATION_CORONAL"), std::string::npos);
    // An unknown name in the JSON (the parser would otherwise drop it silently).
    pb::ClientMessage u;
    u.mutable_update()->set_update_id(6);
    *u.mutable_update()->mutable_scene() = SmallScene(info.id(), 32, 32);
    std::string json = ToJson(u);
    const std::string settings = "\"settings\":{";
    const auto at = json.find(settings);
    ASSERT_NE(at, std::string::npos) << json;
    json.insert(at + settings.size(), "\"mode\":\"BLEND_MODE_XRAY\",");
    ws.SendText(json);
    err = NextError(ws);
    ASSERT_TRUE(err) << "the update was rendered";
    EXPECT_EQ(err->error().code(), "INVALID_ARGUMENT");
    EXPECT_EQ(err->error().update_id(), 6u);
    EXPECT_NE(err->error().message().find("scene.settings.mode"), std::string::npos)
        << err->error().message();
    EXPECT_NE(err->error().message().find("BLEND_MODE_MIP"), std::string::npos);
    // The session goes on: a good update still gets its frame.
    ws.SendText(ToJson(u));
    auto frame = ReadUntil(ws, [](const WsClient::Message& x) { return x.binary; });
    ASSERT_TRUE(frame);
    EXPECT_EQ(ParseWsFrame(frame->data)->header.update_id(), 6u);
}

}  // namespace
}  // namespace surlens::itest
