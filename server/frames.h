// One frame from a request: proto scene (or slice) -> domain -> render -> encode -> Frame with
// FrameStats. Runs on a render worker; throws surlens::Error / ApiError like any request.
#pragma once

#include <cstdint>
#include <string>

#include "server/daemon_context.h"

namespace surlens::server {

class H264Stream;

// `since`: when the request (or the update it answers) arrived; FrameStats.total_ms counts from
// there to the encoded frame. `preview`: the first pass of a progressive still
// (server/view_scheduler.h): the interactive step and encoding at full resolution (unless the
// scene sets its own resolution scale), marked FrameStats.preview.
// How an interactive frame is fitted to a slow link (server/view_scheduler.h): a JPEG quality cap,
// a render scale (0: the quality level's, upscaled to the viewport; else the frame is rendered
// and sent at that fraction of the viewport), and the measured link for FrameStats.
struct LinkFit {
    int max_jpeg_quality = 100;
    double resolution_scale = 0;
    double link_mbit = 0;
};
// `video`: the view's H.264 stream (server/h264_stream.h), for a streamed view's moving frames
// when the scene asks for IMAGE_FORMAT_H264; without it such a frame is refused
// (kInvalidArgument). H.264 frames are sent at the render's size, rounded down to even numbers.
pb::Frame RenderSceneFrame(DaemonContext& core, const pb::Scene& scene, Quality quality,
                           std::uint64_t update_id, Clock::time_point since, bool preview = false,
                           const LinkFit* fit = nullptr, H264Stream* video = nullptr);

// Slices are always lossless PNG. The frame's pane is the request's pane, or the orientation's
// name ("axial", "coronal", "sagittal", "oblique") when empty.
pb::Frame RenderSliceFrame(DaemonContext& core, const pb::SliceRequest& slice,
                           std::uint64_t update_id, Clock::time_point since);

// Answers a pick (the point a pixel of the scene's frame shows: renderer/pick.h) from the scene's
// voxels, on the calling thread. Checks the request as a Render would (CheckScene) first.
pb::PickReply PickScene(DaemonContext& core, const pb::PickRequest& req);

// The pane name a slice request's frames carry.
std::string SlicePaneName(const pb::SliceRequest& slice);

// The quality of the frame that ends a burst of updates: the scene's own (reference when asked),
// otherwise still.
Quality FinalQuality(const pb::Scene& scene);

}  // namespace surlens::server
