// NIfTI-1 / NIfTI-2 reader (.nii, .nii.gz, .hdr/.img pairs, optionally gzipped), plus Analyze 7.5
// .hdr/.img pairs (NIfTI-1 layout with an empty magic, geometry from pixdim only).
//
// Order of work: header bytes, byte order (from sizeof_hdr), magic, dims, datatype, byte count
// checked against the limits, vox_offset, geometry, frame; only then are voxel bytes read, and
// ByteSource::ReadVoxels grows its buffer only as data arrives.
//
// Geometry: sform when sform_code > 0, else qform when qform_code > 0, else pixdim only (the
// NIfTI "method 1"). NIfTI space is RAS; SurLens is LPS, so the x and y components of the origin
// and of every axis are negated.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/labels.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "renderer/volume.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kNifti1HeaderSize = 348;
constexpr std::size_t kNifti2HeaderSize = 540;
// Extensions between the header and the voxels are skipped, never stored; a vox_offset beyond
// this is refused rather than decompressed through.
constexpr std::uint64_t kMaxVoxOffset = 1ull << 30;
constexpr int kIntentLabel = 1002;  // NIFTI_INTENT_LABEL
// Corner positions of the sform and qform further apart than this give a warning.
constexpr double kFormDisagreementMm = 0.1;

using Mat34 = std::array<std::array<double, 4>, 3>;  // rows x, y, z; columns i, j, k, offset

// Format of the file, from sizeof_hdr and magic.
enum class Flavor { kNifti1, kNifti2, kAnalyze };

struct Header {
    Flavor flavor = Flavor::kNifti1;
    bool swap = false;  // the file's byte order differs from the host's
    bool pair = false;  // voxels live in a separate .img file
    std::array<std::int64_t, 8> dim{};
    std::array<double, 8> pixdim{};
    int datatype = 0;
    int bitpix = 0;
    double vox_offset = 0;
    double scl_slope = 0;
    double scl_inter = 0;
    int xyzt_units = 0;
    int intent_code = 0;
    int qform_code = 0;
    int sform_code = 0;
    std::array<double, 3> quatern{};
    std::array<double, 3> qoffset{};
    Mat34 srow{};
    std::string descrip;
};

// Reads a T at byte offset `off` of the header, byte-swapped when the file's order differs.
template <typename T>
T Get(const std::uint8_t* h, std::size_t off, bool swap) {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, h + off, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
}

std::string ToLower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Length of the valid UTF-8 sequence starting at s[i], or 0 when it is not one.
std::size_t Utf8SequenceLength(const std::string& s, std::size_t i) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    if (c >= 0xC2 && c <= 0xDF) {
        n = 2;
    } else if (c >= 0xE0 && c <= 0xEF) {
        n = 3;
    } else if (c >= 0xF0 && c <= 0xF4) {
        n = 4;
    } else {
        return 0;
    }
    if (i + n > s.size()) return 0;
    for (std::size_t k = 1; k < n; ++k) {
        if ((static_cast<unsigned char>(s[i + k]) & 0xC0) != 0x80) return 0;
    }
    return n;
}

// The descrip field as a clean string: up to the first NUL, control characters as spaces,
// invalid UTF-8 bytes as '?', surrounding blanks trimmed.
std::string CleanText(const std::uint8_t* p, std::size_t max_len) {
    std::size_t len = 0;
    while (len < max_len && p[len] != 0) ++len;
    const std::string raw(reinterpret_cast<const char*>(p), len);
    std::string out;
    for (std::size_t i = 0; i < raw.size();) {
        const auto c = static_cast<unsigned char>(raw[i]);
        if (c < 0x80) {
            out += (c < 0x20 || c == 0x7F) ? ' ' : static_cast<char>(c);
            ++i;
        } else if (const std::size_t n = Utf8SequenceLength(raw, i); n > 0) {
            out.append(raw, i, n);
            i += n;
        } else {
            out += '?';
            ++i;
        }
    }
    const auto first = out.find_first_not_of(' ');
    if (first == std::string::npos) return "";
    const auto last = out.find_last_not_of(' ');
    return out.substr(first, last - first + 1);
}

std::string FormatNumber(double v) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.6g", v);
    return buf;
}

// Byte order and flavor from sizeof_hdr (the first 4 bytes of `h`); returns the header's size.
std::size_t DetectFlavor(const std::uint8_t* h, const std::string& name, Header* hdr) {
    const auto size_le = Get<std::int32_t>(h, 0, false);
    const auto size_sw = Get<std::int32_t>(h, 0, true);
    if (size_le == static_cast<std::int32_t>(kNifti1HeaderSize) ||
        size_sw == static_cast<std::int32_t>(kNifti1HeaderSize)) {
        hdr->flavor = Flavor::kNifti1;
        hdr->swap = size_le != static_cast<std::int32_t>(kNifti1HeaderSize);
        return kNifti1HeaderSize;
    }
    if (size_le == static_cast<std::int32_t>(kNifti2HeaderSize) ||
        size_sw == static_cast<std::int32_t>(kNifti2HeaderSize)) {
        hdr->flavor = Flavor::kNifti2;
        hdr->swap = size_le != static_cast<std::int32_t>(kNifti2HeaderSize);
        return kNifti2HeaderSize;
    }
    Fail(ErrorCode::kInvalidArgument, name + ": not a NIfTI file: the header size field is " +
                                          std::to_string(size_le) +
                                          " where NIfTI-1 has 348 and NIfTI-2 has 540.");
}

// The fields of a NIfTI-1 (or Analyze 7.5) header, after its magic.
void ParseNifti1Fields(const std::uint8_t* h, const std::string& name, bool pair_by_name,
                       Header* hdr) {
    const bool sw = hdr->swap;
    const std::uint8_t* magic = h + 344;
    if (std::memcmp(magic, "n+1\0", 4) == 0) {
        hdr->pair = false;
    } else if (std::memcmp(magic, "ni1\0", 4) == 0) {
        hdr->pair = true;
    } else if (pair_by_name && magic[0] == 0 && magic[1] == 0 && magic[2] == 0 && magic[3] == 0) {
        hdr->flavor = Flavor::kAnalyze;  // Analyze 7.5: a .hdr/.img pair without a magic
        hdr->pair = true;
    } else {
        Fail(ErrorCode::kInvalidArgument,
             name +
                 ": bad magic: a NIfTI-1 header must end in \"n+1\" (single file) or "
                 "\"ni1\" (.hdr/.img pair).");
    }
    for (int n = 0; n < 8; ++n) {
        hdr->dim[n] = Get<std::int16_t>(h, 40 + 2 * n, sw);
        hdr->pixdim[n] = Get<float>(h, 76 + 4 * n, sw);
    }
    hdr->datatype = Get<std::int16_t>(h, 70, sw);
    hdr->bitpix = Get<std::int16_t>(h, 72, sw);
    hdr->vox_offset = Get<float>(h, 108, sw);
    hdr->scl_slope = Get<float>(h, 112, sw);
    hdr->scl_inter = Get<float>(h, 116, sw);
    hdr->descrip = CleanText(h + 148, 80);
    if (hdr->flavor != Flavor::kNifti1) return;
    // In Analyze these bytes are other fields (unused1, funused3, orient, originator).
    hdr->intent_code = Get<std::int16_t>(h, 68, sw);
    hdr->xyzt_units = h[123];
    hdr->qform_code = Get<std::int16_t>(h, 252, sw);
    hdr->sform_code = Get<std::int16_t>(h, 254, sw);
    for (int n = 0; n < 3; ++n) {
        hdr->quatern[n] = Get<float>(h, 256 + 4 * n, sw);
        hdr->qoffset[n] = Get<float>(h, 268 + 4 * n, sw);
    }
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) hdr->srow[r][c] = Get<float>(h, 280 + 16 * r + 4 * c, sw);
    }
}

// The fields of a NIfTI-2 header, after its magic and signature.
void ParseNifti2Fields(const std::uint8_t* h, const std::string& name, Header* hdr) {
    const bool sw = hdr->swap;
    const std::uint8_t* magic = h + 4;
    static const std::uint8_t kTail[4] = {'\r', '\n', 0x1A, '\n'};
    if (std::memcmp(magic, "n+2\0", 4) == 0) {
        hdr->pair = false;
    } else if (std::memcmp(magic, "ni2\0", 4) == 0) {
        hdr->pair = true;
    } else {
        Fail(ErrorCode::kInvalidArgument,
             name +
                 ": bad magic: a NIfTI-2 header must start with \"n+2\" (single file) or "
                 "\"ni2\" (.hdr/.img pair).");
    }
    if (std::memcmp(magic + 4, kTail, 4) != 0) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": the NIfTI-2 signature is damaged (was the file transferred as text?).");
    }
    hdr->datatype = Get<std::int16_t>(h, 12, sw);
    hdr->bitpix = Get<std::int16_t>(h, 14, sw);
    for (int n = 0; n < 8; ++n) {
        hdr->dim[n] = Get<std::int64_t>(h, 16 + 8 * n, sw);
        hdr->pixdim[n] = Get<double>(h, 104 + 8 * n, sw);
    }
    const auto offset = Get<std::int64_t>(h, 168, sw);
    hdr->vox_offset = static_cast<double>(offset);
    hdr->scl_slope = Get<double>(h, 176, sw);
    hdr->scl_inter = Get<double>(h, 184, sw);
    hdr->descrip = CleanText(h + 240, 80);
    hdr->qform_code = Get<std::int32_t>(h, 344, sw);
    hdr->sform_code = Get<std::int32_t>(h, 348, sw);
    for (int n = 0; n < 3; ++n) {
        hdr->quatern[n] = Get<double>(h, 352 + 8 * n, sw);
        hdr->qoffset[n] = Get<double>(h, 376 + 8 * n, sw);
    }
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) hdr->srow[r][c] = Get<double>(h, 400 + 32 * r + 8 * c, sw);
    }
    hdr->xyzt_units = Get<std::int32_t>(h, 500, sw);
    hdr->intent_code = Get<std::int32_t>(h, 504, sw);
}

// Parses the header that `source` starts with; `name` names the file in errors.
Header ParseHeader(ByteSource& source, const std::string& name, bool pair_by_name) {
    std::uint8_t h[kNifti2HeaderSize] = {};
    source.ReadExact(h, 4, "header");
    Header hdr;
    const std::size_t header_size = DetectFlavor(h, name, &hdr);
    source.ReadExact(h + 4, header_size - 4, "header");
    if (hdr.flavor == Flavor::kNifti1) {
        ParseNifti1Fields(h, name, pair_by_name, &hdr);
    } else {
        ParseNifti2Fields(h, name, &hdr);
    }
    return hdr;
}

// Maps a NIfTI datatype code to a ScalarType, or refuses it naming the code.
ScalarType DatatypeToScalar(int code, const std::string& name) {
    switch (code) {
        case 2:
            return ScalarType::kU8;
        case 4:
            return ScalarType::kI16;
        case 8:
            return ScalarType::kI32;
        case 16:
            return ScalarType::kF32;
        case 64:
            return ScalarType::kF64;
        case 256:
            return ScalarType::kI8;
        case 512:
            return ScalarType::kU16;
        case 768:
            return ScalarType::kU32;
        default:
            break;
    }
    const char* what = nullptr;
    switch (code) {
        case 1:
            what = "binary (1 bit per voxel)";
            break;
        case 32:
            what = "complex64";
            break;
        case 128:
            what = "RGB24";
            break;
        case 1024:
            what = "int64";
            break;
        case 1280:
            what = "uint64";
            break;
        case 1536:
            what = "float128";
            break;
        case 1792:
            what = "complex128";
            break;
        case 2048:
            what = "complex256";
            break;
        case 2304:
            what = "RGBA32";
            break;
        default:
            break;
    }
    if (!what) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": datatype " + std::to_string(code) + " is not a NIfTI datatype code.");
    }
    if (code == 1024 || code == 1280) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": datatype " + std::to_string(code) + " (" + what +
                 ") is not supported; 64-bit integers must be converted to int32 or float64 "
                 "first.");
    }
    Fail(ErrorCode::kInvalidArgument,
         name + ": datatype " + std::to_string(code) + " (" + what +
             ") is not supported; SurLens reads scalar uint8, int8, uint16, int16, uint32, int32, "
             "float32 and float64 volumes.");
}

struct Geometry {
    Vec3d spacing{1, 1, 1};
    Vec3d origin{0, 0, 0};
    std::array<Vec3d, 3> axes{Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};  // RAS until LPS
};

double Det3(const std::array<Vec3d, 3>& a) {
    return a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
           a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
           a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
}

bool AllFinite(const Mat34& m) {
    for (const auto& row : m) {
        for (double v : row) {
            if (!std::isfinite(v)) return false;
        }
    }
    return true;
}

// Geometry from the sform; false (with *why set) when it is unusable.
bool GeometryFromSform(const Mat34& s, Geometry* g, std::string* why) {
    if (!AllFinite(s)) {
        *why = "holds a value that is not finite";
        return false;
    }
    for (int a = 0; a < 3; ++a) {
        const double norm = std::hypot(s[0][a], s[1][a], s[2][a]);
        if (!(norm > 0) || !std::isfinite(norm)) {
            *why = "has a zero column";
            return false;
        }
        g->spacing[a] = norm;
        for (int r = 0; r < 3; ++r) g->axes[a][r] = s[r][a] / norm;
    }
    if (std::abs(Det3(g->axes)) < 1e-3) {
        *why = "is degenerate (its columns are nearly coplanar)";
        return false;
    }
    for (int r = 0; r < 3; ++r) g->origin[r] = s[r][3];
    return true;
}

// Spacing from pixdim[1..3], replacing unusable values (with a warning each).
Vec3d SpacingFromPixdim(const Header& hdr, std::vector<std::string>* warnings) {
    Vec3d spacing{1, 1, 1};
    for (int a = 0; a < 3; ++a) {
        const double p = hdr.pixdim[a + 1];
        if (!std::isfinite(p) || p == 0) {
            warnings->push_back("pixdim[" + std::to_string(a + 1) + "] is " + FormatNumber(p) +
                                "; using 1 instead.");
        } else if (p < 0) {
            warnings->push_back("pixdim[" + std::to_string(a + 1) + "] is negative (" +
                                FormatNumber(p) + "); using its absolute value.");
            spacing[a] = -p;
        } else {
            spacing[a] = p;
        }
    }
    return spacing;
}

// Geometry from the quaternion (as nifti1_io's nifti_quatern_to_mat44); false when not finite.
bool GeometryFromQform(const Header& hdr, const Vec3d& spacing, Geometry* g,
                       std::vector<std::string>* warnings) {
    double b = hdr.quatern[0], c = hdr.quatern[1], d = hdr.quatern[2];
    for (int n = 0; n < 3; ++n) {
        if (!std::isfinite(hdr.quatern[n]) || !std::isfinite(hdr.qoffset[n])) return false;
    }
    double a = 1.0 - (b * b + c * c + d * d);
    if (!(a >= 1e-7)) {
        // |(b, c, d)| >= 1: a 180-degree rotation, (b, c, d) normalised.
        const double n = std::hypot(b, c, d);
        if (a < -1e-4) {
            warnings->push_back("the qform quaternion (b, c, d) has length " + FormatNumber(n) +
                                " > 1; it was normalised.");
        }
        b /= n;
        c /= n;
        d /= n;
        a = 0;
    } else {
        a = std::sqrt(a);
    }
    const double qfac = hdr.pixdim[0] < 0 ? -1.0 : 1.0;
    const double r[3][3] = {
        {a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
        {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
        {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
    for (int col = 0; col < 3; ++col) {
        const double f = col == 2 ? qfac : 1.0;
        for (int row = 0; row < 3; ++row) g->axes[col][row] = r[row][col] * f;
    }
    g->spacing = spacing;
    for (int n = 0; n < 3; ++n) g->origin[n] = hdr.qoffset[n];
    return true;
}

// Largest distance (mm) between the positions two geometries give to the volume's corners.
double CornerDisagreement(const Geometry& p, const Geometry& q, const Dims3& dims) {
    double worst = 0;
    for (int corner = 0; corner < 8; ++corner) {
        const double ijk[3] = {(corner & 1) ? static_cast<double>(dims[0] - 1) : 0.0,
                               (corner & 2) ? static_cast<double>(dims[1] - 1) : 0.0,
                               (corner & 4) ? static_cast<double>(dims[2] - 1) : 0.0};
        double d2 = 0;
        for (int c = 0; c < 3; ++c) {
            double x = p.origin[c] - q.origin[c];
            for (int a = 0; a < 3; ++a) {
                x += (p.axes[a][c] * p.spacing[a] - q.axes[a][c] * q.spacing[a]) * ijk[a];
            }
            d2 += x * x;
        }
        worst = std::max(worst, std::sqrt(d2));
    }
    return worst;
}

// Millimetres per unit of the header's spatial unit code (0 unknown: taken as mm).
double SpatialUnitScale(int xyzt_units) {
    switch (xyzt_units & 0x07) {
        case 1:
            return 1000.0;  // metres
        case 3:
            return 0.001;  // micrometres
        default:
            return 1.0;
    }
}

// Picks sform, qform or pixdim, as the standard orders them, and converts to LPS.
Geometry ChooseGeometry(const Header& hdr, const Dims3& dims, std::vector<std::string>* warnings) {
    Geometry chosen;
    bool have = false;
    Geometry sform;
    if (hdr.sform_code > 0) {
        std::string why;
        if (GeometryFromSform(hdr.srow, &sform, &why)) {
            chosen = sform;
            have = true;
        } else {
            warnings->push_back("the sform (code " + std::to_string(hdr.sform_code) + ") " + why +
                                "; it was ignored.");
        }
    }
    const bool sform_ok = have;
    if (hdr.qform_code > 0) {
        std::vector<std::string> qform_warnings;
        const Vec3d spacing = SpacingFromPixdim(hdr, &qform_warnings);
        Geometry qform;
        if (GeometryFromQform(hdr, spacing, &qform, &qform_warnings)) {
            if (sform_ok) {
                const double off = CornerDisagreement(sform, qform, dims);
                if (off > kFormDisagreementMm) {
                    warnings->push_back("the sform and the qform disagree by up to " +
                                        FormatNumber(off) + " mm; the sform was used.");
                }
            } else {
                chosen = qform;
                have = true;
                warnings->insert(warnings->end(), qform_warnings.begin(), qform_warnings.end());
            }
        } else {
            warnings->push_back("the qform (code " + std::to_string(hdr.qform_code) +
                                ") holds a value that is not finite; it was ignored.");
        }
    }
    if (!have) {
        chosen.spacing = SpacingFromPixdim(hdr, warnings);
        if (hdr.flavor != Flavor::kAnalyze && hdr.sform_code <= 0 && hdr.qform_code <= 0) {
            warnings->push_back(
                "neither sform nor qform is set; the orientation is taken as RAS from pixdim "
                "alone.");
        }
    }
    if (sform_ok) {
        double worst = 0;
        for (int a = 0; a < 3; ++a) {
            for (int b = a + 1; b < 3; ++b) {
                double dot = 0;
                for (int c = 0; c < 3; ++c) dot += chosen.axes[a][c] * chosen.axes[b][c];
                worst = std::max(worst, std::abs(dot));
            }
        }
        if (worst > 1e-4) {
            const double degrees = std::asin(std::min(1.0, worst)) * 180.0 / 3.14159265358979323846;
            warnings->push_back("the sform axes are not orthogonal (sheared by up to " +
                                FormatNumber(degrees) + " degrees).");
        }
    }
    const double unit = hdr.flavor == Flavor::kAnalyze ? 1.0 : SpatialUnitScale(hdr.xyzt_units);
    for (int a = 0; a < 3; ++a) {
        chosen.spacing[a] *= unit;
        chosen.origin[a] *= unit;
    }
    // RAS -> LPS.
    chosen.origin[0] = -chosen.origin[0];
    chosen.origin[1] = -chosen.origin[1];
    for (auto& axis : chosen.axes) {
        axis[0] = -axis[0];
        axis[1] = -axis[1];
    }
    return chosen;
}

// The file beside `path` that has the same stem and one of the extensions `exts` (lower-case,
// tried as given and in upper case, each also with .gz); empty when there is none.
fs::path FindCompanion(const fs::path& path, std::initializer_list<const char*> exts) {
    const std::string file = path.filename().string();
    std::string stem = file;
    const std::string lower = ToLower(file);
    std::size_t cut = lower.size();
    if (EndsWith(lower, ".gz")) cut -= 3;
    const auto dot = lower.rfind('.', cut == 0 ? 0 : cut - 1);
    if (dot != std::string::npos && dot > 0) stem = file.substr(0, dot);
    std::error_code ec;
    for (const char* ext : exts) {
        const std::string e(ext);
        std::string upper = e;
        std::transform(upper.begin(), upper.end(), upper.begin(),
                       [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
        for (const std::string& candidate : {stem + e, stem + e + ".gz", stem + upper,
                                             stem + upper + ".GZ", stem + upper + ".gz"}) {
            fs::path p = path.parent_path() / candidate;
            if (fs::is_regular_file(p, ec)) return p;
        }
    }
    return {};
}

// The byte offset of the voxels (in the .img of a pair); a single file's vox_offset of 0, written
// by some old tools, means "right after the header and its 4-byte extension flag".
std::int64_t CheckedVoxOffset(const Header& hdr, const std::string& name,
                              std::vector<std::string>* warnings) {
    const double v = hdr.vox_offset;
    const std::size_t header_size =
        hdr.flavor == Flavor::kNifti2 ? kNifti2HeaderSize : kNifti1HeaderSize;
    if (!hdr.pair && v == 0) {
        warnings->push_back(
            "vox_offset is 0 in a single-file NIfTI; the voxels were read from byte " +
            std::to_string(header_size + 4) + ".");
        return static_cast<std::int64_t>(header_size + 4);
    }
    const std::uint64_t min_offset = hdr.pair ? 0 : header_size;
    if (!std::isfinite(v) || v < static_cast<double>(min_offset) ||
        v > static_cast<double>(kMaxVoxOffset)) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": vox_offset " + FormatNumber(v) + " is out of range; it must lie between " +
                 std::to_string(min_offset) + " and " + std::to_string(kMaxVoxOffset) + " bytes.");
    }
    if (v != std::floor(v)) {
        warnings->push_back("vox_offset " + FormatNumber(v) + " is not a whole number; " +
                            std::to_string(static_cast<std::int64_t>(v)) + " was used.");
    }
    return static_cast<std::int64_t>(v);
}

// Skips `n` bytes of `src`, refusing first when an uncompressed file is too short.
void SkipChecked(ByteSource& src, std::uint64_t n, const std::string& what_sentence,
                 const char* what) {
    const std::int64_t left = src.Remaining();
    if (left >= 0 && static_cast<std::uint64_t>(left) < n) {
        Fail(ErrorCode::kInvalidArgument, src.name() + ": " + what_sentence);
    }
    src.Skip(n, what);
}

// The image's extent from dim[]: dim[0] axes; 1..3 space, 4 time, 5..7 must be 1.
struct Shape {
    Dims3 dims{};
    std::int64_t frames = 1;
};

Shape CheckedShape(const Header& hdr, const std::string& header_name, const ReadLimits& limits) {
    const std::int64_t ndim = hdr.dim[0];
    if (ndim < 1 || ndim > 7) {
        Fail(ErrorCode::kInvalidArgument,
             header_name + ": dim[0] is " + std::to_string(ndim) + "; it must be 1 to 7.");
    }
    for (std::int64_t n = 1; n <= ndim; ++n) {
        if (hdr.dim[n] < 1) {
            Fail(ErrorCode::kInvalidArgument, header_name + ": dim[" + std::to_string(n) + "] is " +
                                                  std::to_string(hdr.dim[n]) +
                                                  "; every dimension must be at least 1.");
        }
    }
    for (std::int64_t n = 5; n <= ndim; ++n) {
        if (hdr.dim[n] != 1) {
            Fail(ErrorCode::kInvalidArgument,
                 header_name + ": dim[" + std::to_string(n) + "] is " + std::to_string(hdr.dim[n]) +
                     "; volumes with more than four dimensions are not supported.");
        }
    }
    Shape shape;
    shape.dims = {hdr.dim[1], ndim >= 2 ? hdr.dim[2] : 1, ndim >= 3 ? hdr.dim[3] : 1};
    shape.frames = ndim >= 4 ? hdr.dim[4] : 1;
    if (shape.frames > limits.max_dim) {
        Fail(ErrorCode::kInvalidArgument,
             header_name + ": the header claims " + std::to_string(shape.frames) +
                 " frames, over the limit of " + std::to_string(limits.max_dim) + ".");
    }
    return shape;
}

// scl_slope 0 or not finite: no scaling (NIfTI-1 standard, section on scl_slope).
void ApplyScaling(const Header& hdr, Volume* vol) {
    if (!std::isfinite(hdr.scl_slope) || hdr.scl_slope == 0) return;
    vol->slope = hdr.scl_slope;
    if (std::isfinite(hdr.scl_inter)) {
        vol->intercept = hdr.scl_inter;
    } else {
        vol->warnings.push_back("scl_inter is not finite; 0 was used.");
    }
}

// Where the voxels are: after the header in the same file (`header_source`, taken over), or in
// the .img beside it (the header is closed first). *skip: bytes from the source's position to
// the voxels.
std::unique_ptr<ByteSource> OpenVoxelSource(const fs::path& path, const fs::path& header_path,
                                            bool given_img, const Header& hdr,
                                            std::unique_ptr<ByteSource> header_source,
                                            std::uint64_t* skip) {
    const std::string name = path.filename().string();
    const std::string header_name = header_path.filename().string();
    if (hdr.pair) {
        fs::path image_path = path;
        if (!given_img) {
            image_path = FindCompanion(header_path, {".img"});
            if (image_path.empty()) {
                Fail(ErrorCode::kNotFound,
                     header_name +
                         ": the header is one of a .hdr/.img pair, but no image file "
                         "(.img) with the same name lies beside it.");
            }
        }
        header_source.reset();
        return ByteSource::Open(image_path);
    }
    if (given_img) {
        Fail(ErrorCode::kInvalidArgument,
             header_name +
                 ": the header says it is a single-file NIfTI (\"n+1\"/\"n+2\"), "
                 "yet it was opened through the image file " +
                 name + ".");
    }
    *skip -= hdr.flavor == Flavor::kNifti2 ? kNifti2HeaderSize : kNifti1HeaderSize;
    return header_source;
}

// Skips the extensions and the frames before `frame`, then reads that frame's voxels.
std::vector<std::uint8_t> ReadFrame(ByteSource& src, std::uint64_t skip, std::int64_t vox_offset,
                                    std::uint64_t frame_bytes, std::int64_t frame,
                                    std::int64_t frames, const std::string& name) {
    SkipChecked(src, skip,
                "vox_offset " + std::to_string(vox_offset) + " points past the end of the file.",
                "header extensions");
    std::uint64_t frame_skip = 0;
    if (__builtin_mul_overflow(frame_bytes, static_cast<std::uint64_t>(frame), &frame_skip)) {
        Fail(ErrorCode::kResourceExhausted,
             name + ": frame " + std::to_string(frame) + " lies beyond any file size.");
    }
    SkipChecked(src, frame_skip,
                "the file is truncated: frame " + std::to_string(frame) + " starts past its end.",
                "earlier frames");
    std::vector<std::uint8_t> data = src.ReadVoxels(frame_bytes);
    if (src.compressed() && frame == frames - 1) {
        // Reading one byte past the last frame makes zlib check the gzip trailer (CRC and
        // length), so a corrupt stream is caught even when its deflate blocks decode.
        std::uint8_t extra = 0;
        (void)src.Read(&extra, 1);
    }
    return data;
}

}  // namespace

Volume ReadNifti(const fs::path& path, const ReadOptions& options) {
    const std::string name = path.filename().string();
    const std::string ext = LowerExtension(path);
    const bool given_img = ext == "img" || ext == "img.gz";
    const bool pair_by_name = given_img || ext == "hdr" || ext == "hdr.gz";

    fs::path header_path = path;
    if (given_img) {
        header_path = FindCompanion(path, {".hdr"});
        if (header_path.empty()) {
            Fail(ErrorCode::kNotFound,
                 name + ": no header file (.hdr) with the same name lies beside this image file.");
        }
    }
    std::unique_ptr<ByteSource> header_source = ByteSource::Open(header_path);
    const std::string header_name = header_path.filename().string();
    const Header hdr = ParseHeader(*header_source, header_name, pair_by_name);

    const Shape shape = CheckedShape(hdr, header_name, options.limits);
    const ScalarType type = DatatypeToScalar(hdr.datatype, header_name);
    const std::uint64_t frame_bytes =
        CheckedVoxelBytes(shape.dims, type, options.limits, header_name);
    Volume vol;
    const std::int64_t vox_offset = CheckedVoxOffset(hdr, header_name, &vol.warnings);
    vol.dims = shape.dims;
    vol.type = type;
    vol.frames = shape.frames;
    if (hdr.bitpix != static_cast<int>(8 * ScalarSize(type))) {
        vol.warnings.push_back("bitpix is " + std::to_string(hdr.bitpix) + " but datatype " +
                               std::to_string(hdr.datatype) + " has " +
                               std::to_string(8 * ScalarSize(type)) +
                               " bits; the datatype was used.");
    }

    const Geometry g = ChooseGeometry(hdr, shape.dims, &vol.warnings);
    vol.spacing = g.spacing;
    vol.origin = g.origin;
    vol.axes = g.axes;
    ApplyScaling(hdr, &vol);

    if (options.frame < 0 || options.frame >= shape.frames) {
        Fail(ErrorCode::kInvalidArgument, name + ": frame " + std::to_string(options.frame) +
                                              " was requested but the file " + "holds " +
                                              std::to_string(shape.frames) +
                                              (shape.frames == 1 ? " frame." : " frames."));
    }
    vol.frame = options.frame;

    std::uint64_t skip = static_cast<std::uint64_t>(vox_offset);
    const std::unique_ptr<ByteSource> data_source =
        OpenVoxelSource(path, header_path, given_img, hdr, std::move(header_source), &skip);
    vol.data =
        ReadFrame(*data_source, skip, vox_offset, frame_bytes, options.frame, shape.frames, name);
    if (hdr.swap) SwapBytesInPlace(vol.data.data(), vol.VoxelCount(), ScalarSize(type));

    const char* format = hdr.flavor == Flavor::kNifti1   ? "NIfTI-1 "
                         : hdr.flavor == Flavor::kNifti2 ? "NIfTI-2 "
                                                         : "Analyze 7.5 ";
    vol.description = format + name;
    if (!hdr.descrip.empty()) vol.description += " (" + hdr.descrip + ")";
    vol.Validate(name);
    // A label map by its intent, or by the colour table / label names beside it (mricron ships
    // aal.nii.lut and aal.nii.txt beside aal.nii.gz).
    vol.is_label_map = hdr.intent_code == kIntentLabel;
    if (options.label_sidecars) AttachLabelSidecars(path, &vol);
    return vol;
}

}  // namespace surlens::io
