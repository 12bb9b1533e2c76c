// VTK XML ImageData (.vti) reader. The XML tokenizer is renderer/io/xml.h, the base64 decoder
// renderer/io/base64.h.
//
// Layouts read, as vtkXMLImageDataWriter writes them:
//   format="ascii"     numbers in the DataArray's text;
//   format="binary"    base64 in the DataArray's text: header + data. With a compressor, VTK
//   encodes
//                      the block header and the compressed blocks as two separate base64 runs (the
//                      first ends in '=' padding); a decoder that accepts padding between quads
//                      reads both that and a single run;
//   format="appended"  bytes in <AppendedData encoding="raw|base64"> after its '_' marker, at the
//                      array's offset (in bytes for raw, in base64 characters for base64).
// Headers are UInt32 or UInt64 words (header_type) in the file's byte_order: uncompressed, one word
// with the byte count; compressed (vtkZLibDataCompressor), [blocks, block size, last block size,
// compressed size of each block] followed by the zlib blocks.
//
// Geometry: point (i, j, k) of the extent lies at Origin + Direction * (Spacing * (i, j, k)), with
// Direction row-major (column a is index axis a). VTI carries no anatomical frame; we take its
// coordinates as LPS, which is what ITK-based pipelines (and VTK readers of DICOM) that write .vti
// from medical data produce. Only the first Piece is read, and it must cover the WholeExtent.
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/base64.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "renderer/io/xml.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kReadChunk = 1u << 20;
constexpr std::int64_t kMaxExtent = std::int64_t{1} << 40;

// The tokenizer stops at the '_' that starts <AppendedData>: raw or base64 bytes follow.
constexpr XmlOptions kXmlOptions{"AppendedData", '_', "is it a .vti file?"};

[[noreturn]] void Bad(const std::string& name, const std::string& what) {
    Fail(ErrorCode::kInvalidArgument, name + ": " + what);
}

// ---- The XML part of the file ------------------------------------------------------------------

// Reads the XML part of the file: all of it, or up to the '_' that starts <AppendedData>.
std::string ReadXmlPart(PlainFile& file, const std::string& name, const ReadLimits& limits) {
    // Inline ascii takes a few characters per byte of voxels; bound the XML by that.
    const std::uint64_t cap =
        std::min<std::uint64_t>(limits.max_bytes, 1ull << 60) * 4 + (64u << 20);
    std::string text;
    std::size_t search_from = 0;
    while (text.size() < file.size()) {
        if (text.size() >= cap) {
            Fail(ErrorCode::kResourceExhausted,
                 name + ": the XML part of the file is larger than the limit of " +
                     std::to_string(cap) + " bytes.");
        }
        const std::size_t old = text.size();
        const std::size_t want =
            static_cast<std::size_t>(std::min<std::uint64_t>(kReadChunk, file.size() - old));
        text.resize(old + want);
        const std::size_t got = file.ReadSome(old, text.data() + old, want);
        text.resize(old + got);
        if (got == 0) Bad(name, "the file cannot be read.");
        if (old == 0) {
            // Refuse a binary file early instead of reading all of it as XML.
            std::size_t first = text.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0;
            while (first < text.size() && IsXmlSpace(text[first])) ++first;
            if (first < text.size() && text[first] != '<') {
                Bad(name, "the file is not XML (it does not start with '<'); is it a .vti file?");
            }
        }
        // Stop at the appended data's '_' marker: what follows may be binary.
        const std::size_t at = text.find("<AppendedData", search_from);
        if (at == std::string::npos) {
            search_from = text.size() > 16 ? text.size() - 16 : 0;
            continue;
        }
        search_from = at;
        const std::size_t gt = text.find('>', at);
        if (gt == std::string::npos) continue;
        std::size_t u = gt + 1;
        while (u < text.size() && IsXmlSpace(text[u])) ++u;
        if (u < text.size()) {
            text.resize(u + 1);
            return text;
        }
    }
    return text;
}

// ---- Numbers in attributes ---------------------------------------------------------------------

template <typename T>
std::vector<T> AttrNumbers(const XmlElement& el, const char* key, std::size_t count,
                           const std::string& name, bool required, std::vector<T> fallback) {
    const std::string* v = el.Attr(key);
    if (!v) {
        if (required) Bad(name, "<" + el.name + "> has no " + key + " attribute.");
        return fallback;
    }
    std::vector<T> out;
    std::size_t i = 0;
    while (i < v->size()) {
        while (i < v->size() && IsXmlSpace((*v)[i])) ++i;
        if (i >= v->size()) break;
        std::size_t j = i;
        while (j < v->size() && !IsXmlSpace((*v)[j])) ++j;
        if (out.size() >= count) {
            Bad(name, "<" + el.name + "> " + key + " has more than " + std::to_string(count) +
                          " values.");
        }
        std::string_view word(v->data() + i, j - i);
        if (!word.empty() && word.front() == '+') word.remove_prefix(1);
        T x{};
        const auto [p, ec] = std::from_chars(word.data(), word.data() + word.size(), x);
        bool ok = ec == std::errc() && p == word.data() + word.size();
        if constexpr (std::is_floating_point_v<T>) ok = ok && std::isfinite(x);
        if (!ok) {
            Bad(name, "<" + el.name + "> " + key + " value '" + std::string(word.substr(0, 32)) +
                          "' is not a valid number.");
        }
        out.push_back(x);
        i = j;
    }
    if (out.size() != count) {
        Bad(name, "<" + el.name + "> " + key + " has " + std::to_string(out.size()) +
                      " values where " + std::to_string(count) + " are needed.");
    }
    return out;
}

// ---- Byte streams: raw file bytes, base64 from memory or from the file --------------------------

class ByteStream {
  public:
    virtual ~ByteStream() = default;
    // Reads exactly n bytes or throws "truncated".
    virtual void Read(void* dst, std::size_t n) = 0;
    // An upper bound of the bytes still available (for checks before allocating).
    virtual std::uint64_t MaxRemaining() const = 0;
};

class RawFileStream final : public ByteStream {
  public:
    RawFileStream(PlainFile& file, std::uint64_t offset, const std::string& name)
        : file_(file), pos_(offset), name_(name) {}
    void Read(void* dst, std::size_t n) override {
        if (n > MaxRemaining() || file_.ReadSome(pos_, dst, n) != n) {
            Bad(name_, "the appended data is truncated.");
        }
        pos_ += n;
    }
    std::uint64_t MaxRemaining() const override {
        return pos_ >= file_.size() ? 0 : file_.size() - pos_;
    }

  private:
    PlainFile& file_;
    std::uint64_t pos_;
    const std::string& name_;
};

// The file's characters from `offset` on, in chunks (appended base64 data).
class FileChars final : public CharSource {
  public:
    FileChars(PlainFile& file, std::uint64_t offset) : file_(file), pos_(offset), buf_(1u << 16) {}
    std::string_view Next() override {
        const std::size_t got = file_.ReadSome(pos_, buf_.data(), buf_.size());
        pos_ += got;
        return std::string_view(buf_.data(), got);
    }
    std::uint64_t Remaining() const override {
        return pos_ >= file_.size() ? 0 : file_.size() - pos_;
    }

  private:
    PlainFile& file_;
    std::uint64_t pos_;
    std::vector<char> buf_;
};

// Base64 from memory or from the file, as a byte stream.
class Base64Stream final : public ByteStream {
  public:
    Base64Stream(std::unique_ptr<CharSource> chars, const std::string& name)
        : reader_(std::move(chars), name) {}
    void Read(void* dst, std::size_t n) override { reader_.Read(dst, n); }
    std::uint64_t MaxRemaining() const override { return reader_.MaxRemaining(); }

  private:
    Base64Reader reader_;
};

// ---- VTK data blocks ---------------------------------------------------------------------------

struct Format {
    bool big_endian = false;
    std::size_t header_word = 4;  // UInt32 or UInt64
    bool zlib = false;
};

std::uint64_t ReadWord(ByteStream& in, const Format& f) {
    std::uint8_t b[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    in.Read(b, f.header_word);
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < f.header_word; ++i) {
        const std::size_t shift = f.big_endian ? (f.header_word - 1 - i) * 8 : i * 8;
        v |= static_cast<std::uint64_t>(b[i]) << shift;
    }
    return v;
}

std::vector<std::uint8_t> ReadBlocks(ByteStream& in, const Format& f, std::uint64_t expected,
                                     const std::string& name) {
    std::vector<std::uint8_t> out;
    if (!f.zlib) {
        const std::uint64_t n = ReadWord(in, f);
        if (n != expected) {
            Bad(name, "the data array holds " + std::to_string(n) +
                          " bytes where the extent needs " + std::to_string(expected) + ".");
        }
        if (in.MaxRemaining() < expected) {
            Bad(name, "the data array is truncated: at most " + std::to_string(in.MaxRemaining()) +
                          " bytes follow where the extent needs " + std::to_string(expected) + ".");
        }
        out.resize(static_cast<std::size_t>(expected));
        in.Read(out.data(), out.size());
        return out;
    }
    const std::uint64_t blocks = ReadWord(in, f);
    const std::uint64_t block_size = ReadWord(in, f);
    const std::uint64_t last_size = ReadWord(in, f);
    if (blocks == 0 || block_size == 0 || last_size > block_size) {
        Bad(name, "the compression header is invalid (" + std::to_string(blocks) + " blocks of " +
                      std::to_string(block_size) + " bytes, last " + std::to_string(last_size) +
                      ").");
    }
    // Total = (blocks - 1) * block_size + last, computed without overflow.
    if (blocks - 1 > expected / block_size) {
        Bad(name, "the compression header claims " + std::to_string(blocks) +
                      " blocks, more than the extent needs.");
    }
    const std::uint64_t last = last_size ? last_size : block_size;
    const std::uint64_t full = (blocks - 1) * block_size;  // <= expected, checked above
    if (last != expected - full) {
        Bad(name, "the compressed blocks hold " +
                      std::to_string(static_cast<double>(full) + static_cast<double>(last)) +
                      " bytes where the extent needs " + std::to_string(expected) + ".");
    }
    if (blocks > in.MaxRemaining() / f.header_word) {
        Bad(name, "the compression header is truncated.");
    }
    std::vector<std::uint64_t> sizes(static_cast<std::size_t>(blocks));
    std::uint64_t packed_total = 0;
    for (auto& s : sizes) {
        s = ReadWord(in, f);
        packed_total += s;
        if (s == 0 || s > in.MaxRemaining() || packed_total > in.MaxRemaining()) {
            Bad(name, "the compressed data is truncated or its block sizes are invalid.");
        }
    }
    // Deflate expands at most ~1032:1: a header claiming more than that is refused before any
    // allocation, and the output grows only as blocks inflate.
    for (std::uint64_t b = 0; b < blocks; ++b) {
        const std::uint64_t usize = b + 1 == blocks ? last : block_size;
        if (usize / 1032 > sizes[static_cast<std::size_t>(b)] + 1) {
            Bad(name, "compressed block " + std::to_string(b) + " (" +
                          std::to_string(sizes[static_cast<std::size_t>(b)]) +
                          " bytes) is far too small to hold " + std::to_string(usize) + " bytes.");
        }
    }
    out.reserve(static_cast<std::size_t>(expected));
    std::vector<std::uint8_t> packed;
    for (std::uint64_t b = 0; b < blocks; ++b) {
        const std::uint64_t usize = b + 1 == blocks ? last : block_size;
        packed.resize(static_cast<std::size_t>(sizes[static_cast<std::size_t>(b)]));
        in.Read(packed.data(), packed.size());
        const std::vector<std::uint8_t> plain =
            Inflate(packed.data(), packed.size(), usize, name, usize);
        if (plain.size() != usize) {
            Bad(name, "compressed block " + std::to_string(b) + " inflates to " +
                          std::to_string(plain.size()) + " bytes instead of " +
                          std::to_string(usize) + ".");
        }
        out.insert(out.end(), plain.begin(), plain.end());
    }
    return out;
}

template <typename T>
void ParseAscii(std::string_view text, std::uint64_t count, std::uint8_t* dst,
                const std::string& name) {
    std::size_t i = 0;
    std::uint64_t n = 0;
    for (; n < count; ++n) {
        while (i < text.size() && IsXmlSpace(text[i])) ++i;
        if (i >= text.size()) {
            Bad(name, "the ascii data array has " + std::to_string(n) +
                          " values where the extent needs " + std::to_string(count) + ".");
        }
        std::size_t j = i;
        while (j < text.size() && !IsXmlSpace(text[j])) ++j;
        std::string_view word = text.substr(i, j - i);
        if (!word.empty() && word.front() == '+') word.remove_prefix(1);
        T value{};
        bool ok = false;
        if constexpr (std::is_floating_point_v<T>) {
            const auto [p, ec] = std::from_chars(word.data(), word.data() + word.size(), value);
            ok = (ec == std::errc() || ec == std::errc::result_out_of_range) &&
                 p == word.data() + word.size();
        } else {
            std::int64_t x = 0;
            const auto [p, ec] = std::from_chars(word.data(), word.data() + word.size(), x);
            ok = ec == std::errc() && p == word.data() + word.size() &&
                 x >= static_cast<std::int64_t>(std::numeric_limits<T>::lowest()) &&
                 x <= static_cast<std::int64_t>(std::numeric_limits<T>::max());
            value = static_cast<T>(x);
        }
        if (!ok) {
            Bad(name, "ascii value " + std::to_string(n) + " ('" + std::string(word.substr(0, 32)) +
                          "') is not a valid number of the "
                          "array's type.");
        }
        std::memcpy(dst + n * sizeof(T), &value, sizeof(T));
        i = j;
    }
}

struct TypeName {
    const char* name;
    ScalarType type;
};
constexpr TypeName kTypes[] = {
    {"UInt8", ScalarType::kU8},    {"Int8", ScalarType::kI8},     {"UInt16", ScalarType::kU16},
    {"Int16", ScalarType::kI16},   {"UInt32", ScalarType::kU32},  {"Int32", ScalarType::kI32},
    {"Float32", ScalarType::kF32}, {"Float64", ScalarType::kF64},
};

// ---- The parts of the document -----------------------------------------------------------------

// The <VTKFile> root: its type, and the byte order, header words and compressor of the data.
Format ParseRoot(const XmlElement& root, const std::string& name) {
    if (root.name != "VTKFile")
        Bad(name, "the root element is <" + root.name.substr(0, 64) + ">, not <VTKFile>.");
    const std::string* type = root.Attr("type");
    if (!type || *type != "ImageData") {
        Bad(name, "the VTK file type is '" + (type ? type->substr(0, 64) : std::string()) +
                      "'; only ImageData (.vti) is supported.");
    }
    Format fmt;
    if (const std::string* bo = root.Attr("byte_order")) {
        if (*bo == "BigEndian") {
            fmt.big_endian = true;
        } else if (*bo != "LittleEndian") {
            Bad(name,
                "byte_order '" + bo->substr(0, 64) + "' is neither LittleEndian nor BigEndian.");
        }
    }
    if (const std::string* ht = root.Attr("header_type")) {
        if (*ht == "UInt64") {
            fmt.header_word = 8;
        } else if (*ht != "UInt32") {
            Bad(name, "header_type '" + ht->substr(0, 64) + "' is neither UInt32 nor UInt64.");
        }
    }
    if (const std::string* comp = root.Attr("compressor")) {
        if (*comp == "vtkZLibDataCompressor") {
            fmt.zlib = true;
        } else if (!comp->empty()) {
            Bad(name, "the compressor '" + comp->substr(0, 64) +
                          "' is not supported; write the file with vtkZLibDataCompressor or none.");
        }
    }
    return fmt;
}

// <ImageData>'s extent and geometry attributes, and its first <Piece> (which must cover the
// WholeExtent).
struct ImageData {
    std::vector<std::int64_t> whole;
    std::vector<double> origin, spacing, dir;
    const XmlElement* piece = nullptr;
};

ImageData ParseImageData(const XmlDocument& doc, const XmlElement& root, const std::string& name) {
    const XmlElement* image = doc.Child(root, "ImageData");
    if (!image) Bad(name, "the file has no <ImageData> element.");
    ImageData out;
    out.whole = AttrNumbers<std::int64_t>(*image, "WholeExtent", 6, name, true, {});
    out.origin = AttrNumbers<double>(*image, "Origin", 3, name, false, {0, 0, 0});
    out.spacing = AttrNumbers<double>(*image, "Spacing", 3, name, false, {1, 1, 1});
    out.dir = AttrNumbers<double>(*image, "Direction", 9, name, false, {1, 0, 0, 0, 1, 0, 0, 0, 1});
    out.piece = doc.Child(*image, "Piece");
    if (!out.piece) Bad(name, "<ImageData> has no <Piece>.");
    const auto extent = AttrNumbers<std::int64_t>(*out.piece, "Extent", 6, name, false, out.whole);
    for (int n = 0; n < 6; ++n) {
        if (std::abs(out.whole[static_cast<std::size_t>(n)]) > kMaxExtent) {
            Bad(name, "WholeExtent value " +
                          std::to_string(out.whole[static_cast<std::size_t>(n)]) +
                          " is out of range.");
        }
    }
    if (extent != out.whole) {
        Bad(name,
            "the first <Piece> does not cover the WholeExtent; files split into several "
            "pieces are not supported.");
    }
    return out;
}

// The <DataArray> of the piece's <PointData> that is read: the one its Scalars attribute names,
// else the first (with a warning when the named one is missing).
const XmlElement& FindScalarArray(const XmlDocument& doc, const XmlElement& piece,
                                  const std::string& name, std::vector<std::string>* warnings) {
    const XmlElement* point_data = doc.Child(piece, "PointData");
    if (!point_data) {
        Bad(name, doc.Child(piece, "CellData") ? "the piece holds only cell data; point data "
                                                 "(one value per voxel) is needed."
                                               : "the piece has no <PointData>.");
    }
    const XmlElement* array = nullptr;
    const std::string* scalars = point_data->Attr("Scalars");
    for (std::size_t c : point_data->children) {
        const XmlElement& el = doc.elements[c];
        if (el.name != "DataArray") continue;
        if (!array) array = &el;
        if (scalars) {
            const std::string* n = el.Attr("Name");
            if (n && *n == *scalars) {
                array = &el;
                break;
            }
        }
    }
    if (!array) Bad(name, "<PointData> holds no <DataArray>.");
    if (scalars && (!array->Attr("Name") || *array->Attr("Name") != *scalars)) {
        warnings->push_back(name + ": the Scalars array '" + scalars->substr(0, 64) +
                            "' is missing; the first array was read.");
    }
    return *array;
}

// The array's scalar type; only single-component arrays are read.
ScalarType ArrayType(const XmlElement& array, const std::string& name) {
    const std::string* array_type = array.Attr("type");
    if (!array_type) Bad(name, "the <DataArray> has no type.");
    bool known = false;
    ScalarType type = ScalarType::kU8;
    for (const auto& t : kTypes) {
        if (*array_type == t.name) {
            type = t.type;
            known = true;
        }
    }
    if (!known) {
        Bad(name, "the data array type '" + array_type->substr(0, 64) +
                      "' is not supported; use UInt8, Int8, UInt16, Int16, UInt32, Int32, Float32 "
                      "or Float64.");
    }
    if (const std::string* nc = array.Attr("NumberOfComponents")) {
        if (*nc != "1") {
            Bad(name, "the data array has NumberOfComponents = " + nc->substr(0, 32) +
                          "; only single-component (scalar) arrays are supported.");
        }
    }
    return type;
}

// ---- The voxels ---------------------------------------------------------------------------------

// format="ascii": the numbers of the array's text, into vol->data.
void ReadAsciiArray(std::string_view content, std::uint64_t bytes, const std::string& name,
                    Volume* vol) {
    if (content.size() / 2 + 1 < vol->VoxelCount()) {
        Bad(name, "the ascii data array is too short for the extent (" +
                      std::to_string(vol->VoxelCount()) + " values).");
    }
    vol->data.resize(static_cast<std::size_t>(bytes));
    std::uint8_t* d = vol->data.data();
    const std::uint64_t n = vol->VoxelCount();
    VisitScalarType(vol->type, [&](auto zero) { ParseAscii<decltype(zero)>(content, n, d, name); });
}

// format="appended": the array's blocks in <AppendedData>, raw or base64, at its offset.
std::vector<std::uint8_t> ReadAppendedArray(const XmlDocument& doc, const XmlElement& array,
                                            PlainFile& file, const Format& fmt, std::uint64_t bytes,
                                            const std::string& name) {
    if (!doc.has_raw) Bad(name, "the data array is appended but there is no <AppendedData>.");
    const std::string* off_s = array.Attr("offset");
    std::uint64_t offset = 0;
    if (!off_s) Bad(name, "the appended data array has no offset.");
    {
        std::string_view o(*off_s);
        while (!o.empty() && IsXmlSpace(o.front())) o.remove_prefix(1);
        while (!o.empty() && IsXmlSpace(o.back())) o.remove_suffix(1);
        const auto [p, ec] = std::from_chars(o.data(), o.data() + o.size(), offset);
        if (ec != std::errc() || p != o.data() + o.size() || o.empty()) {
            Bad(name,
                "the appended data offset '" + off_s->substr(0, 32) + "' is not a byte count.");
        }
    }
    const std::uint64_t base = doc.raw_data;
    if (offset >= file.size() || base > file.size() - offset) {
        Bad(name,
            "the appended data offset " + std::to_string(offset) + " is past the end of the file.");
    }
    const XmlElement& appended = doc.elements[doc.raw_element];
    const std::string* enc = appended.Attr("encoding");
    if (enc && *enc == "raw") {
        RawFileStream in(file, base + offset, name);
        return ReadBlocks(in, fmt, bytes, name);
    }
    if (enc && *enc == "base64") {
        Base64Stream in(std::make_unique<FileChars>(file, base + offset), name);
        return ReadBlocks(in, fmt, bytes, name);
    }
    Bad(name, "<AppendedData> encoding '" + (enc ? enc->substr(0, 32) : std::string()) +
                  "' is neither raw nor base64.");
}

// The array's voxels in the host's byte order, into vol->data, by its format attribute.
void ReadArrayData(const XmlDocument& doc, const XmlElement& array, const std::string& xml,
                   PlainFile& file, const Format& fmt, std::uint64_t bytes, const std::string& name,
                   Volume* vol) {
    const std::string* format = array.Attr("format");
    if (!format) Bad(name, "the <DataArray> has no format attribute.");
    const std::string_view content(xml.data() + array.content_begin,
                                   array.content_end - array.content_begin);
    if (*format == "ascii") {
        ReadAsciiArray(content, bytes, name, vol);
    } else if (*format == "binary") {
        Base64Stream in(std::make_unique<MemoryChars>(content), name);
        vol->data = ReadBlocks(in, fmt, bytes, name);
    } else if (*format == "appended") {
        vol->data = ReadAppendedArray(doc, array, file, fmt, bytes, name);
    } else {
        Bad(name, "the data array format '" + format->substr(0, 32) +
                      "' is not ascii, binary or appended.");
    }
    if (fmt.big_endian == HostIsLittleEndian() && *format != "ascii") {
        SwapBytesInPlace(vol->data.data(), static_cast<std::size_t>(vol->VoxelCount()),
                         ScalarSize(vol->type));
    }
}

// Geometry: column a of the row-major Direction is index axis a. Negative spacing flips the
// axis; VTK allows it.
void SetGeometry(const ImageData& image, const std::string& name, Volume* vol) {
    const auto& dir = image.dir;
    const auto& spacing = image.spacing;
    for (std::size_t a = 0; a < 3; ++a) {
        Vec3d axis{dir[a], dir[3 + a], dir[6 + a]};
        const double norm = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
        if (std::abs(norm - 1.0) > 1e-2) {
            Bad(name, "Direction column " + std::to_string(a) + " is not a unit vector (length " +
                          std::to_string(norm) + ").");
        }
        if (spacing[a] == 0) Bad(name, "Spacing along axis " + std::to_string(a) + " is zero.");
        const double sign = spacing[a] < 0 ? -1.0 : 1.0;
        for (double& x : axis) x = x / norm * sign;
        vol->axes[a] = axis;
        vol->spacing[a] = std::abs(spacing[a]);
    }
    // Voxel 0 is extent index (x0, y0, z0).
    for (std::size_t c = 0; c < 3; ++c) {
        double p = image.origin[c];
        for (std::size_t a = 0; a < 3; ++a) {
            p += dir[3 * c + a] * spacing[a] * static_cast<double>(image.whole[2 * a]);
        }
        vol->origin[c] = p;
    }
}

}  // namespace

Volume ReadVti(const fs::path& path, const ReadOptions& options) {
    const std::string name = path.filename().string();
    PlainFile file(path, name);
    const std::string xml = ReadXmlPart(file, name, options.limits);
    const XmlDocument doc = ParseXml(xml, name, kXmlOptions);

    const XmlElement& root = doc.elements[0];
    const Format fmt = ParseRoot(root, name);
    const ImageData image = ParseImageData(doc, root, name);

    Volume vol;
    for (std::size_t a = 0; a < 3; ++a) {
        vol.dims[a] = image.whole[2 * a + 1] - image.whole[2 * a] + 1;
    }
    const XmlElement& array = FindScalarArray(doc, *image.piece, name, &vol.warnings);
    vol.type = ArrayType(array, name);
    const std::uint64_t bytes = CheckedVoxelBytes(vol.dims, vol.type, options.limits, name);
    ReadArrayData(doc, array, xml, file, fmt, bytes, name, &vol);

    SetGeometry(image, name, &vol);
    vol.description = "VTK ImageData " + name;
    vol.Validate(name);
    return vol;
}

}  // namespace surlens::io