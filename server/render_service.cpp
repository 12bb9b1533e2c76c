// RenderService: one frame (Render) and the interactive stream (Stream).
#include <atomic>

#include "server/frames.h"
#include "server/grpc_util.h"
#include "server/resolve.h"
#include "server/services.h"
#include "server/view_scheduler.h"

namespace surlens::server {

namespace {

// Scene updates in, frames out, with ViewScheduler's latest-wins semantics. A bad update ends the
// stream with its status (gRPC has no side channel for per-update errors); the client ending its
// writes gets the pending scene as a final still frame, then OK.
class StreamReactor final : public grpc::ServerBidiReactor<pb::SceneUpdate, pb::Frame> {
  public:
    StreamReactor(DaemonContext& core, grpc::CallbackServerContext* ctx) : core_(core) {
        ApiStatus s = AdmitCall(core_, ctx);
        if (s.ok()) {
            try {
                slot_ = core_.AcquireSession(PeerAddress(ctx));
            } catch (...) {
                s = core_.Count(StatusOf(std::current_exception()));
            }
        }
        if (!s.ok()) {
            FinishOnce(s);
            return;
        }
        ViewScheduler::Hooks hooks;
        hooks.deliver = [this](pb::Frame&& f) {
            out_ = std::move(f);
            out_.set_sequence(++sequence_);
            StartWrite(&out_);
        };
        hooks.failed = [this](const ApiStatus& st, std::uint64_t) { FinishOnce(st); };
        hooks.idle = [this] { FinishOnce({}); };
        scheduler_ = ViewScheduler::Create(
            core_, ViewScheduler::OptionsFor(core_.config, /*still_frames=*/true),
            std::move(hooks));
        StartRead(&in_);
    }

    void OnReadDone(bool ok) override {
        if (!ok) {
            scheduler_->EndInput();  // half-close (or cancel, which OnCancel handles)
            return;
        }
        try {
            CheckScene(in_.scene(), core_.store, core_.limits);
        } catch (...) {
            scheduler_->Close();
            FinishOnce(core_.Count(StatusOf(std::current_exception())));
            return;
        }
        ViewRequest r;
        r.update_id = in_.update_id();
        r.scene = std::make_shared<const pb::Scene>(std::move(*in_.mutable_scene()));
        scheduler_->Update(std::move(r));
        StartRead(&in_);
    }

    void OnWriteDone(bool ok) override {
        if (ok) {
            core_.metrics.BytesSent(out_.ByteSizeLong());
            scheduler_->WriteDone();
        } else {
            scheduler_->Close();
            FinishOnce({grpc::StatusCode::CANCELLED, "the client went away."});
        }
    }

    void OnCancel() override {
        if (scheduler_) scheduler_->Close();
        FinishOnce({grpc::StatusCode::CANCELLED, "cancelled by the client."});
    }

    void OnDone() override {
        if (scheduler_) scheduler_->Close();
        delete this;
    }

  private:
    void FinishOnce(const ApiStatus& s) {
        if (finished_.exchange(true)) return;
        slot_.Release();  // before the client can see the end, so it may open the next session
        Finish(s.ToGrpc());
    }

    DaemonContext& core_;
    DaemonContext::SessionSlot slot_;
    std::shared_ptr<ViewScheduler> scheduler_;
    pb::SceneUpdate in_;
    pb::Frame out_;
    std::uint64_t sequence_ = 0;
    std::atomic<bool> finished_{false};
};

}  // namespace

grpc::ServerUnaryReactor* RenderServiceImpl::RoiStats(grpc::CallbackServerContext* ctx,
                                                      const pb::RoiStatsRequest* req,
                                                      pb::RoiStatsReply* resp) {
    return UnaryOnJobPool(core_, ctx, [this, req, resp] {
        CheckRoiStats(*req, core_.store);
        *resp = RoiStatsReplyFor(*req, *core_.store.Get(req->volume_id()));
    });
}

grpc::ServerUnaryReactor* RenderServiceImpl::Pick(grpc::CallbackServerContext* ctx,
                                                  const pb::PickRequest* req, pb::PickReply* resp) {
    // One ray on the host, after the volume is in memory: on the job pool like a probe.
    return UnaryOnJobPool(core_, ctx, [this, req, resp] { *resp = PickScene(core_, *req); });
}

grpc::ServerUnaryReactor* RenderServiceImpl::Render(grpc::CallbackServerContext* ctx,
                                                    const pb::RenderRequest* req, pb::Frame* resp) {
    auto* reactor = ctx->DefaultReactor();
    const auto received = Clock::now();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    try {
        CheckScene(req->scene(), core_.store, core_.limits);
    } catch (...) {
        FinishWithCurrentException(core_, reactor);
        return reactor;
    }
    const bool large = core_.LargeFrame(req->scene().width(), req->scene().height());
    const bool queued = core_.render_pool.Submit(
        [this, reactor, req, resp, received] {
            try {
                const Quality q = FromProto(req->scene().settings().quality());
                *resp = RenderSceneFrame(core_, req->scene(), q, 0, received);
                resp->set_sequence(1);
                core_.metrics.BytesSent(resp->ByteSizeLong());
                reactor->Finish(grpc::Status::OK);
            } catch (...) {
                FinishWithCurrentException(core_, reactor);
            }
        },
        large);
    if (!queued) {
        reactor->Finish(core_
                            .Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                                    "the daemon's render queue is full; retry shortly."})
                            .ToGrpc());
    }
    return reactor;
}

grpc::ServerBidiReactor<pb::SceneUpdate, pb::Frame>* RenderServiceImpl::Stream(
    grpc::CallbackServerContext* ctx) {
    return new StreamReactor(core_, ctx);
}

}  // namespace surlens::server
