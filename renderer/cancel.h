// Cooperative cancellation of a render in flight. A caller that may want to abandon a long render
// (a still frame the view has already moved away from) makes a CancelToken current on its thread
// for the duration of the Render call (CancelScope); a backend that renders in many pieces checks
// it between pieces and throws RenderCancelled. The CPU backend checks between 16x16 tiles; the
// CUDA backend's frames take milliseconds and ignore it. Without a scope nothing is cancelled.
#pragma once

#include <atomic>
#include <stdexcept>

namespace surlens {

class CancelToken {
  public:
    void Cancel() { cancelled_.store(true, std::memory_order_relaxed); }
    bool cancelled() const { return cancelled_.load(std::memory_order_relaxed); }

  private:
    std::atomic<bool> cancelled_{false};
};

// Thrown by a backend that stopped because its current token was cancelled. Not an Error: it
// never reaches a user, the caller that cancelled expects it.
class RenderCancelled : public std::runtime_error {
  public:
    RenderCancelled() : std::runtime_error("render cancelled") {}
};

namespace detail {
inline thread_local const CancelToken* tl_cancel_token = nullptr;
}  // namespace detail

// The token of the render this thread runs now (nullptr: none).
inline const CancelToken* CurrentCancelToken() { return detail::tl_cancel_token; }

// Makes `token` current on this thread until the scope ends (scopes nest).
class CancelScope {
  public:
    explicit CancelScope(const CancelToken* token) : previous_(detail::tl_cancel_token) {
        detail::tl_cancel_token = token;
    }
    ~CancelScope() { detail::tl_cancel_token = previous_; }
    CancelScope(const CancelScope&) = delete;
    CancelScope& operator=(const CancelScope&) = delete;

  private:
    const CancelToken* previous_;
};

}  // namespace surlens
