// Small pieces the gRPC services share: admission of a call (shutdown, token), error reporting
// and a server-streaming reactor that writes queued messages one at a time.
#pragma once

#include <grpcpp/grpcpp.h>

#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string_view>

#include "server/daemon_context.h"

namespace surlens::server {

// The call's "authorization" metadata ("" when absent).
std::string_view AuthorizationOf(const grpc::CallbackServerContext* ctx);

// The client's IP address without the port, from the peer string ("ipv4:127.0.0.1:5000" ->
// "127.0.0.1", "ipv6:[::1]:5000" -> "::1"); the peer string itself for other transports.
std::string PeerAddress(const grpc::CallbackServerContext* ctx);

// OK, or UNAVAILABLE (draining) / UNAUTHENTICATED (counted in /metrics).
ApiStatus AdmitCall(DaemonContext& core, const grpc::CallbackServerContext* ctx);

// Finishes a unary reactor with the status of the exception being handled (counted).
void FinishWithCurrentException(DaemonContext& core, grpc::ServerUnaryReactor* reactor);

// The answer when the job pool (loads, uploads, folder listings, PACS searches) is full.
extern const ApiStatus kJobQueueFull;

// A unary call whose work reads files or waits on a PACS, so it runs on the job pool: admits the
// call (AdmitCall), then runs `work()` there, which fills the response or throws, and finishes
// with OK or the exception's status; a full queue is kJobQueueFull (all counted in /metrics).
template <typename Work>
grpc::ServerUnaryReactor* UnaryOnJobPool(DaemonContext& core, grpc::CallbackServerContext* ctx,
                                         Work work) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus admitted = AdmitCall(core, ctx);
    if (!admitted.ok()) {
        reactor->Finish(admitted.ToGrpc());
        return reactor;
    }
    const bool queued = core.job_pool.Submit([&core, reactor, work = std::move(work)]() mutable {
        try {
            work();
            reactor->Finish(grpc::Status::OK);
        } catch (...) {
            FinishWithCurrentException(core, reactor);
        }
    });
    if (!queued) reactor->Finish(core.Count(kJobQueueFull).ToGrpc());
    return reactor;
}

// A server-streaming reactor that owns itself: a producer (a pool job) Push()es messages from any
// thread and ends with Close(status); the stream finishes once the producer has closed and every
// queued message is written. It is never finished (hence never deleted) before Close, so the
// producer may keep its pointer until then; after a cancellation or a broken stream, pushes are
// dropped. Deletes itself in OnDone.
template <typename T>
class QueuedWriter : public grpc::ServerWriteReactor<T> {
  public:
    explicit QueuedWriter(DaemonContext& core) : core_(core) {}

    void Push(T message) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (closed_ || dead_) return;
        queue_.push_back(std::move(message));
        if (!writing_) WriteNextLocked();
    }
    void Close(const ApiStatus& status) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (closed_) return;
        closed_ = true;
        if (!dead_) status_ = status.ok() ? status : core_.Count(status);
        if (!writing_) FinishLocked();
    }
    // True once the client cancelled or the stream broke: the producer may stop early.
    bool Dead() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return dead_;
    }

  protected:
    DaemonContext& core_;

  private:
    void WriteNextLocked() {
        current_ = std::move(queue_.front());
        queue_.pop_front();
        writing_ = true;
        this->StartWrite(&current_);
    }
    void FinishLocked() {
        if (finished_) return;
        finished_ = true;
        this->Finish(status_.ToGrpc());
    }
    void Die(const char* why) {
        dead_ = true;
        queue_.clear();
        status_ = {grpc::StatusCode::CANCELLED, why};
    }
    void OnWriteDone(bool ok) override {
        std::lock_guard<std::mutex> lock(mutex_);
        writing_ = false;
        if (ok) {
            core_.metrics.BytesSent(current_.ByteSizeLong());
        } else {
            Die("the client went away.");
        }
        if (!queue_.empty()) {
            WriteNextLocked();
        } else if (closed_) {
            FinishLocked();
        }
    }
    void OnCancel() override {
        std::lock_guard<std::mutex> lock(mutex_);
        Die("cancelled by the client.");
        if (closed_ && !writing_) FinishLocked();
    }
    void OnDone() override { delete this; }

    mutable std::mutex mutex_;
    std::deque<T> queue_;
    T current_;
    bool writing_ = false, closed_ = false, finished_ = false, dead_ = false;
    ApiStatus status_;
};

}  // namespace surlens::server
