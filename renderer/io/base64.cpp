// Base64 encoding and decoding: renderer/io/base64.h.
#include "renderer/io/base64.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <utility>

#include "renderer/error.h"

namespace surlens::io {

namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

// 0..63 for the alphabet, 64 for the '=' pad, -1 for anything else.
int Base64Value(unsigned char c) {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    if (c == '=') return 64;
    return -1;
}

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

}  // namespace

std::string Base64Encode(std::string_view in) {
    std::string out;
    out.reserve((in.size() + 2) / 3 * 4);
    for (std::size_t i = 0; i < in.size(); i += 3) {
        // A group of 1..3 bytes is 2..4 characters, padded with '=' to 4.
        const std::size_t n = std::min<std::size_t>(3, in.size() - i);
        unsigned v = 0;
        for (std::size_t k = 0; k < 3; ++k) {
            v = v << 8 | (k < n ? static_cast<unsigned char>(in[i + k]) : 0u);
        }
        for (std::size_t k = 0; k < 4; ++k) {
            out += k <= n ? kAlphabet[(v >> (18 - 6 * k)) & 63] : '=';
        }
    }
    return out;
}

std::vector<std::uint8_t> Base64Decode(std::string_view text, const std::string& name) {
    return Base64Reader(std::make_unique<MemoryChars>(text), name).ReadAll();
}

Base64Reader::Base64Reader(std::unique_ptr<CharSource> chars, const std::string& name)
    : chars_(std::move(chars)), name_(name) {}

void Base64Reader::Read(void* dst, std::size_t n) {
    auto* out = static_cast<std::uint8_t*>(dst);
    std::size_t done = 0;
    while (done < n) {
        if (have_ == used_) DecodeQuad(false);
        const std::size_t take = std::min<std::size_t>(n - done, have_ - used_);
        std::memcpy(out + done, bytes_ + used_, take);
        used_ += take;
        done += take;
    }
}

std::uint64_t Base64Reader::MaxRemaining() const {
    return (chunk_.size() + chars_->Remaining()) / 4 * 3 + (have_ - used_) + 3;
}

std::vector<std::uint8_t> Base64Reader::ReadAll() {
    std::vector<std::uint8_t> out;
    do {
        out.insert(out.end(), bytes_ + used_, bytes_ + have_);
        used_ = have_;
    } while (DecodeQuad(true));
    return out;
}

int Base64Reader::NextChar() {
    for (;;) {
        if (chunk_.empty()) {
            chunk_ = chars_->Next();
            if (chunk_.empty()) return -1;
        }
        const unsigned char c = static_cast<unsigned char>(chunk_.front());
        chunk_.remove_prefix(1);
        ++offset_;
        if (!IsSpace(static_cast<char>(c))) return c;
    }
}

bool Base64Reader::DecodeQuad(bool end_ok) {
    int v[4];
    for (int q = 0; q < 4; ++q) {
        const int c = NextChar();
        if (c < 0 && q == 0 && end_ok) return false;
        if (c < 0) Fail(ErrorCode::kInvalidArgument, name_ + ": the base64 data is truncated.");
        v[q] = Base64Value(static_cast<unsigned char>(c));
        if (v[q] < 0) {
            Fail(ErrorCode::kInvalidArgument,
                 name_ + ": the base64 data holds an invalid character (code " + std::to_string(c) +
                     ") near character " + std::to_string(offset_) + ", or it is truncated.");
        }
    }
    if (v[0] == 64 || v[1] == 64 || (v[2] == 64 && v[3] != 64)) {
        Fail(ErrorCode::kInvalidArgument,
             name_ + ": the base64 data is invalid (misplaced '=' padding near character " +
                 std::to_string(offset_) + ").");
    }
    const std::uint32_t bits =
        static_cast<std::uint32_t>(v[0]) << 18 | static_cast<std::uint32_t>(v[1]) << 12 |
        static_cast<std::uint32_t>(v[2] & 63) << 6 | static_cast<std::uint32_t>(v[3] & 63);
    bytes_[0] = static_cast<std::uint8_t>(bits >> 16);
    bytes_[1] = static_cast<std::uint8_t>(bits >> 8);
    bytes_[2] = static_cast<std::uint8_t>(bits);
    have_ = v[2] == 64 ? 1 : v[3] == 64 ? 2 : 3;
    used_ = 0;
    return true;
}

}  // namespace surlens::io
