// The daemon's life: flags and environment, start-up failures, authentication, TLS, persistence
// across a crash, and the SIGTERM drain.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <future>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "renderer/image.h"
#include "tests/integration/harness.h"
#include "tests/support/affinity.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("life_") + info->name();
}

// Runs the binary with arguments, returns {exit status, stdout+stderr}.
std::pair<int, std::string> RunBinary(const std::string& args) {
    const fs::path out = Scratch(TestName()) / "out.txt";
    const std::string cmd = "'" + ServerBin() + "' " + args + " >'" + out.string() + "' 2>&1";
    const int rc = std::system(cmd.c_str());
    return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, ReadFile(out)};
}

// A listening socket on a free port, held for the test.
struct PortHolder {
    int fd = -1;
    int port = 0;
    PortHolder() {
        fd = ::socket(AF_INET, SOCK_STREAM, 0);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        a.sin_port = 0;
        ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
        ::listen(fd, 4);
        socklen_t len = sizeof a;
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
        port = ntohs(a.sin_port);
    }
    ~PortHolder() { ::close(fd); }
};

TEST(Lifecycle, HelpDocumentsEveryFlag) {
    const auto [rc, out] = RunBinary("--help");
    EXPECT_EQ(rc, 0);
    for (const char* flag : {"--grpc-port",
                             "--http-port",
                             "--data-root",
                             "--state-dir",
                             "--token-file",
                             "--no-demo",
                             "--host",
                             "--web-root",
                             "--backend",
                             "--tls-cert",
                             "--tls-key",
                             "--max-sessions",
                             "--max-frame",
                             "--max-volume-bytes",
                             "--max-message-bytes",
                             "--max-update-rate",
                             "--still-delay-ms",
                             "--demo",
                             "--allow-origin",
                             "--mesh-workers",
                             "--max-mesh-queue",
                             "--max-mesh-triangles",
                             "--dicom-port",
                             "--ae-title",
                             "--dicom-peers",
                             "--dicom-accept-any",
                             "--dicom-quiet-s",
                             "--dicom-max-associations",
                             "--dicom-max-instance-bytes",
                             "--dicom-quota-bytes",
                             "--hello-timeout-s",
                             "--max-sessions-per-address",
                             "--max-uploads",
                             "--max-upload-spool-bytes",
                             "--large-frame-pixels",
                             "SURLENS_MESH_WORKERS",
                             "SURLENS_GRPC_PORT",
                             "SURLENS_TOKEN_FILE",
                             "SURLENS_TOKEN"}) {
        EXPECT_NE(out.find(flag), std::string::npos) << flag;
    }
    const auto [bad_rc, bad_out] = RunBinary("--no-such-flag");
    EXPECT_EQ(bad_rc, 2);
    EXPECT_NE(bad_out.find("--no-such-flag"), std::string::npos) << bad_out;
    const auto [frame_rc, frame_out] = RunBinary("--max-frame 12by7");
    EXPECT_EQ(frame_rc, 2);
    EXPECT_NE(frame_out.find("--max-frame"), std::string::npos) << frame_out;
}

TEST(Lifecycle, PortsInUseFailStartupLoudly) {
    PortHolder held;
    for (const char* flag : {"--http-port", "--grpc-port"}) {
        DaemonOptions o;
        o.expect_start = false;
        o.args = {flag, std::to_string(held.port)};  // after the harness's "0": the flag wins
        Daemon d(TestName() + (flag[2] == 'h' ? "_http" : "_grpc"), o);
        const int rc = d.WaitExit(30s);
        EXPECT_NE(rc, 0);
        EXPECT_NE(rc, -1) << "the daemon should exit by itself";
        const std::string log = d.Log();
        EXPECT_NE(log.find("cannot listen on 127.0.0.1:" + std::to_string(held.port)),
                  std::string::npos)
            << log;
        EXPECT_NE(log.find(flag), std::string::npos) << log;
    }
}

TEST(Lifecycle, EnvironmentVariablesConfigureAndFlagsWin) {
    DaemonOptions o;
    o.ports_from_env = true;  // SURLENS_GRPC_PORT / SURLENS_HTTP_PORT / SURLENS_PORTS_FILE
    o.env["SURLENS_MAX_FRAME"] = "200x100";
    o.env["SURLENS_RENDER_WORKERS"] = "5";
    Daemon d(TestName(), o);
    EXPECT_NE(d.Log().find("render workers: 5 (--render-workers)\n"), std::string::npos) << d.Log();
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 300, 50);
    pb::Frame f;
    grpc::Status s = d.Renders()->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("200"), std::string::npos) << s.error_message();
    d.Terminate();

    DaemonOptions o2 = o;
    o2.args = {"--max-frame", "400x400", "--render-workers", "3"};
    Daemon d2(TestName() + "_flag", o2);
    EXPECT_NE(d2.Log().find("render workers: 3 (--render-workers)\n"), std::string::npos)
        << d2.Log();
    const pb::VolumeInfo info2 = LoadOrDie(*d2.Volumes(), kCh2);
    *req.mutable_scene() = SmallScene(info2.id(), 300, 50);
    s = d2.Renders()->Render(Ctx(60s).get(), req, &f);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(f.width(), 300);
}

TEST(Lifecycle, TokenIsRequiredForGrpcAndWebSocket) {
    const fs::path dir = Scratch(TestName());
    { std::ofstream(dir / "token") << "s3cret-token\n"; }
    DaemonOptions o;
    o.args = {"--token-file", (dir / "token").string()};
    Daemon d(TestName(), o);
    auto stub = d.Volumes();
    pb::ListVolumesResponse list;
    grpc::Status s = stub->ListVolumes(Ctx().get(), {}, &list);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_NE(s.error_message().find("Bearer"), std::string::npos) << s.error_message();
    s = stub->ListVolumes(Ctx(30s, "wrong").get(), {}, &list);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_TRUE(stub->ListVolumes(Ctx(30s, "s3cret-token").get(), {}, &list).ok());
    const pb::VolumeInfo info = LoadOrDie(*stub, kCh2, "s3cret-token");

    // Streams too.
    {
        auto ctx = Ctx(30s);
        auto stream = d.Renders()->Stream(ctx.get());
        pb::SceneUpdate u;
        *u.mutable_scene() = SmallScene(info.id(), 32, 32);
        stream->Write(u);
        pb::Frame f;
        while (stream->Read(&f)) {
        }
        EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
    }
    // Health and /healthz stay open.
    auto health = grpc::health::v1::Health::NewStub(d.Channel());
    grpc::health::v1::HealthCheckResponse hr;
    EXPECT_TRUE(health->Check(Ctx().get(), {}, &hr).ok());
    EXPECT_EQ(HttpRequest(d.http_port(), "/healthz")->status, 200);

    // WebSocket: refused until hello carries the token.
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        auto hello = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(hello && hello->has_hello());
        EXPECT_TRUE(hello->hello().token_required());
        EXPECT_FALSE(hello->hello().authenticated());
        ws.SendText(R"({"listVolumes": {}})");
        auto err = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(err && err->has_error());
        EXPECT_EQ(err->error().code(), "UNAUTHENTICATED");
        ws.SendText(R"({"hello": {"token": "s3cret-token"}})");
        auto ok = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(ok && ok->has_hello());
        EXPECT_TRUE(ok->hello().authenticated());
        ws.SendText(R"({"listVolumes": {}})");
        auto vols = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(vols && vols->has_volumes());
        EXPECT_EQ(vols->volumes().volumes_size(), 1);
    }
    {
        WsClient ws;  // the header works as well
        ASSERT_TRUE(ws.Connect(d.http_port(), "", "Bearer s3cret-token"));
        auto hello = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(hello && hello->has_hello());
        EXPECT_TRUE(hello->hello().authenticated());
    }
    {
        WsClient ws;  // a wrong token closes the socket
        ASSERT_TRUE(ws.Connect(d.http_port()));
        ws.Read();
        ws.SendText(R"({"hello": {"token": "guess"}})");
        auto err = ParseServerMessage(ws.Read()->data);
        ASSERT_TRUE(err && err->has_error());
        EXPECT_EQ(err->error().code(), "UNAUTHENTICATED");
        EXPECT_FALSE(ws.Read(5s).has_value());
        EXPECT_TRUE(ws.Closed());
    }
}

TEST(Lifecycle, TlsForGrpcAndHttps) {
    const fs::path dir = Scratch(TestName());
    const fs::path cert = dir / "cert.pem", key = dir / "key.pem";
    ASSERT_TRUE(MakeSelfSignedCert(cert, key)) << "openssl CLI missing";
    DaemonOptions o;
    o.args = {"--tls-cert", cert.string(), "--tls-key", key.string()};
    o.tls_ca = cert;  // the harness probes /healthz over HTTPS
    Daemon d(TestName(), o);

    grpc::SslCredentialsOptions so;
    so.pem_root_certs = ReadFile(cert);
    auto channel = grpc::CreateChannel(d.grpc_target(), grpc::SslCredentials(so));
    auto stub = pb::VolumeService::NewStub(channel);
    const pb::VolumeInfo info = LoadOrDie(*stub, kCh2);
    EXPECT_EQ(info.dims(2), 181);
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 48, 48);
    pb::Frame f;
    ASSERT_TRUE(pb::RenderService::NewStub(channel)->Render(Ctx(60s).get(), req, &f).ok());
    EXPECT_EQ(
        DecodePng(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size()).width,
        48);

    // Plain text is not spoken on either port.
    pb::ListVolumesResponse list;
    const grpc::Status plain = d.Volumes()->ListVolumes(Ctx(5s).get(), {}, &list);
    EXPECT_FALSE(plain.ok());
    EXPECT_FALSE(HttpRequest(d.http_port(), "/healthz").has_value());
    auto https = HttpRequest(d.http_port(), "/healthz", "GET", {}, cert);
    ASSERT_TRUE(https.has_value());
    EXPECT_EQ(https->status, 200);

    // wss:// on the same port: hello, then a frame.
    WsClient ws;
    std::string err;
    ASSERT_TRUE(ws.Connect(d.http_port(), "", "", &err, cert)) << err;
    auto hello = ws.Read();
    ASSERT_TRUE(hello);
    ASSERT_TRUE(ParseServerMessage(hello->data)->has_hello());
    pb::ClientMessage m;
    m.mutable_update()->set_update_id(5);
    *m.mutable_update()->mutable_scene() = SmallScene(info.id(), 40, 30);
    ws.SendText(ToJson(m));
    std::optional<WsClient::Message> frame;
    while ((frame = ws.Read()) && !frame->binary) {
    }
    ASSERT_TRUE(frame);
    auto parsed = ParseWsFrame(frame->data);
    ASSERT_TRUE(parsed);
    EXPECT_EQ(parsed->header.update_id(), 5u);
    EXPECT_EQ(parsed->header.width(), 40);
}

TEST(Lifecycle, VolumesSurviveACrashAndBrokenEntriesAreQuarantined) {
    const fs::path state = Scratch(TestName()) / "state";
    std::string id, label_id;
    {
        DaemonOptions o;
        o.state_dir = state;
        Daemon d(TestName() + "_1", o);
        auto stub = d.Volumes();
        id = LoadOrDie(*stub, kCh2).id();
        label_id = LoadOrDie(*stub, "mricron/JHU-WhiteMatter-labels-2mm.nii.gz").id();
        d.Kill();  // no clean shutdown
    }
    // Damage the second volume's catalogue entry.
    {
        std::ofstream(state / "volumes" / label_id / "meta.json", std::ios::trunc)
            << "{\"format\": 7";
    }
    DaemonOptions o;
    o.state_dir = state;
    Daemon d(TestName() + "_2", o);
    auto stub = d.Volumes();
    pb::ListVolumesResponse list;
    ASSERT_TRUE(stub->ListVolumes(Ctx().get(), {}, &list).ok());
    ASSERT_EQ(list.volumes_size(), 1);
    EXPECT_EQ(list.volumes(0).id(), id);
    EXPECT_EQ(list.volumes(0).dims(0), 181);
    // Out of the catalogue, never deleted: kept aside, with a warning in the log and the list.
    EXPECT_NE(d.Log().find("volume " + label_id + " failed its integrity check"), std::string::npos)
        << d.Log();
    ASSERT_EQ(list.warnings_size(), 1);
    EXPECT_NE(list.warnings(0).find(label_id), std::string::npos) << list.warnings(0);
    EXPECT_EQ(list.warnings(0).find(state.string()), std::string::npos) << list.warnings(0);
    EXPECT_FALSE(fs::exists(state / "volumes" / label_id));
    std::size_t kept = 0;
    for (const auto& e : fs::directory_iterator(state / "quarantine")) {
        kept += e.path().filename().string().rfind(label_id, 0) == 0 &&
                fs::exists(e.path() / "voxels.raw");
    }
    EXPECT_EQ(kept, 1u);
    // The voxels come back from the store (validated against the id) and render.
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(id, 40, 40);
    pb::Frame f;
    const grpc::Status s = d.Renders()->Render(Ctx(60s).get(), req, &f);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(f.width(), 40);
    // Loading the file again finds it stored (same id, nothing new).
    EXPECT_EQ(LoadOrDie(*stub, kCh2).id(), id);

    // Voxels damaged on disk: detected on first use, quarantined, NOT_FOUND with what to do.
    d.Kill();
    {
        std::fstream raw(state / "volumes" / id / "voxels.raw",
                         std::ios::in | std::ios::out | std::ios::binary);
        raw.seekp(1000);
        raw.put('\x7f');
    }
    Daemon d3(TestName() + "_3", o);
    const grpc::Status damaged = d3.Renders()->Render(Ctx(60s).get(), req, &f);
    EXPECT_EQ(damaged.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_NE(damaged.error_message().find("load the file again"), std::string::npos)
        << damaged.error_message();
}

TEST(Lifecycle, SigtermDuringARenderExitsZeroAfterTheFrame) {
    DaemonOptions o;
    o.args = {"--drain-timeout-s", "60"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    pb::RenderRequest req;
    // About two seconds of reference-quality rendering on two cores.
    *req.mutable_scene() = SmallScene(info.id(), 400, 400, pb::QUALITY_REFERENCE);
    pb::Frame f;
    auto ctx = Ctx(120s);
    auto call = std::async(std::launch::async, [&] { return render->Render(ctx.get(), req, &f); });
    // Wait until the frame is being rendered.
    bool running = false;
    for (int i = 0; i < 500 && !running; ++i) {
        auto m = HttpRequest(d.http_port(), "/metrics");
        running = m && MetricValue(m->body, "surlens_render_queue_jobs").value_or(0) >= 1;
        if (!running) std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(running) << "the render never started";
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = d.Terminate(90s);
    const grpc::Status s = call.get();
    EXPECT_EQ(rc, 0) << d.Log();
    ASSERT_TRUE(s.ok()) << s.error_code() << " " << s.error_message();
    std::cout << "reference 400x400 frame: render " << f.stats().render_ms() << " ms\n";
    EXPECT_EQ(f.width(), 400);
    EXPECT_EQ(f.stats().quality(), pb::QUALITY_REFERENCE);
    const Image img =
        DecodePng(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size());
    EXPECT_EQ(img.height, 400);
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 60s);
    EXPECT_NE(d.Log().find("draining"), std::string::npos) << d.Log();
}

TEST(Lifecycle, DrainIsBoundedByTheDrainTimeout) {
    DaemonOptions o;
    o.args = {"--drain-timeout-s", "0.3"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 1024, 1024, pb::QUALITY_REFERENCE);  // ~10 s
    pb::Frame f;
    auto ctx = Ctx(120s);
    auto call =
        std::async(std::launch::async, [&] { return d.Renders()->Render(ctx.get(), req, &f); });
    bool running = false;
    for (int i = 0; i < 500 && !running; ++i) {
        auto m = HttpRequest(d.http_port(), "/metrics");
        running = m && MetricValue(m->body, "surlens_render_queue_jobs").value_or(0) >= 1;
        if (!running) std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(running);
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(d.Terminate(30s), 0) << d.Log();
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 4s) << "the drain must not wait for the frame";
    EXPECT_FALSE(call.get().ok());
    EXPECT_NE(d.Log().find("drain timed out"), std::string::npos) << d.Log();
}

TEST(Lifecycle, DemoVolumeLoadsAtStartup) {
    DaemonOptions o;
    o.args = {"--demo", (DataDir() / kCh2).string()};
    Daemon d(TestName(), o);
    // The demo loads in the background; its line comes once it is stored.
    for (int i = 0; i < 400 && d.Log().find("demo volume: ") == std::string::npos; ++i) {
        std::this_thread::sleep_for(25ms);
    }
    pb::ListVolumesResponse list;
    ASSERT_TRUE(d.Volumes()->ListVolumes(Ctx().get(), {}, &list).ok());
    ASSERT_EQ(list.volumes_size(), 1);
    const std::string log = d.Log();
    EXPECT_NE(log.find("demo volume: " + list.volumes(0).id()), std::string::npos) << log;
    EXPECT_NE(log.find("open http://127.0.0.1:" + std::to_string(d.http_port()) + "/"),
              std::string::npos)
        << log;
    EXPECT_TRUE(log.find("backend: cpu") != std::string::npos ||
                log.find("backend: cuda") != std::string::npos)
        << log;
    // How many frames it renders at once, and why (the CPU backend's default is 2; CUDA's
    // depends on the cores, tests/server/render_workers_test.cpp).
    if (log.find("backend: cpu") != std::string::npos) {
        EXPECT_NE(log.find("render workers: 2 (the backend's default)\n"), std::string::npos)
            << log;
    } else {
        EXPECT_NE(log.find("render workers: "), std::string::npos) << log;
    }
    // No patient-identifying names in the log: ids and sizes only.
    EXPECT_EQ(log.find("ch2.nii.gz stored"), std::string::npos) << log;
}

// A daemon whose affinity mask allows one CPU (taskset; podman's --cpuset-cpus does the same)
// starts one render thread, not one per CPU of the host, and says why.
TEST(Lifecycle, OneCpuInTheAffinityMaskGivesOneRenderThread) {
    const int first = surlens::test::FirstAllowedCpu();
    ASSERT_GE(first, 0);
    DaemonOptions o;
    o.wrapper = {"taskset", "-c", std::to_string(first)};
    Daemon d(TestName(), o);
    std::string log = d.Log();
    for (int i = 0; i < 200 && log.find("render workers: ") == std::string::npos; ++i) {
        std::this_thread::sleep_for(25ms);
        log = d.Log();
    }
    EXPECT_NE(log.find("cores: 1 ("), std::string::npos) << log;
    if (std::thread::hardware_concurrency() > 1) {
        EXPECT_NE(log.find("(the affinity mask: 1 of "), std::string::npos) << log;
    }
    if (log.find("backend: cpu") != std::string::npos) {
        EXPECT_NE(log.find("backend: cpu (1 thread)"), std::string::npos) << log;
    }
}

}  // namespace
}  // namespace surlens::itest
