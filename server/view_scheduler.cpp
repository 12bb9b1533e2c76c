#include "server/view_scheduler.h"

#include <algorithm>
#include <chrono>
#include <optional>

#include "server/frames.h"

namespace surlens::server {

namespace {
// Set while this thread runs one of a scheduler's hooks, so that a hook closing its own scheduler
// does not wait for itself.
thread_local int tl_in_hook = 0;

// The ladder of interactive frames on a slow link, cheapest last. From the first rung the frame is
// sent at its render size (interactive: half the viewport) instead of upscaled to the viewport,
// which the viewer does when it draws: a quarter of the pixels. Then lower JPEG quality, then a
// smaller render.
constexpr LinkFit kLinkLadder[] = {
    {100, 0}, {70, 0.5}, {55, 0.5}, {45, 0.4}, {40, 0.33}, {35, 0.25},
};
constexpr int kLinkLevels = static_cast<int>(sizeof kLinkLadder / sizeof kLinkLadder[0]);
// About how many times more bytes a frame has one rung up the ladder.
constexpr double kLinkRungBytes = 1.6;
// The shortest window the link's rate is measured over.
constexpr double kLinkWindowS = 0.1;
// Frames in a row with the socket nearly empty before stepping back up.
constexpr int kLinkCalmFrames = 3;
}  // namespace

ViewScheduler::ViewScheduler(DaemonContext& core, Options options, Hooks hooks)
    : core_(core),
      options_(options),
      hooks_(std::move(hooks)),
      timer_(core.io),
      video_(&core.metrics) {}

std::shared_ptr<ViewScheduler> ViewScheduler::Create(DaemonContext& core, Options options,
                                                     Hooks hooks) {
    return std::make_shared<ViewScheduler>(core, options, std::move(hooks));
}

ViewScheduler::Options ViewScheduler::OptionsFor(const Config& c, bool still_frames) {
    Options o;
    o.still_frames = still_frames;
    o.still_delay = std::chrono::milliseconds(c.still_delay_ms);
    o.min_interval = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1.0 / c.max_update_rate));
    o.progressive_still_ms = c.progressive_still_ms;
    o.link_target_fps = c.link_target_fps;
    return o;
}

void ViewScheduler::Update(ViewRequest request) {
    Action a;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        if (closed_ || input_ended_) return;
        core_.metrics.UpdateReceived();
        if (pending_) core_.metrics.UpdateCoalesced();
        // A still pass of a scene the view has left is not worth finishing.
        if (in_flight_cancel_) in_flight_cancel_->Cancel();
        pending_ = std::move(request);
        last_update_ = Clock::now();
        a = PumpLocked();
    }
    Run(std::move(a));
}

void ViewScheduler::EndInput() {
    Action a;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        if (closed_) return;
        input_ended_ = true;
        a = PumpLocked();
    }
    Run(std::move(a));
}

void ViewScheduler::WriteDone(std::optional<LinkSample> link) {
    Action a;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        busy_ = false;
        if (link && measure_next_write_) MeasureLinkLocked(Clock::now(), *link);
        measure_next_write_ = false;
        a = PumpLocked();
    }
    Run(std::move(a));
}

LinkFit ViewScheduler::FitLocked() const {
    LinkFit fit = kLinkLadder[link_level_];
    fit.link_mbit = link_limited_ ? link_bytes_per_s_ * 8e-6 : 0;
    return fit;
}

void ViewScheduler::MeasureLinkLocked(Clock::time_point now, const LinkSample& link) {
    if (options_.link_target_fps <= 0) return;
    const double delivered =
        static_cast<double>(link.written_total) - static_cast<double>(link.queued);
    // The rate over windows of at least kLinkWindowS that start with bytes in the socket: what
    // left it then is what the link carried (shorter windows see acknowledgements in bursts).
    const double window_s = prev_at_ ? std::chrono::duration<double>(now - *prev_at_).count() : 0.0;
    if (!prev_at_ || prev_queued_ == 0 || window_s >= kLinkWindowS) {
        if (prev_at_ && prev_queued_ > 0 && delivered > prev_delivered_) {
            const double carried = delivered - prev_delivered_;
            const double rate = carried / window_s;
            if (carried < static_cast<double>(prev_queued_)) {
                // The socket never ran dry in the window: the link was busy all along.
                link_bytes_per_s_ =
                    link_bytes_per_s_ > 0 ? 0.6 * link_bytes_per_s_ + 0.4 * rate : rate;
            } else {
                // It may have idled (no frame to send): the link carries at least this much.
                link_bytes_per_s_ = std::max(link_bytes_per_s_, rate);
            }
        }
        prev_at_ = now;
        prev_delivered_ = delivered;
        prev_queued_ = link.queued;
    }
    // How long the next frame would wait behind what the socket still holds, and how many bytes a
    // frame may have for the link to carry link_target_fps of them.
    const double budget = 1.0 / options_.link_target_fps;
    const auto queued = static_cast<double>(link.queued);
    const double frame = static_cast<double>(std::max<std::size_t>(last_frame_bytes_, 1));
    double wait = 0;
    if (link_bytes_per_s_ > 0) {
        wait = queued / link_bytes_per_s_;
    } else if (queued > 2 * frame) {
        wait = 2 * budget;  // no rate yet, but more than the frame just written is stuck
    }
    link_limited_ = wait > 0.25 * budget;
    if (!link_limited_) {
        // The socket empties faster than frames come: step back up after a few such frames.
        if (link_level_ > 0 && ++link_calm_ >= kLinkCalmFrames) {
            link_calm_ = 0;
            --link_level_;
        }
        return;
    }
    const double frame_budget = link_bytes_per_s_ > 0 ? link_bytes_per_s_ * budget : 0;
    if (frame > frame_budget || wait > 2 * budget) {
        // Frames larger than the link carries at the target rate, or a queue building up.
        link_calm_ = 0;
        link_level_ = std::min(link_level_ + 1, kLinkLevels - 1);
    } else if (frame * kLinkRungBytes < 0.9 * frame_budget && wait < budget) {
        // The next rung up would still fit.
        if (link_level_ > 0 && ++link_calm_ >= kLinkCalmFrames) {
            link_calm_ = 0;
            --link_level_;
        }
    } else {
        link_calm_ = 0;
    }
}

void ViewScheduler::Close() {
    std::unique_lock<std::mutex> lock(mutex_);
    closed_ = true;
    timer_.cancel();
    timer_at_.reset();
    if (tl_in_hook == 0) hooks_done_.wait(lock, [this] { return hooks_running_ == 0; });
}

ViewScheduler::Action ViewScheduler::PumpLocked() {
    Action a;
    if (closed_ || busy_) return a;
    const auto now = Clock::now();
    if (pending_) {
        if (!input_ended_ && now < next_start_) {
            ArmLocked(next_start_);  // over the update rate: coalesce until the slot opens
            return a;
        }
        const bool final = !options_.still_frames || input_ended_;
        a.kind = Action::kRender;
        a.request = std::move(*pending_);
        pending_.reset();
        a.quality = !final            ? Quality::kInteractive
                    : a.request.scene ? FinalQuality(*a.request.scene)
                                      : Quality::kStill;
        next_start_ = now + options_.min_interval;
        busy_ = true;
        if (options_.still_frames) {
            last_ = a.request;
            still_sent_ = final;
            preview_sent_ = false;
        }
        return a;
    }
    if (options_.still_frames && last_ && !still_sent_) {
        const auto due = last_update_ + options_.still_delay;
        if (input_ended_ || now >= due) {
            a.kind = Action::kRender;
            a.request = *last_;
            a.request.received = now;
            a.quality = a.request.scene ? FinalQuality(*a.request.scene) : Quality::kStill;
            if (!input_ended_ && !preview_sent_ && WantsPreviewLocked()) {
                a.preview = true;
                preview_sent_ = true;
            } else {
                still_sent_ = true;
            }
            a.cancel = std::make_shared<CancelToken>();
            in_flight_cancel_ = a.cancel;
            busy_ = true;
            return a;
        }
        ArmLocked(due);
        return a;
    }
    if (input_ended_ && !idle_called_) {
        idle_called_ = true;
        a.kind = Action::kIdle;
    }
    return a;
}

bool ViewScheduler::WantsPreviewLocked() const {
    return options_.progressive_still_ms >= 0 && last_ && last_->scene &&
           last_interactive_ms_ >= options_.progressive_still_ms;
}

void ViewScheduler::ArmLocked(Clock::time_point at) {
    if (timer_at_ && *timer_at_ == at) return;
    timer_at_ = at;
    timer_.expires_at(at);
    std::weak_ptr<ViewScheduler> weak = weak_from_this();
    timer_.async_wait([weak](const boost::system::error_code& ec) {
        if (ec) return;  // cancelled or re-armed
        auto self = weak.lock();
        if (!self) return;
        Action next;
        {
            std::unique_lock<std::mutex> lock(self->mutex_);
            self->timer_at_.reset();
            next = self->PumpLocked();
        }
        self->Run(std::move(next));
    });
}

template <typename F>
void ViewScheduler::CallHook(std::unique_lock<std::mutex>& lock, F&& f) {
    if (closed_) return;
    ++hooks_running_;
    lock.unlock();
    ++tl_in_hook;
    try {
        f();
    } catch (...) {
        --tl_in_hook;
        lock.lock();
        --hooks_running_;
        hooks_done_.notify_all();
        throw;
    }
    --tl_in_hook;
    lock.lock();
    --hooks_running_;
    hooks_done_.notify_all();
}

void ViewScheduler::Run(Action a) {
    if (a.kind == Action::kNone) return;
    if (a.kind == Action::kIdle) {
        std::unique_lock<std::mutex> lock(mutex_);
        if (hooks_.idle) CallHook(lock, [this] { hooks_.idle(); });
        return;
    }
    auto self = shared_from_this();
    const Quality q = a.quality;
    auto job = [self, request = a.request, q, preview = a.preview, cancel = a.cancel]() mutable {
        self->Render(std::move(request), q, preview, std::move(cancel));
    };
    const bool large =
        a.request.scene && core_.LargeFrame(a.request.scene->width(), a.request.scene->height());
    if (!core_.render_pool.Submit(std::move(job), large)) {
        const ApiStatus s = core_.Count(
            core_.draining ? ApiStatus{grpc::StatusCode::UNAVAILABLE,
                                       "the daemon is shutting down; no new frames."}
                           : ApiStatus{grpc::StatusCode::RESOURCE_EXHAUSTED,
                                       "the daemon's render queue is full; retry shortly."});
        std::unique_lock<std::mutex> lock(mutex_);
        if (in_flight_cancel_ == a.cancel) in_flight_cancel_.reset();
        CallHook(lock, [&] { hooks_.failed(s, a.request.update_id); });
    }
}

void ViewScheduler::Render(ViewRequest request, Quality quality, bool preview,
                           std::shared_ptr<CancelToken> cancel) {
    pb::Frame frame;
    ApiStatus error;
    bool cancelled = false;
    // A moving frame: the only kind fitted to the link, and the H.264 stream's.
    const bool moving = request.scene && quality == Quality::kInteractive && !preview;
    const bool fitted = moving && options_.link_target_fps > 0;
    LinkFit fit;
    if (fitted) {
        std::lock_guard<std::mutex> lock(mutex_);
        fit = FitLocked();
    }
    // While the view moves, its frames keep the interactive level and the link fit, and a
    // progressive still's first pass its interactive step: an error target
    // (RenderSettings.target_error) governs the refined still that ends the motion.
    std::optional<pb::Scene> untargeted;
    if (request.scene && (quality == Quality::kInteractive || preview) &&
        request.scene->settings().has_target_error()) {
        untargeted = *request.scene;
        untargeted->mutable_settings()->clear_target_error();
    }
    try {
        const CancelScope scope(cancel.get());
        frame = request.scene
                    ? RenderSceneFrame(core_, untargeted ? *untargeted : *request.scene, quality,
                                       request.update_id, request.received, preview,
                                       fitted ? &fit : nullptr, moving ? &video_ : nullptr)
                    : RenderSliceFrame(core_, *request.slice, request.update_id, request.received);
        // A moving frame in another format: the client's decoder starts again at a key frame.
        if (moving && frame.format() != pb::IMAGE_FORMAT_H264) video_.Reset();
    } catch (const RenderCancelled&) {
        cancelled = true;
    } catch (...) {
        error = core_.Count(StatusOf(std::current_exception()));
    }
    std::unique_lock<std::mutex> lock(mutex_);
    if (cancel && in_flight_cancel_ == cancel) in_flight_cancel_.reset();
    if (cancelled) {
        // Nothing to write: the update that cancelled it is pending and renders now.
        core_.metrics.StillCancelled();
        busy_ = false;
        Action next = PumpLocked();
        lock.unlock();
        Run(std::move(next));
        return;
    }
    if (error.ok() && request.scene && quality == Quality::kInteractive) {
        last_interactive_ms_ = frame.stats().render_ms();
    }
    if (!error.ok()) {
        // No still frame of a scene that cannot be rendered.
        if (last_ && last_->scene == request.scene && last_->slice == request.slice) {
            still_sent_ = true;
        }
        CallHook(lock, [&] { hooks_.failed(error, request.update_id); });
        return;
    }
    measure_next_write_ = fitted;
    if (fitted) last_frame_bytes_ = frame.image().size();
    CallHook(lock, [&] { hooks_.deliver(std::move(frame)); });
}

}  // namespace surlens::server
