// A streaming parser of MIME multipart bodies (RFC 2046), as WADO-RS sends a series:
//     multipart/related; type="application/dicom"; boundary=B
// Bytes go in as they arrive from the socket, in pieces of any size; each part's headers and body
// come out through callbacks, the body in pieces, so that a part can be written straight to disk
// and the response is never held in memory. At most one delimiter's length of body bytes is kept
// back between calls (a delimiter may be split across two pieces).
//
// Checked: the delimiter lines, part headers (at most 64 header lines of 8 KiB together), a part's
// Content-Length against its body when given, and the close delimiter ("--B--"): Finish() fails
// when the body ended before it (a connection lost mid-series). Preamble and epilogue are ignored.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace surlens::server {

// The boundary parameter of a multipart Content-Type (quoted or not); nullopt when the type is not
// multipart/* or has no valid boundary (1..70 characters).
std::optional<std::string> MultipartBoundary(std::string_view content_type);

class MultipartParser {
  public:
    struct Part {
        std::map<std::string, std::string> headers;  // lower-case names, trimmed values
        std::optional<std::uint64_t> content_length;
    };
    struct Callbacks {
        std::function<void(const Part&)> begin;                     // headers read
        std::function<void(const char* data, std::size_t n)> data;  // body bytes, in order
        std::function<void()> end;                                  // the part's body is complete
    };

    MultipartParser(std::string boundary, Callbacks callbacks);

    // Feeds the next bytes of the body. Throws std::runtime_error with a sentence on malformed
    // input; callbacks may throw too (the exception propagates, the parser is then unusable).
    void Feed(const char* data, std::size_t n);
    void Feed(std::string_view s) { Feed(s.data(), s.size()); }
    // The body has ended. Throws when the close delimiter was not seen (truncated body).
    void Finish();

    bool done() const { return state_ == State::kEpilogue; }
    std::uint64_t parts() const { return parts_; }
    std::uint64_t body_bytes() const { return body_bytes_; }  // of all parts

  private:
    enum class State { kPreamble, kAfterDelimiter, kHeaders, kBody, kEpilogue };
    void Run();
    void ParseHeaders(std::string_view block);
    void EndPart();

    std::string delimiter_;  // "\r\n--" + boundary
    Callbacks cb_;
    State state_ = State::kPreamble;
    std::string buf_;  // bytes not yet consumed
    Part part_;
    std::uint64_t part_bytes_ = 0;
    std::uint64_t parts_ = 0, body_bytes_ = 0;
};

}  // namespace surlens::server
