// State shared by the HTTP side (Beast's chat-multi layout: listener -> http_session ->
// websocket_session, all holding this): the core, the TLS context, the live WebSocket sessions
// (closed on shutdown) and the small JSON/text endpoints.
#pragma once

#include <boost/asio/ssl/context.hpp>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "server/core.h"

namespace surlens::server {

// What SharedState needs of a WebSocket session, whatever its stream type.
class WsSessionBase : public std::enable_shared_from_this<WsSessionBase> {
  public:
    virtual ~WsSessionBase() = default;
    // Sends a going-away close (thread-safe; the session ends on its own strand).
    virtual void CloseForShutdown() = 0;
};

class SharedState {
  public:
    SharedState(Core& core, boost::asio::ssl::context* tls) : core_(core), tls_(tls) {}

    Core& core() { return core_; }
    boost::asio::ssl::context* tls() { return tls_; }

    void Join(WsSessionBase* s);
    void Leave(WsSessionBase* s);
    std::size_t Sessions() const;
    void CloseAll();

    // Whether a WebSocket handshake's Origin may connect: absent (non-browser clients), the
    // daemon's own host (the Host header), or one of --allow-origin ("*" allows any).
    bool OriginAllowed(std::string_view origin, std::string_view host) const;

    std::string HealthJson() const;  // {"status":"ok","backend":...,"volumes":N,...}
    std::string MetricsText() const;

  private:
    Core& core_;
    boost::asio::ssl::context* tls_;
    mutable std::mutex mutex_;
    std::unordered_map<WsSessionBase*, std::weak_ptr<WsSessionBase>> sessions_;
};

}  // namespace surlens::server
