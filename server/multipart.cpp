#include "server/multipart.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <stdexcept>

namespace surlens::server {

namespace {

constexpr std::size_t kMaxHeaderBytes = 8192;
constexpr std::size_t kMaxHeaderLines = 64;
constexpr std::size_t kMaxPaddingBytes = 1024;  // transport padding after a delimiter

std::string Lower(std::string_view s) {
    std::string out(s);
    for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return out;
}

std::string_view Trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
    return s;
}

// RFC 2046 bchars.
bool BoundaryChar(char c) {
    return std::isalnum(static_cast<unsigned char>(c)) ||
           std::string_view("'()+_,-./:=? ").find(c) != std::string_view::npos;
}

}  // namespace

std::optional<std::string> MultipartBoundary(std::string_view content_type) {
    if (Lower(Trim(content_type.substr(0, 10))) != "multipart/") return std::nullopt;
    // Parameters: ; name=value or ; name="value", the boundary's value case kept.
    std::size_t pos = content_type.find(';');
    while (pos != std::string_view::npos) {
        ++pos;
        while (pos < content_type.size() && (content_type[pos] == ' ' || content_type[pos] == '\t'))
            ++pos;
        const std::size_t eq = content_type.find('=', pos);
        if (eq == std::string_view::npos) return std::nullopt;
        const std::string name = Lower(Trim(content_type.substr(pos, eq - pos)));
        std::size_t v = eq + 1;
        std::string value;
        if (v < content_type.size() && content_type[v] == '"') {
            ++v;
            while (v < content_type.size() && content_type[v] != '"') {
                if (content_type[v] == '\\' && v + 1 < content_type.size()) ++v;
                value += content_type[v++];
            }
            if (v >= content_type.size()) return std::nullopt;  // unterminated quote
            ++v;
            pos = content_type.find(';', v);
        } else {
            const std::size_t end = content_type.find(';', v);
            value = std::string(Trim(content_type.substr(
                v, end == std::string_view::npos ? std::string_view::npos : end - v)));
            pos = end;
        }
        if (name == "boundary") {
            if (value.empty() || value.size() > 70 || value.back() == ' ' ||
                !std::all_of(value.begin(), value.end(), BoundaryChar)) {
                return std::nullopt;
            }
            return value;
        }
    }
    return std::nullopt;
}

MultipartParser::MultipartParser(std::string boundary, Callbacks callbacks)
    : delimiter_("\r\n--" + std::move(boundary)), cb_(std::move(callbacks)) {
    // The first delimiter may open the body without a CRLF before it: pretend there was one.
    buf_ = "\r\n";
}

void MultipartParser::Feed(const char* data, std::size_t n) {
    if (state_ == State::kEpilogue) return;  // the epilogue is ignored
    buf_.append(data, n);
    Run();
}

void MultipartParser::Run() {
    std::size_t pos = 0;
    const std::string_view b(buf_);
    for (;;) {
        const std::size_t avail = b.size() - pos;
        if (state_ == State::kPreamble) {
            const std::size_t at = b.find(delimiter_, pos);
            if (at == std::string_view::npos) {
                // Keep what could be the start of a delimiter.
                if (avail > delimiter_.size()) pos = b.size() - (delimiter_.size() - 1);
                if (pos > (1u << 20) && parts_ == 0) {
                    throw std::runtime_error("no multipart boundary in the first MiB of the body");
                }
                break;
            }
            pos = at + delimiter_.size();
            state_ = State::kAfterDelimiter;
        } else if (state_ == State::kAfterDelimiter) {
            if (avail < 2) break;
            if (b.compare(pos, 2, "--") == 0) {
                state_ = State::kEpilogue;
                pos = b.size();
                break;
            }
            const std::size_t eol = b.find("\r\n", pos);
            if (eol == std::string_view::npos) {
                if (avail > kMaxPaddingBytes)
                    throw std::runtime_error("a multipart delimiter line is malformed");
                break;
            }
            for (std::size_t i = pos; i < eol; ++i) {
                if (b[i] != ' ' && b[i] != '\t') {
                    throw std::runtime_error("a multipart delimiter line is malformed");
                }
            }
            pos = eol + 2;
            state_ = State::kHeaders;
        } else if (state_ == State::kHeaders) {
            if (avail < 2) break;
            std::size_t end;
            std::size_t skip;
            if (b.compare(pos, 2, "\r\n") == 0) {  // no headers
                end = pos;
                skip = 2;
            } else {
                end = b.find("\r\n\r\n", pos);
                skip = 4;
                if (end == std::string_view::npos) {
                    if (avail > kMaxHeaderBytes) {
                        throw std::runtime_error("a multipart part's headers exceed 8 KiB");
                    }
                    break;
                }
            }
            if (end - pos > kMaxHeaderBytes) {
                throw std::runtime_error("a multipart part's headers exceed 8 KiB");
            }
            ParseHeaders(b.substr(pos, end - pos));
            pos = end + skip;
            state_ = State::kBody;
            part_bytes_ = 0;
            ++parts_;
            if (cb_.begin) cb_.begin(part_);
        } else if (state_ == State::kBody) {
            if (part_.content_length) {
                // Known length: pass the bytes through without looking at them, then expect the
                // delimiter exactly there.
                const std::uint64_t left = *part_.content_length - part_bytes_;
                const std::size_t take =
                    static_cast<std::size_t>(std::min<std::uint64_t>(left, avail));
                if (take > 0) {
                    if (cb_.data) cb_.data(b.data() + pos, take);
                    part_bytes_ += take;
                    body_bytes_ += take;
                    pos += take;
                }
                if (part_bytes_ < *part_.content_length) break;
                if (b.size() - pos < delimiter_.size()) break;
                if (b.compare(pos, delimiter_.size(), delimiter_) != 0) {
                    throw std::runtime_error(
                        "part " + std::to_string(parts_) +
                        " of the multipart body is longer than its Content-Length of " +
                        std::to_string(*part_.content_length) + " bytes");
                }
                pos += delimiter_.size();
                EndPart();
            } else {
                const std::size_t at = b.find(delimiter_, pos);
                const std::size_t safe = at != std::string_view::npos
                                             ? at
                                             : (b.size() > pos + delimiter_.size() - 1
                                                    ? b.size() - (delimiter_.size() - 1)
                                                    : pos);
                if (safe > pos) {
                    if (cb_.data) cb_.data(b.data() + pos, safe - pos);
                    part_bytes_ += safe - pos;
                    body_bytes_ += safe - pos;
                    pos = safe;
                }
                if (at == std::string_view::npos) break;
                pos = at + delimiter_.size();
                EndPart();
            }
        } else {
            pos = b.size();
            break;
        }
    }
    buf_.erase(0, pos);
}

void MultipartParser::ParseHeaders(std::string_view block) {
    part_ = Part{};
    std::size_t lines = 0;
    while (!block.empty()) {
        const std::size_t eol = block.find("\r\n");
        const std::string_view line = block.substr(0, eol);
        block = eol == std::string_view::npos ? std::string_view() : block.substr(eol + 2);
        if (line.empty()) continue;
        if (++lines > kMaxHeaderLines) {
            throw std::runtime_error("a multipart part has more than 64 header lines");
        }
        const std::size_t colon = line.find(':');
        if (colon == std::string_view::npos || colon == 0) {
            throw std::runtime_error("a multipart part has a malformed header line");
        }
        part_.headers[Lower(Trim(line.substr(0, colon)))] =
            std::string(Trim(line.substr(colon + 1)));
    }
    const auto cl = part_.headers.find("content-length");
    if (cl != part_.headers.end()) {
        std::uint64_t v = 0;
        const std::string& t = cl->second;
        const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
        if (t.empty() || r.ec != std::errc() || r.ptr != t.data() + t.size()) {
            throw std::runtime_error("a multipart part's Content-Length is not a number");
        }
        part_.content_length = v;
    }
}

void MultipartParser::EndPart() {
    if (part_.content_length && part_bytes_ != *part_.content_length) {
        throw std::runtime_error("part " + std::to_string(parts_) +
                                 " of the multipart body is shorter than its Content-Length");
    }
    state_ = State::kAfterDelimiter;
    if (cb_.end) cb_.end();
}

void MultipartParser::Finish() {
    if (state_ == State::kEpilogue) return;
    const std::uint64_t complete = state_ == State::kBody ? parts_ - 1 : parts_;
    throw std::runtime_error("the multipart body ended after " + std::to_string(complete) +
                             " complete part(s), before its closing boundary (the connection was "
                             "closed early)");
}

}  // namespace surlens::server
