// Errors that reach users: a code the server maps to gRPC/WebSocket statuses and one sentence a
// person can act on. Thrown by readers and renderers; never used for control flow in hot loops.
#pragma once

#include <stdexcept>
#include <string>

namespace surlens {

enum class ErrorCode {
    kInvalidArgument,    // the request or file is malformed
    kNotFound,           // no such file, volume or series
    kResourceExhausted,  // over a configured limit or out of memory
    kUnavailable,        // a backend or device is not available now
    kInternal,           // a bug or an unexpected failure of a library
};

const char* ErrorCodeName(ErrorCode code);

class Error : public std::runtime_error {
  public:
    Error(ErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
    ErrorCode code() const { return code_; }

  private:
    ErrorCode code_;
};

[[noreturn]] inline void Fail(ErrorCode code, const std::string& message) {
    throw Error(code, message);
}

}  // namespace surlens
