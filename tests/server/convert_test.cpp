// The proto <-> domain translation without a catalogue: server/convert.h is pure, so a request
// is translated against a volume and its entry made here, with no VolumeStore and no daemon. The
// store-facing half (unknown ids, label overlays) is server/resolve.h, tested through the daemon.
#include "server/convert.h"

#include <gtest/gtest.h>

#include <functional>
#include <limits>
#include <optional>
#include <string>

#include "renderer/error.h"
#include "renderer/histogram.h"
#include "tests/support/phantoms.h"

namespace surlens::server {
namespace {

struct Fixture {
    std::shared_ptr<Volume> volume = test::SphereVolume(24, 8.0);
    VolumeEntry entry;
    Fixture() {
        entry.id = std::string(64, 'b');
        entry.name = "sphere";
        entry.header = *volume;
        entry.header.data.clear();
        entry.histogram = ComputeHistogram(*volume, 256);
        entry.value_range = volume->ValueRange();
    }
};

// The code f throws with, or none.
std::optional<ErrorCode> CodeOf(const std::function<void()>& f, std::string* message = nullptr) {
    try {
        f();
    } catch (const Error& e) {
        if (message) *message = e.what();
        return e.code();
    }
    return std::nullopt;
}

TEST(Convert, SceneDefaultsNeedNoStore) {
    const Fixture f;
    pb::Scene p;  // every field at its proto3 zero
    const Scene s = SceneFromProto(p, f.volume, f.entry, FrameLimits{}, Quality::kStill);
    EXPECT_EQ(s.width, 512);
    EXPECT_EQ(s.height, 512);
    EXPECT_EQ(s.volume, f.volume);
    EXPECT_FALSE(s.labels);
    EXPECT_EQ(s.tf.name, "MR-Default");  // not CT: the MR default preset
    EXPECT_EQ(s.settings.mode, BlendMode::kComposite);
}

TEST(Convert, SceneChecksNeedNoVolume) {
    pb::Scene p;
    p.set_width(100000);
    std::string message;
    EXPECT_EQ(CodeOf([&] { CheckScene(p, FrameLimits{}); }, &message), ErrorCode::kInvalidArgument);
    EXPECT_NE(message.find("scene.width"), std::string::npos) << message;
    p.set_width(64);
    p.mutable_settings()->set_mode(static_cast<pb::BlendMode>(99));
    EXPECT_EQ(CodeOf([&] { CheckScene(p, FrameLimits{}); }, &message), ErrorCode::kInvalidArgument);
    EXPECT_NE(message.find("scene.settings.mode"), std::string::npos) << message;
}

TEST(Convert, SliceOfAVolumeWithoutTheStore) {
    const Fixture f;
    pb::SliceRequest req;
    const SliceJob j = SliceFromProto(req, f.volume, f.entry, FrameLimits{});
    EXPECT_EQ(j.width, 256);
    EXPECT_EQ(j.height, 256);
    EXPECT_FALSE(j.by_label);
    EXPECT_FALSE(j.labels);
    req.set_pane("3d");
    EXPECT_EQ(CodeOf([&] { CheckSlice(req, FrameLimits{}); }), ErrorCode::kInvalidArgument);
}

TEST(Convert, MeshRequestAgainstTheEntry) {
    const Fixture f;
    pb::ExtractMeshRequest req;
    req.set_iso_value(0.5);
    const MeshJob j = MeshFromProto(req, f.volume, f.entry, 1000);
    EXPECT_EQ(j.format, mesh::MeshFormat::kStl);
    EXPECT_STREQ(j.extension, ".stl");
    EXPECT_EQ(j.extract.max_triangles, 1000u);
    std::string message;
    req.set_iso_value(5.0);  // the sphere's values lie in [0, 1]
    EXPECT_EQ(CodeOf([&] { CheckMeshRequest(req, f.entry); }, &message),
              ErrorCode::kInvalidArgument);
    EXPECT_NE(message.find("outside the volume's data range"), std::string::npos) << message;
    req.set_iso_value(0.5);
    req.add_crop(0);
    EXPECT_EQ(CodeOf([&] { CheckMeshRequest(req, f.entry); }), ErrorCode::kInvalidArgument);
}

TEST(Convert, ProbeAndRoiChecksNeedNoVolume) {
    pb::ProbeRequest probe;
    probe.mutable_point()->set_x(std::numeric_limits<double>::infinity());
    EXPECT_EQ(CodeOf([&] { CheckProbe(probe); }), ErrorCode::kInvalidArgument);
    pb::RoiStatsRequest roi;
    EXPECT_EQ(CodeOf([&] { CheckRoiStats(roi); }), ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace surlens::server
