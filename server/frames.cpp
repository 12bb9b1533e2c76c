#include "server/frames.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "renderer/calibration.h"
#include "renderer/frame_plan.h"
#include "renderer/image.h"
#include "renderer/pick.h"
#include "renderer/slice.h"
#include "server/h264_stream.h"
#include "server/resolve.h"

namespace surlens::server {

namespace {

double MsSince(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

// An H.264 frame's size: the render's own (the viewer scales frames to its pane), in even numbers
// for 4:2:0. False when the viewport is too small for the encoder (the frame goes as JPEG). A
// link fit has already set the scene to its render size (resolution_scale 1).
bool SizeForH264(Scene* s) {
    const double scale = ResolveQuality(*s).resolution_scale;
    const auto even = [scale](int n) {
        return static_cast<int>(std::lround(n * std::min(scale, 1.0))) & ~1;
    };
    const int w = even(s->width), h = even(s->height);
    if (w < 16 || h < 16) return false;
    s->width = w;
    s->height = h;
    s->settings.resolution_scale = 1;
    return true;
}

EncodedFrame EncodeH264(H264Stream& video, const Image& img, int jpeg_quality,
                        H264Stream::Packet* packet) {
    *packet = video.Encode(img, H264CrfForJpegQuality(jpeg_quality));
    EncodedFrame ef;
    ef.bytes = std::move(packet->bytes);
    ef.width = img.width;
    ef.height = img.height;
    ef.png = false;
    ef.encode_ms = packet->encode_ms;
    ef.encoder = "h264 (libx264 veryfast)";
    return ef;
}

}  // namespace

Quality FinalQuality(const pb::Scene& scene) {
    return scene.settings().quality() == pb::QUALITY_REFERENCE ? Quality::kReference
                                                               : Quality::kStill;
}

pb::PickReply PickScene(DaemonContext& core, const pb::PickRequest& req) {
    CheckScene(req.scene(), core.store, core.limits);
    if (!std::isfinite(req.x()) || !std::isfinite(req.y())) {
        Fail(ErrorCode::kInvalidArgument, "pick: x and y must be finite (frame pixels).");
    }
    const Scene s = SceneFromProto(req.scene(), core.store, core.limits, Quality::kStill);
    const PickResult r = Pick(s, req.x(), req.y());
    pb::PickReply out;
    out.set_request_id(req.request_id());
    out.set_volume_id(req.scene().volume_id());
    out.set_hit(r.hit);
    if (!r.hit) return out;
    ToProto(r.point, out.mutable_point());
    out.set_depth_mm(r.depth_mm);
    out.set_inside(r.inside);
    if (r.inside) {
        for (auto n : r.voxel) out.add_voxel(n);
        out.set_value(r.value);
    }
    return out;
}

pb::Frame RenderSceneFrame(DaemonContext& core, const pb::Scene& scene, Quality quality,
                           std::uint64_t update_id, Clock::time_point since, bool preview,
                           const LinkFit* fit, H264Stream* video) {
    if (preview) quality = Quality::kInteractive;
    Scene s = SceneFromProto(scene, core.store, core.limits, quality);
    if (preview && !(s.settings.resolution_scale > 0)) s.settings.resolution_scale = 1;
    Encoding enc = EncodingFor(scene.settings(), quality);
    if (preview) enc.h264 = false;  // a still's first pass: JPEG, not part of the stream
    if (enc.h264 && !video) {
        Fail(ErrorCode::kInvalidArgument,
             "settings.format: IMAGE_FORMAT_H264 is for the moving frames of a streamed view "
             "(Stream, the WebSocket); ask a single Render for PNG or JPEG.");
    }
    if (fit) {
        // Sent at the render's own size: the viewer scales frames to its pane.
        if (fit->resolution_scale > 0) {
            s.width = std::max(1, static_cast<int>(std::lround(s.width * fit->resolution_scale)));
            s.height = std::max(1, static_cast<int>(std::lround(s.height * fit->resolution_scale)));
            s.settings.resolution_scale = 1;
        }
        enc.jpeg_quality = std::min(enc.jpeg_quality, fit->max_jpeg_quality);
    }
    // Without libx264 (ServerHello.video_codecs says so), or in a viewport too small for it, the
    // moving frames go as JPEG.
    if (enc.h264 && (!core.H264() || !SizeForH264(&s))) {
        enc.h264 = false;
        enc.png = false;
    }
    const auto entry = core.store.Find(scene.volume_id());
    // An error target replaces the level's knobs (a streamed view's moving frames and previews
    // come without one: ViewScheduler::Render).
    std::optional<TargetChoice> target;
    if (s.settings.target_error && entry) {
        target = ApplyTargetError(&s, core.renderer->Kind(), entry->value_range,
                                  enc.png ? 0 : enc.jpeg_quality);
    }
    RenderStats stats;
    H264Stream::Packet packet;
    const EncodedFrame ef =
        enc.h264 ? EncodeH264(*video, core.renderer->Render(s, &stats), enc.jpeg_quality, &packet)
                 : core.renderer->RenderEncoded(s, {enc.png, enc.jpeg_quality}, &stats);
    stats.quality = quality;
    pb::Frame f;
    f.set_update_id(update_id);
    ToProto(ef, enc, stats, s, entry ? &entry->value_range : nullptr, target ? &*target : nullptr,
            MsSince(since), core.renderer->Name(), &f);
    if (fit) f.mutable_stats()->set_link_mbit(fit->link_mbit);
    if (enc.h264) {
        f.set_key_frame(packet.key);
        f.set_codec(packet.codec);
        f.mutable_stats()->set_h264_crf(packet.crf);
        core.metrics.H264Frame(packet.key);
    }
    if (preview) {
        f.mutable_stats()->set_preview(true);
        core.metrics.StillPreview();
    }
    core.metrics.FrameDone(quality, stats.render_ms);
    return f;
}

std::string SlicePaneName(const pb::SliceRequest& slice) {
    if (!slice.pane().empty()) return slice.pane();
    switch (slice.orientation()) {
        case pb::SLICE_ORIENTATION_CORONAL:
            return "coronal";
        case pb::SLICE_ORIENTATION_SAGITTAL:
            return "sagittal";
        case pb::SLICE_ORIENTATION_OBLIQUE:
            return "oblique";
        default:
            return "axial";
    }
}

pb::Frame RenderSliceFrame(DaemonContext& core, const pb::SliceRequest& req,
                           std::uint64_t update_id, Clock::time_point since) {
    const SliceJob job = SliceFromProto(req, core.store, core.limits);
    const auto t0 = Clock::now();
    const LabelColours* overlay = job.labels ? &job.colours : nullptr;
    const Image img = job.by_label
                          ? RenderLabelSlice(*job.volume, job.plane, job.own_colours, job.width,
                                             job.height, job.labels.get(), overlay)
                          : RenderSlice(*job.volume, job.plane, job.wl, job.width, job.height,
                                        job.labels.get(), overlay);
    const double render_ms = MsSince(t0);
    const auto t1 = Clock::now();
    std::vector<std::uint8_t> bytes = EncodePng(img);
    const double encode_ms = MsSince(t1);

    pb::Frame f;
    f.set_update_id(update_id);
    f.set_width(img.width);
    f.set_height(img.height);
    f.set_format(pb::IMAGE_FORMAT_PNG);
    f.set_image(bytes.data(), bytes.size());
    f.set_pane(SlicePaneName(req));
    RenderStats stats;
    stats.render_ms = render_ms;
    stats.quality = Quality::kStill;
    stats.backend = "cpu slice";
    stats.render_width = img.width;
    stats.render_height = img.height;
    stats.samples = img.PixelCount();
    ToProto(stats, encode_ms, MsSince(since), f.mutable_stats());
    f.mutable_stats()->set_encoder("png (libspng)");
    core.metrics.FrameDone(Quality::kStill, render_ms);
    return f;
}

}  // namespace surlens::server
