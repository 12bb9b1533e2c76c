// A radiologist's reading tools through the real daemon: rotation movies (gRPC ExportMovie and the
// WebSocket's exportMovie, decoded by FFmpeg's ffprobe/ffmpeg), ROI statistics against the voxels
// of the file, and slab MIP slices against the maximum of thin slices.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "renderer/image.h"
#include "renderer/io/reader.h"
#include "renderer/slice.h"
#include "tests/integration/harness.h"
#include "tests/prerequisites.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("reading_") + info->name();
}

// Output of a shell command (stdout), or nullopt when it could not run or failed.
std::optional<std::string> Shell(const std::string& command) {
    FILE* p = ::popen(command.c_str(), "r");
    if (!p) return std::nullopt;
    std::string out;
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    if (::pclose(p) != 0) return std::nullopt;
    return out;
}

struct Probed {
    std::string codec;
    int width = 0, height = 0, frames = 0;
};
Probed FfProbe(const fs::path& file) {
    const auto out = Shell(
        "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
        "stream=codec_name,width,height,nb_read_frames -of "
        "default=noprint_wrappers=1 '" +
        file.string() + "'");
    Probed p;
    if (!out) return p;
    std::istringstream in(*out);
    for (std::string line; std::getline(in, line);) {
        const auto eq = line.find('=');
        if (eq == std::string::npos) continue;
        const std::string k = line.substr(0, eq), v = line.substr(eq + 1);
        if (k == "codec_name") p.codec = v;
        if (k == "width") p.width = std::stoi(v);
        if (k == "height") p.height = std::stoi(v);
        if (k == "nb_read_frames") p.frames = std::stoi(v);
    }
    return p;
}

// PSNR (dB) of the movie's first frame, decoded by ffmpeg to RGB, against an image.
double FirstFramePsnr(const fs::path& movie, const Image& reference) {
    const auto rgb = Shell("ffmpeg -v error -i '" + movie.string() +
                           "' -frames:v 1 -f rawvideo -pix_fmt rgb24 -");
    if (!rgb || rgb->size() != reference.PixelCount() * 3) return 0;
    Image decoded(reference.width, reference.height);
    for (std::size_t i = 0; i < reference.PixelCount(); ++i) {
        for (std::size_t c = 0; c < 3; ++c) {
            decoded.rgba[i * 4 + c] = static_cast<std::uint8_t>((*rgb)[i * 3 + c]);
        }
        decoded.rgba[i * 4 + 3] = 255;
    }
    return CompareImages(decoded, reference).psnr_db;
}

void WriteFile(const fs::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::optional<pb::ServerMessage> Text(const WsClient::Message& m) {
    if (m.binary) return std::nullopt;
    return ParseServerMessage(m.data);
}

// The "SLM1" movie message: its MovieChunk header and the file.
struct WsMovie {
    pb::MovieChunk header;
    std::string file;
};
std::optional<WsMovie> ParseWsMovie(const std::string& data) {
    if (data.size() < 8 || data.compare(0, 4, "SLM1") != 0) return std::nullopt;
    std::uint32_t h = 0;
    for (std::size_t b = 0; b < 4; ++b) {
        h |= static_cast<std::uint32_t>(static_cast<unsigned char>(data[4 + b])) << (8 * b);
    }
    if (8 + h > data.size()) return std::nullopt;
    WsMovie m;
    const auto st = google::protobuf::util::JsonStringToMessage(data.substr(8, h), &m.header);
    if (!st.ok()) return std::nullopt;
    m.file = data.substr(8 + h);
    return m;
}

std::string Hello() { return R"({"hello": {}})"; }

pb::Vec3 V(double x, double y, double z) {
    pb::Vec3 v;
    v.set_x(x);
    v.set_y(y);
    v.set_z(z);
    return v;
}

TEST(ReadingTools, GrpcExportMovieStreamsProgressThenAnMp4OfTheStillFrames) {
    ASSERT_TRUE(test::Have({test::kFfmpeg}));
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    pb::MovieRequest req;
    req.mutable_scene()->set_volume_id(info.id());
    req.mutable_scene()->set_width(96);
    req.mutable_scene()->set_height(65);  // rounded down to 64 for 4:2:0
    req.set_frames(6);
    req.set_fps(12);
    req.set_request_id(41);
    auto ctx = Ctx(120s);
    auto reader = render->ExportMovie(ctx.get(), req);
    std::vector<int> progress;
    std::string file;
    pb::MovieChunk first_data, c;
    bool data_seen = false;
    while (reader->Read(&c)) {
        EXPECT_EQ(c.request_id(), 41u);
        if (c.data().empty() && !data_seen) {
            progress.push_back(c.frames_done());
            EXPECT_EQ(c.frames(), 6);
            continue;
        }
        if (!data_seen) first_data = c;
        data_seen = true;
        file += c.data();
    }
    const grpc::Status s = reader->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(progress, (std::vector<int>{1, 2, 3, 4, 5, 6}));
    EXPECT_EQ(first_data.file_name(), "ch2-rotation.mp4");
    EXPECT_EQ(first_data.bytes(), file.size());
    EXPECT_EQ(first_data.width(), 96);
    EXPECT_EQ(first_data.height(), 64);
    EXPECT_EQ(first_data.fps(), 12);
    EXPECT_EQ(first_data.encoder(), "libx264");
    ASSERT_GT(file.size(), 12u);
    EXPECT_EQ(file.substr(4, 4), "ftyp");
    const fs::path mp4 = d.scratch() / "grpc-movie.mp4";
    WriteFile(mp4, file);
    const Probed p = FfProbe(mp4);
    EXPECT_EQ(p.codec, "h264");
    EXPECT_EQ(p.width, 96);
    EXPECT_EQ(p.height, 64);
    EXPECT_EQ(p.frames, 6);

    // The first frame is the still frame of the scene as asked (the camera not yet turned).
    pb::RenderRequest still;
    *still.mutable_scene() = req.scene();
    still.mutable_scene()->set_height(64);
    pb::Frame f;
    ASSERT_TRUE(render->Render(Ctx(60s).get(), still, &f).ok());
    const Image reference =
        DecodePng(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size());
    const double psnr = FirstFramePsnr(mp4, reference);
    EXPECT_GT(psnr, 35) << "the movie's first frame against the still frame";

    // Bad requests are refused before any work, naming what to change.
    const auto code = [&](pb::MovieRequest bad) {
        auto bctx = Ctx(30s);
        auto r = render->ExportMovie(bctx.get(), bad);
        while (r->Read(&c)) {
        }
        return r->Finish();
    };
    pb::MovieRequest bad = req;
    bad.set_frames(1000);
    grpc::Status bs = code(bad);
    EXPECT_EQ(bs.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(bs.error_message().find("frames"), std::string::npos) << bs.error_message();
    bad = req;
    *bad.mutable_axis() = V(0, 0, 0);
    EXPECT_EQ(code(bad).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    bad = req;
    bad.mutable_scene()->set_width(8);
    EXPECT_EQ(code(bad).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    bad = req;
    bad.mutable_scene()->set_width(1920);
    bad.mutable_scene()->set_height(1080);
    bad.set_frames(720);  // over the pixel budget
    EXPECT_EQ(code(bad).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    bad = req;
    bad.mutable_scene()->set_volume_id(std::string(64, 'a'));
    EXPECT_EQ(code(bad).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST(ReadingTools, WithoutFfmpegAMovieIsUnavailableAndTheDaemonServes) {
    ASSERT_TRUE(test::Have({test::kUnshare}));
    // libavcodec hidden in a private mount namespace: the daemon has no movies and no H.264
    // frames, and says so.
    const auto lib = Shell("ldconfig -p | awk '$1 == \"libavcodec.so.59\" {print $NF; exit}'");
    ASSERT_TRUE(lib && !lib->empty()) << "libavcodec59 (Debian's FFmpeg) is not installed";
    const std::string path = lib->substr(0, lib->find('\n'));
    DaemonOptions o;
    o.wrapper = {
        "unshare", "-rm", "sh", "-c", "mount --bind /dev/null \"$0\" || exit 3; exec \"$@\"", path};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    pb::MovieRequest req;
    req.mutable_scene()->set_volume_id(info.id());
    req.mutable_scene()->set_width(64);
    req.mutable_scene()->set_height(64);
    req.set_frames(3);
    auto ctx = Ctx(60s);
    auto reader = d.Renders()->ExportMovie(ctx.get(), req);
    pb::MovieChunk c;
    while (reader->Read(&c)) {
    }
    const grpc::Status s = reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
    EXPECT_NE(s.error_message().find("libavcodec59"), std::string::npos) << s.error_message();
    // Everything else still works.
    pb::RenderRequest still;
    *still.mutable_scene() = req.scene();
    pb::Frame f;
    const grpc::Status rs = d.Renders()->Render(Ctx().get(), still, &f);
    EXPECT_TRUE(rs.ok()) << rs.error_message();
    EXPECT_NE(d.Log().find("video: no H.264"), std::string::npos) << d.Log();
    // A stream that asks for H.264 gets JPEG moving frames, as the frames' format says.
    auto sctx = Ctx(60s);
    auto stream = d.Renders()->Stream(sctx.get());
    pb::SceneUpdate u;
    u.set_update_id(1);
    *u.mutable_scene() = req.scene();
    u.mutable_scene()->mutable_settings()->set_format(pb::IMAGE_FORMAT_H264);
    u.mutable_scene()->mutable_settings()->set_quality(pb::QUALITY_INTERACTIVE);
    ASSERT_TRUE(stream->Write(u));
    pb::Frame moving;
    ASSERT_TRUE(stream->Read(&moving));
    EXPECT_EQ(moving.stats().quality(), pb::QUALITY_INTERACTIVE);
    EXPECT_EQ(moving.format(), pb::IMAGE_FORMAT_JPEG);
    stream->WritesDone();
    while (stream->Read(&moving)) {
    }
    EXPECT_TRUE(stream->Finish().ok());
}

TEST(ReadingTools, GrpcRoiStatsCountTheVoxelsOfTheFile) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    const Volume v = io::ReadVolume(DataDir() / kCh2);
    // An axial ellipse on layer k, as the axial pane's plane (right +L... the pane's axes).
    const std::int64_t k = v.dims[2] / 2;
    const Vec3d c = v.IndexToLps(90.3, 100.6, static_cast<double>(k));
    const Vec3d right{1, 0, 0}, up{0, -1, 0};
    const double a = 25, b = 14;
    pb::RoiStatsRequest req;
    req.set_volume_id(info.id());
    *req.mutable_centre() = V(c[0], c[1], c[2]);
    *req.mutable_right() = V(1, 0, 0);
    *req.mutable_up() = V(0, -1, 0);
    req.set_radius_right_mm(a);
    req.set_radius_up_mm(b);
    req.set_request_id(5);
    pb::RoiStatsReply r;
    const grpc::Status s = d.Renders()->RoiStats(Ctx().get(), req, &r);
    ASSERT_TRUE(s.ok()) << s.error_message();
    std::uint64_t n = 0;
    double sum = 0, sum2 = 0, mn = 1e300, mx = -1e300;
    for (std::int64_t j = 0; j < v.dims[1]; ++j) {
        for (std::int64_t i = 0; i < v.dims[0]; ++i) {
            const Vec3d p = v.IndexToLps(static_cast<double>(i), static_cast<double>(j),
                                         static_cast<double>(k));
            const Vec3d dp{p[0] - c[0], p[1] - c[1], p[2] - c[2]};
            const double x = dp[0] * right[0] + dp[1] * right[1] + dp[2] * right[2];
            const double y = dp[0] * up[0] + dp[1] * up[1] + dp[2] * up[2];
            if ((x / a) * (x / a) + (y / b) * (y / b) > 1 + 1e-9) continue;
            const double val = v.ValueAt(i, j, k);
            ++n, sum += val, sum2 += val * val;
            mn = std::min(mn, val), mx = std::max(mx, val);
        }
    }
    EXPECT_EQ(r.request_id(), 5u);
    EXPECT_EQ(r.samples(), n);
    const double count = static_cast<double>(n), mean = sum / count;
    EXPECT_NEAR(r.mean(), mean, 1e-9);
    EXPECT_NEAR(r.sd(), std::sqrt(sum2 / count - mean * mean), 1e-6);
    EXPECT_EQ(r.min(), mn);
    EXPECT_EQ(r.max(), mx);
    EXPECT_NEAR(r.area_mm2(), M_PI * a * b, 1e-9);
    EXPECT_FALSE(r.partial());

    req.set_radius_up_mm(0);
    EXPECT_EQ(d.Renders()->RoiStats(Ctx().get(), req, &r).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
    req.set_radius_up_mm(b);
    req.clear_up();
    EXPECT_EQ(d.Renders()->RoiStats(Ctx().get(), req, &r).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
    req.set_volume_id(std::string(64, 'b'));
    EXPECT_EQ(d.Renders()->RoiStats(Ctx().get(), req, &r).error_code(),
              grpc::StatusCode::NOT_FOUND);
}

// A slice frame decoded, answering the slice request with `update_id`.
std::optional<Image> SliceFrame(WsClient& ws, const pb::SliceRequest& slice) {
    pb::ClientMessage m;
    *m.mutable_slice() = slice;
    ws.SendText(ToJson(m));
    auto got = ReadUntil(ws, [&](const WsClient::Message& msg) {
        if (!msg.binary) return false;
        auto f = ParseWsFrame(msg.data);
        return f && f->header.update_id() == slice.update_id();
    });
    if (!got) return std::nullopt;
    auto f = ParseWsFrame(got->data);
    return DecodePng(reinterpret_cast<const std::uint8_t*>(f->image.data()), f->image.size());
}

TEST(ReadingTools, WsSlabMipIsTheMaximumOfTheThinSlicesInIt) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    ws.SendText(Hello());
    // ch2 is 1 mm isotropic: a 6 mm slab is the plane and 3 voxel steps on each side.
    const Volume v = io::ReadVolume(DataDir() / kCh2);
    const Vec3d c = v.IndexToLps(90, 108, 100);
    pb::SliceRequest s;
    s.set_volume_id(info.id());
    s.set_pane("axial");
    s.set_orientation(pb::SLICE_ORIENTATION_AXIAL);
    s.set_width(128);
    s.set_height(128);
    s.set_window(120);
    s.set_level(60);
    std::uint64_t id = 1;
    Image thin_max;
    for (int dz = -3; dz <= 3; ++dz) {
        *s.mutable_centre() = V(c[0], c[1], c[2] + dz);
        s.set_update_id(id++);
        auto img = SliceFrame(ws, s);
        ASSERT_TRUE(img);
        if (thin_max.rgba.empty()) {
            thin_max = *img;
        } else {
            for (std::size_t n = 0; n < img->rgba.size(); ++n) {
                thin_max.rgba[n] = std::max(thin_max.rgba[n], img->rgba[n]);
            }
        }
    }
    *s.mutable_centre() = V(c[0], c[1], c[2]);
    s.set_slab_thickness_mm(6);
    s.set_slab_mode(pb::BLEND_MODE_MIP);
    s.set_update_id(id++);
    auto slab = SliceFrame(ws, s);
    ASSERT_TRUE(slab);
    int worst = 0, brighter = 0;
    for (std::size_t n = 0; n < slab->rgba.size(); ++n) {
        worst = std::max(worst, std::abs(int(slab->rgba[n]) - int(thin_max.rgba[n])));
    }
    // The thin slice in the middle is darker than the slab in many pixels.
    s.set_slab_thickness_mm(0);
    s.set_update_id(id++);
    auto middle = SliceFrame(ws, s);
    ASSERT_TRUE(middle);
    for (std::size_t n = 0; n < slab->rgba.size(); n += 4) {
        brighter += slab->rgba[n] > middle->rgba[n] + 2;
    }
    EXPECT_LE(worst, 1) << "slab MIP against the maximum of 7 thin slices";
    EXPECT_GT(brighter, 500);

    // A slab thicker than the limit, or one that composites, is refused, naming the field.
    s.set_slab_thickness_mm(kMaxSlabMm + 1);
    s.set_update_id(77);
    pb::ClientMessage m;
    *m.mutable_slice() = s;
    ws.SendText(ToJson(m));
    auto err = ReadUntil(ws, [](const WsClient::Message& msg) {
        auto t = Text(msg);
        return t && t->has_error();
    });
    ASSERT_TRUE(err);
    const auto e = Text(*err)->error();
    EXPECT_EQ(e.code(), "INVALID_ARGUMENT");
    EXPECT_EQ(e.update_id(), 77u);
    EXPECT_NE(e.message().find("slab_thickness_mm"), std::string::npos) << e.message();
}

TEST(ReadingTools, WsMoviesAreOneAtATimeCancelAndFreeTheirWorkerWhenTheSessionGoes) {
    ASSERT_TRUE(test::Have({test::kFfmpeg}));
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    const auto movie = [&](int frames, int size, std::uint64_t id) {
        pb::ClientMessage m;
        m.mutable_export_movie()->mutable_scene()->set_volume_id(info.id());
        m.mutable_export_movie()->mutable_scene()->set_width(size);
        m.mutable_export_movie()->mutable_scene()->set_height(size);
        m.mutable_export_movie()->set_frames(frames);
        m.mutable_export_movie()->set_request_id(id);
        return ToJson(m);
    };
    const auto error_for = [](WsClient& ws, std::uint64_t id) {
        auto got = ReadUntil(ws, [id](const WsClient::Message& msg) {
            auto t = Text(msg);
            return t && t->has_error() && t->error().update_id() == id;
        });
        return got ? Text(*got)->error() : pb::ErrorReply{};
    };
    {
        WsClient ws;
        ASSERT_TRUE(ws.Connect(d.http_port()));
        ws.SendText(Hello());
        ws.SendText(movie(400, 256, 1));  // long enough to be running when the next arrive
        ws.SendText(movie(4, 64, 2));
        EXPECT_EQ(error_for(ws, 2).code(), "RESOURCE_EXHAUSTED");
        // Progress comes, then a cancel stops it with CANCELLED.
        auto p = ReadUntil(ws, [](const WsClient::Message& msg) {
            auto t = Text(msg);
            return t && t->has_movie_progress() && t->movie_progress().frames_done() >= 1;
        });
        ASSERT_TRUE(p);
        EXPECT_EQ(Text(*p)->movie_progress().frames(), 400);
        ws.SendText(R"({"cancelMovie": {"requestId": "1"}})");
        EXPECT_EQ(error_for(ws, 1).code(), "CANCELLED");
        // Then a short one arrives whole.
        ws.SendText(movie(4, 64, 3));
        auto bin = ReadUntil(ws, [](const WsClient::Message& msg) { return msg.binary; });
        ASSERT_TRUE(bin);
        const auto mv = ParseWsMovie(bin->data);
        ASSERT_TRUE(mv);
        EXPECT_EQ(mv->header.request_id(), 3u);
        EXPECT_EQ(mv->header.bytes(), mv->file.size());
        EXPECT_EQ(mv->header.file_name(), "ch2-rotation.mp4");
        const fs::path mp4 = d.scratch() / "ws-movie.mp4";
        WriteFile(mp4, mv->file);
        const Probed pr = FfProbe(mp4);
        EXPECT_EQ(pr.frames, 4);
        EXPECT_EQ(pr.width, 64);
        // A long movie left running by a session that goes away.
        ws.SendText(movie(400, 256, 4));
        ASSERT_TRUE(ReadUntil(ws, [](const WsClient::Message& msg) {
            auto t = Text(msg);
            return t && t->has_movie_progress();
        }));
    }
    // Its worker is freed: another session's movies (more than the long-job workers) all finish.
    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    ws.SendText(Hello());
    for (std::uint64_t id = 10; id < 13; ++id) {
        ws.SendText(movie(3, 32, id));
        auto bin = ReadUntil(
            ws, [](const WsClient::Message& msg) { return msg.binary; }, 30s);
        ASSERT_TRUE(bin) << "movie " << id << "\n" << d.Log();
        const auto mv = ParseWsMovie(bin->data);
        ASSERT_TRUE(mv);
        EXPECT_EQ(mv->header.request_id(), id);
    }
    EXPECT_TRUE(d.Running());
}

// A 4-D NIfTI-1 file (uint8, 1 mm, no qform/sform) of `frames` frames of n^3 voxels: frame t holds
// 10 * (t + 1) plus a ramp along i, so that no two frames are equal.
fs::path Write4dNifti(const fs::path& dir, int n, int frames) {
    std::string h(352, '\0');
    const auto put16 = [&](std::size_t at, std::int16_t v) { std::memcpy(&h[at], &v, 2); };
    const auto put32 = [&](std::size_t at, std::int32_t v) { std::memcpy(&h[at], &v, 4); };
    const auto putf = [&](std::size_t at, float v) { std::memcpy(&h[at], &v, 4); };
    put32(0, 348);
    const std::int16_t dim[8] = {4,
                                 static_cast<std::int16_t>(n),
                                 static_cast<std::int16_t>(n),
                                 static_cast<std::int16_t>(n),
                                 static_cast<std::int16_t>(frames),
                                 1,
                                 1,
                                 1};
    for (std::size_t d = 0; d < 8; ++d) {
        put16(40 + 2 * d, dim[d]);
        putf(76 + 4 * d, 1.0f);
    }
    put16(70, 2);  // DT_UINT8
    put16(72, 8);
    putf(108, 352);  // vox_offset
    putf(112, 1);    // scl_slope
    h[123] = 2 | 8;  // mm, s
    std::memcpy(&h[344], "n+1\0", 4);
    std::string data;
    for (int t = 0; t < frames; ++t) {
        for (int k = 0; k < n; ++k) {
            for (int j = 0; j < n; ++j) {
                for (int i = 0; i < n; ++i) data += static_cast<char>(10 * (t + 1) + i);
            }
        }
    }
    fs::create_directories(dir);
    const fs::path p = dir / "beating.nii";
    WriteFile(p, h + data);
    return p;
}

TEST(ReadingTools, AllFramesOfA4dFileShareAGroupThatSurvivesARestart) {
    const fs::path root = fs::temp_directory_path() / ("surlens-4d-" + std::to_string(::getpid()));
    fs::remove_all(root);
    Write4dNifti(root, 12, 5);
    DaemonOptions o;
    o.args = {"--data-root", root.string()};
    o.state_dir = root / "state";
    std::string group;
    {
        Daemon d(TestName(), o);
        auto volumes = d.Volumes();
        pb::LoadVolumeRequest req;
        req.set_path("beating.nii");
        req.set_frame(2);
        req.set_all_frames(true);
        pb::VolumeInfo info;
        grpc::Status s = volumes->LoadVolume(Ctx(60s).get(), req, &info);
        ASSERT_TRUE(s.ok()) << s.error_message();
        EXPECT_EQ(info.frame(), 2);
        EXPECT_EQ(info.frames(), 5);
        EXPECT_EQ(info.name(), "beating.nii frame 2");
        group = info.frame_group();
        ASSERT_EQ(group.size(), 64u);
        pb::ListVolumesResponse list;
        ASSERT_TRUE(volumes->ListVolumes(Ctx().get(), {}, &list).ok());
        std::map<std::int64_t, pb::VolumeInfo> frames;
        for (const auto& v : list.volumes()) {
            if (v.frame_group() == group) frames[v.frame()] = v;
        }
        ASSERT_EQ(frames.size(), 5u);
        EXPECT_EQ(frames[0].id(), group);  // the group is frame 0's content address
        EXPECT_EQ(frames[2].id(), info.id());
        for (int t = 0; t < 5; ++t) {
            EXPECT_DOUBLE_EQ(frames[t].value_range(0), 10 * (t + 1)) << "frame " << t;
        }
        // A frame loaded alone keeps no group; loading the file's frames later gives it one.
        req.set_all_frames(false);
        req.set_frame(4);
        ASSERT_TRUE(volumes->LoadVolume(Ctx(60s).get(), req, &info).ok());
        EXPECT_EQ(info.frame_group(), group);  // the same content: already grouped
        // Over the limit of frames' voxels together: refused, nothing half-loaded reported.
        DaemonOptions small = o;
        small.state_dir = root / "state-small";
        small.args.push_back("--max-volume-bytes");
        small.args.push_back("5000");  // one frame is 1728 bytes, five are 8640
        Daemon d2(TestName() + "_small", small);
        req.set_all_frames(true);
        req.set_frame(0);
        s = d2.Volumes()->LoadVolume(Ctx(60s).get(), req, &info);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
        req.set_frame(9);
        s = volumes->LoadVolume(Ctx(60s).get(), req, &info);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
    }
    {
        // Frame 3 stored alone first, then the file's frames: frame 3 joins the group.
        DaemonOptions alone = o;
        alone.state_dir = root / "state-alone";
        Daemon d3(TestName() + "_alone", alone);
        pb::LoadVolumeRequest req;
        req.set_path("beating.nii");
        req.set_frame(3);
        pb::VolumeInfo first, info;
        ASSERT_TRUE(d3.Volumes()->LoadVolume(Ctx(60s).get(), req, &first).ok());
        EXPECT_EQ(first.frame_group(), "");
        req.set_all_frames(true);
        ASSERT_TRUE(d3.Volumes()->LoadVolume(Ctx(60s).get(), req, &info).ok());
        EXPECT_EQ(info.id(), first.id());
        EXPECT_EQ(info.frame_group(), group);
        const std::string meta = ReadFile(alone.state_dir / "volumes" / first.id() / "meta.json");
        EXPECT_NE(meta.find(group), std::string::npos) << meta;
    }
    // After a restart the catalogue still knows the group (meta.json).
    Daemon d(TestName() + "_again", o);
    pb::ListVolumesResponse list;
    ASSERT_TRUE(d.Volumes()->ListVolumes(Ctx().get(), {}, &list).ok());
    int grouped = 0;
    for (const auto& v : list.volumes()) grouped += v.frame_group() == group;
    EXPECT_EQ(grouped, 5);
    fs::remove_all(root);
}

}  // namespace
}  // namespace surlens::itest
