// Base64 (RFC 4648: the standard alphabet with '+' and '/', '=' padding). The encoder writes one
// run without line breaks (HTTP Basic credentials); the decoders read what VTK XML files hold
// (renderer/io/vti.cpp): white space (space, tab, CR, LF) anywhere is skipped, and a padded quad
// may be followed by another run (VTK writes a compression header and its blocks as two runs).
// Decoding errors throw surlens::Error kInvalidArgument, naming the data's source:
//   "NAME: the base64 data is truncated."
//   "NAME: the base64 data holds an invalid character (code C) near character N, or it is
//    truncated."
//   "NAME: the base64 data is invalid (misplaced '=' padding near character N)."
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace surlens::io {

// `bytes` as base64, padded with '=' to a multiple of 4 characters.
std::string Base64Encode(std::string_view bytes);

// All of `text` decoded; `name` starts the error messages.
std::vector<std::uint8_t> Base64Decode(std::string_view text, const std::string& name);

// Characters for a Base64Reader, in chunks.
class CharSource {
  public:
    virtual ~CharSource() = default;
    virtual std::string_view Next() = 0;          // empty at the end
    virtual std::uint64_t Remaining() const = 0;  // characters not yet returned by Next()
};

// Characters held elsewhere in memory, as one chunk.
class MemoryChars final : public CharSource {
  public:
    explicit MemoryChars(std::string_view s) : s_(s) {}
    std::string_view Next() override {
        const std::string_view out = s_;
        s_ = {};
        return out;
    }
    std::uint64_t Remaining() const override { return s_.size(); }

  private:
    std::string_view s_;
};

// Decodes base64 from `chars` as the bytes are asked for (a data array in a file is never held
// as text). `name` is kept by reference: it must outlive the reader.
class Base64Reader {
  public:
    Base64Reader(std::unique_ptr<CharSource> chars, const std::string& name);

    // Reads exactly n bytes or throws.
    void Read(void* dst, std::size_t n);
    // An upper bound of the bytes still available (for checks before allocating).
    std::uint64_t MaxRemaining() const;
    // Every byte left, to the end of the characters.
    std::vector<std::uint8_t> ReadAll();

  private:
    int NextChar();
    // Decodes the next quad into bytes_; false at the end of the characters when `end_ok`.
    bool DecodeQuad(bool end_ok);

    std::unique_ptr<CharSource> chars_;
    const std::string& name_;
    std::string_view chunk_;
    std::uint64_t offset_ = 0;
    std::uint8_t bytes_[3] = {0, 0, 0};
    std::size_t have_ = 0;
    std::size_t used_ = 0;
};

}  // namespace surlens::io
