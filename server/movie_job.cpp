#include "server/movie_job.h"

#include <chrono>
#include <cmath>

#include "renderer/vec3.h"
#include "server/mesh_job.h"
#include "server/mp4_writer.h"
#include "server/resolve.h"

namespace surlens::server {

namespace {

// x264's constant rate factor: 16 keeps the still frames' detail (visually lossless).
constexpr int kMovieCrf = 16;

Vec3d AxisOf(const pb::MovieRequest& req) {
    if (!req.has_axis()) return {0, 0, 1};
    return {req.axis().x(), req.axis().y(), req.axis().z()};
}

int FramesOf(const pb::MovieRequest& req) {
    return req.frames() == 0 ? kDefaultMovieFrames : req.frames();
}
int FpsOf(const pb::MovieRequest& req) { return req.fps() == 0 ? kDefaultMovieFps : req.fps(); }
int EvenDown(int n) { return n - n % 2; }

}  // namespace

pb::MovieChunk MovieHeader(const MovieFile& f, std::uint64_t request_id) {
    pb::MovieChunk h;
    h.set_request_id(request_id);
    h.set_frames_done(f.frames);
    h.set_frames(f.frames);
    h.set_file_name(f.file_name);
    h.set_bytes(f.bytes.size());
    h.set_width(f.width);
    h.set_height(f.height);
    h.set_fps(f.fps);
    h.set_format("mp4");
    h.set_ms(f.ms);
    h.set_encoder(f.encoder);
    return h;
}

void CheckMovieRequest(const pb::MovieRequest& req, DaemonContext& core) {
    CheckEnums(req, "exportMovie");
    CheckScene(req.scene(), core.store, core.limits);
    const int frames = FramesOf(req), fps = FpsOf(req);
    if (frames < 2 || frames > kMaxMovieFrames) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "exportMovie.frames: give 2 to " + std::to_string(kMaxMovieFrames) +
                   " (0: " + std::to_string(kDefaultMovieFrames) + ").");
    }
    if (fps < 1 || fps > 60) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT, "exportMovie.fps: give 1 to 60 (0: 24).");
    }
    const Vec3d axis = AxisOf(req);
    const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    if (!std::isfinite(n) || n < 1e-9) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "exportMovie.axis: give a finite, non-zero LPS direction (unset: superior).");
    }
    const int w = EvenDown(req.scene().width() == 0 ? 512 : req.scene().width());
    const int h = EvenDown(req.scene().height() == 0 ? 512 : req.scene().height());
    if (w < 16 || h < 16) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "exportMovie.scene: a movie's frames are at least 16 x 16 pixels.");
    }
    if (static_cast<double>(w) * h * frames > kMaxMoviePixels) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "exportMovie: " + std::to_string(frames) + " frames of " + std::to_string(w) +
                   " x " + std::to_string(h) +
                   " is over the budget of 360 frames at 1920 x 1080; use fewer frames or a "
                   "smaller size.");
    }
}

MovieFile RunMovieJob(DaemonContext& core, const pb::MovieRequest& req,
                      const std::function<void(int, int)>& progress,
                      const std::function<bool()>& cancelled) {
    const auto t0 = std::chrono::steady_clock::now();
    CheckMovieRequest(req, core);
    const int frames = FramesOf(req), fps = FpsOf(req);
    Scene scene = SceneFromProto(req.scene(), core.store, core.limits, Quality::kStill);
    scene.width = EvenDown(scene.width);
    scene.height = EvenDown(scene.height);
    Vec3d axis = AxisOf(req);
    const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    for (auto& a : axis) a /= n;
    const Camera first = scene.camera;
    const Vec3d arm{first.position[0] - first.focal_point[0],
                    first.position[1] - first.focal_point[1],
                    first.position[2] - first.focal_point[2]};

    Mp4Writer writer(scene.width, scene.height, fps, kMovieCrf);
    for (int i = 0; i < frames; ++i) {
        if (cancelled && cancelled())
            Refuse(grpc::StatusCode::CANCELLED, "exportMovie: cancelled.");
        const double angle = 2 * M_PI * i / frames;
        const Vec3d r = vec3::Rotate(arm, axis, angle);
        scene.camera.position = {first.focal_point[0] + r[0], first.focal_point[1] + r[1],
                                 first.focal_point[2] + r[2]};
        scene.camera.view_up = vec3::Rotate(first.view_up, axis, angle);
        RenderStats stats;
        writer.Add(core.renderer->Render(scene, &stats));
        core.metrics.FrameDone(Quality::kStill, stats.render_ms);
        if (progress) progress(i + 1, frames);
    }
    MovieFile out;
    out.encoder = writer.encoder();
    out.bytes = writer.Finish();
    out.frames = frames;
    out.width = scene.width;
    out.height = scene.height;
    out.fps = fps;
    const auto entry = core.store.Find(req.scene().volume_id());
    out.file_name = (entry ? DownloadStem(*entry) : std::string("volume")) + "-rotation.mp4";
    out.ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return out;
}

}  // namespace surlens::server
