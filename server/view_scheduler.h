// Latest-wins scheduling of one interactive view (a gRPC Stream, the WebSocket's 3-D view, or one
// slice pane), shared by both transports:
//   - an update replaces the one still waiting (never a queue);
//   - at most one frame is in flight: from the start of its render until its owner says it was
//     written (WriteDone), so a stopped or slow client never makes frames pile up;
//   - renders start at most max-update-rate times per second (excess updates coalesce);
//   - 3-D views: when no update came for still_delay, one still-quality frame of the last scene
//     ends the burst; when the client ends its input, the pending scene is rendered straight at
//     still quality and then Idle() is called;
//   - progressive stills: where the view's last interactive frame took at least
//     progressive_still_ms to render (a slow backend, a large view), the still comes in two
//     passes, first at full resolution with the interactive step (FrameStats.preview), then the
//     refined still with the same update id; a new update cancels a still pass in flight
//     (renderer/cancel.h), so the next interactive frame never waits for a still nobody wants;
//   - frames sized to the link (owners that report a LinkSample with WriteDone: the WebSocket):
//     from the bytes the socket still holds and the rate at which it empties, the time the next
//     frame would wait; where that is over 1/link_target_fps the next interactive frames step
//     down a ladder (lower JPEG quality, then a smaller render), and after a few frames with the
//     socket nearly empty they step back up. Stills and previews are never reduced. FrameStats
//     carries the JPEG quality used and the measured link;
//   - H.264 (RenderSettings.format IMAGE_FORMAT_H264): the view's moving frames are one stream
//     (server/h264_stream.h), encoded in the order they are delivered, one at a time; a moving
//     frame sent in another format ends it, so the next H.264 frame is a key frame.
// Renders run on the core's render pool; timers on its io_context.
#pragma once

#include <boost/asio/steady_timer.hpp>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>

#include "renderer/cancel.h"
#include "server/daemon_context.h"
#include "server/frames.h"
#include "server/h264_stream.h"

namespace surlens::server {

// What the owner's socket says right after a frame was written: every byte handed to it so far,
// and how many of those it has not sent yet (SIOCOUTQNSD: a slow reader fills its receive window,
// then these pile up; unacknowledged bytes are not counted, since delayed ACKs hold them even on
// loopback).
struct LinkSample {
    std::uint64_t written_total = 0;
    std::uint64_t queued = 0;
};

struct ViewRequest {
    std::uint64_t update_id = 0;
    std::shared_ptr<const pb::Scene> scene;         // a 3-D view
    std::shared_ptr<const pb::SliceRequest> slice;  // or a slice pane
    Clock::time_point received = Clock::now();
};

class ViewScheduler : public std::enable_shared_from_this<ViewScheduler> {
  public:
    struct Hooks {
        // A frame to write; the owner calls WriteDone() once it is written (or dropped).
        std::function<void(pb::Frame&&)> deliver;
        // A request failed; the owner reports it and calls WriteDone() afterwards.
        std::function<void(const ApiStatus&, std::uint64_t update_id)> failed;
        // EndInput() was called and every frame is written (optional).
        std::function<void()> idle;
    };
    struct Options {
        bool still_frames = true;  // false for slice panes: every request is final
        Clock::duration still_delay = std::chrono::milliseconds(150);
        Clock::duration min_interval = std::chrono::milliseconds(16);
        double progressive_still_ms = -1;  // negative: stills in one pass
        double link_target_fps = 0;        // 0: frames are never fitted to the link
    };

    static std::shared_ptr<ViewScheduler> Create(DaemonContext& core, Options options, Hooks hooks);
    static Options OptionsFor(const Config& c, bool still_frames);

    void Update(ViewRequest request);
    void EndInput();
    void WriteDone(std::optional<LinkSample> link = std::nullopt);
    // After Close returns no hook runs any more (hooks running on other threads are waited for).
    void Close();

    ViewScheduler(DaemonContext& core, Options options, Hooks hooks);

  private:
    struct Action {
        enum Kind { kNone, kRender, kIdle } kind = kNone;
        ViewRequest request;
        Quality quality = Quality::kStill;
        bool preview = false;                 // a still's first pass
        std::shared_ptr<CancelToken> cancel;  // still passes: cancelled by a newer update
    };
    Action PumpLocked();
    bool WantsPreviewLocked() const;
    void Run(Action a);
    void ArmLocked(Clock::time_point at);
    void Render(ViewRequest request, Quality quality, bool preview,
                std::shared_ptr<CancelToken> cancel);
    // The next interactive frame's rung of the ladder, with the link as measured.
    LinkFit FitLocked() const;
    void MeasureLinkLocked(Clock::time_point now, const LinkSample& link);
    template <typename F>
    void CallHook(std::unique_lock<std::mutex>& lock, F&& f);

    DaemonContext& core_;
    const Options options_;
    Hooks hooks_;
    boost::asio::steady_timer timer_;

    std::mutex mutex_;
    std::condition_variable hooks_done_;
    int hooks_running_ = 0;
    bool closed_ = false;
    bool busy_ = false;
    bool input_ended_ = false;
    bool idle_called_ = false;
    std::optional<ViewRequest> pending_;
    std::optional<ViewRequest> last_;  // the last scene rendered (for the still frame)
    bool still_sent_ = true;
    bool preview_sent_ = false;                      // the last scene's first still pass
    double last_interactive_ms_ = 0;                 // render time of the last interactive frame
    std::shared_ptr<CancelToken> in_flight_cancel_;  // the still pass rendering now
    Clock::time_point last_update_{};
    Clock::time_point next_start_{};
    std::optional<Clock::time_point> timer_at_;
    // The link: the last interactive frame written (its size, whether its WriteDone is still to
    // be measured), the previous sample, the rung of the ladder, and the rate at which the socket
    // emptied while it held bytes (EWMA, bytes/s; 0: unknown).
    bool measure_next_write_ = false;
    std::size_t last_frame_bytes_ = 0;
    std::optional<Clock::time_point> prev_at_;
    double prev_delivered_ = 0;
    std::uint64_t prev_queued_ = 0;
    int link_level_ = 0;
    int link_calm_ = 0;  // frames in a row with the socket nearly empty
    double link_bytes_per_s_ = 0;
    bool link_limited_ = false;  // the last sample found the link holding frames back
    // The moving frames' H.264 stream: used by one render at a time (busy_), never under mutex_.
    H264Stream video_;
};

}  // namespace surlens::server
