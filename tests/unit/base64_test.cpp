// Base64 (renderer/io/base64.h): the encoder against RFC 4648's vectors, round trips through the
// decoder, the padding and white space VTK files hold, and the inputs the decoder refuses, each
// with its message.
#include "renderer/io/base64.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "renderer/error.h"

namespace surlens {
namespace {

using io::Base64Decode;
using io::Base64Encode;

std::string Decoded(std::string_view text) {
    const std::vector<std::uint8_t> bytes = Base64Decode(text, "t");
    return std::string(bytes.begin(), bytes.end());
}

// The decoder's error for `text`: code kInvalidArgument and a message holding every part.
void ExpectRefused(std::string_view text, const std::vector<std::string>& parts) {
    try {
        Base64Decode(text, "data.vti");
        ADD_FAILURE() << "decoded '" << text << "' without an error";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << text;
        for (const std::string& part : parts) {
            EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
                << "'" << text << "': " << e.what() << " lacks '" << part << "'";
        }
    }
}

// RFC 4648's vectors; the HTTP Basic credentials the DICOMweb client and the Orthanc tests send;
// every character of the alphabet ('+' and '/' included) and bytes with the high bit set.
struct Vector {
    std::string plain, encoded;
};
const std::vector<Vector>& Vectors() {
    static const std::vector<Vector> v = {
        {"", ""},
        {"f", "Zg=="},
        {"fo", "Zm8="},
        {"foo", "Zm9v"},
        {"foob", "Zm9vYg=="},
        {"fooba", "Zm9vYmE="},
        {"foobar", "Zm9vYmFy"},
        {"user:pa ss", "dXNlcjpwYSBzcw=="},
        {std::string("\xfb\xff\xbf", 3), "+/+/"},
        {std::string("\0\0\0", 3), "AAAA"},
    };
    return v;
}

TEST(Base64, EncodesTheRfc4648Vectors) {
    for (const Vector& t : Vectors()) EXPECT_EQ(Base64Encode(t.plain), t.encoded) << t.encoded;
}

TEST(Base64, DecodesTheRfc4648Vectors) {
    for (const Vector& t : Vectors()) EXPECT_EQ(Decoded(t.encoded), t.plain) << t.encoded;
}

TEST(Base64, RoundTripsEveryByteAndLength) {
    std::string all;
    for (int c = 0; c < 256; ++c) all.push_back(static_cast<char>(c));
    EXPECT_EQ(Decoded(Base64Encode(all)), all);
    std::mt19937 rng(7);
    for (std::size_t n = 0; n < 200; ++n) {
        std::string bytes(n, '\0');
        for (char& c : bytes) c = static_cast<char>(rng() & 0xff);
        const std::string text = Base64Encode(bytes);
        EXPECT_EQ(text.size(), (n + 2) / 3 * 4) << n;
        EXPECT_EQ(text.size() % 4, 0u);
        EXPECT_EQ(Decoded(text), bytes) << n;
    }
}

TEST(Base64, SkipsWhiteSpaceAndReadsRunsAfterPadding) {
    EXPECT_EQ(Decoded("  Zm9v\nYmFy\r\n"), "foobar");
    EXPECT_EQ(Decoded("Z m\t9 v"), "foo");
    EXPECT_EQ(Decoded("\n \t\r\n"), "");
    // VTK writes a compression header and its blocks as two runs: padding inside the text.
    EXPECT_EQ(Decoded("Zg==Zm8=Zm9v"), "ffofoo");
    EXPECT_EQ(Decoded(Base64Encode("header") + "\n" + Base64Encode("blocks")), "headerblocks");
}

TEST(Base64, ReaderReadsOnDemandAcrossQuadsAndRuns) {
    const std::string name = "r.vti";
    const std::string text = Base64Encode("ab") + Base64Encode("cdefg");
    io::Base64Reader reader(std::make_unique<io::MemoryChars>(text), name);
    EXPECT_GE(reader.MaxRemaining(), 7u);
    char buf[8] = {};
    reader.Read(buf, 1);
    reader.Read(buf + 1, 4);  // across the padded quad into the second run
    EXPECT_EQ(std::string(buf, 5), "abcde");
    const std::vector<std::uint8_t> rest = reader.ReadAll();
    EXPECT_EQ(std::string(rest.begin(), rest.end()), "fg");
    try {
        reader.Read(buf, 1);
        ADD_FAILURE() << "read past the end";
    } catch (const Error& e) {
        EXPECT_EQ(std::string(e.what()), "r.vti: the base64 data is truncated.");
    }
}

TEST(Base64, RefusesInvalidCharacters) {
    ExpectRefused("Zm9*", {"data.vti: ", "invalid character (code 42) near character 4"});
    ExpectRefused("Zm9v-_==", {"invalid character (code 45) near character 5"});
    ExpectRefused("Zm\n9v\xc3\xa9", {"invalid character (code 195) near character 6"});
    try {
        Base64Decode("ab.d", "x");
        ADD_FAILURE();
    } catch (const Error& e) {
        EXPECT_EQ(std::string(e.what()),
                  "x: the base64 data holds an invalid character (code 46) near character 3, or "
                  "it is truncated.");
    }
}

TEST(Base64, RefusesMisplacedPadding) {
    ExpectRefused("=AAA", {"misplaced '=' padding near character 4"});
    ExpectRefused("A===", {"misplaced '=' padding"});
    ExpectRefused("====", {"misplaced '=' padding"});
    ExpectRefused("AA=A", {"misplaced '=' padding"});
    ExpectRefused("Zm9vA===", {"misplaced '=' padding near character 8"});
    try {
        Base64Decode("Zm=v", "x");
        ADD_FAILURE();
    } catch (const Error& e) {
        EXPECT_EQ(std::string(e.what()),
                  "x: the base64 data is invalid (misplaced '=' padding near character 4).");
    }
}

TEST(Base64, RefusesTruncatedText) {
    ExpectRefused("Z", {"data.vti: the base64 data is truncated."});
    ExpectRefused("Zm9", {"truncated"});
    ExpectRefused("Zm9vYg=", {"truncated"});
    ExpectRefused("Zm9v Yg\n", {"truncated"});
}

TEST(Base64, AcceptsNonZeroPadBitsAsBefore) {
    // The decoder does not insist on zero bits under the padding (RFC 4648 lets it): "Zh==" is
    // "f" with a stray low bit.
    EXPECT_EQ(Decoded("Zh=="), "f");
    EXPECT_EQ(Decoded("Zm9="), "fo");
}

}  // namespace
}  // namespace surlens
