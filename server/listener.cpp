#include "server/listener.h"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>

#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <iostream>
#include <stdexcept>

#include "server/http_session.h"

namespace surlens::server {

Listener::Listener(net::io_context& ioc, const tcp::endpoint& endpoint,
                   std::shared_ptr<SharedState> state)
    : ioc_(ioc),
      acceptor_(net::make_strand(ioc)),
      backoff_(acceptor_.get_executor()),
      state_(std::move(state)) {
    const std::string where =
        endpoint.address().to_string() + ":" + std::to_string(endpoint.port());
    beast::error_code ec;
    acceptor_.open(endpoint.protocol(), ec);
    if (!ec) acceptor_.set_option(net::socket_base::reuse_address(true), ec);
    if (!ec) acceptor_.bind(endpoint, ec);
    if (ec) {
        throw std::runtime_error("HTTP: cannot listen on " + where + ": " + ec.message() +
                                 (ec == net::error::address_in_use
                                      ? " (another program uses the port; pick another with "
                                        "--http-port)"
                                      : ""));
    }
    acceptor_.listen(net::socket_base::max_listen_connections, ec);
    if (ec) throw std::runtime_error("HTTP: cannot listen on " + where + ": " + ec.message());
    port_ = acceptor_.local_endpoint().port();
}

void Listener::Run() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] { self->DoAccept(); });
}

void Listener::Stop() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
        beast::error_code ec;
        self->acceptor_.close(ec);
    });
}

void Listener::DoAccept() {
    acceptor_.async_accept(net::make_strand(ioc_),
                           beast::bind_front_handler(&Listener::OnAccept, shared_from_this()));
}

void Listener::OnAccept(beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !acceptor_.is_open()) return;
    if (!ec) {
        // Interactive frames: no Nagle delay waiting for the client's delayed ACK (~40 ms).
        beast::error_code nd;
        socket.set_option(tcp::no_delay(true), nd);
        // A frame counts as written (and the next one may start) once the kernel holds at most
        // this much of it unsent, not once it sits in a send buffer that autotuning grows to
        // megabytes: over a slow link the daemon then renders at the link's pace, the newest
        // scene, instead of queueing seconds of old frames (docs/BENCHMARKS.md, slow links).
        const int lowat = state_->core().config.send_lowat_bytes;
        if (lowat > 0) {
            ::setsockopt(socket.native_handle(), IPPROTO_TCP, TCP_NOTSENT_LOWAT, &lowat,
                         sizeof lowat);
        }
        if (state_->tls()) {
            std::make_shared<HttpSession<TlsStream>>(TlsStream(std::move(socket), *state_->tls()),
                                                     state_)
                ->Run();
        } else {
            std::make_shared<HttpSession<PlainStream>>(PlainStream(std::move(socket)), state_)
                ->Run();
        }
    } else if (ec == net::error::no_descriptors || ec == net::error::no_buffer_space) {
        // Out of file descriptors: back off instead of spinning.
        std::cerr << "surlens-server: HTTP accept: " << ec.message() << "\n";
        backoff_.expires_after(std::chrono::milliseconds(200));
        backoff_.async_wait([self = shared_from_this()](beast::error_code) { self->DoAccept(); });
        return;
    }
    DoAccept();
}

}  // namespace surlens::server
