// Label maps through the real daemon: mricron's aal.nii.gz with its aal.nii.lut and aal.nii.txt.
// The names and colours reach VolumeInfo, slices and 3-D frames are coloured by the table (not
// the default palette, not grey), and the table survives a restart of the daemon.
#include <gtest/gtest.h>

#include <array>
#include <cstdlib>
#include <fstream>

#include "renderer/image.h"
#include "renderer/io/reader.h"
#include "renderer/scene.h"
#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

constexpr const char* kAal = "mricron/aal.nii.gz";

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("labels_") + info->name();
}

pb::Vec3 ToPb(const Vec3d& v) {
    pb::Vec3 p;
    p.set_x(v[0]);
    p.set_y(v[1]);
    p.set_z(v[2]);
    return p;
}

// A voxel deep inside one label (the same label 3 voxels around it on every axis) whose table
// colour is neither black nor the default palette's: found in the file itself.
struct Probe {
    std::int64_t i = 0, j = 0, k = 0;
    std::int64_t label = 0;
    std::array<std::uint8_t, 4> rgba{};
    std::string name;
};

Probe FindProbe(const Volume& v) {
    const LabelColours palette = LabelColours::Default(static_cast<int>(v.ValueRange()[1]) + 1);
    const auto usable = [&](std::int64_t label) -> const LabelInfo* {
        for (const LabelInfo& l : v.label_table) {
            if (l.value != label) continue;
            const auto& d = palette.rgba[static_cast<std::size_t>(label)];
            const bool black = l.rgba[0] == 0 && l.rgba[1] == 0 && l.rgba[2] == 0;
            const bool palette_like = std::abs(l.rgba[0] - d[0] * 255) < 8 &&
                                      std::abs(l.rgba[1] - d[1] * 255) < 8 &&
                                      std::abs(l.rgba[2] - d[2] * 255) < 8;
            const bool grey = l.rgba[0] == l.rgba[1] && l.rgba[1] == l.rgba[2];
            return black || palette_like || grey || l.rgba[3] != 255 ? nullptr : &l;
        }
        return nullptr;
    };
    const int r = 3;
    for (std::int64_t k = v.dims[2] / 2; k < v.dims[2] - r; ++k) {
        for (std::int64_t j = r; j < v.dims[1] - r; ++j) {
            for (std::int64_t i = r; i < v.dims[0] - r; ++i) {
                const double c = v.ValueAt(i, j, k);
                if (c < 1) continue;
                const LabelInfo* l = usable(static_cast<std::int64_t>(c));
                if (!l) continue;
                bool same = true;
                for (int dk = -r; dk <= r && same; ++dk) {
                    for (int dj = -r; dj <= r && same; ++dj) {
                        for (int di = -r; di <= r && same; ++di) {
                            same = v.ValueAt(i + di, j + dj, k + dk) == c;
                        }
                    }
                }
                if (same) return Probe{i, j, k, l->value, l->rgba, l->name};
            }
        }
    }
    ADD_FAILURE() << "no voxel deep inside a coloured label";
    return {};
}

std::unique_ptr<WsClient> Connect(const Daemon& d) {
    auto ws = std::make_unique<WsClient>();
    std::string err;
    EXPECT_TRUE(ws->Connect(d.http_port(), "", "", &err)) << err;
    auto hello = ws->Read();
    EXPECT_TRUE(hello && !hello->binary);
    return ws;
}

// The axial slice through the probe, 33 x 33 pixels of 0.5 mm: the probe voxel is the centre.
Image SliceAt(const Daemon& d, const std::string& id, const Vec3d& centre) {
    auto ws = Connect(d);
    pb::ClientMessage m;
    pb::SliceRequest* s = m.mutable_slice();
    s->set_volume_id(id);
    s->set_pane("axial");
    s->set_orientation(pb::SLICE_ORIENTATION_AXIAL);
    *s->mutable_centre() = ToPb(centre);
    s->set_field_of_view_mm(16.5);
    s->set_width(33);
    s->set_height(33);
    s->set_update_id(1);
    ws->SendText(ToJson(m));
    auto msg = ReadUntil(*ws, [](const WsClient::Message& x) { return x.binary; });
    EXPECT_TRUE(msg);
    if (!msg) return Image(1, 1);
    auto f = ParseWsFrame(msg->data);
    EXPECT_TRUE(f);
    if (!f) return Image(1, 1);
    return DecodePng(reinterpret_cast<const std::uint8_t*>(f->image.data()), f->image.size());
}

// The WebSocket probe at `point`: the voxel, its value and its label's name.
pb::ProbeReply ProbeAt(const Daemon& d, const std::string& id, const Vec3d& point) {
    auto ws = Connect(d);
    pb::ClientMessage m;
    m.mutable_probe()->set_volume_id(id);
    *m.mutable_probe()->mutable_point() = ToPb(point);
    m.mutable_probe()->set_request_id(42);
    ws->SendText(ToJson(m));
    auto msg = ReadUntil(*ws, [](const WsClient::Message& x) { return !x.binary; });
    EXPECT_TRUE(msg);
    auto sm = ParseServerMessage(msg ? msg->data : "");
    EXPECT_TRUE(sm && sm->has_probe()) << (msg ? msg->data : "");
    return sm && sm->has_probe() ? sm->probe() : pb::ProbeReply{};
}

void ExpectTable(const pb::VolumeInfo& info, const Volume& local) {
    EXPECT_TRUE(info.label_map());
    EXPECT_EQ(info.label_source(), "aal.nii.lut + aal.nii.txt");
    ASSERT_EQ(info.labels_size(), 116);
    EXPECT_EQ(info.labels(0).value(), 1);
    EXPECT_EQ(info.labels(0).name(), "Precentral_L");
    EXPECT_EQ(info.labels(115).name(), "Vermis_10");
    for (int n = 0; n < info.labels_size(); ++n) {
        const LabelInfo& l = local.label_table[static_cast<std::size_t>(n)];
        EXPECT_EQ(info.labels(n).value(), l.value);
        EXPECT_EQ(info.labels(n).name(), l.name);
        EXPECT_EQ(info.labels(n).r(), l.rgba[0]);
        EXPECT_EQ(info.labels(n).g(), l.rgba[1]);
        EXPECT_EQ(info.labels(n).b(), l.rgba[2]);
        EXPECT_EQ(info.labels(n).a(), l.rgba[3]);
    }
}

TEST(Labels, AalNamesColouredSlicesAndFramesSurviveARestart) {
    const Volume local = io::ReadVolume(DataDir() / kAal);
    ASSERT_EQ(local.label_table.size(), 116u);
    const Probe p = FindProbe(local);
    ASSERT_GT(p.label, 0);
    const Vec3d centre = local.IndexToLps(static_cast<double>(p.i), static_cast<double>(p.j),
                                          static_cast<double>(p.k));

    const fs::path state = Scratch(TestName()) / "state";
    DaemonOptions o;
    o.state_dir = state;
    std::string id;
    {
        Daemon d(TestName() + "_1", o);
        const pb::VolumeInfo loaded = LoadOrDie(*d.Volumes(), kAal);
        id = loaded.id();
        EXPECT_TRUE(loaded.label_map());
        EXPECT_EQ(loaded.label_source(), "aal.nii.lut + aal.nii.txt");
        EXPECT_EQ(loaded.labels_size(), 0);  // the table comes with GetVolume, like the histogram
        pb::GetVolumeRequest get;
        get.set_id(id);
        pb::VolumeInfo info;
        ASSERT_TRUE(d.Volumes()->GetVolume(Ctx().get(), get, &info).ok());
        ExpectTable(info, local);

        // The slice pane: the probe's pixel has its label's table colour, exactly (nearest).
        const Image slice = SliceAt(d, id, centre);
        ASSERT_EQ(slice.width, 33);
        const std::uint8_t* px = slice.Pixel(16, 16);
        EXPECT_EQ(px[0], p.rgba[0]) << p.name;
        EXPECT_EQ(px[1], p.rgba[1]) << p.name;
        EXPECT_EQ(px[2], p.rgba[2]) << p.name;

        // The name under the cursor: the probe at the same point.
        const pb::ProbeReply probe = ProbeAt(d, id, centre);
        EXPECT_EQ(probe.request_id(), 42u);
        EXPECT_TRUE(probe.inside());
        ASSERT_EQ(probe.voxel_size(), 3);
        EXPECT_EQ(probe.voxel(0), p.i);
        EXPECT_EQ(probe.voxel(1), p.j);
        EXPECT_EQ(probe.voxel(2), p.k);
        EXPECT_EQ(probe.value(), static_cast<double>(p.label));
        EXPECT_TRUE(probe.labelled());
        EXPECT_EQ(probe.label(), p.name);
        // Outside the volume: nothing there.
        const pb::ProbeReply out = ProbeAt(d, id, {1000, 1000, 1000});
        EXPECT_FALSE(out.inside());
        EXPECT_EQ(out.voxel_size(), 0);

        // The 3-D view without a transfer function: the labels, in their table colours. An
        // orthographic ray along +j through the probe, the volume cropped to start 2 voxels
        // before it, so the first sample lies inside the probe's label.
        pb::RenderRequest req;
        pb::Scene& s = *req.mutable_scene();
        s = SmallScene(id, 33, 33);
        pb::Camera& cam = *s.mutable_camera();
        cam.set_orthographic(true);
        const Vec3d dir = local.axes[1];
        *cam.mutable_focal_point() = ToPb(centre);
        *cam.mutable_position() =
            ToPb({centre[0] - 300 * dir[0], centre[1] - 300 * dir[1], centre[2] - 300 * dir[2]});
        *cam.mutable_view_up() = ToPb(local.axes[2]);
        cam.set_parallel_scale(8);
        const double ny1 = static_cast<double>(local.dims[1] - 1);
        for (double c : {0.0, static_cast<double>(p.j - 2) / ny1, 0.0, 1.0, 1.0, 1.0}) {
            s.mutable_settings()->add_crop(c);
        }
        pb::Frame f;
        const grpc::Status st = d.Renders()->Render(Ctx(60s).get(), req, &f);
        ASSERT_TRUE(st.ok()) << st.error_message();
        const Image img =
            DecodePng(reinterpret_cast<const std::uint8_t*>(f.image().data()), f.image().size());
        const std::uint8_t* q = img.Pixel(16, 16);
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(q[c], p.rgba[static_cast<std::size_t>(c)], 1) << "channel " << c;
        }
        d.Kill();  // no clean shutdown
    }
    // The table is in the catalogue and comes back after a restart.
    EXPECT_NE(ReadFile(state / "volumes" / id / "meta.json").find("\"Precentral_L\""),
              std::string::npos);
    Daemon d(TestName() + "_2", o);
    pb::GetVolumeRequest get;
    get.set_id(id);
    pb::VolumeInfo info;
    ASSERT_TRUE(d.Volumes()->GetVolume(Ctx().get(), get, &info).ok());
    EXPECT_EQ(info.id(), id);
    ExpectTable(info, local);
    // A probe before any pane: the voxels are not in memory yet and are read on the job pool.
    const pb::ProbeReply first = ProbeAt(d, id, centre);
    EXPECT_TRUE(first.labelled());
    EXPECT_EQ(first.label(), p.name);
    // The voxels load (the id, which covers the table, checks out) and slice in the same colour.
    const Image slice = SliceAt(d, id, centre);
    ASSERT_EQ(slice.width, 33);
    EXPECT_EQ(slice.Pixel(16, 16)[0], p.rgba[0]);
    EXPECT_EQ(slice.Pixel(16, 16)[2], p.rgba[2]);
    EXPECT_EQ(LoadOrDie(*d.Volumes(), kAal).id(), id);  // already stored
    EXPECT_EQ(d.Log().find("damaged"), std::string::npos) << d.Log();
}

TEST(Labels, ABrokenTableIsAWarningNotAFailedLoad) {
    // A data root of our own: aal with a broken names file beside its colour table.
    const fs::path root = Scratch(TestName()) / "root";
    fs::create_directories(root);
    fs::copy_file(DataDir() / kAal, root / "aal.nii.gz");
    fs::copy_file(DataDir() / "mricron/aal.nii.lut", root / "aal.nii.lut");
    std::ofstream(root / "aal.nii.txt") << "1 Precentral_L\n2\n";
    DaemonOptions o;
    o.add_data_root = false;
    o.args = {"--data-root", root.string()};
    Daemon d(TestName(), o);
    const pb::VolumeInfo info = LoadOrDie(*d.Volumes(), "aal.nii.gz");
    EXPECT_TRUE(info.label_map());
    EXPECT_EQ(info.label_source(), "aal.nii.lut");
    ASSERT_EQ(info.warnings_size(), 1);
    EXPECT_NE(info.warnings(0).find("aal.nii.txt line 2"), std::string::npos) << info.warnings(0);
    EXPECT_EQ(info.warnings(0).find(root.string()), std::string::npos) << info.warnings(0);
}

}  // namespace
}  // namespace surlens::itest
