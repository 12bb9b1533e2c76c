#include "server/http_session.h"

#include <boost/asio/dispatch.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <filesystem>
#include <sstream>

#include "server/paths.h"
#include "server/websocket_session.h"

namespace surlens::server {

namespace fs = std::filesystem;
namespace websocket = beast::websocket;

namespace {

constexpr auto kReadTimeout = std::chrono::seconds(30);
constexpr std::uint64_t kBodyLimit = 64 * 1024;

template <class Request>
http::response<http::string_body> Text(const Request& req, http::status status, std::string body,
                                       const char* type = "text/plain; charset=utf-8") {
    http::response<http::string_body> res{status, req.version()};
    res.set(http::field::server, "surlens-server");
    res.set(http::field::content_type, type);
    res.set(http::field::cache_control, "no-store");
    res.set("X-Content-Type-Options", "nosniff");
    res.keep_alive(req.keep_alive());
    if (req.method() == http::verb::head) {
        res.content_length(body.size());
    } else {
        res.body() = std::move(body);
        res.prepare_payload();
    }
    return res;
}

std::string PathOf(std::string_view target) {
    const auto q = target.find_first_of("?#");
    return std::string(target.substr(0, q));
}

std::string ETagOf(const fs::path& p, std::uintmax_t size) {
    std::error_code ec;
    const auto t = fs::last_write_time(p, ec).time_since_epoch().count();
    std::ostringstream s;
    s << "\"" << std::hex << size << "-" << static_cast<unsigned long long>(t) << "\"";
    return s.str();
}

}  // namespace

template <class Stream>
HttpSession<Stream>::HttpSession(Stream&& stream, std::shared_ptr<SharedState> state)
    : stream_(std::move(stream)), state_(std::move(state)) {}

template <class Stream>
void HttpSession<Stream>::Run() {
    net::dispatch(stream_.get_executor(), [self = this->shared_from_this()] {
        if constexpr (std::is_same_v<Stream, TlsStream>) {
            beast::get_lowest_layer(self->stream_).expires_after(kReadTimeout);
            self->stream_.async_handshake(net::ssl::stream_base::server,
                                          [self](beast::error_code ec) {
                                              if (!ec) self->DoRead();
                                          });
        } else {
            self->DoRead();
        }
    });
}

template <class Stream>
void HttpSession<Stream>::DoRead() {
    parser_.emplace();
    parser_->body_limit(kBodyLimit);
    beast::get_lowest_layer(stream_).expires_after(kReadTimeout);
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&HttpSession::OnRead, this->shared_from_this()));
}

template <class Stream>
template <class Body>
void HttpSession<Stream>::Send(http::response<Body>&& res) {
    auto sp = std::make_shared<http::response<Body>>(std::move(res));
    res_ = sp;
    const bool keep_alive = sp->keep_alive();
    http::async_write(
        stream_, *sp,
        [self = this->shared_from_this(), keep_alive](beast::error_code ec, std::size_t bytes) {
            self->OnWrite(keep_alive, ec, bytes);
        });
}

template <class Stream>
void HttpSession<Stream>::OnRead(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) return DoClose();
    if (ec) {
        if (ec == http::error::body_limit || ec == http::error::header_limit) {
            http::request<http::string_body> dummy;
            dummy.version(11);
            dummy.keep_alive(false);
            return Send(Text(dummy, http::status::payload_too_large, "request too large\n"));
        }
        return;  // timeout, reset, TLS failure: nothing to answer
    }
    auto& req = parser_->get();
    Core& core = state_->core();
    const std::string path = PathOf(req.target());

    if (websocket::is_upgrade(req)) {
        if (path == "/ws") return Upgrade();
        return Send(Text(req, http::status::not_found, "no WebSocket endpoint here; use /ws\n"));
    }
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
        auto res = Text(req, http::status::method_not_allowed, "only GET and HEAD\n");
        res.set(http::field::allow, "GET, HEAD");
        return Send(std::move(res));
    }
    if (path == "/healthz") {
        const bool draining = core.draining;
        return Send(Text(req, draining ? http::status::service_unavailable : http::status::ok,
                         state_->HealthJson() + "\n", "application/json"));
    }
    if (path == "/metrics") {
        return Send(
            Text(req, http::status::ok, state_->MetricsText(), "text/plain; version=0.0.4"));
    }
    if (path == "/ws") {
        return Send(Text(req, http::status::upgrade_required, "connect with a WebSocket\n"));
    }

    const auto file = ResolveWebPath(core.config.web_root, path);
    if (!file) return Send(Text(req, http::status::not_found, "not found\n"));
    std::error_code fec;
    const auto size = fs::file_size(*file, fec);
    if (fec) return Send(Text(req, http::status::not_found, "not found\n"));
    const std::string etag = ETagOf(*file, size);
    if (req[http::field::if_none_match] == etag) {
        http::response<http::empty_body> res{http::status::not_modified, req.version()};
        res.set(http::field::server, "surlens-server");
        res.set(http::field::etag, etag);
        res.set(http::field::cache_control, "no-cache");
        res.keep_alive(req.keep_alive());
        return Send(std::move(res));
    }
    const std::string type = MimeType(*file);
    if (req.method() == http::verb::head) {
        http::response<http::empty_body> res{http::status::ok, req.version()};
        res.set(http::field::server, "surlens-server");
        res.set(http::field::content_type, type);
        res.set(http::field::etag, etag);
        res.set(http::field::cache_control, "no-cache");
        res.content_length(size);
        res.keep_alive(req.keep_alive());
        return Send(std::move(res));
    }
    http::file_body::value_type body;
    beast::error_code bec;
    body.open(file->c_str(), beast::file_mode::scan, bec);
    if (bec) return Send(Text(req, http::status::not_found, "not found\n"));
    const auto body_size = body.size();
    http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                        std::make_tuple(http::status::ok, req.version())};
    res.set(http::field::server, "surlens-server");
    res.set(http::field::content_type, type);
    res.set(http::field::etag, etag);
    res.set(http::field::cache_control, "no-cache");
    res.set("X-Content-Type-Options", "nosniff");
    res.content_length(body_size);
    res.keep_alive(req.keep_alive());
    return Send(std::move(res));
}

template <class Stream>
void HttpSession<Stream>::Upgrade() {
    http::request<http::string_body> req = parser_->release();
    const std::string origin(req[http::field::origin]);
    const std::string host(req[http::field::host]);
    if (!state_->OriginAllowed(origin, host)) {
        state_->core().metrics.Error("PERMISSION_DENIED");
        auto res = Text(req, http::status::forbidden,
                        "WebSocket origin not allowed; the daemon's operator can add it with "
                        "--allow-origin\n");
        res.keep_alive(false);
        return Send(std::move(res));
    }
    const bool authed = state_->core().TokenOk(req[http::field::authorization]);
    beast::get_lowest_layer(stream_).expires_never();  // the WebSocket has its own timeouts
    std::make_shared<WebSocketSession<Stream>>(std::move(stream_), state_)
        ->Run(std::move(req), authed);
}

template <class Stream>
void HttpSession<Stream>::OnWrite(bool keep_alive, beast::error_code ec, std::size_t bytes) {
    res_.reset();
    if (ec) return;
    state_->core().metrics.BytesSent(bytes);
    if (!keep_alive) return DoClose();
    DoRead();
}

template <class Stream>
void HttpSession<Stream>::DoClose() {
    if constexpr (std::is_same_v<Stream, TlsStream>) {
        beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(5));
        stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {});
    } else {
        beast::error_code ec;
        stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    }
}

template class HttpSession<PlainStream>;
template class HttpSession<TlsStream>;

}  // namespace surlens::server
