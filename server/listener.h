// Accepts TCP connections on the HTTP port and starts an HttpSession on each (TLS when the shared
// state has a context), each on its own strand.
#pragma once

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <memory>

#include "server/shared_state.h"

namespace surlens::server {

namespace beast = boost::beast;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

class Listener : public std::enable_shared_from_this<Listener> {
  public:
    // Binds and listens; throws std::runtime_error with a sentence naming the address when the
    // port is taken or the address is not local.
    Listener(net::io_context& ioc, const tcp::endpoint& endpoint,
             std::shared_ptr<SharedState> state);

    unsigned short Port() const { return port_; }
    void Run();
    void Stop();  // closes the acceptor (thread-safe)

  private:
    void DoAccept();
    void OnAccept(beast::error_code ec, tcp::socket socket);

    net::io_context& ioc_;
    tcp::acceptor acceptor_;
    net::steady_timer backoff_;
    std::shared_ptr<SharedState> state_;
    unsigned short port_ = 0;
};

}  // namespace surlens::server
