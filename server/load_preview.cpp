#include "server/load_preview.h"

#include <algorithm>
#include <iostream>
#include <memory>
#include <utility>

#include "renderer/camera.h"
#include "renderer/error.h"
#include "renderer/histogram.h"
#include "renderer/io/reader.h"
#include "server/convert.h"

namespace surlens::server {

namespace {

using SteadyClock = std::chrono::steady_clock;
using Seconds = std::chrono::duration<double>;

// Below this many images a partial series is no picture of the study.
constexpr std::int64_t kMinPreviewImages = 3;

SteadyClock::duration FromSeconds(double s) {
    return std::chrono::duration_cast<SteadyClock::duration>(Seconds(s));
}

// The camera the whole series will get: the partial volume's default camera, with the slice
// stack it will have (`expected` images) centred on the images that are here.
Camera FramingCamera(const Volume& partial, std::int64_t expected) {
    Volume h;
    h.dims = partial.dims;
    h.spacing = partial.spacing;
    h.axes = partial.axes;
    h.origin = partial.origin;
    const std::int64_t k = partial.dims[2];
    if (expected > k) {
        const double shift = partial.spacing[2] * static_cast<double>(expected - k) / 2;
        for (int c = 0; c < 3; ++c) h.origin[c] -= partial.axes[2][c] * shift;
        h.dims[2] = expected;
    }
    return DefaultCamera(h);
}

void SetCamera(const Camera& c, pb::Camera* out) {
    out->mutable_position()->set_x(c.position[0]);
    out->mutable_position()->set_y(c.position[1]);
    out->mutable_position()->set_z(c.position[2]);
    out->mutable_focal_point()->set_x(c.focal_point[0]);
    out->mutable_focal_point()->set_y(c.focal_point[1]);
    out->mutable_focal_point()->set_z(c.focal_point[2]);
    out->mutable_view_up()->set_x(c.view_up[0]);
    out->mutable_view_up()->set_y(c.view_up[1]);
    out->mutable_view_up()->set_z(c.view_up[2]);
    out->set_view_angle_deg(c.view_angle_deg);
    out->set_parallel_scale(c.parallel_scale);
}

}  // namespace

void CheckPreviewSize(const pb::LoadVolumeRequest& req) {
    const int w = req.preview_width(), h = req.preview_height();
    if (w == 0 && h == 0) return;
    if (w < 1 || h < 1 || w > kMaxPreviewSide || h > kMaxPreviewSide) {
        Fail(ErrorCode::kInvalidArgument, "preview_width, preview_height: give both 1.." +
                                              std::to_string(kMaxPreviewSide) +
                                              " pixels, or both 0 for no previews (not " +
                                              std::to_string(w) + " x " + std::to_string(h) + ").");
    }
}

SeriesPreviewer::SeriesPreviewer(DaemonContext& core, std::filesystem::path series_dir,
                                 std::string series_uid, int width, int height,
                                 std::int64_t expected, PreviewFn send)
    : core_(core),
      dir_(std::move(series_dir)),
      series_(std::move(series_uid)),
      width_(width),
      height_(height),
      expected_(expected),
      send_(std::move(send)),
      start_(SteadyClock::now()),
      next_(start_ + FromSeconds(kFirstPreviewAfterS)) {}

void SeriesPreviewer::Received(std::int64_t received, double fraction) {
    if (!send_ || width_ <= 0 || height_ <= 0) return;
    if (received < kMinPreviewImages || received <= last_received_) return;
    if (expected_ > 0 && received >= expected_) return;  // the volume itself comes next
    if (SteadyClock::now() < next_) return;
    const auto t0 = SteadyClock::now();
    try {
        Make(received, fraction);
    } catch (const std::exception& e) {
        // A partial series the reader refuses (say, images not yet adjacent): no preview now.
        // The message names no patient (reader errors name files and tags, not values).
        std::cerr << "surlens-server: no load preview at " << received << " image(s): " << e.what()
                  << "\n";
    }
    last_received_ = received;
    const auto cost = SteadyClock::now() - t0;
    next_ = SteadyClock::now() + std::max(FromSeconds(kPreviewIntervalS), 3 * cost);
}

void SeriesPreviewer::Make(std::int64_t received, double fraction) {
    const auto t0 = SteadyClock::now();
    io::ReadOptions o;
    o.limits.max_bytes = core_.config.max_volume_bytes;
    o.series_uid = series_;
    o.missing_slices_nearest = true;  // slices still to come look like their neighbours
    auto volume = std::make_shared<Volume>(io::ReadDicomSeries(dir_, o));
    volume->Validate("preview");

    VolumeEntry entry;
    {
        std::vector<std::uint8_t> data = std::move(volume->data);
        entry.header = *volume;
        volume->data = std::move(data);
    }
    entry.histogram = ComputeHistogram(*volume, 256);
    entry.value_range = volume->ValueRange();

    pb::Scene scene;
    scene.set_width(width_);
    scene.set_height(height_);
    SetCamera(FramingCamera(*volume, expected_), scene.mutable_camera());
    scene.mutable_settings()->set_quality(pb::QUALITY_INTERACTIVE);
    scene.mutable_settings()->set_format(pb::IMAGE_FORMAT_JPEG);
    const Scene s = SceneFromProto(scene, volume, entry, core_.limits, Quality::kInteractive);
    const Encoding enc = EncodingFor(scene.settings(), Quality::kInteractive);
    RenderStats stats;
    const EncodedFrame ef = core_.renderer->RenderEncoded(s, {enc.png, enc.jpeg_quality}, &stats);

    pb::LoadProgress p;
    p.set_fraction(fraction);
    p.set_stage("retrieving");
    p.set_images_received(received);
    p.set_images_expected(expected_);
    stats.quality = Quality::kInteractive;
    ToProto(ef, enc, stats, s, &entry.value_range, nullptr,
            std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count(),
            core_.renderer->Name(), p.mutable_preview());
    send_(std::move(p));
    ++sent_;
}

}  // namespace surlens::server
