#include "server/http_session.h"

#include <boost/asio/dispatch.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <filesystem>
#include <sstream>

#include "server/http_api.h"
#include "server/paths.h"
#include "server/resolve.h"
#include "server/websocket_session.h"

namespace surlens::server {

namespace fs = std::filesystem;
namespace websocket = beast::websocket;

namespace {

constexpr auto kReadTimeout = std::chrono::seconds(30);
constexpr auto kMeshWriteTimeout = std::chrono::minutes(5);  // a mesh may be hundreds of MB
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
        if (ec == http::error::body_limit || ec == http::error::header_limit) return SendTooLarge();
        return;  // timeout, reset, TLS failure: nothing to answer
    }
    auto& req = parser_->get();
    DaemonContext& core = state_->core();
    const std::string path = PathOf(req.target());

    if (websocket::is_upgrade(req)) {
        if (path == "/ws") return Upgrade();
        return Send(Text(req, http::status::not_found, "no WebSocket endpoint here; use /ws\n"));
    }
    if (path.rfind("/api/", 0) == 0) return Api(path);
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
    ServeStatic(path);
}

template <class Stream>
void HttpSession<Stream>::SendTooLarge() {
    http::request<http::string_body> dummy;
    dummy.version(11);
    dummy.keep_alive(false);
    // The start line is parsed by now (the limits apply to the fields and the body).
    if (PathOf(parser_->get().target()).rfind("/api/", 0) == 0) {
        auto res = Text(dummy, http::status::payload_too_large,
                        ErrorJson(state_->core().Count(
                            {grpc::StatusCode::RESOURCE_EXHAUSTED,
                             "the request is over " + std::to_string(kBodyLimit / 1024) +
                                 " KiB; API requests are small JSON objects."})) +
                            "\n",
                        "application/json");
        return Send(std::move(res));
    }
    Send(Text(dummy, http::status::payload_too_large, "request too large\n"));
}

namespace {

// The headers every static file's answer carries (also 304 and HEAD).
template <class Response>
void StaticHeaders(Response& res, const std::string& etag, bool keep_alive) {
    res.set(http::field::server, "surlens-server");
    res.set(http::field::etag, etag);
    res.set(http::field::cache_control, "no-cache");
    res.keep_alive(keep_alive);
}

}  // namespace

template <class Stream>
void HttpSession<Stream>::ServeStatic(const std::string& path) {
    auto& req = parser_->get();
    const auto file = ResolveWebPath(state_->core().config.web_root, path);
    if (!file) return Send(Text(req, http::status::not_found, "not found\n"));
    std::error_code fec;
    const auto size = fs::file_size(*file, fec);
    if (fec) return Send(Text(req, http::status::not_found, "not found\n"));
    const std::string etag = ETagOf(*file, size);
    if (req[http::field::if_none_match] == etag) {
        http::response<http::empty_body> res{http::status::not_modified, req.version()};
        StaticHeaders(res, etag, req.keep_alive());
        return Send(std::move(res));
    }
    const std::string type = MimeType(*file);
    if (req.method() == http::verb::head) {
        http::response<http::empty_body> res{http::status::ok, req.version()};
        StaticHeaders(res, etag, req.keep_alive());
        res.set(http::field::content_type, type);
        res.content_length(size);
        return Send(std::move(res));
    }
    http::file_body::value_type body;
    beast::error_code bec;
    body.open(file->c_str(), beast::file_mode::scan, bec);
    if (bec) return Send(Text(req, http::status::not_found, "not found\n"));
    const auto body_size = body.size();
    http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                        std::make_tuple(http::status::ok, req.version())};
    StaticHeaders(res, etag, req.keep_alive());
    res.set(http::field::content_type, type);
    res.set("X-Content-Type-Options", "nosniff");
    res.content_length(body_size);
    Send(std::move(res));
}

template <class Stream>
void HttpSession<Stream>::Upgrade() {
    http::request<http::string_body> req = parser_->release();
    if (!state_->OriginAllowed(req[http::field::origin])) {
        state_->core().metrics.Error("PERMISSION_DENIED");
        auto res = Text(req, http::status::forbidden,
                        "WebSocket origin not allowed; the daemon's operator can add it with "
                        "--allow-origin\n");
        res.keep_alive(false);
        return Send(std::move(res));
    }
    const bool authed = state_->core().TokenOk(req[http::field::authorization]);
    beast::error_code rec;
    const auto remote = beast::get_lowest_layer(stream_).socket().remote_endpoint(rec);
    std::string address = rec ? "" : ClientAddressKey(remote.address().to_string());
    beast::get_lowest_layer(stream_).expires_never();  // the WebSocket has its own timeouts
    std::make_shared<WebSocketSession<Stream>>(std::move(stream_), state_)
        ->Run(std::move(req), authed, std::move(address));
}

template <class Stream>
void HttpSession<Stream>::SendApiError(http::status status, const ApiStatus& s) {
    auto res = Text(parser_->get(), status, ErrorJson(s) + "\n", "application/json");
    if (status == http::status::unauthorized) res.set(http::field::www_authenticate, "Bearer");
    if (status == http::status::service_unavailable) res.set(http::field::retry_after, "5");
    if (status == http::status::method_not_allowed) res.set(http::field::allow, "POST");
    return Send(std::move(res));
}

template <class Stream>
void HttpSession<Stream>::Api(const std::string& path) {
    auto& req = parser_->get();
    DaemonContext& core = state_->core();
    const auto id = MeshRouteId(path);
    if (!id) {
        return SendApiError(http::status::not_found,
                            core.Count({grpc::StatusCode::NOT_FOUND,
                                        "no API route here; the daemon answers POST "
                                        "/api/v1/volumes/{id}/mesh."}));
    }
    if (req.method() != http::verb::post) {
        return SendApiError(http::status::method_not_allowed,
                            core.Count({grpc::StatusCode::INVALID_ARGUMENT,
                                        "use POST with an ExtractMeshRequest JSON body."}));
    }
    // The same rules as the WebSocket: a browser page of another origin may not use the daemon
    // unless --allow-origin names it (clients that send no Origin are not browsers).
    if (!state_->OriginAllowed(req[http::field::origin])) {
        return SendApiError(http::status::forbidden,
                            core.Count({grpc::StatusCode::PERMISSION_DENIED,
                                        "this page's origin may not use the daemon's API; the "
                                        "daemon's operator can add it with --allow-origin."}));
    }
    const std::string_view authorization = req[http::field::authorization];
    ApiStatus admit = core.Admit(authorization);
    if (!admit.ok()) {
        if (admit.code == grpc::StatusCode::UNAUTHENTICATED && authorization.empty()) {
            admit.message =
                "this daemon requires a token: send the header 'Authorization: Bearer <token>'.";
        }
        return SendApiError(HttpStatusOf(admit.code), core.Count(admit));
    }
    pb::ExtractMeshRequest mreq;
    std::string filename;
    try {
        mreq = ParseMeshRequest(req.body(), *id);
        CheckMeshRequest(mreq, core.store);  // no voxels: refused before it takes a slot
        const auto entry = core.store.Info(*id);
        filename = MeshFileName(*entry, mreq.iso_value(), MeshExtension(mreq.format()));
    } catch (...) {
        const ApiStatus s = core.Count(StatusOf(std::current_exception()));
        return SendApiError(HttpStatusOf(s.code), s);
    }
    // The connection waits (no read timeout) while a mesh worker runs the job; the answer comes
    // back to this session's strand.
    beast::get_lowest_layer(stream_).expires_never();
    auto self = this->shared_from_this();
    auto executor = stream_.get_executor();
    DaemonContext* c = &core;
    const bool queued =
        core.SubmitMesh([self, executor, c, mreq, filename](DaemonContext::MeshSlot& slot) {
            MeshFile file;
            ApiStatus status;
            try {
                file = RunMeshJob(*c, mreq, MeshApi::kHttp);
            } catch (...) {
                status = c->Count(StatusOf(std::current_exception()));
            }
            slot.Release();  // before the answer: a client may ask again as soon as it has it
            net::post(executor, [self, file = std::move(file), status, filename]() mutable {
                self->SendMesh(std::move(file), status, filename);
            });
        });
    if (!queued) {
        // Busy is worth a retry (503 + Retry-After), unlike a mesh over the limits (507).
        return SendApiError(http::status::service_unavailable, core.Count(MeshRefusal(core)));
    }
}

template <class Stream>
void HttpSession<Stream>::SendMesh(MeshFile file, const ApiStatus& status,
                                   const std::string& filename) {
    beast::get_lowest_layer(stream_).expires_after(kMeshWriteTimeout);
    if (!status.ok()) return SendApiError(HttpStatusOf(status.code), status);
    auto& req = parser_->get();
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(file.path.c_str(), beast::file_mode::scan, ec);
    file.Remove();  // the open file stays readable; nothing is left behind if the client goes
    if (ec) {
        return SendApiError(http::status::internal_server_error,
                            state_->core().Count({grpc::StatusCode::INTERNAL,
                                                  "the mesh file could not be read back on "
                                                  "the daemon."}));
    }
    const auto size = body.size();
    http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                        std::make_tuple(http::status::ok, req.version())};
    SetMeshHeaders(res.base(), file, filename);
    res.content_length(size);
    res.keep_alive(req.keep_alive());
    return Send(std::move(res));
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
