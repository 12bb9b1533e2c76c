// State shared by the HTTP side (Beast's chat-multi layout: listener -> http_session ->
// websocket_session, all holding this): the core, the TLS context, the live WebSocket sessions
// (closed on shutdown) and the small JSON/text endpoints.
#pragma once

#include <boost/asio/ssl/context.hpp>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "server/daemon_context.h"

namespace surlens::server {

// What SharedState needs of a WebSocket session, whatever its stream type.
class WsSessionBase : public std::enable_shared_from_this<WsSessionBase> {
  public:
    virtual ~WsSessionBase() = default;
    // Sends a going-away close (thread-safe; the session ends on its own strand).
    virtual void CloseForShutdown() = 0;
    // Sends a ServerMessage JSON text the client did not ask for, if the session is authenticated
    // by the time its strand runs it (thread-safe).
    virtual void NotifyIfAuthenticated(std::shared_ptr<const std::string> json) = 0;
};

class SharedState {
  public:
    SharedState(DaemonContext& core, boost::asio::ssl::context* tls) : core_(core), tls_(tls) {}

    DaemonContext& core() { return core_; }
    boost::asio::ssl::context* tls() { return tls_; }

    void Join(WsSessionBase* s);
    void Leave(WsSessionBase* s);
    std::size_t Sessions() const;
    void CloseAll();
    // NotifyIfAuthenticated on every live session (e.g. ServerMessage.series_arrived).
    void NotifyAuthenticated(const std::string& json);

    // The origins the daemon serves itself, from the address it listens on and its bound HTTP
    // port, with its own scheme (https with TLS, else http): for a loopback or wildcard address,
    // localhost, 127.0.0.1 and [::1]; for a wildcard address, also every interface's address and
    // the machine's host name. Called once, before the listener accepts.
    void SetOwnOrigins(const std::string& listen_host, int http_port);

    // Whether a browser request's Origin (WebSocket handshake, /api) may use the daemon: absent
    // (non-browser clients), one of the daemon's own origins, or one of --allow-origin ("*"
    // allows any). Compared as scheme, host and port (default ports filled in); the request's
    // Host header plays no part (a DNS-rebinding page controls it).
    bool OriginAllowed(std::string_view origin) const;
    const std::vector<std::string>& OwnOrigins() const { return own_origins_; }

    std::string HealthJson() const;  // {"status":"ok","backend":...,"volumes":N,...}
    std::string MetricsText() const;

  private:
    DaemonContext& core_;
    boost::asio::ssl::context* tls_;
    std::vector<std::string> own_origins_;      // normalised: scheme://host:port
    std::vector<std::string> allowed_origins_;  // --allow-origin, normalised where possible
    bool any_origin_ = false;                   // --allow-origin '*'
    mutable std::mutex mutex_;
    std::unordered_map<WsSessionBase*, std::weak_ptr<WsSessionBase>> sessions_;
};

}  // namespace surlens::server
