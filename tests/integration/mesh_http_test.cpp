// The browser's "download surface" route, POST /api/v1/volumes/{id}/mesh (docs/PROTOCOL.md),
// against the real daemon: the files (STL, PLY, OBJ) and their statistics headers, the same bytes
// as gRPC ExtractMesh, every refusal with its JSON body, the token, the limits and the busy queue.
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <boost/json/src.hpp>  // header-only Boost.JSON, compiled once into this test
#include <cstring>
#include <future>
#include <sstream>
#include <thread>

#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("mesh_http_") + info->name();
}

// A daemon whose demo volume is Colin27 ch2 (1 mm, 181x217x181 u8, values 0..254), as the browser
// tests run it; waits until the demo is in the store and returns its id through `id`.
DaemonOptions DemoOptions(std::vector<std::string> extra = {}) {
    DaemonOptions o;
    o.args = {"--demo", (DataDir() / "mricron" / "ch2.nii.gz").string(), "--backend", "cpu"};
    o.args.insert(o.args.end(), extra.begin(), extra.end());
    return o;
}

std::string DemoId(const Daemon& d, const std::string& token = "") {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < deadline) {
        pb::ListVolumesRequest req;
        pb::ListVolumesResponse res;
        if (d.Volumes()->ListVolumes(Ctx(10s, token).get(), req, &res).ok() &&
            res.volumes_size() > 0) {
            return res.volumes(0).id();
        }
        std::this_thread::sleep_for(50ms);
    }
    ADD_FAILURE() << "the demo volume never appeared";
    return "";
}

std::string MeshPath(const std::string& id) { return "/api/v1/volumes/" + id + "/mesh"; }

struct ApiError {
    std::string code, message;
};
// The JSON error body {"code": ..., "message": ...}; empty code when the body is not one.
ApiError ErrorOf(const HttpResponse& r) {
    boost::system::error_code ec;
    const auto v = boost::json::parse(r.body, ec);
    if (ec || !v.is_object()) return {};
    const auto& o = v.as_object();
    if (!o.contains("code") || !o.at("code").is_string() || !o.contains("message") ||
        !o.at("message").is_string()) {
        return {};
    }
    return {std::string(o.at("code").as_string()), std::string(o.at("message").as_string())};
}

// Expects an error answer: the status, application/json, the code, and a message holding `what`.
void ExpectError(const std::optional<HttpResponse>& r, int status, const std::string& code,
                 const std::string& what = "") {
    ASSERT_TRUE(r) << "no answer";
    EXPECT_EQ(r->status, status) << r->body;
    EXPECT_EQ(r->headers.at("content-type"), "application/json");
    const ApiError e = ErrorOf(*r);
    EXPECT_EQ(e.code, code) << r->body;
    EXPECT_FALSE(e.message.empty()) << r->body;
    if (!what.empty()) {
        EXPECT_NE(e.message.find(what), std::string::npos) << e.message;
    }
}

std::uint32_t U32(const std::string& s, std::size_t at) {
    std::uint32_t v = 0;
    std::memcpy(&v, s.data() + at, 4);
    return v;  // little endian on every machine this runs on
}

double HeaderNumber(const HttpResponse& r, const std::string& name) {
    const auto it = r.headers.find(name);
    if (it == r.headers.end()) {
        ADD_FAILURE() << "no header " << name;
        return -1;
    }
    std::size_t used = 0;
    const double v = std::stod(it->second, &used);
    EXPECT_EQ(used, it->second.size()) << name << ": " << it->second;
    return v;
}

// The same request through gRPC ExtractMesh: the file and the first chunk's statistics.
struct GrpcMesh {
    grpc::Status status;
    std::string file;
    std::uint64_t triangles = 0;
    double area = 0, volume = 0;
};
GrpcMesh ExtractOverGrpc(const Daemon& d, const pb::ExtractMeshRequest& req) {
    GrpcMesh out;
    auto ctx = Ctx(120s);
    auto reader = d.Meshes()->ExtractMesh(ctx.get(), req);
    pb::MeshChunk c;
    bool first = true;
    while (reader->Read(&c)) {
        if (first) {
            out.triangles = c.triangles();
            out.area = c.area_mm2();
            out.volume = c.volume_mm3();
            first = false;
        }
        out.file += c.data();
    }
    out.status = reader->Finish();
    return out;
}

TEST(MeshHttp, DownloadsAnStlOfTheDemoVolume) {
    Daemon d(TestName(), DemoOptions());
    const std::string id = DemoId(d);
    const auto t0 = std::chrono::steady_clock::now();
    auto r = HttpPost(d.http_port(), MeshPath(id), R"({"isoValue": 180})");
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    std::cout << "[ timing ] ch2 iso 180 STL over HTTP: " << ms << " ms, " << r->body.size()
              << " bytes, daemon " << r->headers["x-surlens-mesh-ms"] << " ms\n";
    EXPECT_EQ(r->headers["content-type"], "model/stl");
    EXPECT_EQ(r->headers["content-disposition"], "attachment; filename=\"ch2-iso180.stl\"");
    EXPECT_EQ(r->headers["content-length"], std::to_string(r->body.size()));
    EXPECT_EQ(r->headers["cache-control"], "no-store");

    // Binary STL: 80-byte header, uint32 triangle count, 50 bytes per triangle.
    const std::string& stl = r->body;
    ASSERT_GE(stl.size(), 84u);
    const std::uint32_t n = U32(stl, 80);
    EXPECT_GT(n, 1000u);
    EXPECT_EQ(stl.size(), 84u + 50u * static_cast<std::size_t>(n));
    EXPECT_EQ(HeaderNumber(*r, "x-surlens-triangles"), static_cast<double>(n));
    EXPECT_GT(HeaderNumber(*r, "x-surlens-vertices"), 0);
    const double area = HeaderNumber(*r, "x-surlens-area-mm2");
    const double volume = HeaderNumber(*r, "x-surlens-volume-mm3");
    EXPECT_GT(area, 0);
    EXPECT_GT(volume, 0);  // outward orientation
    EXPECT_EQ(r->headers["x-surlens-watertight"], "true");
    EXPECT_GE(HeaderNumber(*r, "x-surlens-mesh-ms"), 0);

    // One pipeline: gRPC ExtractMesh gives the same bytes and the same statistics.
    pb::ExtractMeshRequest req;
    req.set_volume_id(id);
    req.set_iso_value(180);
    const GrpcMesh g = ExtractOverGrpc(d, req);
    ASSERT_TRUE(g.status.ok()) << g.status.error_message();
    EXPECT_EQ(g.triangles, n);
    EXPECT_DOUBLE_EQ(g.area, area);
    EXPECT_DOUBLE_EQ(g.volume, volume);
    EXPECT_TRUE(g.file == stl) << "gRPC and HTTP files differ (" << g.file.size() << " and "
                               << stl.size() << " bytes)";

    // Smoothing, the largest component and decimation change the surface as they should.
    auto s = HttpPost(d.http_port(), MeshPath(id),
                      R"({"isoValue": 180, "smoothPasses": 5, "largestComponent": true,
                          "decimateTo": "5000", "format": "MESH_FORMAT_STL"})");
    ASSERT_TRUE(s);
    ASSERT_EQ(s->status, 200) << s->body;
    const std::uint32_t ns = U32(s->body, 80);
    EXPECT_LE(ns, 5000u);
    EXPECT_GT(ns, 1000u);
    EXPECT_EQ(s->body.size(), 84u + 50u * static_cast<std::size_t>(ns));
    EXPECT_EQ(HeaderNumber(*s, "x-surlens-triangles"), static_cast<double>(ns));
    EXPECT_EQ(s->headers["x-surlens-watertight"], "true");
    EXPECT_LT(HeaderNumber(*s, "x-surlens-area-mm2"), area);

    auto m = HttpRequest(d.http_port(), "/metrics");
    ASSERT_TRUE(m);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_jobs_total{api=\"http\",outcome=\"ok\"}"), 2.0);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_jobs_total{api=\"grpc\",outcome=\"ok\"}"), 1.0);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_triangles_total"), 2.0 * n + ns);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_job_ms_count"), 3.0);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_queue_jobs"), 0.0);
    // No temporary mesh file is left behind.
    for (const auto& e : fs::recursive_directory_iterator(d.state_dir())) {
        EXPECT_EQ(e.path().filename().string().rfind("mesh-", 0), std::string::npos) << e.path();
    }
}

TEST(MeshHttp, PlyAndObjParse) {
    Daemon d(TestName(), DemoOptions());
    const std::string id = DemoId(d);

    auto ply =
        HttpPost(d.http_port(), MeshPath(id), R"({"isoValue": 230, "format": "MESH_FORMAT_PLY"})");
    ASSERT_TRUE(ply);
    ASSERT_EQ(ply->status, 200) << ply->body;
    EXPECT_EQ(ply->headers["content-type"], "application/octet-stream");
    EXPECT_EQ(ply->headers["content-disposition"], "attachment; filename=\"ch2-iso230.ply\"");
    const std::string& p = ply->body;
    const auto end = p.find("end_header\n");
    ASSERT_NE(end, std::string::npos);
    std::istringstream header(p.substr(0, end));
    std::string line;
    std::uint64_t vertices = 0, faces = 0;
    std::getline(header, line);
    EXPECT_EQ(line, "ply");
    std::getline(header, line);
    EXPECT_EQ(line, "format binary_little_endian 1.0");
    while (std::getline(header, line)) {
        if (line.rfind("element vertex ", 0) == 0) vertices = std::stoull(line.substr(15));
        if (line.rfind("element face ", 0) == 0) faces = std::stoull(line.substr(13));
    }
    EXPECT_GT(faces, 100u);
    EXPECT_EQ(static_cast<double>(faces), HeaderNumber(*ply, "x-surlens-triangles"));
    EXPECT_EQ(static_cast<double>(vertices), HeaderNumber(*ply, "x-surlens-vertices"));
    // Six floats per vertex (position, normal); a uchar count and three ints per face.
    EXPECT_EQ(p.size(), end + 11 + vertices * 24 + faces * 13);
    EXPECT_EQ(static_cast<unsigned char>(p[end + 11 + vertices * 24]), 3u);

    auto obj =
        HttpPost(d.http_port(), MeshPath(id), R"({"iso_value": 230, "format": "MESH_FORMAT_OBJ"})");
    ASSERT_TRUE(obj);
    ASSERT_EQ(obj->status, 200) << obj->body;
    EXPECT_EQ(obj->headers["content-type"], "model/obj");
    EXPECT_EQ(obj->headers["content-disposition"], "attachment; filename=\"ch2-iso230.obj\"");
    std::istringstream text(obj->body);
    std::uint64_t v = 0, vn = 0, f = 0;
    while (std::getline(text, line)) {
        if (line.rfind("v ", 0) == 0) ++v;
        if (line.rfind("vn ", 0) == 0) ++vn;
        if (line.rfind("f ", 0) == 0) {
            ++f;
            // "f a//a b//b c//c" or "f a b c": three 1-based indices within the vertices so far.
            std::istringstream fs(line.substr(2));
            std::string corner;
            int corners = 0;
            while (fs >> corner) {
                const auto index = std::stoull(corner.substr(0, corner.find('/')));
                EXPECT_GE(index, 1u);
                EXPECT_LE(index, v);
                ++corners;
            }
            EXPECT_EQ(corners, 3) << line;
        }
    }
    EXPECT_EQ(v, vertices);
    EXPECT_EQ(vn, vertices);
    EXPECT_EQ(f, faces);
}

TEST(MeshHttp, RefusalsAreJsonWithTheRightStatus) {
    DaemonOptions o = DemoOptions({"--allow-origin", "https://viewer.example"});
    Daemon d(TestName(), o);
    const std::string id = DemoId(d);
    const int port = d.http_port();

    ExpectError(HttpPost(port, MeshPath(std::string(64, '0')), R"({"isoValue": 100})"), 404,
                "NOT_FOUND", "not loaded");
    ExpectError(HttpPost(port, MeshPath("nonsense"), R"({"isoValue": 100})"), 404, "NOT_FOUND");
    ExpectError(HttpPost(port, "/api/v1/volumes/" + id, R"({"isoValue": 100})"), 404, "NOT_FOUND",
                "/api/v1/volumes/{id}/mesh");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 1000})"), 400, "INVALID_ARGUMENT",
                "outside the volume's data range [0, 254]");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": -0.5})"), 400, "INVALID_ARGUMENT",
                "outside");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "format": "MESH_FORMAT_GLB"})"),
                400, "INVALID_ARGUMENT", "format");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "format": 9})"), 400,
                "INVALID_ARGUMENT", "format");
    ExpectError(HttpPost(port, MeshPath(id), R"({"format": "MESH_FORMAT_STL"})"), 400,
                "INVALID_ARGUMENT", "isoValue: required");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "smooth": 3})"), 400,
                "INVALID_ARGUMENT", "smooth");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "smoothPasses": -1})"), 400,
                "INVALID_ARGUMENT", "smooth_passes");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "decimateTo": 2})"), 400,
                "INVALID_ARGUMENT", "decimate_to");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "crop": [0, 0, 0, 500, 9, 9]})"),
                400, "INVALID_ARGUMENT", "crop");
    ExpectError(HttpPost(port, MeshPath(id), R"({"isoValue": 100, "volumeId": "other"})"), 400,
                "INVALID_ARGUMENT", "volumeId");
    ExpectError(HttpPost(port, MeshPath(id), "iso=100"), 400, "INVALID_ARGUMENT", "JSON");
    ExpectError(HttpPost(port, MeshPath(id), ""), 400, "INVALID_ARGUMENT");
    ExpectError(HttpPost(port, MeshPath(id), std::string(100 * 1024, ' ')), 413,
                "RESOURCE_EXHAUSTED");

    auto get = HttpRequest(port, MeshPath(id));
    ExpectError(get, 405, "INVALID_ARGUMENT", "POST");
    if (get) {
        EXPECT_EQ(get->headers["allow"], "POST");
    }

    // Origins: the WebSocket's rules.
    const std::string body = R"({"isoValue": 230})";
    ExpectError(HttpPost(port, MeshPath(id), body, {{"Origin", "https://evil.example"}}), 403,
                "PERMISSION_DENIED", "--allow-origin");
    ExpectError(HttpPost(port, MeshPath(id), body, {{"Origin", "null"}}), 403, "PERMISSION_DENIED");
    for (const std::string& origin : std::vector<std::string>{
             "https://viewer.example", "http://127.0.0.1:" + std::to_string(port)}) {
        auto ok = HttpPost(port, MeshPath(id), body, {{"Origin", origin}});
        ASSERT_TRUE(ok);
        EXPECT_EQ(ok->status, 200) << origin << ": " << ok->body;
    }

    // Every refusal is counted; none of them ran a job.
    auto m = HttpRequest(port, "/metrics");
    ASSERT_TRUE(m);
    EXPECT_GE(MetricValue(m->body, "surlens_errors_total{code=\"INVALID_ARGUMENT\"}").value_or(0),
              13.0);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_jobs_total{api=\"http\",outcome=\"error\"}"), 0.0);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_jobs_total{api=\"http\",outcome=\"ok\"}"), 2.0);
}

TEST(MeshHttp, TokenIsRequiredWhenTheDaemonHasOne) {
    DaemonOptions o = DemoOptions();
    o.env["SURLENS_TOKEN"] = "s3cret-token";
    o.token = "s3cret-token";
    Daemon d(TestName(), o);
    const std::string id = DemoId(d, "s3cret-token");
    const std::string body = R"({"isoValue": 230})";

    auto none = HttpPost(d.http_port(), MeshPath(id), body);
    ExpectError(none, 401, "UNAUTHENTICATED", "Authorization: Bearer");
    if (none) {
        EXPECT_EQ(none->headers["www-authenticate"], "Bearer");
    }
    ExpectError(HttpPost(d.http_port(), MeshPath(id), body, {{"Authorization", "Bearer wrong"}}),
                401, "UNAUTHENTICATED", "not the daemon's");
    ExpectError(HttpPost(d.http_port(), MeshPath(id), body, {{"Authorization", "s3cret-token"}}),
                401, "UNAUTHENTICATED");
    // Even an unknown volume is not revealed without the token.
    ExpectError(HttpPost(d.http_port(), MeshPath(std::string(64, '0')), body), 401,
                "UNAUTHENTICATED");

    for (const char* auth : {"Bearer s3cret-token", "bearer  s3cret-token "}) {
        auto ok = HttpPost(d.http_port(), MeshPath(id), body, {{"Authorization", auth}});
        ASSERT_TRUE(ok);
        EXPECT_EQ(ok->status, 200) << auth << ": " << ok->body;
        EXPECT_EQ(ok->body.rfind("SurLens", 0), 0u);
    }
}

TEST(MeshHttp, SurfaceOverTheTriangleLimitIs507) {
    Daemon d(TestName(), DemoOptions({"--max-mesh-triangles", "1000"}));
    const std::string id = DemoId(d);
    ExpectError(HttpPost(d.http_port(), MeshPath(id), R"({"isoValue": 180})"), 507,
                "RESOURCE_EXHAUSTED", "1000 triangles");
    auto m = HttpRequest(d.http_port(), "/metrics");
    ASSERT_TRUE(m);
    EXPECT_EQ(MetricValue(m->body, "surlens_mesh_jobs_total{api=\"http\",outcome=\"error\"}"), 1.0);
    // gRPC shares the limit (the same pipeline).
    pb::ExtractMeshRequest req;
    req.set_volume_id(id);
    req.set_iso_value(180);
    EXPECT_EQ(ExtractOverGrpc(d, req).status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST(MeshHttp, BusyDaemonAnswers503AndKeepsServing) {
    Daemon d(TestName(), DemoOptions({"--mesh-workers", "1", "--max-mesh-queue", "0"}));
    const std::string id = DemoId(d);
    // A slow job: a million triangles decimated to 20 000 (seconds on the CPU).
    auto slow = std::async(std::launch::async, [&] {
        return HttpPost(d.http_port(), MeshPath(id),
                        R"({"isoValue": 128, "decimateTo": 20000, "smoothPasses": 10})");
    });
    // Wait until it holds the one mesh slot.
    bool running = false;
    for (int i = 0; i < 400 && !running; ++i) {
        auto m = HttpRequest(d.http_port(), "/metrics");
        running = m && MetricValue(m->body, "surlens_mesh_queue_jobs") == 1.0;
        if (!running) std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(running) << "the first mesh job never showed in surlens_mesh_queue_jobs";

    auto busy = HttpPost(d.http_port(), MeshPath(id), R"({"isoValue": 230})");
    ExpectError(busy, 503, "RESOURCE_EXHAUSTED", "busy");
    if (busy) {
        EXPECT_EQ(busy->headers["retry-after"], "5");
    }
    // gRPC shares the slot.
    pb::ExtractMeshRequest req;
    req.set_volume_id(id);
    req.set_iso_value(230);
    EXPECT_EQ(ExtractOverGrpc(d, req).status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);

    // Neither the HTTP threads nor the renderer wait for the mesh.
    const auto t0 = std::chrono::steady_clock::now();
    auto health = HttpRequest(d.http_port(), "/healthz");
    ASSERT_TRUE(health);
    EXPECT_EQ(health->status, 200);
    pb::RenderRequest render;
    *render.mutable_scene() = SmallScene(id, 64, 64);
    pb::Frame frame;
    EXPECT_TRUE(d.Renders()->Render(Ctx(30s).get(), render, &frame).ok());
    const double answered_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(slow.wait_for(0s), std::future_status::timeout)
        << "the slow mesh finished before the checks; they proved nothing";
    std::cout << "[ timing ] /healthz + a 64x64 render during a mesh job: " << answered_ms
              << " ms\n";

    auto r = slow.get();
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_LE(U32(r->body, 80), 20000u);
    std::cout << "[ timing ] ch2 iso 128, 10 passes, decimated to 20 000: daemon "
              << r->headers["x-surlens-mesh-ms"] << " ms\n";
    // The slot is free again.
    auto again = HttpPost(d.http_port(), MeshPath(id), R"({"isoValue": 230})");
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 200) << again->body;
}

}  // namespace
}  // namespace surlens::itest
