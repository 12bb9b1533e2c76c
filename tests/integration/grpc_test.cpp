// The daemon over gRPC: volumes, renders, the interactive stream, meshes, errors, health and
// reflection, with the real binary and generated C++ stubs.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "renderer/image.h"
#include "renderer/io/reader.h"
#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("grpc_") + info->name();
}

std::string Metrics(const Daemon& d) {
    auto r = HttpRequest(d.http_port(), "/metrics");
    return r ? r->body : "";
}

TEST(Grpc, LoadGetListDeleteVolume) {
    Daemon d(TestName());
    auto stub = d.Volumes();
    const pb::VolumeInfo info = LoadOrDie(*stub, kCh2);

    // What the file says, read here with the same readers.
    const Volume expected = io::ReadVolume(DataDir() / kCh2);
    ASSERT_EQ(info.id().size(), 64u);
    ASSERT_EQ(info.dims_size(), 3);
    EXPECT_EQ(info.dims(0), expected.dims[0]);
    EXPECT_EQ(info.dims(1), expected.dims[1]);
    EXPECT_EQ(info.dims(2), expected.dims[2]);
    EXPECT_EQ(info.dims(0), 181);
    EXPECT_EQ(info.scalar_type(), pb::SCALAR_TYPE_U8);
    EXPECT_EQ(info.native_bytes(), expected.ByteCount());
    EXPECT_DOUBLE_EQ(info.spacing().x(), expected.spacing[0]);
    EXPECT_DOUBLE_EQ(info.origin().z(), expected.origin[2]);
    ASSERT_EQ(info.value_range_size(), 2);
    EXPECT_DOUBLE_EQ(info.value_range(0), expected.ValueRange()[0]);
    EXPECT_DOUBLE_EQ(info.value_range(1), expected.ValueRange()[1]);
    EXPECT_EQ(info.name(), "ch2.nii.gz");
    EXPECT_FALSE(info.has_histogram());  // only GetVolume carries it
    EXPECT_TRUE(fs::exists(d.state_dir() / "volumes" / info.id() / "meta.json"));
    EXPECT_EQ(fs::file_size(d.state_dir() / "volumes" / info.id() / "voxels.raw"),
              expected.ByteCount());

    // The same file again: the same content address, stored once.
    const pb::VolumeInfo again = LoadOrDie(*stub, kCh2);
    EXPECT_EQ(again.id(), info.id());
    pb::ListVolumesResponse list;
    ASSERT_TRUE(stub->ListVolumes(Ctx().get(), {}, &list).ok());
    ASSERT_EQ(list.volumes_size(), 1);
    EXPECT_EQ(list.volumes(0).id(), info.id());

    pb::GetVolumeRequest get;
    get.set_id(info.id());
    pb::VolumeInfo full;
    ASSERT_TRUE(stub->GetVolume(Ctx().get(), get, &full).ok());
    ASSERT_EQ(full.histogram().counts_size(), 256);
    std::uint64_t total = 0;
    for (auto c : full.histogram().counts()) total += c;
    EXPECT_EQ(total, expected.VoxelCount());
    EXPECT_DOUBLE_EQ(full.histogram().lo(), expected.ValueRange()[0]);
    EXPECT_DOUBLE_EQ(full.histogram().hi(), expected.ValueRange()[1]);

    pb::DeleteVolumeRequest del;
    del.set_id(info.id());
    pb::DeleteVolumeResponse dr;
    ASSERT_TRUE(stub->DeleteVolume(Ctx().get(), del, &dr).ok());
    EXPECT_FALSE(fs::exists(d.state_dir() / "volumes" / info.id()));
    list.Clear();
    ASSERT_TRUE(stub->ListVolumes(Ctx().get(), {}, &list).ok());
    EXPECT_EQ(list.volumes_size(), 0);
    const grpc::Status gone = stub->GetVolume(Ctx().get(), get, &full);
    EXPECT_EQ(gone.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_NE(gone.error_message().find(info.id()), std::string::npos) << gone.error_message();
    EXPECT_EQ(stub->DeleteVolume(Ctx().get(), del, &dr).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST(Grpc, LoadVolumeWithProgressReportsStages) {
    Daemon d(TestName());
    auto stub = d.Volumes();
    pb::LoadVolumeRequest req;
    req.set_path(kCh2);
    auto ctx = Ctx(60s);
    auto reader = stub->LoadVolumeWithProgress(ctx.get(), req);
    std::vector<pb::LoadProgress> msgs;
    pb::LoadProgress p;
    while (reader->Read(&p)) msgs.push_back(p);
    ASSERT_TRUE(reader->Finish().ok());
    ASSERT_GE(msgs.size(), 3u);
    EXPECT_EQ(msgs.front().stage(), "reading");
    EXPECT_EQ(msgs[msgs.size() - 2].stage(), "storing");
    EXPECT_EQ(msgs.back().stage(), "done");
    EXPECT_DOUBLE_EQ(msgs.back().fraction(), 1.0);
    for (std::size_t i = 1; i < msgs.size(); ++i) {
        EXPECT_GE(msgs[i].fraction(), msgs[i - 1].fraction());
    }
    EXPECT_EQ(msgs.back().volume().dims(1), 217);
    EXPECT_EQ(msgs.back().volume().id().size(), 64u);

    // Errors end the stream with the status.
    req.set_path("mricron/no-such-file.nii.gz");
    auto ctx2 = Ctx(30s);
    auto bad = stub->LoadVolumeWithProgress(ctx2.get(), req);
    while (bad->Read(&p)) {
    }
    EXPECT_EQ(bad->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST(Grpc, UploadVolumeStoresTheSameContent) {
    Daemon d(TestName());
    auto stub = d.Volumes();
    const std::string bytes = ReadFile(DataDir() / kCh2);
    ASSERT_GT(bytes.size(), 1000000u);

    pb::VolumeInfo uploaded;
    auto ctx = Ctx(60s);
    auto writer = stub->UploadVolume(ctx.get(), &uploaded);
    const std::size_t chunk = 256 * 1024;
    for (std::size_t off = 0; off < bytes.size(); off += chunk) {
        pb::UploadVolumeChunk c;
        if (off == 0) c.set_file_name("upload/ch2.nii.gz");
        c.set_data(bytes.substr(off, chunk));
        ASSERT_TRUE(writer->Write(c));
    }
    ASSERT_TRUE(writer->WritesDone());
    const grpc::Status s = writer->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(uploaded.dims(0), 181);
    EXPECT_EQ(uploaded.name(), "upload/ch2.nii.gz");

    // The upload and a load of the same file are one volume.
    const pb::VolumeInfo loaded = LoadOrDie(*stub, kCh2);
    EXPECT_EQ(loaded.id(), uploaded.id());
    pb::ListVolumesResponse list;
    ASSERT_TRUE(stub->ListVolumes(Ctx().get(), {}, &list).ok());
    EXPECT_EQ(list.volumes_size(), 1);
    // No temporary file is left behind.
    EXPECT_TRUE(fs::is_empty(d.state_dir() / "tmp"));

    // No file name: refused, naming the field.
    {
        pb::VolumeInfo out;
        auto c2 = Ctx(30s);
        auto w = stub->UploadVolume(c2.get(), &out);
        pb::UploadVolumeChunk c;
        c.set_data("abc");
        w->Write(c);
        w->WritesDone();
        const grpc::Status st = w->Finish();
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
        EXPECT_NE(st.error_message().find("file_name"), std::string::npos) << st.error_message();
    }
    // Not a volume: the reader's error, without the daemon's temporary path.
    {
        pb::VolumeInfo out;
        auto c3 = Ctx(30s);
        auto w = stub->UploadVolume(c3.get(), &out);
        pb::UploadVolumeChunk c;
        c.set_file_name("junk.nii");
        c.set_data(std::string(1000, 'x'));
        w->Write(c);
        w->WritesDone();
        const grpc::Status st = w->Finish();
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
        EXPECT_EQ(st.error_message().find(d.state_dir().string()), std::string::npos)
            << st.error_message();
    }
}

TEST(Grpc, UploadOverTheVolumeLimitIsRefused) {
    DaemonOptions o;
    o.args = {"--max-volume-bytes", "1M"};
    Daemon d(TestName(), o);
    auto stub = d.Volumes();
    const std::string bytes = ReadFile(DataDir() / kCh2);
    pb::VolumeInfo out;
    auto ctx = Ctx(60s);
    auto w = stub->UploadVolume(ctx.get(), &out);
    for (std::size_t off = 0; off < bytes.size(); off += 128 * 1024) {
        pb::UploadVolumeChunk c;
        if (off == 0) c.set_file_name("ch2.nii.gz");
        c.set_data(bytes.substr(off, 128 * 1024));
        if (!w->Write(c)) break;  // the daemon finished the call early
    }
    w->WritesDone();
    const grpc::Status st = w->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(st.error_message().find("--max-volume-bytes"), std::string::npos)
        << st.error_message();
    // Loading it is refused by the readers' limit too (7 MB of voxels > 1 MiB).
    pb::LoadVolumeRequest req;
    req.set_path(kCh2);
    pb::VolumeInfo info;
    const grpc::Status ls = stub->LoadVolume(Ctx(60s).get(), req, &info);
    EXPECT_EQ(ls.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << ls.error_message();
}

TEST(Grpc, PathsOutsideTheDataRootsAreNotFound) {
    // A second root with a top-level link (allowed) and a deeper link leading out (refused).
    const fs::path extra = Scratch(TestName() + "_root");
    fs::create_directories(extra / "inner");
    fs::create_symlink(DataDir() / "mricron", extra / "mr");
    fs::create_symlink("/etc", extra / "inner" / "escape");
    DaemonOptions o;
    o.args = {"--data-root", extra.string()};
    Daemon d(TestName(), o);
    auto stub = d.Volumes();
    const std::vector<std::string> paths = {"../../etc/passwd",
                                            "/etc/passwd",
                                            "mricron/../../../../../etc/hostname",
                                            "inner/escape/hostname",
                                            "mricron/no-such.nii.gz",
                                            "../CMakeLists.txt",
                                            "mricron/../../CMakeLists.txt"};
    for (const std::string& path : paths) {
        pb::LoadVolumeRequest req;
        req.set_path(path);
        pb::VolumeInfo info;
        const grpc::Status s = stub->LoadVolume(Ctx().get(), req, &info);
        EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << path << ": " << s.error_message();
        // The answer names the request only, never the daemon's folders.
        EXPECT_EQ(s.error_message().find(DataDir().string()), std::string::npos)
            << s.error_message();
        EXPECT_EQ(s.error_message().find(extra.string()), std::string::npos) << s.error_message();
        EXPECT_NE(s.error_message().find("data root"), std::string::npos) << s.error_message();
    }
    pb::LoadVolumeRequest empty;
    pb::VolumeInfo info;
    EXPECT_EQ(stub->LoadVolume(Ctx().get(), empty, &info).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
    // data/pydicom is a top-level link of the repository's data root (scripts/setup.sh).
    if (fs::exists(DataDir() / "pydicom" / "CT_small.dcm")) {
        const pb::VolumeInfo ct = LoadOrDie(*stub, "pydicom/CT_small.dcm");
        EXPECT_EQ(ct.modality(), "CT");
        EXPECT_EQ(ct.dims(0), 128);
    }
    // The top-level link of the extra root resolves, and is the same content as data/mricron's.
    const pb::VolumeInfo via_link = LoadOrDie(*stub, "mr/ch2.nii.gz");
    EXPECT_EQ(via_link.id(), LoadOrDie(*stub, kCh2).id());
}

TEST(Grpc, RenderReturnsAPngOfTheRequestedSizeWithStats) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();

    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 96, 64);
    pb::Frame f;
    const grpc::Status s = render->Render(Ctx(60s).get(), req, &f);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_PNG);
    EXPECT_EQ(f.width(), 96);
    EXPECT_EQ(f.height(), 64);
    const Image img =
        DecodePng(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size());
    EXPECT_EQ(img.width, 96);
    EXPECT_EQ(img.height, 64);
    int lit = 0;
    for (std::size_t i = 0; i < img.PixelCount(); ++i) lit += img.rgba[i * 4] > 20 ? 1 : 0;
    EXPECT_GT(lit, 96 * 64 / 20) << "the brain should cover part of the frame";
    const pb::FrameStats& st = f.stats();
    EXPECT_EQ(st.quality(), pb::QUALITY_STILL);
    EXPECT_GT(st.render_ms(), 0);
    EXPECT_GT(st.encode_ms(), 0);
    EXPECT_GE(st.total_ms(), st.render_ms());
    // The daemon's --backend auto: the CPU here, CUDA on a GPU machine.
    EXPECT_TRUE(st.backend().rfind("cpu", 0) == 0 || st.backend().rfind("cuda", 0) == 0)
        << st.backend();
    EXPECT_GT(st.samples(), 0u);
    EXPECT_GT(st.step_mm(), 0);
    EXPECT_EQ(st.render_width(), 96);
    EXPECT_EQ(st.render_height(), 64);

    // Interactive: JPEG (quality 85) at reduced render resolution, upscaled to the viewport.
    req.mutable_scene()->mutable_settings()->set_quality(pb::QUALITY_INTERACTIVE);
    ASSERT_TRUE(render->Render(Ctx(60s).get(), req, &f).ok());
    EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_JPEG);
    const Image jpg =
        DecodeJpeg(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size());
    EXPECT_EQ(jpg.width, 96);
    EXPECT_EQ(jpg.height, 64);
    EXPECT_EQ(f.stats().quality(), pb::QUALITY_INTERACTIVE);
    EXPECT_LE(f.stats().render_width(), 96);

    // A named preset and MIP.
    req.mutable_scene()->mutable_transfer_function()->set_preset("MR-MIP");
    req.mutable_scene()->mutable_settings()->set_mode(pb::BLEND_MODE_MIP);
    req.mutable_scene()->mutable_settings()->set_format(pb::IMAGE_FORMAT_PNG);
    ASSERT_TRUE(render->Render(Ctx(60s).get(), req, &f).ok());
    EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_PNG);
}

TEST(Grpc, PreintegrationAndTrilinearSettingsReachTheRenderer) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    // A sharp TF: opacity jumps from 0 to 0.9 within one unit of the T1's values.
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 96, 96);
    pb::TransferFunction* tf = req.mutable_scene()->mutable_transfer_function();
    for (double x : {0.0, 255.0}) {
        pb::ColourPoint* c = tf->add_colour();
        c->set_x(x);
        c->set_r(1);
        c->set_g(0.9);
        c->set_b(0.8);
    }
    const double steps[][2] = {{0, 0}, {80, 0}, {81, 0.9}, {82, 0}, {255, 0}};
    for (const auto& p : steps) {
        pb::OpacityPoint* o = tf->add_opacity();
        o->set_x(p[0]);
        o->set_a(p[1]);
    }
    auto frame = [&](pb::Preintegration pre, pb::Trilinear tri) {
        req.mutable_scene()->mutable_settings()->set_preintegration(pre);
        req.mutable_scene()->mutable_settings()->set_trilinear(tri);
        pb::Frame f;
        const grpc::Status s = render->Render(Ctx(60s).get(), req, &f);
        EXPECT_TRUE(s.ok()) << s.error_message();
        return f.image();
    };
    const std::string on = frame(pb::PREINTEGRATION_ON, pb::TRILINEAR_SOFTWARE);
    const std::string off = frame(pb::PREINTEGRATION_OFF, pb::TRILINEAR_SOFTWARE);
    const std::string automatic = frame(pb::PREINTEGRATION_UNSPECIFIED, pb::TRILINEAR_SOFTWARE);
    EXPECT_NE(on, off) << "pre-integration must change a sharp TF's frame";
    EXPECT_EQ(automatic, on) << "auto pre-integrates a sharp TF";
    // Hardware trilinear exists on the GPU only; either way the frame renders.
    EXPECT_FALSE(frame(pb::PREINTEGRATION_ON, pb::TRILINEAR_HARDWARE).empty());
}

TEST(Grpc, AnErrorTargetPicksTheSettingsAndSaysWhetherItIsMet) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    pb::RenderRequest req;
    *req.mutable_scene() = SmallScene(info.id(), 96, 96);
    pb::RenderSettings* st = req.mutable_scene()->mutable_settings();
    st->set_quality(pb::QUALITY_STILL);
    auto frame = [&](double psnr) {
        st->mutable_target_error()->set_psnr_db(psnr);
        pb::Frame f;
        const grpc::Status s = render->Render(Ctx(60s).get(), req, &f);
        EXPECT_TRUE(s.ok()) << s.error_message();
        return f.stats();
    };
    // Colin27 is 1 mm: a tighter target takes a finer step, and the estimate meets each target.
    const pb::FrameStats loose = frame(25), tight = frame(38);
    EXPECT_TRUE(loose.target_met());
    EXPECT_TRUE(tight.target_met());
    EXPECT_GE(loose.estimated_psnr_db(), 25);
    EXPECT_GE(tight.estimated_psnr_db(), 38);
    EXPECT_LT(tight.step_mm(), loose.step_mm());
    EXPECT_LE(tight.estimated_error(), loose.estimated_error());
    // Beyond anything calibrated: the most accurate setting, and the frame says it falls short.
    const pb::FrameStats beyond = frame(90);
    EXPECT_FALSE(beyond.target_met());
    EXPECT_LT(beyond.estimated_psnr_db(), 90);
    EXPECT_LE(beyond.step_mm(), tight.step_mm());
    // A target with neither metric, or out of range, is refused by name.
    st->mutable_target_error()->Clear();
    pb::Frame f;
    grpc::Status s = render->Render(Ctx(60s).get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("target_error"), std::string::npos) << s.error_message();
    st->mutable_target_error()->set_p99_error(300);
    s = render->Render(Ctx(60s).get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST(Grpc, RenderErrorsNameTheField) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    pb::RenderRequest req;
    pb::Frame f;

    *req.mutable_scene() = SmallScene(info.id(), 100000, 64);
    grpc::Status s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("width"), std::string::npos) << s.error_message();
    EXPECT_NE(s.error_message().find("4096"), std::string::npos) << s.error_message();

    *req.mutable_scene() = SmallScene(info.id(), 64, -3);
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("height"), std::string::npos) << s.error_message();

    const std::string unknown(64, 'f');
    *req.mutable_scene() = SmallScene(unknown, 64, 64);
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_NE(s.error_message().find(unknown), std::string::npos) << s.error_message();

    *req.mutable_scene() = SmallScene("", 64, 64);
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("volume_id"), std::string::npos) << s.error_message();

    *req.mutable_scene() = SmallScene(info.id(), 64, 64);
    req.mutable_scene()->mutable_transfer_function()->set_preset("CT-Nonsense");
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_NE(s.error_message().find("MR-Default"), std::string::npos) << s.error_message();

    *req.mutable_scene() = SmallScene(info.id(), 64, 64);
    req.mutable_scene()->mutable_settings()->set_jpeg_quality(101);
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("jpeg_quality"), std::string::npos) << s.error_message();

    *req.mutable_scene() = SmallScene(info.id(), 64, 64);
    auto* cam = req.mutable_scene()->mutable_camera();
    cam->mutable_position()->set_x(1);
    cam->mutable_focal_point()->set_x(1);
    s = render->Render(Ctx().get(), req, &f);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("camera"), std::string::npos) << s.error_message();

    const std::string metrics = Metrics(d);
    EXPECT_GE(MetricValue(metrics, "surlens_errors_total{code=\"INVALID_ARGUMENT\"}").value_or(0),
              4);
    EXPECT_GE(MetricValue(metrics, "surlens_errors_total{code=\"NOT_FOUND\"}").value_or(0), 2);
}

// 50 updates sent as fast as possible: far fewer frames, latest wins, a still PNG last.
TEST(Grpc, StreamCoalescesUpdatesAndEndsWithAStill) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    auto ctx = Ctx(120s);
    auto stream = render->Stream(ctx.get());
    constexpr int kUpdates = 50;
    for (int i = 1; i <= kUpdates; ++i) {
        pb::SceneUpdate u;
        u.set_update_id(static_cast<std::uint64_t>(i));
        *u.mutable_scene() = SmallScene(info.id(), 128, 128);
        u.mutable_scene()->mutable_transfer_function()->set_shift(i * 0.5);
        ASSERT_TRUE(stream->Write(u));
    }
    ASSERT_TRUE(stream->WritesDone());
    std::vector<pb::Frame> frames;
    pb::Frame f;
    while (stream->Read(&f)) frames.push_back(f);
    const grpc::Status s = stream->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();

    ASSERT_FALSE(frames.empty());
    EXPECT_LT(frames.size(), static_cast<std::size_t>(kUpdates) / 2) << "updates must coalesce";
    const pb::Frame& last = frames.back();
    EXPECT_EQ(last.stats().quality(), pb::QUALITY_STILL);
    EXPECT_EQ(last.format(), pb::IMAGE_FORMAT_PNG);
    EXPECT_EQ(last.update_id(), static_cast<std::uint64_t>(kUpdates));
    const Image img =
        DecodePng(reinterpret_cast<const std::uint8_t*>(last.image().data()), last.image().size());
    EXPECT_EQ(img.width, 128);
    std::uint64_t prev_update = 0;
    for (std::size_t i = 0; i < frames.size(); ++i) {
        EXPECT_EQ(frames[i].sequence(), i + 1);
        EXPECT_GE(frames[i].update_id(), prev_update);
        prev_update = frames[i].update_id();
        if (i + 1 < frames.size()) {
            EXPECT_EQ(frames[i].stats().quality(), pb::QUALITY_INTERACTIVE);
            EXPECT_EQ(frames[i].format(), pb::IMAGE_FORMAT_JPEG);
            // A progressive still's first pass repeats its update's id (a slow, loaded machine).
            if (!frames[i].stats().preview()) {
                EXPECT_GT(frames[i].update_id(), i == 0 ? 0u : frames[i - 1].update_id());
            }
        }
    }
    const std::string metrics = Metrics(d);
    EXPECT_EQ(MetricValue(metrics, "surlens_scene_updates_total").value_or(0), kUpdates);
    EXPECT_GE(MetricValue(metrics, "surlens_scene_updates_coalesced_total").value_or(0),
              kUpdates - static_cast<double>(frames.size()));
}

// A client that stops reading: the daemon keeps one frame in flight and renders nothing more,
// however many updates arrive; when the client reads again it gets the newest scene.
TEST(Grpc, StreamKeepsOneFrameInFlightForAStalledClient) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    // The daemon sees a write complete once HTTP/2 flow control accepts it, so what a stalled
    // client can have buffered is its receive window: keep it at the protocol's 64 KiB (no BDP
    // growth) to see the daemon's own bound, one frame in flight.
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 65535);
    auto render = pb::RenderService::NewStub(d.Channel(args));
    auto ctx = Ctx(120s);
    auto stream = render->Stream(ctx.get());
    // Large lossless frames, so that a few fill every transport buffer between us.
    auto update = [&](int i) {
        pb::SceneUpdate u;
        u.set_update_id(static_cast<std::uint64_t>(i));
        *u.mutable_scene() = SmallScene(info.id(), 768, 768);
        u.mutable_scene()->mutable_settings()->set_format(pb::IMAGE_FORMAT_PNG);
        u.mutable_scene()->mutable_settings()->set_mode(pb::BLEND_MODE_MIP);
        u.mutable_scene()->mutable_camera()->set_view_angle_deg(20 + (i % 10));
        return u;
    };
    int sent = 0;
    const auto until = std::chrono::steady_clock::now() + 2500ms;
    while (std::chrono::steady_clock::now() < until) {
        ASSERT_TRUE(stream->Write(update(++sent)));
        std::this_thread::sleep_for(20ms);
    }
    const std::string metrics = Metrics(d);
    const double rendered =
        MetricValue(metrics, "surlens_frames_total{quality=\"interactive\"}").value_or(0) +
        MetricValue(metrics, "surlens_frames_total{quality=\"still\"}").value_or(0);
    std::cout << "stalled client: " << sent << " updates sent, " << rendered
              << " frames rendered while it did not read\n";
    EXPECT_GE(sent, 40);
    EXPECT_GE(rendered, 1);
    EXPECT_LE(rendered, 4) << "frames must not pile up for a client that does not read";

    ASSERT_TRUE(stream->WritesDone());
    std::vector<pb::Frame> frames;
    pb::Frame f;
    while (stream->Read(&f)) frames.push_back(f);
    ASSERT_TRUE(stream->Finish().ok());
    ASSERT_FALSE(frames.empty());
    EXPECT_EQ(frames.back().update_id(), static_cast<std::uint64_t>(sent));
    EXPECT_EQ(frames.back().stats().quality(), pb::QUALITY_STILL);
    EXPECT_LE(frames.size(), static_cast<std::size_t>(rendered) + 2);
}

// Progressive stills (--progressive-still-ms 0: always two passes): a still comes first as a
// full-resolution pass at the interactive step (FrameStats.preview), then as the refined still of
// the same update. An update that arrives while a still pass renders cancels it: that frame never
// comes, and the new update's frame does not wait for it. The CPU backend, whose reference still
// of a 384x384 view takes seconds, so that the update surely lands during the refined pass.
TEST(Grpc, StillsComeInTwoPassesAndANewUpdateCancelsOne) {
    DaemonOptions o;
    o.args = {"--backend", "cpu", "--progressive-still-ms", "0"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    auto ctx = Ctx(180s);
    auto stream = render->Stream(ctx.get());
    auto update = [&](std::uint64_t id, int size, pb::Quality quality) {
        pb::SceneUpdate u;
        u.set_update_id(id);
        *u.mutable_scene() = SmallScene(info.id(), size, size, quality);
        return u;
    };
    pb::Frame f;
    ASSERT_TRUE(stream->Write(update(1, 160, pb::QUALITY_STILL)));
    ASSERT_TRUE(stream->Read(&f));
    EXPECT_EQ(f.update_id(), 1u);
    EXPECT_EQ(f.stats().quality(), pb::QUALITY_INTERACTIVE);
    EXPECT_FALSE(f.stats().preview());
    EXPECT_LT(f.stats().render_width(), 160) << "interactive frames render at reduced resolution";
    ASSERT_TRUE(stream->Read(&f));
    EXPECT_EQ(f.update_id(), 1u);
    EXPECT_TRUE(f.stats().preview());
    EXPECT_EQ(f.stats().quality(), pb::QUALITY_INTERACTIVE);
    EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_JPEG);
    EXPECT_EQ(f.stats().render_width(), 160) << "the first still pass is at full resolution";
    const double preview_step = f.stats().step_mm();
    ASSERT_TRUE(stream->Read(&f));
    EXPECT_EQ(f.update_id(), 1u);
    EXPECT_FALSE(f.stats().preview());
    EXPECT_EQ(f.stats().quality(), pb::QUALITY_STILL);
    EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_PNG);
    EXPECT_EQ(f.stats().render_width(), 160);
    EXPECT_LT(f.stats().step_mm(), preview_step) << "the refined pass takes finer steps";

    ASSERT_TRUE(stream->Write(update(2, 384, pb::QUALITY_REFERENCE)));
    ASSERT_TRUE(stream->Read(&f));
    EXPECT_EQ(f.update_id(), 2u);
    EXPECT_FALSE(f.stats().preview());
    ASSERT_TRUE(stream->Read(&f));
    EXPECT_EQ(f.update_id(), 2u);
    EXPECT_TRUE(f.stats().preview());
    std::this_thread::sleep_for(300ms);  // the refined (reference) pass is rendering now
    const auto sent = std::chrono::steady_clock::now();
    ASSERT_TRUE(stream->Write(update(3, 96, pb::QUALITY_STILL)));
    ASSERT_TRUE(stream->WritesDone());
    std::vector<pb::Frame> rest;
    while (stream->Read(&f)) rest.push_back(f);
    const double waited_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - sent).count();
    ASSERT_TRUE(stream->Finish().ok());
    ASSERT_FALSE(rest.empty());
    for (const pb::Frame& r : rest) {
        EXPECT_NE(r.update_id(), 2u) << "the cancelled still of update 2 must not be sent";
    }
    EXPECT_EQ(rest.back().update_id(), 3u);
    EXPECT_EQ(rest.back().stats().quality(), pb::QUALITY_STILL);
    std::cout << "update 3 answered " << waited_ms << " ms after it was sent, during update 2's "
              << "reference pass\n";
    const std::string metrics = Metrics(d);
    EXPECT_GE(MetricValue(metrics, "surlens_stills_cancelled_total").value_or(0), 1);
    EXPECT_GE(MetricValue(metrics, "surlens_still_previews_total").value_or(0), 2);
}

TEST(Grpc, StreamBadUpdateEndsWithInvalidArgument) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    auto ctx = Ctx(60s);
    auto stream = render->Stream(ctx.get());
    pb::SceneUpdate u;
    u.set_update_id(1);
    *u.mutable_scene() = SmallScene(info.id(), 100000, 32);
    stream->Write(u);
    stream->WritesDone();
    pb::Frame f;
    while (stream->Read(&f)) {
    }
    const grpc::Status s = stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("width"), std::string::npos) << s.error_message();
}

TEST(Grpc, ExtractMeshStreamsAnStlFile) {
    Daemon d(TestName());
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto meshes = d.Meshes();
    pb::ExtractMeshRequest req;
    req.set_volume_id(info.id());
    req.set_iso_value(80);
    for (long v : {60L, 70L, 60L, 120L, 130L, 120L}) req.add_crop(v);  // a 61^3 box
    req.set_format(pb::MESH_FORMAT_STL);
    auto ctx = Ctx(120s);
    auto reader = meshes->ExtractMesh(ctx.get(), req);
    std::string file;
    pb::MeshChunk c;
    std::uint64_t triangles = 0;
    double area = 0;
    bool first = true;
    while (reader->Read(&c)) {
        if (first) {
            triangles = c.triangles();
            area = c.area_mm2();
            first = false;
        }
        file += c.data();
    }
    const grpc::Status s = reader->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_GT(triangles, 100u);
    EXPECT_GT(area, 0);
    // Binary STL: 80-byte header, uint32 count, 50 bytes per triangle.
    ASSERT_GE(file.size(), 84u);
    std::uint32_t n = 0;
    std::memcpy(&n, file.data() + 80, 4);
    EXPECT_EQ(n, triangles);
    EXPECT_EQ(file.size(), 84u + 50u * triangles);

    // Cleanup, smoothing and decimation, as binary PLY.
    req.set_largest_component(true);
    req.set_smooth_passes(3);
    req.set_decimate_to(1000);
    req.set_format(pb::MESH_FORMAT_PLY);
    auto ctx_ply = Ctx(120s);
    auto ply_reader = meshes->ExtractMesh(ctx_ply.get(), req);
    std::string ply;
    std::uint64_t ply_triangles = 0;
    first = true;
    while (ply_reader->Read(&c)) {
        if (first) ply_triangles = c.triangles();
        first = false;
        ply += c.data();
    }
    const grpc::Status ps = ply_reader->Finish();
    ASSERT_TRUE(ps.ok()) << ps.error_message();
    EXPECT_EQ(ply.rfind("ply\n", 0), 0u);
    EXPECT_NE(ply.find("element face " + std::to_string(ply_triangles)), std::string::npos);
    EXPECT_LE(ply_triangles, 1100u);
    EXPECT_LT(ply_triangles, triangles);

    req.set_iso_value(1e6);  // outside the data range
    auto ctx2 = Ctx(60s);
    auto bad = meshes->ExtractMesh(ctx2.get(), req);
    while (bad->Read(&c)) {
    }
    EXPECT_EQ(bad->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST(Grpc, MessageSizeLimitIsEnforced) {
    DaemonOptions o;
    o.args = {"--max-message-bytes", "64K"};
    Daemon d(TestName(), o);
    pb::VolumeInfo out;
    auto ctx = Ctx(30s);
    auto w = d.Volumes()->UploadVolume(ctx.get(), &out);
    pb::UploadVolumeChunk c;
    c.set_file_name("big.nii");
    c.set_data(std::string(100 * 1024, 'x'));
    w->Write(c);
    w->WritesDone();
    EXPECT_EQ(w->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST(Grpc, HealthServiceAnswersServing) {
    Daemon d(TestName());
    auto health = grpc::health::v1::Health::NewStub(d.Channel());
    grpc::health::v1::HealthCheckRequest req;
    grpc::health::v1::HealthCheckResponse res;
    const grpc::Status s = health->Check(Ctx().get(), req, &res);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(res.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(Grpc, ReflectionListsTheServices) {
    Daemon d(TestName());
    auto refl = grpc::reflection::v1alpha::ServerReflection::NewStub(d.Channel());
    auto ctx = Ctx();
    auto stream = refl->ServerReflectionInfo(ctx.get());
    grpc::reflection::v1alpha::ServerReflectionRequest req;
    req.set_list_services("");
    ASSERT_TRUE(stream->Write(req));
    grpc::reflection::v1alpha::ServerReflectionResponse res;
    ASSERT_TRUE(stream->Read(&res));
    std::set<std::string> names;
    for (const auto& s : res.list_services_response().service()) names.insert(s.name());
    EXPECT_TRUE(names.count("surlens.v1.VolumeService"));
    EXPECT_TRUE(names.count("surlens.v1.RenderService"));
    EXPECT_TRUE(names.count("surlens.v1.MeshService"));
    EXPECT_TRUE(names.count("grpc.health.v1.Health"));
    // And the schema itself: the file that defines RenderService.
    req.set_file_containing_symbol("surlens.v1.RenderService");
    ASSERT_TRUE(stream->Write(req));
    ASSERT_TRUE(stream->Read(&res));
    EXPECT_GE(res.file_descriptor_response().file_descriptor_proto_size(), 1);
    stream->WritesDone();
    EXPECT_TRUE(stream->Finish().ok());
}

TEST(Grpc, SessionLimitIsResourceExhausted) {
    DaemonOptions o;
    o.args = {"--max-sessions", "1"};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), kCh2);
    auto render = d.Renders();
    auto ctx1 = Ctx(60s);
    auto first = render->Stream(ctx1.get());
    pb::SceneUpdate u;
    u.set_update_id(1);
    *u.mutable_scene() = SmallScene(info.id(), 32, 32);
    ASSERT_TRUE(first->Write(u));
    pb::Frame f;
    ASSERT_TRUE(first->Read(&f));  // the session is open

    auto ctx2 = Ctx(30s);
    auto second = render->Stream(ctx2.get());
    second->Write(u);
    while (second->Read(&f)) {
    }
    const grpc::Status s = second->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(s.error_message().find("--max-sessions"), std::string::npos) << s.error_message();

    first->WritesDone();
    while (first->Read(&f)) {
    }
    EXPECT_TRUE(first->Finish().ok());
    // The slot is free again.
    auto ctx3 = Ctx(60s);
    auto third = render->Stream(ctx3.get());
    ASSERT_TRUE(third->Write(u));
    third->WritesDone();
    int frames = 0;
    while (third->Read(&f)) ++frames;
    EXPECT_TRUE(third->Finish().ok());
    EXPECT_GE(frames, 1);
}

}  // namespace
}  // namespace surlens::itest
