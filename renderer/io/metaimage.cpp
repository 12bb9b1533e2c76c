// MetaImage (.mha / .mhd) reader.
//
// The header is a list of "Key = Value" lines ending with ElementDataFile. The voxels follow in the
// same file (ElementDataFile = LOCAL, .mha) or lie in a separate file next to the header (.mhd).
// Geometry follows ITK, which writes and reads MetaImage in LPS: Offset is the centre of voxel 0,
// TransformMatrix lists the direction of each index axis in turn (the first NDims numbers are the
// direction of index axis i), and AnatomicalOrientation is a description of those axes in ITK's
// "from" convention (RAI = the identity in LPS). When both are present the matrix wins, as in ITK.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kMaxHeaderBytes = 1u << 20;  // MetaImage headers are a few hundred bytes
constexpr std::size_t kMaxHeaderLines = 4096;

std::string Lower(std::string_view s) {
    std::string out(s);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
}

std::string_view Trim(std::string_view s) {
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
    return s;
}

std::vector<std::string_view> SplitWords(std::string_view s) {
    std::vector<std::string_view> words;
    std::size_t i = 0;
    while (i < s.size() && words.size() < 1024) {
        while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
        const std::size_t start = i;
        while (i < s.size() && !std::isspace(static_cast<unsigned char>(s[i]))) ++i;
        if (i > start) words.push_back(s.substr(start, i - start));
    }
    return words;
}

bool ParseDouble(std::string_view s, double* out) {
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
    return ec == std::errc() && ptr == s.data() + s.size() && std::isfinite(*out);
}

bool ParseInt(std::string_view s, std::int64_t* out) {
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
    return ec == std::errc() && ptr == s.data() + s.size();
}

struct Header {
    std::map<std::string, std::string> fields;  // lower-case key -> trimmed value
    std::map<std::string, std::string> keys;    // lower-case key -> key as written
    std::uint64_t data_start = 0;               // byte after the ElementDataFile line
};

Header ParseHeader(PlainFile& file, const std::string& name) {
    const std::size_t n =
        static_cast<std::size_t>(std::min<std::uint64_t>(file.size(), kMaxHeaderBytes));
    std::string text(n, '\0');
    file.ReadAt(0, text.data(), n, "header");
    Header h;
    std::size_t pos = 0;
    std::size_t line_no = 0;
    while (pos < text.size()) {
        if (++line_no > kMaxHeaderLines) {
            Fail(ErrorCode::kInvalidArgument, name + ": the header has more than " +
                                                  std::to_string(kMaxHeaderLines) +
                                                  " lines without an ElementDataFile line.");
        }
        std::size_t eol = text.find('\n', pos);
        const bool last = eol == std::string::npos;
        if (last) {
            if (n < file.size()) break;  // the header runs past the part read
            eol = text.size();
        }
        const std::string_view line = Trim(std::string_view(text).substr(pos, eol - pos));
        pos = last ? eol : eol + 1;
        if (line.empty()) continue;
        const std::size_t eq = line.find('=');
        if (eq == std::string_view::npos) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": header line " + std::to_string(line_no) +
                     " is not of the form 'Key = Value'; is this a MetaImage file?");
        }
        const std::string_view key = Trim(line.substr(0, eq));
        const std::string_view value = Trim(line.substr(eq + 1));
        if (key.empty() || key.size() > 128 || !std::all_of(key.begin(), key.end(), [](char c) {
                return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
            })) {
            Fail(ErrorCode::kInvalidArgument, name + ": header line " + std::to_string(line_no) +
                                                  " has no valid key; is this a MetaImage file?");
        }
        const std::string lkey = Lower(key);
        h.fields[lkey] = std::string(value);
        h.keys[lkey] = std::string(key);
        if (lkey == "elementdatafile") {
            h.data_start = pos;
            return h;
        }
    }
    Fail(ErrorCode::kInvalidArgument,
         name + ": the header has no ElementDataFile line (within its first " +
             std::to_string(kMaxHeaderBytes >> 10) + " KiB); is this a MetaImage file?");
}

const std::string* Find(const Header& h, std::initializer_list<const char*> names,
                        std::string* which = nullptr) {
    for (const char* k : names) {
        const auto it = h.fields.find(k);
        if (it != h.fields.end()) {
            if (which) *which = h.keys.at(k);
            return &it->second;
        }
    }
    return nullptr;
}

std::vector<double> Numbers(const std::string& value, std::size_t count, const std::string& key,
                            const std::string& name) {
    const auto words = SplitWords(value);
    if (words.size() != count) {
        Fail(ErrorCode::kInvalidArgument, name + ": " + key + " has " +
                                              std::to_string(words.size()) + " values where " +
                                              std::to_string(count) + " are needed.");
    }
    std::vector<double> out(count);
    for (std::size_t i = 0; i < count; ++i) {
        if (!ParseDouble(words[i], &out[i])) {
            Fail(ErrorCode::kInvalidArgument, name + ": " + key + " value '" +
                                                  std::string(words[i]) +
                                                  "' is not a finite number.");
        }
    }
    return out;
}

bool ParseBool(const std::string& value, const std::string& key, const std::string& name) {
    const std::string v = Lower(value);
    if (v == "true" || v == "1" || v == "yes") return true;
    if (v == "false" || v == "0" || v == "no") return false;
    Fail(ErrorCode::kInvalidArgument,
         name + ": " + key + " is '" + value + "'; it must be True or False.");
}

ScalarType ParseElementType(const std::string& value, const std::string& name) {
    static const std::pair<const char*, ScalarType> kTypes[] = {
        {"MET_UCHAR", ScalarType::kU8},   {"MET_CHAR", ScalarType::kI8},
        {"MET_USHORT", ScalarType::kU16}, {"MET_SHORT", ScalarType::kI16},
        {"MET_UINT", ScalarType::kU32},   {"MET_INT", ScalarType::kI32},
        {"MET_ULONG", ScalarType::kU32},  {"MET_LONG", ScalarType::kI32},  // 4 bytes in MetaIO
        {"MET_FLOAT", ScalarType::kF32},  {"MET_DOUBLE", ScalarType::kF64},
    };
    for (const auto& [n, t] : kTypes) {
        if (value == n) return t;
    }
    if (value == "MET_LONG_LONG" || value == "MET_ULONG_LONG") {
        Fail(ErrorCode::kInvalidArgument,
             name + ": ElementType " + value + " (64-bit integers) is not supported.");
    }
    Fail(ErrorCode::kInvalidArgument,
         name + ": ElementType '" + value.substr(0, 64) +
             "' is not supported; use MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, "
             "MET_INT, MET_FLOAT or MET_DOUBLE.");
}

// ITK's AnatomicalOrientation letters name the side each index axis comes from: "RAI" is the
// identity in LPS (axis 0 runs from Right to Left = +x, axis 1 Anterior to Posterior = +y, axis 2
// Inferior to Superior = +z). Returns false for a code that is not a valid combination.
bool OrientationAxes(const std::string& code, int ndims, std::array<Vec3d, 3>* axes) {
    if (static_cast<int>(code.size()) != ndims) return false;
    bool used[3] = {false, false, false};
    for (int a = 0; a < ndims; ++a) {
        int comp = -1;
        double sign = 1;
        switch (std::toupper(static_cast<unsigned char>(code[static_cast<std::size_t>(a)]))) {
            case 'R':
                comp = 0;
                sign = 1;
                break;
            case 'L':
                comp = 0;
                sign = -1;
                break;
            case 'A':
                comp = 1;
                sign = 1;
                break;
            case 'P':
                comp = 1;
                sign = -1;
                break;
            case 'I':
                comp = 2;
                sign = 1;
                break;
            case 'S':
                comp = 2;
                sign = -1;
                break;
            default:
                return false;
        }
        if (used[comp]) return false;
        used[comp] = true;
        (*axes)[static_cast<std::size_t>(a)] = Vec3d{0, 0, 0};
        (*axes)[static_cast<std::size_t>(a)][static_cast<std::size_t>(comp)] = sign;
    }
    return true;
}

std::string Modality(const std::string& value) {
    static const std::pair<const char*, const char*> kMods[] = {
        {"MET_MOD_CT", "CT"}, {"MET_MOD_MR", "MR"},  {"MET_MOD_NM", "NM"},
        {"MET_MOD_US", "US"}, {"MET_MOD_PET", "PT"}, {"MET_MOD_OTHER", ""},
    };
    for (const auto& [k, v] : kMods) {
        if (value == k) return v;
    }
    return "";
}

// ObjectType, NDims, DimSize, ElementType, ElementNumberOfChannels and BinaryData: the image's
// shape and type, into vol. Returns NDims.
std::size_t ParseShape(const Header& h, const std::string& name, Volume* vol) {
    if (const std::string* obj = Find(h, {"objecttype"})) {
        if (Lower(*obj) != "image") {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": ObjectType is '" + obj->substr(0, 64) + "'; only Image is supported.");
        }
    }
    const std::string* ndims_s = Find(h, {"ndims"});
    if (!ndims_s) Fail(ErrorCode::kInvalidArgument, name + ": the header has no NDims.");
    std::int64_t ndims = 0;
    if (!ParseInt(*ndims_s, &ndims) || ndims < 2 || ndims > 3) {
        Fail(ErrorCode::kInvalidArgument, name + ": NDims is '" + ndims_s->substr(0, 32) +
                                              "'; only 2-D and 3-D images are read.");
    }
    const auto nd = static_cast<std::size_t>(ndims);

    const std::string* dims_s = Find(h, {"dimsize"});
    if (!dims_s) Fail(ErrorCode::kInvalidArgument, name + ": the header has no DimSize.");
    const auto dim_words = SplitWords(*dims_s);
    if (dim_words.size() != nd) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": DimSize has " + std::to_string(dim_words.size()) +
                 " values where NDims is " + std::to_string(ndims) + ".");
    }
    vol->dims = {1, 1, 1};
    for (std::size_t a = 0; a < nd; ++a) {
        if (!ParseInt(dim_words[a], &vol->dims[a])) {
            Fail(ErrorCode::kInvalidArgument, name + ": DimSize value '" +
                                                  std::string(dim_words[a]).substr(0, 32) +
                                                  "' is not an integer.");
        }
    }

    const std::string* type_s = Find(h, {"elementtype"});
    if (!type_s) Fail(ErrorCode::kInvalidArgument, name + ": the header has no ElementType.");
    vol->type = ParseElementType(*type_s, name);

    if (const std::string* ch = Find(h, {"elementnumberofchannels"})) {
        std::int64_t channels = 0;
        if (!ParseInt(*ch, &channels) || channels != 1) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": ElementNumberOfChannels is " + ch->substr(0, 32) +
                     "; only single-channel (scalar) images are supported.");
        }
    }
    if (const std::string* bd = Find(h, {"binarydata"})) {
        if (!ParseBool(*bd, "BinaryData", name)) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": BinaryData = False (voxels as text) is not supported.");
        }
    }
    return nd;
}

// TransformMatrix (or Rotation, Orientation; `key` as written): the direction of each index axis,
// into vol->axes.
void ParseMatrix(const std::string& matrix, std::size_t nd, const std::string& key,
                 const std::string& name, Volume* vol) {
    const auto v = Numbers(matrix, nd * nd, key, name);
    for (std::size_t a = 0; a < nd; ++a) {
        Vec3d axis{0, 0, 0};
        double norm = 0;
        for (std::size_t c = 0; c < nd; ++c) {
            axis[c] = v[a * nd + c];
            norm += axis[c] * axis[c];
        }
        norm = std::sqrt(norm);
        if (std::abs(norm - 1.0) > 1e-2) {
            Fail(ErrorCode::kInvalidArgument, name + ": " + key + " row " + std::to_string(a) +
                                                  " is not a unit vector (length " +
                                                  std::to_string(norm) + ").");
        }
        for (double& x : axis) x /= norm;  // undo rounding in the written digits
        vol->axes[a] = axis;
    }
}

// AnatomicalOrientation: checked against the matrix (`matrix_key` as written) when there is one,
// else the orientation of the axes.
void ApplyAnatomicalOrientation(const std::string& value, std::size_t nd, bool matrix,
                                const std::string& matrix_key, const std::string& name,
                                Volume* vol) {
    std::array<Vec3d, 3> code_axes = vol->axes;
    const std::string code = value.substr(0, 8);
    if (code.find('?') != std::string::npos) {
        // "???": unknown orientation, written by tools that do not know; nothing to check.
    } else if (!OrientationAxes(code, static_cast<int>(nd), &code_axes)) {
        vol->warnings.push_back(name + ": AnatomicalOrientation '" + code +
                                "' is not understood and was ignored.");
    } else if (matrix) {
        for (std::size_t a = 0; a < nd; ++a) {
            double dot = 0;
            for (std::size_t c = 0; c < 3; ++c) dot += code_axes[a][c] * vol->axes[a][c];
            if (dot < 0.5) {
                vol->warnings.push_back(name + ": AnatomicalOrientation '" + code +
                                        "' disagrees with " + matrix_key +
                                        "; the matrix is used, as ITK does.");
                break;
            }
        }
    } else if (Lower(code) != (nd == 3 ? "rai" : "ra")) {
        vol->axes = code_axes;
        vol->warnings.push_back(name + ": the orientation comes from AnatomicalOrientation '" +
                                code + "' (ITK convention, RAI = LPS) as there is no " +
                                "TransformMatrix.");
    }
}

// Spacing, origin, direction and modality, into vol.
void ParseGeometry(const Header& h, std::size_t nd, const std::string& name, Volume* vol) {
    std::string key;
    if (const std::string* sp = Find(h, {"elementspacing", "elementsize"}, &key)) {
        const auto v = Numbers(*sp, nd, key, name);
        for (std::size_t a = 0; a < nd; ++a) {
            if (!(v[a] > 0)) {
                Fail(ErrorCode::kInvalidArgument, name + ": " + key + " must be positive (axis " +
                                                      std::to_string(a) + " is " +
                                                      std::to_string(v[a]) + ").");
            }
            vol->spacing[a] = v[a];
        }
    }
    if (const std::string* off = Find(h, {"offset", "origin", "position"}, &key)) {
        const auto v = Numbers(*off, nd, key, name);
        for (std::size_t a = 0; a < nd; ++a) vol->origin[a] = v[a];
    }
    const std::string* matrix = Find(h, {"transformmatrix", "rotation", "orientation"}, &key);
    if (matrix) ParseMatrix(*matrix, nd, key, name, vol);
    if (const std::string* ao = Find(h, {"anatomicalorientation"})) {
        ApplyAnatomicalOrientation(*ao, nd, matrix != nullptr, key, name, vol);
    }
    if (const std::string* mod = Find(h, {"modality"})) vol->modality = Modality(*mod);
}

// How the voxels are stored.
struct Storage {
    bool msb = false;
    bool compressed = false;
    std::int64_t compressed_size = -1;
    std::int64_t header_size = 0;
};

Storage ParseStorage(const Header& h, const std::string& name) {
    Storage st;
    std::string key;
    if (const std::string* bo = Find(h, {"elementbyteordermsb", "binarydatabyteordermsb"}, &key)) {
        st.msb = ParseBool(*bo, key, name);
    }
    if (const std::string* cd = Find(h, {"compresseddata"})) {
        st.compressed = ParseBool(*cd, "CompressedData", name);
    }
    if (const std::string* cs = Find(h, {"compresseddatasize"})) {
        if (!ParseInt(*cs, &st.compressed_size) || st.compressed_size < 0) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": CompressedDataSize '" + cs->substr(0, 32) + "' is not a byte count.");
        }
    }
    if (const std::string* hs = Find(h, {"headersize"})) {
        if (!ParseInt(*hs, &st.header_size) || st.header_size < -1) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": HeaderSize '" + hs->substr(0, 32) + "' must be -1 or a byte count.");
        }
    }
    return st;
}

// The file that holds the voxels (the header's own for LOCAL) and where they may start.
struct DataFile {
    std::unique_ptr<PlainFile> separate;  // null for LOCAL
    PlainFile* file = nullptr;
    std::string name;
    std::uint64_t start = 0;
};

DataFile OpenDataFile(const fs::path& path, PlainFile& header_file, const Header& h,
                      const std::string& name) {
    const std::string& data_file = h.fields.at("elementdatafile");
    const std::string lower_df = Lower(data_file);
    if (data_file.empty()) Fail(ErrorCode::kInvalidArgument, name + ": ElementDataFile is empty.");
    if (lower_df == "list") {
        Fail(ErrorCode::kInvalidArgument,
             name +
                 ": ElementDataFile = LIST (one file per slice) is not supported; convert the "
                 "volume to a single .mha file.");
    }
    if (data_file.find('%') != std::string::npos) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": ElementDataFile '" + data_file.substr(0, 128) +
                 "' is a file-name pattern, which is not supported; convert the volume to a "
                 "single .mha file.");
    }
    DataFile df;
    df.file = &header_file;
    df.name = name;
    if (lower_df == "local") {
        df.start = h.data_start;
        return df;
    }
    // The header's own folder, absolute: "a.mhd" alone has an empty parent_path().
    const fs::path data_path = ResolveInside(fs::absolute(path).parent_path(), data_file, name);
    df.name = data_path.filename().string();
    std::error_code ec;
    if (!fs::is_regular_file(data_path, ec)) {
        Fail(ErrorCode::kNotFound,
             name + ": the data file '" + data_file.substr(0, 256) + "' does not exist.");
    }
    df.separate = std::make_unique<PlainFile>(data_path, df.name);
    df.file = df.separate.get();
    return df;
}

// Moves df->start to the first voxel byte: HeaderSize bytes on, or (-1) `stored` bytes before
// the end of the file.
void SeekVoxels(const Storage& st, std::uint64_t stored, const std::string& name, DataFile* df) {
    const std::uint64_t size = df->file->size();
    if (st.header_size == -1) {
        if (st.compressed && st.compressed_size < 0) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": HeaderSize = -1 with compressed data needs CompressedDataSize.");
        }
        if (stored > size - std::min(size, df->start)) {
            Fail(ErrorCode::kInvalidArgument, df->name + ": the file is truncated: it holds " +
                                                  std::to_string(size - std::min(size, df->start)) +
                                                  " bytes of voxel data where the header needs " +
                                                  std::to_string(stored) + ".");
        }
        df->start = size - stored;
    } else {
        const auto skip = static_cast<std::uint64_t>(st.header_size);
        if (skip > size || df->start > size - skip) {
            Fail(ErrorCode::kInvalidArgument, df->name + ": the voxel data would start at byte " +
                                                  std::to_string(df->start + skip) +
                                                  ", past the end of the file (" +
                                                  std::to_string(size) + " bytes).");
        }
        df->start += skip;
    }
}

// The `bytes` voxel bytes from df->start on, inflated when compressed, into vol->data.
void ReadVoxelData(const DataFile& df, const Storage& st, std::uint64_t stored, std::uint64_t bytes,
                   Volume* vol) {
    const std::uint64_t avail = df.file->size() - df.start;
    if (!st.compressed) {
        if (avail < bytes) {
            Fail(ErrorCode::kInvalidArgument,
                 df.name + ": the file is truncated: it holds " + std::to_string(avail) +
                     " bytes of voxel data where the header needs " + std::to_string(bytes) + ".");
        }
        if (avail > bytes) {
            vol->warnings.push_back(df.name + ": " + std::to_string(avail - bytes) +
                                    " bytes after the voxel data were ignored.");
        }
        vol->data.resize(static_cast<std::size_t>(bytes));
        df.file->ReadAt(df.start, vol->data.data(), vol->data.size(), "voxel data");
        return;
    }
    const std::uint64_t span = st.compressed_size >= 0 ? stored : avail;
    if (span > avail) {
        Fail(ErrorCode::kInvalidArgument,
             df.name + ": the file is truncated: CompressedDataSize is " + std::to_string(span) +
                 " bytes but only " + std::to_string(avail) + " follow the header.");
    }
    if (span == 0) {
        Fail(ErrorCode::kInvalidArgument, df.name + ": the compressed voxel data is empty.");
    }
    if (span > std::numeric_limits<std::uint32_t>::max()) {
        Fail(ErrorCode::kInvalidArgument,
             df.name +
                 ": the compressed voxel data is larger than 4 GiB, which is not "
                 "supported.");
    }
    std::vector<std::uint8_t> packed(static_cast<std::size_t>(span));
    df.file->ReadAt(df.start, packed.data(), packed.size(), "compressed voxel data");
    vol->data = Inflate(packed.data(), packed.size(), bytes, df.name, bytes);
    if (vol->data.size() != bytes) {
        Fail(ErrorCode::kInvalidArgument,
             df.name + ": the compressed data is truncated: it inflates to " +
                 std::to_string(vol->data.size()) + " bytes where the header needs " +
                 std::to_string(bytes) + ".");
    }
}

}  // namespace

Volume ReadMetaImage(const fs::path& path, const ReadOptions& options) {
    const std::string name = path.filename().string();
    PlainFile file(path, name);
    const Header h = ParseHeader(file, name);

    Volume vol;
    const std::size_t nd = ParseShape(h, name, &vol);
    const std::uint64_t bytes = CheckedVoxelBytes(vol.dims, vol.type, options.limits, name);
    ParseGeometry(h, nd, name, &vol);
    const Storage st = ParseStorage(h, name);

    // Where the voxels are.
    DataFile df = OpenDataFile(path, file, h, name);
    const std::uint64_t stored =
        st.compressed
            ? (st.compressed_size >= 0 ? static_cast<std::uint64_t>(st.compressed_size) : 0)
            : bytes;
    SeekVoxels(st, stored, name, &df);
    ReadVoxelData(df, st, stored, bytes, &vol);
    if (st.msb == HostIsLittleEndian()) {
        SwapBytesInPlace(vol.data.data(), static_cast<std::size_t>(vol.VoxelCount()),
                         ScalarSize(vol.type));
    }
    vol.description = "MetaImage " + name;
    vol.Validate(name);
    return vol;
}

}  // namespace surlens::io
