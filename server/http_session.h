// One HTTP connection (plain or TLS): keep-alive GET/HEAD of the static web client, /healthz and
// /metrics; the JSON API under /api/v1 (http_api.h: POST .../volumes/{id}/mesh, run on a mesh
// worker while the connection waits); an upgrade on /ws becomes a WebSocketSession after the
// Origin check.
#pragma once

#include <boost/beast/http.hpp>
#include <memory>
#include <optional>

#include "server/errors.h"
#include "server/listener.h"
#include "server/mesh_job.h"

namespace surlens::server {

namespace http = beast::http;

template <class Stream>
class HttpSession : public std::enable_shared_from_this<HttpSession<Stream>> {
  public:
    HttpSession(Stream&& stream, std::shared_ptr<SharedState> state);
    void Run();

  private:
    void DoRead();
    void OnRead(beast::error_code ec, std::size_t bytes);
    template <class Body>
    void Send(http::response<Body>&& res);
    void OnWrite(bool keep_alive, beast::error_code ec, std::size_t bytes);
    void DoClose();
    void Upgrade();
    // 413 for a request over the header or body limit (JSON under /api/).
    void SendTooLarge();
    // A file of the viewer (--web-root): 304 on a matching ETag, HEAD, or the file.
    void ServeStatic(const std::string& path);
    void Api(const std::string& path);
    void SendApiError(http::status status, const ApiStatus& s);
    void SendMesh(MeshFile file, const ApiStatus& status, const std::string& filename);

    Stream stream_;
    beast::flat_buffer buffer_;
    std::shared_ptr<SharedState> state_;
    std::optional<http::request_parser<http::string_body>> parser_;
    std::shared_ptr<void> res_;  // the response being written
};

extern template class HttpSession<PlainStream>;
extern template class HttpSession<TlsStream>;

}  // namespace surlens::server
