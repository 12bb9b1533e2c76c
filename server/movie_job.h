// The one movie pipeline behind RenderService.ExportMovie (gRPC) and the WebSocket's exportMovie:
// the request's checks, the camera turned about an axis through its focal point, each frame
// rendered at still quality by the daemon's renderer and encoded into an MP4 (mp4_writer.h). Both
// APIs queue it with DaemonContext::SubmitMesh (the pool of long jobs), never on a network thread.
#pragma once

#include <functional>
#include <string>

#include "server/daemon_context.h"

namespace surlens::server {

inline constexpr int kDefaultMovieFrames = 72;
inline constexpr int kMaxMovieFrames = 720;
inline constexpr int kDefaultMovieFps = 24;
// Frames x width x height of one movie: 360 frames at 1920 x 1080.
inline constexpr double kMaxMoviePixels = 360.0 * 1920 * 1080;

struct MovieFile {
    std::string bytes;      // the MP4 file
    std::string file_name;  // "ch2better-rotation.mp4"
    std::string encoder;    // "libx264"
    int frames = 0, width = 0, height = 0, fps = 0;
    double ms = 0;  // render and encode
};

// What a client is told of a finished movie (file name, size, frames, width, height, fps, format,
// time, encoder): the first gRPC chunk's fields and the WebSocket's SLM1 header; no data.
pb::MovieChunk MovieHeader(const MovieFile& movie, std::uint64_t request_id);

// Checks what needs no voxels (the scene, frames, fps, axis, the pixel budget); throws ApiError /
// surlens::Error. Called before queueing, so that a bad request never takes a slot.
void CheckMovieRequest(const pb::MovieRequest& req, DaemonContext& core);

// Runs the pipeline on the calling thread (a long-job worker). `progress(done, frames)` is called
// after each frame; `cancelled`, when given, is asked between frames (CANCELLED when true).
MovieFile RunMovieJob(DaemonContext& core, const pb::MovieRequest& req,
                      const std::function<void(int, int)>& progress,
                      const std::function<bool()>& cancelled = {});

}  // namespace surlens::server
