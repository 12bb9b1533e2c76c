// One mapping from everything a request can throw to an API status: surlens::Error codes,
// server-side refusals (authentication, limits, shutdown) and unexpected exceptions. gRPC handlers
// turn it into grpc::Status, the WebSocket session into an ErrorReply.
#pragma once

#include <grpcpp/support/status.h>

#include <cstddef>
#include <exception>
#include <string>
#include <string_view>

#include "renderer/error.h"

namespace surlens::server {

// A value the client sent, as an error message may echo it: at most `max_bytes` bytes (cut at a
// UTF-8 character boundary, then "..."), with control characters, NUL and invalid UTF-8 shown as
// '?'. Every echoed id, path, name or parser excerpt goes through this.
std::string Excerpt(std::string_view value, std::size_t max_bytes = 80);

// The longest message the daemon sends with an error (gRPC status, WebSocket error, HTTP JSON);
// longer ones are cut by BoundedMessage, a last line of defence behind Excerpt.
constexpr std::size_t kMaxErrorMessageBytes = 1024;
std::string BoundedMessage(std::string_view message);

struct ApiStatus {
    grpc::StatusCode code = grpc::StatusCode::OK;
    std::string message;

    bool ok() const { return code == grpc::StatusCode::OK; }
    grpc::Status ToGrpc() const { return grpc::Status(code, BoundedMessage(message)); }
};

// Thrown by server code for refusals that have no surlens::ErrorCode (UNAUTHENTICATED, ...).
class ApiError : public std::runtime_error {
  public:
    ApiError(grpc::StatusCode code, const std::string& message)
        : std::runtime_error(message), code_(code) {}
    grpc::StatusCode code() const { return code_; }

  private:
    grpc::StatusCode code_;
};

[[noreturn]] inline void Refuse(grpc::StatusCode code, const std::string& message) {
    throw ApiError(code, message);
}

grpc::StatusCode ToGrpcCode(ErrorCode code);
// "INVALID_ARGUMENT", "NOT_FOUND", ...
const char* StatusCodeName(grpc::StatusCode code);

// The status of an exception (call inside a catch block, or pass std::current_exception()).
// std::bad_alloc becomes RESOURCE_EXHAUSTED; anything unknown INTERNAL with a generic sentence.
ApiStatus StatusOf(std::exception_ptr e);

}  // namespace surlens::server
