// DICOM series reader (DCMTK).
//
// ReadDicomSeries(path): `path` is a folder (scanned recursively, bounded, symbolic-link loops
// visited once) or one file (that object alone, e.g. a multi-frame). Two passes:
//   1. headers: every candidate file (DICM after the preamble, or a data set without meta header)
//      is parsed by DCMTK with large values left on disk; image objects (PixelData, Rows, Columns)
//      become frame records with their geometry (per-frame/shared functional groups,
//      GridFrameOffsetVector, or the plain image plane attributes) and are checked: pixel format,
//      transfer syntax, pixel data length against Rows x Columns x frames, RLE fragment headers;
//   2. pixels: only the files of the chosen series are opened again and their frames decoded one
//      by one with DcmPixelData::getUncompressedFrame (native data is read straight from the
//      file into the volume; JPEG, JPEG-LS and RLE go through DCMTK's codecs). This is used
//      instead of chooseRepresentation(EXS_LittleEndianExplicit) so that a multi-frame object is
//      never held decompressed beside the volume.
// Choices (each reported in Volume::warnings when it applies):
//   - the series named in ReadOptions::series_uid, else the series with the largest loadable
//     stack; copies of one SOP instance count once;
//   - within the series, the largest stack of frames with equal size, pixel format and
//     orientation; the others (localizers, a second orientation) are excluded;
//   - slices sorted by ImagePositionPatient along the normal row x column; slice spacing is the
//     median distance between positions (never SliceThickness);
//   - a gap of a whole number of slices is filled with the series minimum so that every index
//     keeps its true position; other uneven spacing is stacked at the median;
//   - gantry tilt: the third axis is the actual slice-to-slice direction (a sheared grid);
//   - the same number of slices at every position is a 4-D series: ReadOptions::frame picks one;
//     uneven duplicates keep the first by InstanceNumber;
//   - differing rescale between slices: float32 with each slice's rescale applied;
//   - in a folder scan, files that cannot be parsed or whose pixel data is truncated are skipped
//     with a warning naming them (the gap they leave is reported like any missing slice); a
//     single file with such a problem is an error.
// Refused with a clear error: JPEG 2000 and other transfer syntaxes DCMTK cannot decode, colour
// images, BitsAllocated other than 8/16/32. Nothing from the patient module (names, IDs, dates)
// goes into descriptions, warnings or errors.
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <set>
#include <string>
#include <system_error>
#include <thread>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dccodec.h"
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcdict.h"
#include "dcmtk/dcmdata/dcfcache.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcpixel.h"
#include "dcmtk/dcmdata/dcpixseq.h"
#include "dcmtk/dcmdata/dcpxitem.h"
#include "dcmtk/dcmdata/dcrledrg.h"
#include "dcmtk/dcmdata/dcsequen.h"
#include "dcmtk/dcmdata/dcvr.h"
#include "dcmtk/dcmdata/dcxfer.h"
#include "dcmtk/dcmjpeg/djdecode.h"
#include "dcmtk/dcmjpls/djdecode.h"
#include "dcmtk/oflog/oflog.h"
#include "renderer/error.h"
#include "renderer/io/dicom_text.h"
#include "renderer/io/reader.h"
#include "renderer/vec3.h"
#include "zlib.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

// Bounds of a folder scan.
constexpr std::size_t kMaxFiles = 100000;           // regular files under the folder
constexpr std::size_t kMaxDirEntries = 1000000;     // directory entries visited in all
constexpr int kMaxDepth = 32;                       // folder nesting
constexpr std::size_t kMaxFrameRecords = 1u << 20;  // frames over all image objects
constexpr std::int64_t kMaxFramesPerObject = 1 << 20;
// Decoded bytes may exceed compressed bytes by this factor (plus a fixed allowance) before the
// claim is refused: blank slices compress very well, but a 1 KiB file claiming gigabytes is not
// believed.
constexpr double kMaxCompressionRatio = 1000.0;
constexpr std::uint64_t kCompressionAllowance = 64ull << 20;
constexpr int kMaxStacks = 64;          // distinct (size, orientation) groups tracked
constexpr std::size_t kMaxListed = 10;  // series or files named in one message

// Geometry tolerances.
constexpr double kOrientationTolerance = 5e-3;  // per direction-cosine component
constexpr double kSamePositionMm = 1e-3;        // slices closer than this share a position
constexpr double kUnevenFraction = 0.01;        // >1% spacing variation is "uneven"
constexpr double kTiltDegrees = 0.05;           // drift off the normal beyond this is a tilt

// ---------------------------------------------------------------------------------------------
// DCMTK set-up: decoders registered once (thread-safe), DCMTK's own logging silenced (problems
// are reported through surlens::Error and Volume::warnings instead).

void InitDcmtk() {
    static std::once_flag once;
    std::call_once(once, [] {
        OFLog::getLogger("dcmtk").setLogLevel(OFLogger::OFF_LOG_LEVEL);
        // Elements written as UN (e.g. by gdcmconv) but known to the dictionary get their real
        // VR back, so their values can be read (process-wide DCMTK setting).
        dcmEnableUnknownVRConversion.set(OFTrue);
        DJDecoderRegistration::registerCodecs();
        DJLSDecoderRegistration::registerCodecs();
        DcmRLEDecoderRegistration::registerCodecs();
    });
    if (!dcmDataDict.isDictionaryLoaded()) {
        Fail(ErrorCode::kInternal,
             "DCMTK's data dictionary is not loaded (install dcmtk's dicom.dic or set "
             "DCMDICTPATH); DICOM files cannot be read.");
    }
}

// ---------------------------------------------------------------------------------------------
// Small helpers.

using vec3::Add;
using vec3::Cross;
using vec3::Dot;
using vec3::Norm;
using vec3::Scale;
using vec3::Sub;

std::string Fmt(double v, int digits = 4) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
    return buf;
}

// DICOM strings may be in any character set: keep printable ASCII (so descriptions stay valid
// UTF-8 for the API), trim padding, bound the length.
std::string Printable(const OFString& in, std::size_t max_len = 64) {
    std::string out;
    for (std::size_t n = 0; n < in.size() && out.size() < max_len; ++n) {
        const unsigned char c = static_cast<unsigned char>(in[n]);
        out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    while (!out.empty() && out.front() == ' ') out.erase(out.begin());
    return out;
}

}  // namespace

std::string DicomText(DcmItem* item, const DcmTagKey& tag, std::size_t max_len) {
    OFString value;
    if (item == nullptr || item->findAndGetOFString(tag, value).bad()) return {};
    return Printable(value, max_len);
}

namespace {

// Reads `n` finite numbers of a multi-valued DS/FD attribute; false if absent or malformed.
bool GetDoubles(DcmItem* item, const DcmTagKey& tag, double* out, unsigned long n) {
    if (item == nullptr) return false;
    for (unsigned long i = 0; i < n; ++i) {
        Float64 v = 0;
        if (item->findAndGetFloat64(tag, v, i).bad() || !std::isfinite(v)) return false;
        out[i] = v;
    }
    return true;
}

bool GetDouble(DcmItem* item, const DcmTagKey& tag, double* out) {
    return GetDoubles(item, tag, out, 1);
}

// First item of a sequence in `item`, or null.
DcmItem* SequenceItem(DcmItem* item, const DcmTagKey& seq) {
    if (item == nullptr) return nullptr;
    DcmItem* child = nullptr;
    if (item->findAndGetSequenceItem(seq, child, 0).bad()) return nullptr;
    return child;
}

// All items of a sequence in order (iterated in O(n): DcmSequenceOfItems::getItem is O(index)).
std::vector<DcmItem*> SequenceItems(DcmItem* item, const DcmTagKey& seq, std::size_t max_items) {
    std::vector<DcmItem*> items;
    DcmSequenceOfItems* sq = nullptr;
    if (item == nullptr || item->findAndGetSequence(seq, sq).bad() || sq == nullptr) return items;
    for (DcmObject* obj = sq->nextInContainer(nullptr); obj != nullptr && items.size() < max_items;
         obj = sq->nextInContainer(obj)) {
        items.push_back(static_cast<DcmItem*>(obj));
    }
    return items;
}

// Row/column direction cosines, orthonormalised; false if absent or degenerate.
bool GetOrientation(DcmItem* item, Vec3d* row, Vec3d* col) {
    double v[6];
    if (!GetDoubles(item, DCM_ImageOrientationPatient, v, 6)) return false;
    Vec3d r{v[0], v[1], v[2]}, c{v[3], v[4], v[5]};
    const double nr = Norm(r), nc = Norm(c);
    if (!(nr > 0.5 && nr < 1.5 && nc > 0.5 && nc < 1.5)) return false;
    r = Scale(r, 1.0 / nr);
    c = Scale(c, 1.0 / nc);
    const double d = Dot(r, c);
    if (std::abs(d) > 0.05) return false;  // not a plane: far from orthogonal
    c = Sub(c, Scale(r, d));
    c = Scale(c, 1.0 / Norm(c));
    *row = r;
    *col = c;
    return true;
}

// ---------------------------------------------------------------------------------------------
// Records of the header pass.

struct ObjectInfo {
    fs::path path;
    std::string display;  // path as shown in messages
    std::string series_uid, sop_uid, series_description, modality, photometric;
    std::uint32_t rows = 0, cols = 0;
    std::uint16_t bits_allocated = 0, bits_stored = 0, high_bit = 0;
    bool is_signed = false;
    std::uint16_t samples = 1;
    std::int64_t frames = 1;
    std::int32_t instance = 0;
    bool big_endian = false;
    bool encapsulated = false;
    std::uint64_t frame_bytes = 0;       // one decoded frame
    std::uint64_t compressed_bytes = 0;  // encapsulated: bytes in all fragments
    std::string problem;                 // why it cannot be loaded; empty if it can
    ErrorCode problem_code = ErrorCode::kInvalidArgument;
    std::size_t first_frame = 0;     // index of its first record in the frame list
    std::vector<std::string> notes;  // per-object warnings (synthesised frame positions ...)
    DicomIdentity identity;          // study/patient/series identification (Volume::identity)
};

struct FrameInfo {
    std::uint32_t object = 0;
    std::uint32_t frame = 0;
    bool has_position = false;
    Vec3d position{0, 0, 0};
    bool has_orientation = false;
    Vec3d row{1, 0, 0}, col{0, 1, 0};
    bool has_pixel_spacing = false;
    bool imager_spacing = false;       // from ImagerPixelSpacing (projection images)
    double pixel_spacing[2] = {1, 1};  // DICOM order: between rows, between columns
    double slope = 1, intercept = 0;
    double thickness = 0;  // SliceThickness, 0 if unknown
    double between = 0;    // SpacingBetweenSlices, 0 if unknown
};

enum class Kind { kNotDicom, kUnreadable, kNonImage, kImage };

struct ParseResult {
    Kind kind = Kind::kNotDicom;
    std::string reason;    // kUnreadable: why
    std::string modality;  // kNonImage: for the message
};

std::string ConditionText(const OFCondition& cond) {
    if (cond == EC_StreamNotifyClient) {
        return "the file is truncated (it ends inside an element; DCMTK: " +
               std::string(cond.text()) + ")";
    }
    return "DCMTK cannot parse it (" + std::string(cond.text()) + ")";
}

// What the first bytes of a file say.
struct Sniff {
    bool dicm = false;      // DICM after the 128-byte preamble
    bool dataset = false;   // no preamble, but it starts like a data set (group 0002 or 0008)
    bool deflated = false;  // meta header names Deflated Explicit VR Little Endian
    std::uint64_t dataset_offset = 0;  // deflated: where the compressed data set starts
    std::uint64_t file_size = 0;
    bool Candidate() const { return dicm || dataset; }
};

constexpr const char* kDeflatedUid = "1.2.840.10008.1.2.1.99";

Sniff SniffFile(const fs::path& path) {
    Sniff sn;
    std::ifstream in(path, std::ios::binary);
    if (!in) return sn;
    std::vector<unsigned char> buf(16384);
    in.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
    const auto got = static_cast<std::size_t>(in.gcount());
    std::error_code ec;
    sn.file_size = fs::file_size(path, ec);
    if (got >= 132 && std::memcmp(buf.data() + 128, "DICM", 4) == 0) {
        sn.dicm = true;
    } else if (got >= 8) {
        const unsigned group_le = buf[0] | (buf[1] << 8);
        const unsigned group_be = (buf[0] << 8) | buf[1];
        sn.dataset =
            group_le == 0x0008 || group_le == 0x0002 || group_be == 0x0008 || group_be == 0x0002;
        return sn;
    } else {
        return sn;
    }
    // The meta header (explicit VR little endian): find TransferSyntaxUID and where it ends.
    auto u16 = [&](std::size_t at) { return static_cast<unsigned>(buf[at] | (buf[at + 1] << 8)); };
    auto u32 = [&](std::size_t at) {
        return static_cast<std::uint64_t>(u16(at)) |
               (static_cast<std::uint64_t>(u16(at + 2)) << 16);
    };
    std::size_t at = 132;
    std::uint64_t meta_end = 0;
    for (int n = 0; n < 64 && at + 8 <= got && u16(at) == 0x0002; ++n) {
        const unsigned element = u16(at + 2);
        const std::string vr{static_cast<char>(buf[at + 4]), static_cast<char>(buf[at + 5])};
        const bool long_form =
            vr == "OB" || vr == "OW" || vr == "OF" || vr == "SQ" || vr == "UT" || vr == "UN";
        std::uint64_t length = 0;
        std::size_t value = 0;
        if (long_form) {
            if (at + 12 > got) break;
            length = u32(at + 8);
            value = at + 12;
        } else {
            length = u16(at + 6);
            value = at + 8;
        }
        if (value + length > got) break;
        if (element == 0x0000 && length == 4) meta_end = value + 4 + u32(value);
        if (element == 0x0010) {
            std::string uid(reinterpret_cast<const char*>(buf.data() + value),
                            static_cast<std::size_t>(length));
            while (!uid.empty() && (uid.back() == '\0' || uid.back() == ' ')) uid.pop_back();
            sn.deflated = uid == kDeflatedUid;
        }
        at = value + static_cast<std::size_t>(length);
    }
    sn.dataset_offset = meta_end > 0 ? meta_end : at;
    return sn;
}

// Raw deflate (RFC 1951, as DICOM specifies; zlib-wrapped data is accepted too), bounded.
bool InflateDataSet(const std::vector<std::uint8_t>& in, std::uint64_t max_out,
                    std::vector<std::uint8_t>* out, std::string* error) {
    for (const int window : {-15, 15}) {
        z_stream zs{};
        if (inflateInit2(&zs, window) != Z_OK) {
            *error = "zlib cannot be initialised";
            return false;
        }
        out->clear();
        zs.next_in = const_cast<Bytef*>(in.data());
        zs.avail_in = static_cast<uInt>(std::min<std::size_t>(in.size(), UINT32_MAX));
        int rc = Z_OK;
        std::vector<std::uint8_t> chunk(1 << 16);
        while (rc == Z_OK) {
            zs.next_out = chunk.data();
            zs.avail_out = static_cast<uInt>(chunk.size());
            rc = inflate(&zs, Z_NO_FLUSH);
            const std::size_t produced = chunk.size() - zs.avail_out;
            if (out->size() + produced > max_out) {
                inflateEnd(&zs);
                *error = "the deflated data set inflates to more than " + std::to_string(max_out) +
                         " bytes";
                return false;
            }
            out->insert(out->end(), chunk.data(), chunk.data() + produced);
            if (rc == Z_BUF_ERROR && zs.avail_in == 0) break;  // input ended without Z_STREAM_END
            if (rc == Z_BUF_ERROR) rc = Z_OK;
        }
        inflateEnd(&zs);
        if (rc == Z_STREAM_END || (rc == Z_BUF_ERROR && !out->empty())) return true;
        if (window == 15) break;
    }
    *error = "the deflated data set is corrupt (zlib cannot inflate it)";
    return false;
}

// One parsed DICOM object. Large values stay in the file (read on demand). Deflated files are
// the exception that needs care: DCMTK inflates them while parsing and, not knowing how much data
// follows, allocates whatever an element's length claims (up to 4 GiB) before reading it (it
// does the same for data sets in memory). Only for plain files does it check each length against
// the bytes left in the file. So a deflated data set is inflated here within a bound, written to
// a temporary file as Explicit VR Little Endian, and parsed from there.
class LoadedObject {
  public:
    LoadedObject() = default;
    LoadedObject(const LoadedObject&) = delete;
    LoadedObject& operator=(const LoadedObject&) = delete;
    ~LoadedObject() {
        if (!temp_.empty()) {
            std::error_code ec;
            fs::remove(temp_, ec);
        }
    }

    // Empty on success, else why the file cannot be parsed.
    std::string Load(const fs::path& path, const Sniff& sniff, const ReadLimits& limits) {
        fs::path source = path;
        if (sniff.deflated) {
            std::string error = Inflate(path, sniff, limits);
            if (!error.empty()) return error;
            source = temp_;
        }
        const OFCondition cond =
            file_.loadFile(source.c_str(), EXS_Unknown, EGL_noChange, 4096, ERM_autoDetect);
        if (cond.bad()) return ConditionText(cond);
        return {};
    }
    DcmDataset* dataset() { return file_.getDataset(); }

  private:
    std::string Inflate(const fs::path& path, const Sniff& sniff, const ReadLimits& limits) {
        if (sniff.dataset_offset >= sniff.file_size) return "the deflated data set is missing";
        const std::uint64_t compressed = sniff.file_size - sniff.dataset_offset;
        if (compressed > limits.max_bytes) return "the deflated data set is too large";
        std::vector<std::uint8_t> in(static_cast<std::size_t>(compressed));
        {
            std::ifstream f(path, std::ios::binary);
            f.seekg(static_cast<std::streamoff>(sniff.dataset_offset));
            f.read(reinterpret_cast<char*>(in.data()), static_cast<std::streamsize>(in.size()));
            if (static_cast<std::uint64_t>(f.gcount()) != compressed) {
                return "the file cannot be read";
            }
        }
        const double bound = std::min(static_cast<double>(limits.max_bytes),
                                      kMaxCompressionRatio * static_cast<double>(compressed) +
                                          static_cast<double>(kCompressionAllowance));
        std::vector<std::uint8_t> inflated;
        std::string error;
        if (!InflateDataSet(in, static_cast<std::uint64_t>(bound), &inflated, &error)) {
            return error;
        }
        in.clear();
        in.shrink_to_fit();
        static std::atomic<std::uint64_t> counter{0};
        std::error_code ec;
        temp_ = fs::temp_directory_path(ec) / ("surlens-inflated-" + std::to_string(::getpid()) +
                                               "-" + std::to_string(counter.fetch_add(1)) + ".dcm");
        std::ofstream out(temp_, std::ios::binary | std::ios::trunc);
        // Preamble, DICM, and a meta header that names Explicit VR Little Endian.
        static const char kUid[] = "1.2.840.10008.1.2.1";  // 19 characters + NUL pad = 20
        const unsigned char meta[] = {0x02, 0x00, 0x00, 0x00, 'U',  'L',  0x04, 0x00, 28, 0,
                                      0,    0,    0x02, 0x00, 0x10, 0x00, 'U',  'I',  20, 0};
        const std::string preamble(128, '\0');
        out.write(preamble.data(), 128);
        out.write("DICM", 4);
        out.write(reinterpret_cast<const char*>(meta), sizeof(meta));
        out.write(kUid, 20);
        out.write(reinterpret_cast<const char*>(inflated.data()),
                  static_cast<std::streamsize>(inflated.size()));
        out.close();
        if (!out) return "the inflated data set cannot be written to a temporary file";
        return {};
    }

    DcmFileFormat file_;
    fs::path temp_;
};

bool IsJpeg2000(E_TransferSyntax xfer) {
    return xfer == EXS_JPEG2000LosslessOnly || xfer == EXS_JPEG2000 ||
           xfer == EXS_JPEG2000MulticomponentLosslessOnly || xfer == EXS_JPEG2000Multicomponent;
}

// Decides whether the object's pixel format can become a scalar volume; empty if so.
std::string PixelFormatProblem(const ObjectInfo& o) {
    const bool colour =
        o.samples != 1 || !(o.photometric.empty() || o.photometric == "MONOCHROME1" ||
                            o.photometric == "MONOCHROME2");
    if (colour) {
        return "a colour image (PhotometricInterpretation " +
               (o.photometric.empty() ? std::string("unknown") : o.photometric) +
               ", SamplesPerPixel " + std::to_string(o.samples) +
               "), not a scalar volume; SurLens loads greyscale images only";
    }
    if (o.bits_allocated != 8 && o.bits_allocated != 16 && o.bits_allocated != 32) {
        return "BitsAllocated " + std::to_string(o.bits_allocated) +
               " is not supported (8, 16 or 32 bits per sample only" +
               (o.bits_allocated == 1 ? std::string(", a 1-bit segmentation cannot be loaded")
                                      : std::string()) +
               ")";
    }
    if (o.bits_stored == 0 || o.bits_stored > o.bits_allocated || o.high_bit + 1u < o.bits_stored ||
        o.high_bit >= o.bits_allocated) {
        return "inconsistent bit depth (BitsAllocated " + std::to_string(o.bits_allocated) +
               ", BitsStored " + std::to_string(o.bits_stored) + ", HighBit " +
               std::to_string(o.high_bit) + ")";
    }
    return {};
}

// RLE Lossless (PS3.5 annex G): every frame is one fragment that starts with a 64-byte header of
// 16 little-endian words: the segment count (one per byte of a sample), then the segment offsets.
// DCMTK 3.6.7 follows the offsets without checking them against the fragment (a fuzzed header
// makes it read far outside the buffer), so they are checked here first.
std::string RleHeaderProblem(DcmPixelItem* item, const ObjectInfo& o, DcmFileCache* cache) {
    const std::uint64_t length = item->getLength();
    if (length < 64) return "an RLE fragment is shorter than its 64-byte header";
    std::uint8_t header[64];
    if (item->getPartialValue(header, 0, 64, cache).bad()) {
        return "an RLE fragment header cannot be read";
    }
    auto word = [&](int n) {
        return static_cast<std::uint64_t>(header[4 * n]) |
               (static_cast<std::uint64_t>(header[4 * n + 1]) << 8) |
               (static_cast<std::uint64_t>(header[4 * n + 2]) << 16) |
               (static_cast<std::uint64_t>(header[4 * n + 3]) << 24);
    };
    const std::uint64_t segments = word(0);
    const std::uint64_t expected = std::uint64_t{o.samples} * (o.bits_allocated / 8u);
    if (segments != expected) {
        return "an RLE fragment has " + std::to_string(segments) + " segments where " +
               std::to_string(expected) + " are needed";
    }
    std::uint64_t previous = 0;
    for (int n = 1; n <= static_cast<int>(segments); ++n) {
        const std::uint64_t offset = word(n);
        if ((n == 1 && offset != 64) || (n > 1 && offset <= previous) || offset >= length) {
            return "an RLE fragment header has an invalid segment offset (" +
                   std::to_string(offset) + " in a fragment of " + std::to_string(length) +
                   " bytes)";
        }
        previous = offset;
    }
    return {};
}

// Parses one file's header into `objects`/`frames`. Large values (pixel data) stay on disk.
ParseResult ParseObject(const fs::path& path, const std::string& display, const ReadLimits& limits,
                        std::vector<ObjectInfo>* objects, std::vector<FrameInfo>* frames) {
    ParseResult result;
    const Sniff sniff = SniffFile(path);
    if (!sniff.Candidate()) return result;
    LoadedObject file;
    const std::string failure = file.Load(path, sniff, limits);
    if (!failure.empty()) {
        // Without the DICM magic the first bytes were only a guess: not a DICOM file after all.
        if (!sniff.dicm) return result;
        result.kind = Kind::kUnreadable;
        result.reason = failure;
        return result;
    }
    DcmDataset* ds = file.dataset();
    ObjectInfo o;
    o.path = path;
    o.display = display;
    o.modality = DicomText(ds, DCM_Modality, 16);
    Uint16 rows = 0, cols = 0;
    DcmElement* pixel_element = nullptr;
    const bool has_pixels =
        ds->findAndGetElement(DCM_PixelData, pixel_element).good() && pixel_element != nullptr;
    ds->findAndGetUint16(DCM_Rows, rows);
    ds->findAndGetUint16(DCM_Columns, cols);
    if (!has_pixels || rows == 0 || cols == 0) {
        result.kind = Kind::kNonImage;
        result.modality = o.modality;
        return result;
    }
    result.kind = Kind::kImage;
    o.rows = rows;
    o.cols = cols;
    o.series_uid = DicomText(ds, DCM_SeriesInstanceUID, 64);
    o.sop_uid = DicomText(ds, DCM_SOPInstanceUID, 64);
    o.series_description = DicomText(ds, DCM_SeriesDescription, 64);
    o.photometric = DicomText(ds, DCM_PhotometricInterpretation, 16);
    {
        DicomIdentity& id = o.identity;
        id.study_uid = DicomText(ds, DCM_StudyInstanceUID, 64);
        id.series_uid = o.series_uid;
        id.patient_name = DicomText(ds, DCM_PatientName, 324);
        id.patient_id = DicomText(ds, DCM_PatientID, 64);
        id.birth_date = DicomText(ds, DCM_PatientBirthDate, 8);
        id.sex = DicomText(ds, DCM_PatientSex, 16);
        id.study_date = DicomText(ds, DCM_StudyDate, 8);
        id.study_description = DicomText(ds, DCM_StudyDescription, 64);
        id.accession = DicomText(ds, DCM_AccessionNumber, 16);
        id.series_description = o.series_description;
        Sint32 number = 0;
        if (ds->findAndGetSint32(DCM_SeriesNumber, number).good()) id.series_number = number;
    }
    Uint16 u16 = 0;
    if (ds->findAndGetUint16(DCM_SamplesPerPixel, u16).good()) o.samples = u16;
    if (ds->findAndGetUint16(DCM_BitsAllocated, u16).good()) o.bits_allocated = u16;
    o.bits_stored = o.bits_allocated;
    if (ds->findAndGetUint16(DCM_BitsStored, u16).good()) o.bits_stored = u16;
    o.high_bit = o.bits_stored > 0 ? static_cast<Uint16>(o.bits_stored - 1) : 0;
    if (ds->findAndGetUint16(DCM_HighBit, u16).good()) o.high_bit = u16;
    if (ds->findAndGetUint16(DCM_PixelRepresentation, u16).good()) o.is_signed = u16 == 1;
    Sint32 s32 = 0;
    if (ds->findAndGetSint32(DCM_InstanceNumber, s32).good()) o.instance = s32;
    OFString frames_text;
    if (ds->findAndGetOFString(DCM_NumberOfFrames, frames_text).good() && !frames_text.empty()) {
        Sint32 nf = 0;
        if (ds->findAndGetSint32(DCM_NumberOfFrames, nf).bad() || nf < 1) {
            o.problem = "NumberOfFrames '" + Printable(frames_text, 16) + "' is not a count";
        } else if (nf > kMaxFramesPerObject) {
            o.problem = "NumberOfFrames " + std::to_string(nf) + " is over the limit of " +
                        std::to_string(kMaxFramesPerObject);
        } else {
            o.frames = nf;
        }
    }
    const E_TransferSyntax xfer = ds->getOriginalXfer();
    const DcmXfer xfer_info(xfer);
    o.big_endian = xfer_info.isBigEndian();
    o.encapsulated = xfer_info.isEncapsulated();

    if (o.problem.empty()) o.problem = PixelFormatProblem(o);
    if (o.problem.empty() && o.encapsulated) {
        if (IsJpeg2000(xfer)) {
            o.problem = std::string("the pixel data is JPEG 2000 compressed (") +
                        xfer_info.getXferName() +
                        "), which DCMTK does not decode; convert the file to an uncompressed "
                        "transfer syntax first (e.g. with gdcmconv --raw)";
        } else if (!DcmCodecList::canChangeCoding(xfer, EXS_LittleEndianExplicit)) {
            o.problem = std::string("the pixel data is compressed with ") +
                        xfer_info.getXferName() + ", which SurLens cannot decode";
        }
    }
    if (o.problem.empty()) {
        try {
            // The claim of this one object, checked before anything is sized from it.
            CheckedVoxelBytes(Dims3{o.cols, o.rows, o.frames}, ScalarType::kU8, limits, display);
        } catch (const Error& e) {
            o.problem = e.what();
            o.problem_code = e.code();
            const std::string prefix = display + ": ";
            if (o.problem.rfind(prefix, 0) == 0) o.problem = o.problem.substr(prefix.size());
            while (!o.problem.empty() && o.problem.back() == '.') o.problem.pop_back();
        }
    }
    if (o.problem.empty()) {
        o.frame_bytes = std::uint64_t{o.rows} * o.cols * (o.bits_allocated / 8u);
        const std::uint64_t needed = o.frame_bytes * static_cast<std::uint64_t>(o.frames);
        if (o.frame_bytes > 0xFFFFFFF0ull) {
            o.problem = "one frame of " + std::to_string(o.rows) + " x " + std::to_string(o.cols) +
                        " samples is too large to decode";
        } else if (!o.encapsulated) {
            const std::uint64_t have = pixel_element->getLength();
            if (have < needed) {
                result.kind = Kind::kUnreadable;
                result.reason = "the pixel data is truncated: " + std::to_string(have) +
                                " bytes for " + std::to_string(o.rows) + " x " +
                                std::to_string(o.cols) + " x " + std::to_string(o.frames) +
                                " samples of " + std::to_string(o.bits_allocated / 8u) +
                                " byte(s), which need " + std::to_string(needed);
                return result;
            }
        } else {
            auto* pixel_data = dynamic_cast<DcmPixelData*>(pixel_element);
            DcmPixelSequence* seq = nullptr;
            if (pixel_data == nullptr ||
                pixel_data->getEncapsulatedRepresentation(xfer, nullptr, seq).bad() ||
                seq == nullptr) {
                o.problem = "the compressed pixel data has no fragments";
            } else {
                const bool rle = xfer == EXS_RLELossless;
                std::uint64_t fragments = 0;
                DcmFileCache cache;
                for (DcmObject* it = seq->nextInContainer(nullptr); it != nullptr;
                     it = seq->nextInContainer(it)) {
                    if (fragments++ == 0) continue;  // the offset table
                    o.compressed_bytes += it->getLength();
                    if (rle && o.problem.empty()) {
                        o.problem = RleHeaderProblem(static_cast<DcmPixelItem*>(it), o, &cache);
                    }
                }
                // Item 0 is the offset table; a fragment never holds data of two frames.
                if (fragments < 2 || fragments - 1 < static_cast<std::uint64_t>(o.frames)) {
                    result.kind = Kind::kUnreadable;
                    result.reason = "the compressed pixel data is truncated: " +
                                    std::to_string(fragments > 0 ? fragments - 1 : 0) +
                                    " fragment(s) for " + std::to_string(o.frames) + " frame(s)";
                    return result;
                }
                if (rle && o.problem.empty() &&
                    fragments - 1 != static_cast<std::uint64_t>(o.frames)) {
                    o.problem = "RLE Lossless needs exactly one fragment per frame, but " +
                                std::to_string(fragments - 1) + " fragments hold " +
                                std::to_string(o.frames) + " frame(s)";
                }
            }
        }
    }

    // Geometry per frame: per-frame functional groups, then shared ones, then the plain image
    // plane attributes (with GridFrameOffsetVector for RT dose grids).
    if (o.problem.empty()) {
        if (frames->size() + static_cast<std::size_t>(o.frames) > kMaxFrameRecords) {
            Fail(ErrorCode::kResourceExhausted, display + ": the images hold more than " +
                                                    std::to_string(kMaxFrameRecords) +
                                                    " frames in all, over the limit of one scan.");
        }
        const std::vector<DcmItem*> per_frame = SequenceItems(
            ds, DCM_PerFrameFunctionalGroupsSequence, static_cast<std::size_t>(o.frames));
        DcmItem* shared = SequenceItem(ds, DCM_SharedFunctionalGroupsSequence);
        auto group = [&](std::int64_t f, const DcmTagKey& seq) -> DcmItem* {
            if (static_cast<std::size_t>(f) < per_frame.size()) {
                if (DcmItem* item = SequenceItem(per_frame[static_cast<std::size_t>(f)], seq)) {
                    return item;
                }
            }
            return SequenceItem(shared, seq);
        };
        o.first_frame = frames->size();
        FrameInfo base;
        base.object = static_cast<std::uint32_t>(objects->size());
        double ipp[3];
        base.has_position = GetDoubles(ds, DCM_ImagePositionPatient, ipp, 3);
        if (base.has_position) base.position = {ipp[0], ipp[1], ipp[2]};
        base.has_orientation = GetOrientation(ds, &base.row, &base.col);
        double ps[2];
        if (GetDoubles(ds, DCM_PixelSpacing, ps, 2)) {
            base.has_pixel_spacing = true;
        } else if (GetDoubles(ds, DCM_ImagerPixelSpacing, ps, 2)) {
            base.has_pixel_spacing = true;
            base.imager_spacing = true;
        }
        if (base.has_pixel_spacing) {
            base.pixel_spacing[0] = ps[0];
            base.pixel_spacing[1] = ps[1];
        }
        double v = 0;
        if (GetDouble(ds, DCM_RescaleSlope, &v)) {
            base.slope = v;
        } else if (GetDouble(ds, DCM_DoseGridScaling, &v)) {
            base.slope = v;
        }
        if (GetDouble(ds, DCM_RescaleIntercept, &v)) base.intercept = v;
        if (GetDouble(ds, DCM_SliceThickness, &v)) base.thickness = v;
        if (GetDouble(ds, DCM_SpacingBetweenSlices, &v)) base.between = v;

        // RT dose: offsets of the frames along the normal (relative to IPP when the first is 0,
        // else absolute; either way the first frame lies at IPP).
        std::vector<double> offsets;
        if (o.frames > 1) {
            DcmElement* grid = nullptr;
            if (ds->findAndGetElement(DCM_GridFrameOffsetVector, grid).good() && grid != nullptr &&
                grid->getVM() >= static_cast<unsigned long>(o.frames)) {
                offsets.resize(static_cast<std::size_t>(o.frames));
                for (std::size_t f = 0; f < offsets.size(); ++f) {
                    Float64 x = 0;
                    if (grid->getFloat64(x, static_cast<unsigned long>(f)).bad() ||
                        !std::isfinite(x)) {
                        offsets.clear();
                        break;
                    }
                    offsets[f] = x;
                }
            }
        }
        bool synthesised = false;
        const char* pitch_source = base.between > 0     ? "SpacingBetweenSlices"
                                   : base.thickness > 0 ? "SliceThickness"
                                                        : "a default";
        const double pitch =
            base.between > 0 ? base.between : (base.thickness > 0 ? base.thickness : 1.0);
        for (std::int64_t f = 0; f < o.frames; ++f) {
            FrameInfo fi = base;
            fi.frame = static_cast<std::uint32_t>(f);
            if (DcmItem* pos = group(f, DCM_PlanePositionSequence)) {
                fi.has_position = GetDoubles(pos, DCM_ImagePositionPatient, ipp, 3);
                if (fi.has_position) fi.position = {ipp[0], ipp[1], ipp[2]};
            }
            if (DcmItem* ori = group(f, DCM_PlaneOrientationSequence)) {
                fi.has_orientation = GetOrientation(ori, &fi.row, &fi.col);
            }
            if (DcmItem* meas = group(f, DCM_PixelMeasuresSequence)) {
                if (GetDoubles(meas, DCM_PixelSpacing, ps, 2)) {
                    fi.has_pixel_spacing = true;
                    fi.imager_spacing = false;
                    fi.pixel_spacing[0] = ps[0];
                    fi.pixel_spacing[1] = ps[1];
                }
                if (GetDouble(meas, DCM_SliceThickness, &v)) fi.thickness = v;
                if (GetDouble(meas, DCM_SpacingBetweenSlices, &v)) fi.between = v;
            }
            if (DcmItem* pvt = group(f, DCM_PixelValueTransformationSequence)) {
                if (GetDouble(pvt, DCM_RescaleSlope, &v)) fi.slope = v;
                if (GetDouble(pvt, DCM_RescaleIntercept, &v)) fi.intercept = v;
            }
            const bool own_position = group(f, DCM_PlanePositionSequence) != nullptr;
            if (!own_position && f > 0 && base.has_position && fi.has_orientation) {
                const Vec3d normal = Cross(fi.row, fi.col);
                double step = 0;
                if (!offsets.empty()) {
                    step = offsets[static_cast<std::size_t>(f)] - offsets[0];
                } else {
                    step = pitch * static_cast<double>(f);
                    synthesised = true;
                }
                fi.position = Add(base.position, Scale(normal, step));
                fi.has_position = true;
            }
            frames->push_back(fi);
        }
        if (synthesised) {
            o.notes.push_back(display + ": " + std::to_string(o.frames) +
                              " frames without per-frame positions; stacked along the slice "
                              "normal at " +
                              Fmt(pitch) + " mm (" + pitch_source + ")");
        }
    }
    objects->push_back(std::move(o));
    return result;
}

// ---------------------------------------------------------------------------------------------
// Folder scan: bounded, follows symbolic links but visits every folder and file once.

struct FileScan {
    std::vector<fs::path> files;
    std::size_t loops = 0;     // folders reached twice (symbolic link loops)
    std::size_t too_deep = 0;  // folders below kMaxDepth, not entered
};

FileScan CollectFiles(const fs::path& root) {
    FileScan scan;
    std::set<std::pair<dev_t, ino_t>> seen_dirs, seen_files;
    struct stat st {};
    if (::stat(root.c_str(), &st) == 0) seen_dirs.insert({st.st_dev, st.st_ino});
    std::vector<std::pair<fs::path, int>> pending{{root, 0}};
    std::size_t entries = 0;
    while (!pending.empty()) {
        const auto [dir, depth] = pending.back();
        pending.pop_back();
        std::error_code ec;
        fs::directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec);
        for (; !ec && it != fs::directory_iterator(); it.increment(ec)) {
            if (++entries > kMaxDirEntries) {
                Fail(ErrorCode::kResourceExhausted,
                     root.string() + ": more than " + std::to_string(kMaxDirEntries) +
                         " folder entries; point SurLens at the folder of one series.");
            }
            const fs::path& p = it->path();
            if (::stat(p.c_str(), &st) != 0) continue;  // dangling link, vanished file
            if (S_ISDIR(st.st_mode)) {
                if (!seen_dirs.insert({st.st_dev, st.st_ino}).second) {
                    ++scan.loops;
                } else if (depth + 1 > kMaxDepth) {
                    ++scan.too_deep;
                } else {
                    pending.push_back({p, depth + 1});
                }
            } else if (S_ISREG(st.st_mode)) {
                if (!seen_files.insert({st.st_dev, st.st_ino}).second) continue;
                scan.files.push_back(p);
                if (scan.files.size() > kMaxFiles) {
                    Fail(ErrorCode::kResourceExhausted,
                         root.string() + ": more than " + std::to_string(kMaxFiles) +
                             " files; point SurLens at the folder of one series.");
                }
            }
        }
    }
    std::sort(scan.files.begin(), scan.files.end());
    return scan;
}

// ---------------------------------------------------------------------------------------------
// Pixel conversion.

struct PixelFormat {
    unsigned bits_allocated = 16;
    unsigned bits_stored = 16;
    unsigned high_bit = 15;
    bool is_signed = false;
    bool swap_words = false;  // 32-bit samples of a big-endian file read as 16-bit words
};

template <typename U>
U Unpack(U raw, const PixelFormat& fmt) {
    if constexpr (sizeof(U) == 4) {
        if (fmt.swap_words) raw = static_cast<U>((raw << 16) | (raw >> 16));
    }
    if (fmt.bits_stored < fmt.bits_allocated) {
        const unsigned shift = fmt.high_bit + 1 - fmt.bits_stored;
        const U mask = static_cast<U>((U{1} << fmt.bits_stored) - 1);
        raw = static_cast<U>((raw >> shift) & mask);
        if (fmt.is_signed && (raw & (U{1} << (fmt.bits_stored - 1)))) {
            raw = static_cast<U>(raw | static_cast<U>(~mask));
        }
    }
    return raw;
}

// Converts one decoded frame (`count` samples in host order) into `dst`: native samples, or
// float32 with the frame's rescale applied.
template <typename U>
void ConvertFrame(const std::uint8_t* src, std::size_t count, const PixelFormat& fmt,
                  std::uint8_t* dst, bool to_float, double slope, double intercept) {
    using S = std::make_signed_t<U>;
    const bool trivial = !fmt.swap_words && fmt.bits_stored == fmt.bits_allocated;
    if (!to_float && trivial) {
        if (src != dst) std::memcpy(dst, src, count * sizeof(U));
        return;
    }
    for (std::size_t n = 0; n < count; ++n) {
        U raw;
        std::memcpy(&raw, src + n * sizeof(U), sizeof(U));
        raw = Unpack(raw, fmt);
        if (to_float) {
            const double stored =
                fmt.is_signed ? static_cast<double>(static_cast<S>(raw)) : static_cast<double>(raw);
            const double real =
                std::clamp(stored * slope + intercept, -double{std::numeric_limits<float>::max()},
                           double{std::numeric_limits<float>::max()});
            const auto value = static_cast<float>(real);
            std::memcpy(dst + n * sizeof(float), &value, sizeof(float));
        } else {
            std::memcpy(dst + n * sizeof(U), &raw, sizeof(U));
        }
    }
}

template <typename T>
void FillSlices(std::vector<std::uint8_t>* data, std::size_t slice_samples,
                const std::vector<bool>& filled_slot) {
    T* p = reinterpret_cast<T*>(data->data());
    T lo = std::numeric_limits<T>::max();
    bool any = false;
    for (std::size_t k = 0; k < filled_slot.size(); ++k) {
        if (filled_slot[k]) continue;
        for (std::size_t n = 0; n < slice_samples; ++n) {
            const T x = p[k * slice_samples + n];
            if constexpr (std::is_floating_point_v<T>) {
                if (!std::isfinite(x)) continue;
            }
            lo = x < lo ? x : lo;
            any = true;
        }
    }
    if (!any) lo = T{0};
    for (std::size_t k = 0; k < filled_slot.size(); ++k) {
        if (filled_slot[k]) std::fill(p + k * slice_samples, p + (k + 1) * slice_samples, lo);
    }
}

// Missing slices as a copy of the nearest slice that is there (the nearer below on a tie):
// ReadOptions::missing_slices_nearest, for previews of a series still arriving.
void FillSlicesNearest(std::vector<std::uint8_t>* data, std::size_t slice_bytes,
                       const std::vector<bool>& filled_slot) {
    const std::size_t n = filled_slot.size();
    std::vector<std::ptrdiff_t> below(n, -1), above(n, -1);
    for (std::size_t k = 0, last = SIZE_MAX; k < n; ++k) {
        if (!filled_slot[k]) last = k;
        below[k] = last == SIZE_MAX ? -1 : static_cast<std::ptrdiff_t>(last);
    }
    for (std::size_t k = n, last = SIZE_MAX; k-- > 0;) {
        if (!filled_slot[k]) last = k;
        above[k] = last == SIZE_MAX ? -1 : static_cast<std::ptrdiff_t>(last);
    }
    std::uint8_t* p = data->data();
    for (std::size_t k = 0; k < n; ++k) {
        if (!filled_slot[k]) continue;
        const std::ptrdiff_t b = below[k], a = above[k];
        const auto kk = static_cast<std::ptrdiff_t>(k);
        const std::ptrdiff_t src = b < 0 ? a : a < 0 ? b : (kk - b <= a - kk ? b : a);
        if (src < 0) continue;  // no slice at all: not a series the reader returns
        std::memcpy(p + k * slice_bytes, p + static_cast<std::size_t>(src) * slice_bytes,
                    slice_bytes);
    }
}

// Large voxel buffers: ask for transparent huge pages before first touch (where THP is in
// "madvise" mode this turns ~25000 page faults per 100 MB into ~50). Advisory only.
void AdviseHugePages(void* data, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    constexpr std::uintptr_t kHuge = 2u << 20;
    if (bytes < 4 * kHuge) return;
    const auto begin = reinterpret_cast<std::uintptr_t>(data);
    const std::uintptr_t first = (begin + kHuge - 1) & ~(kHuge - 1);
    const std::uintptr_t end = (begin + bytes) & ~(kHuge - 1);
    if (end > first) {
        ::madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
    }
#else
    (void)data;
    (void)bytes;
#endif
}

ScalarType NativeType(unsigned bits, bool is_signed) {
    if (bits == 8) return is_signed ? ScalarType::kI8 : ScalarType::kU8;
    if (bits == 16) return is_signed ? ScalarType::kI16 : ScalarType::kU16;
    return is_signed ? ScalarType::kI32 : ScalarType::kU32;
}

// ---------------------------------------------------------------------------------------------
// Series assembly.

struct Scan {
    fs::path root;
    bool folder = false;
    std::vector<ObjectInfo> objects;
    std::vector<FrameInfo> frames;
    std::size_t non_dicom = 0;
    std::size_t non_image = 0;
    std::vector<std::string> unreadable;  // "FILE: reason"
    std::size_t unreadable_count = 0;
};

std::string Display(const Scan& scan, const fs::path& p) {
    if (!scan.folder) return p.string();
    const fs::path rel = p.lexically_relative(scan.root);
    return rel.empty() ? p.string() : rel.string();
}

std::string SeriesLabel(const std::string& uid) {
    return uid.empty() ? std::string("(without SeriesInstanceUID)") : uid;
}

bool SameStack(const ObjectInfo& a, const FrameInfo& fa, const ObjectInfo& b, const FrameInfo& fb) {
    if (a.rows != b.rows || a.cols != b.cols || a.bits_allocated != b.bits_allocated ||
        a.is_signed != b.is_signed || fa.has_orientation != fb.has_orientation) {
        return false;
    }
    if (!fa.has_orientation) return true;
    for (int c = 0; c < 3; ++c) {
        if (std::abs(fa.row[c] - fb.row[c]) > kOrientationTolerance ||
            std::abs(fa.col[c] - fb.col[c]) > kOrientationTolerance) {
            return false;
        }
    }
    return true;
}

std::string StackLabel(const ObjectInfo& o, const FrameInfo& f) {
    std::string s = std::to_string(o.cols) + "x" + std::to_string(o.rows);
    if (f.has_orientation) {
        s += ", orientation " + Fmt(f.row[0], 3) + "\\" + Fmt(f.row[1], 3) + "\\" +
             Fmt(f.row[2], 3) + "\\" + Fmt(f.col[0], 3) + "\\" + Fmt(f.col[1], 3) + "\\" +
             Fmt(f.col[2], 3);
    } else {
        s += ", no orientation";
    }
    return s;
}

// One series: its image objects, the usable ones deduplicated, and their frames in stacks.
struct SeriesEntry {
    std::vector<std::size_t> objects;  // all image objects, path order
    std::size_t copies = 0;            // objects repeating a SOP instance already seen
    std::size_t unloadable = 0;
    std::string first_unloadable;  // "FILE: problem"
    ErrorCode unloadable_code = ErrorCode::kInvalidArgument;
    std::int64_t frames = 0;  // frames of the usable objects
    std::vector<std::vector<std::int64_t>> stacks;
    std::vector<std::int64_t> overflow;  // frames beyond kMaxStacks distinct stacks
    std::size_t best_stack = 0;
    std::size_t BestSize() const { return stacks.empty() ? 0 : stacks[best_stack].size(); }
};

void BuildSeries(const Scan& scan, SeriesEntry* entry) {
    std::set<std::pair<std::string, std::int64_t>> seen;
    for (const std::size_t n : entry->objects) {
        const ObjectInfo& o = scan.objects[n];
        if (!o.problem.empty()) {
            if (entry->unloadable++ == 0) {
                entry->first_unloadable = o.display + ": " + o.problem;
                entry->unloadable_code = o.problem_code;
            }
            continue;
        }
        if (!o.sop_uid.empty() && !seen.insert({o.sop_uid, o.frames}).second) {
            ++entry->copies;
            continue;
        }
        entry->frames += o.frames;
        for (std::size_t f = o.first_frame; f < o.first_frame + static_cast<std::size_t>(o.frames);
             ++f) {
            const FrameInfo& fi = scan.frames[f];
            bool placed = false;
            for (auto& st : entry->stacks) {
                const FrameInfo& rep = scan.frames[static_cast<std::size_t>(st.front())];
                if (SameStack(scan.objects[rep.object], rep, o, fi)) {
                    st.push_back(static_cast<std::int64_t>(f));
                    placed = true;
                    break;
                }
            }
            if (placed) continue;
            if (entry->stacks.size() < static_cast<std::size_t>(kMaxStacks)) {
                entry->stacks.push_back({static_cast<std::int64_t>(f)});
            } else {
                entry->overflow.push_back(static_cast<std::int64_t>(f));
            }
        }
    }
    for (std::size_t s = 1; s < entry->stacks.size(); ++s) {
        if (entry->stacks[s].size() > entry->stacks[entry->best_stack].size())
            entry->best_stack = s;
    }
}

// Coordinates beyond this (10 km) are corrupt headers; they would overflow the geometry maths.
constexpr double kMaxMm = 1e7;

bool Plausible(const Vec3d& p) {
    return std::abs(p[0]) < kMaxMm && std::abs(p[1]) < kMaxMm && std::abs(p[2]) < kMaxMm;
}

double Median(std::vector<double> v) {
    if (v.empty()) return 0;
    const std::size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    double m = v[mid];
    if (v.size() % 2 == 0) {
        const double lower =
            *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
        m = 0.5 * (m + lower);
    }
    return m;
}

// The ordered slices of the volume: frame record per slot (-1: a filled gap).
struct Layout {
    std::vector<std::int64_t> slot_frame;
    Vec3d origin{0, 0, 0};
    std::array<Vec3d, 3> axes{Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};
    double slice_spacing = 1;
    std::int64_t time_frames = 1;
};

// Temporal (or duplicate) order of frames sharing a position.
bool TemporalLess(const Scan& scan, std::int64_t a, std::int64_t b) {
    const FrameInfo& fa = scan.frames[static_cast<std::size_t>(a)];
    const FrameInfo& fb = scan.frames[static_cast<std::size_t>(b)];
    const ObjectInfo& oa = scan.objects[fa.object];
    const ObjectInfo& ob = scan.objects[fb.object];
    if (oa.instance != ob.instance) return oa.instance < ob.instance;
    if (fa.object != fb.object) return fa.object < fb.object;  // objects are in path order
    return fa.frame < fb.frame;
}

// nearest: missing slices will be filled from their nearest neighbour (the warning says so).
Layout Arrange(const Scan& scan, const std::vector<std::int64_t>& stack, std::int64_t want_frame,
               const std::string& what, std::vector<std::string>* warnings, bool nearest = false) {
    Layout out;
    const FrameInfo& first = scan.frames[static_cast<std::size_t>(stack.front())];
    const bool all_positioned = std::all_of(stack.begin(), stack.end(), [&](std::int64_t f) {
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(f)];
        return fi.has_position && fi.has_orientation && Plausible(fi.position);
    });
    if (first.has_orientation) {
        out.axes[0] = first.row;
        out.axes[1] = first.col;
        out.axes[2] = Cross(first.row, first.col);
    }
    auto fallback_pitch = [&](const char** source) {
        if (first.between > 0) {
            *source = "SpacingBetweenSlices";
            return first.between;
        }
        if (first.thickness > 0) {
            *source = "SliceThickness";
            return first.thickness;
        }
        *source = "a default of 1 mm";
        return 1.0;
    };

    if (!all_positioned) {
        // No usable geometry along the stack: order by InstanceNumber, spacing from the headers.
        std::vector<std::int64_t> order = stack;
        std::stable_sort(order.begin(), order.end(),
                         [&](std::int64_t a, std::int64_t b) { return TemporalLess(scan, a, b); });
        const char* source = "";
        out.slice_spacing = fallback_pitch(&source);
        out.slot_frame = order;
        if (first.has_position) out.origin = first.position;
        if (order.size() > 1 || !first.has_position || !first.has_orientation) {
            warnings->push_back(
                what + ": " +
                (first.has_orientation ? std::string("ImagePositionPatient is missing")
                                       : std::string("ImagePositionPatient/ImageOrientationPatient "
                                                     "are missing")) +
                "; slices are ordered by InstanceNumber, spaced by " + source +
                (first.has_orientation ? std::string() : std::string(", axes assumed LPS")) +
                (first.has_position ? std::string() : std::string(", origin set to 0")) + ".");
        }
        if (want_frame != 0) {
            Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                                  " was requested, but the series has 1 frame.");
        }
        return out;
    }

    const Vec3d normal = out.axes[2];
    struct Item {
        std::int64_t frame;
        double proj;
    };
    std::vector<Item> items;
    items.reserve(stack.size());
    for (const std::int64_t f : stack) {
        items.push_back({f, Dot(scan.frames[static_cast<std::size_t>(f)].position, normal)});
    }
    std::stable_sort(items.begin(), items.end(), [&](const Item& a, const Item& b) {
        if (a.proj != b.proj) return a.proj < b.proj;
        return TemporalLess(scan, a.frame, b.frame);
    });
    // Positions: runs of slices closer than kSamePositionMm.
    std::vector<std::vector<std::int64_t>> positions;
    std::vector<double> position_proj;
    for (std::size_t n = 0; n < items.size(); ++n) {
        if (n == 0 || items[n].proj - position_proj.back() > kSamePositionMm) {
            positions.emplace_back();
            position_proj.push_back(items[n].proj);
        }
        positions.back().push_back(items[n].frame);
    }
    for (auto& group : positions) {
        std::stable_sort(group.begin(), group.end(),
                         [&](std::int64_t a, std::int64_t b) { return TemporalLess(scan, a, b); });
    }
    // 4-D (the same number of slices at every position) or duplicates.
    const std::size_t count0 = positions.front().size();
    const bool uniform = std::all_of(positions.begin(), positions.end(),
                                     [&](const auto& g) { return g.size() == count0; });
    std::size_t pick = 0;
    if (count0 > 1 && uniform) {
        out.time_frames = static_cast<std::int64_t>(count0);
        if (want_frame < 0 || want_frame >= out.time_frames) {
            Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                                  " was requested, but the series has " +
                                                  std::to_string(out.time_frames) +
                                                  " frames (slices per position).");
        }
        pick = static_cast<std::size_t>(want_frame);
        warnings->push_back(what + ": every position holds " + std::to_string(count0) +
                            " slices: a 4-D series of " + std::to_string(count0) +
                            " frames ordered by InstanceNumber; loaded frame " +
                            std::to_string(want_frame) + ".");
    } else {
        if (want_frame != 0) {
            Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                                  " was requested, but the series has 1 frame.");
        }
        std::size_t extra = 0;
        for (const auto& g : positions) extra += g.size() - 1;
        if (extra > 0) {
            warnings->push_back(what + ": duplicate positions: " + std::to_string(extra) +
                                " slice(s) share their position with another; kept the first of "
                                "each by InstanceNumber.");
        }
    }
    std::vector<std::int64_t> chosen;
    chosen.reserve(positions.size());
    for (const auto& g : positions) chosen.push_back(g[pick]);
    out.origin = scan.frames[static_cast<std::size_t>(chosen.front())].position;

    if (chosen.size() == 1) {
        const char* source = "";
        out.slice_spacing = fallback_pitch(&source);
        out.slot_frame = chosen;
        return out;
    }
    std::vector<double> diffs(chosen.size() - 1);
    for (std::size_t n = 0; n + 1 < position_proj.size(); ++n) {
        diffs[n] = position_proj[n + 1] - position_proj[n];
    }
    const double median = Median(diffs);

    // Gantry tilt: the line through the slice positions is not along the normal.
    const Vec3d p_first = scan.frames[static_cast<std::size_t>(chosen.front())].position;
    const Vec3d p_last = scan.frames[static_cast<std::size_t>(chosen.back())].position;
    const Vec3d drift = Sub(p_last, p_first);
    const double along = Dot(drift, normal);
    const double lateral = Norm(Sub(drift, Scale(normal, along)));
    const double tilt_deg = std::atan2(lateral, along) * 180.0 / std::numbers::pi;
    double pitch_factor = 1.0;
    if (tilt_deg > kTiltDegrees) {
        out.axes[2] = Scale(drift, 1.0 / Norm(drift));
        pitch_factor = Norm(drift) / along;
        warnings->push_back(what + ": gantry tilt: the slices are offset at " + Fmt(tilt_deg, 3) +
                            " degrees from their normal; the volume's third axis follows the "
                            "slice positions (a sheared grid).");
    }
    out.slice_spacing = median * pitch_factor;

    // Gaps of whole slices are filled; other deviations are stacked at the median.
    out.slot_frame.push_back(chosen.front());
    std::size_t filled = 0, gaps = 0;
    double lo = median, hi = median;
    std::string first_gap;
    for (std::size_t n = 0; n < diffs.size(); ++n) {
        const double ratio = diffs[n] / median;
        const double whole = std::round(ratio);
        const bool gap = whole >= 2 && whole <= 64 &&
                         std::abs(diffs[n] - whole * median) <= 0.1 * median &&
                         filled + static_cast<std::size_t>(whole) - 1 <= chosen.size();
        if (gap) {
            const auto fill = static_cast<std::size_t>(whole) - 1;
            if (gaps == 0) {
                first_gap =
                    Fmt(diffs[n]) + " mm after position " + Fmt(position_proj[n], 6) + " mm";
            }
            ++gaps;
            filled += fill;
            for (std::size_t k = 0; k < fill; ++k) out.slot_frame.push_back(-1);
        } else {
            lo = std::min(lo, diffs[n]);
            hi = std::max(hi, diffs[n]);
        }
        out.slot_frame.push_back(chosen[n + 1]);
    }
    if (gaps > 0) {
        warnings->push_back(what + ": missing slices: " + std::to_string(gaps) +
                            " gap(s) of whole slices (first: " + first_gap + ", median spacing " +
                            Fmt(median) + " mm); filled " + std::to_string(filled) +
                            (nearest ? " slice(s) with the nearest slice received"
                                     : " slice(s) with the series minimum") +
                            " so that positions stay exact.");
    }
    if ((hi - lo) > kUnevenFraction * median) {
        // Largest distance of a slice from the position its index gets.
        double worst = 0;
        std::size_t slot = 0;
        for (std::size_t n = 0; n < out.slot_frame.size(); ++n) {
            if (out.slot_frame[n] < 0) continue;
            const double expected = position_proj.front() + static_cast<double>(n) * median;
            worst = std::max(worst, std::abs(position_proj[slot] - expected));
            ++slot;
        }
        warnings->push_back(what + ": uneven slice spacing: slice-to-slice distances from " +
                            Fmt(lo) + " to " + Fmt(hi) + " mm (median " + Fmt(median) +
                            " mm); slices are stacked at the median, so positions are off by up "
                            "to " +
                            Fmt(worst, 3) + " mm.");
    }
    return out;
}

// Pixel decoding runs on up to this many threads, one per this many objects at least.
constexpr std::size_t kMaxDecodeThreads = 4;
constexpr std::size_t kObjectsPerDecodeThread = 16;

// Decodes the chosen frames of one object into their slots of `volume` (only those: objects
// decode concurrently into one volume).
void DecodeObject(
    const ObjectInfo& o,
    const std::vector<std::pair<std::uint32_t, std::size_t>>& frame_slots,  // sorted by frame
    const PixelFormat& fmt, bool to_float, const std::vector<double>& slot_slope,
    const std::vector<double>& slot_intercept, const ReadLimits& limits,
    std::vector<std::uint8_t>* scratch, Volume* volume) {
    LoadedObject file;
    const std::string failure = file.Load(o.path, SniffFile(o.path), limits);
    if (!failure.empty()) Fail(ErrorCode::kInvalidArgument, o.display + ": " + failure + ".");
    DcmDataset* ds = file.dataset();
    OFCondition cond;
    Uint16 rows = 0, cols = 0;
    ds->findAndGetUint16(DCM_Rows, rows);
    ds->findAndGetUint16(DCM_Columns, cols);
    DcmElement* element = nullptr;
    ds->findAndGetElement(DCM_PixelData, element);
    auto* pixel_data = dynamic_cast<DcmPixelData*>(element);
    if (rows != o.rows || cols != o.cols || pixel_data == nullptr) {
        Fail(ErrorCode::kInvalidArgument, o.display + ": the file changed while it was read.");
    }
    const std::size_t samples = std::size_t{o.rows} * o.cols;
    const std::size_t out_size = ScalarSize(volume->type);
    const auto frame_bytes = static_cast<std::size_t>(o.frame_bytes);
    // DCMTK wants an even buffer size; the scratch buffer is kept across objects.
    if (scratch->size() < frame_bytes + 1) scratch->resize(frame_bytes + 1);
    DcmFileCache cache;
    Uint32 start_fragment = 0;
    std::size_t next = 0;
    // Compressed frames are decoded in increasing order (fragment tracking needs it); native ones
    // are read directly.
    const std::uint32_t last = frame_slots.back().first;
    for (std::uint32_t f = o.encapsulated ? 0 : frame_slots.front().first; f <= last; ++f) {
        const bool wanted = next < frame_slots.size() && frame_slots[next].first == f;
        if (!wanted && !o.encapsulated) continue;
        // A frame kept at native precision is decoded straight into its slice.
        const bool direct = wanted && !to_float && frame_bytes % 2 == 0 &&
                            (next + 1 == frame_slots.size() || frame_slots[next + 1].first != f);
        std::uint8_t* target =
            direct ? volume->data.data() + frame_slots[next].second * samples * out_size
                   : scratch->data();
        const std::size_t target_size = direct ? frame_bytes : (frame_bytes + 1) & ~std::size_t{1};
        OFString colour_model;
        cond = pixel_data->getUncompressedFrame(
            ds, f, start_fragment, target, static_cast<Uint32>(target_size), colour_model, &cache);
        if (cond.bad()) {
            Fail(ErrorCode::kInvalidArgument, o.display + ": frame " + std::to_string(f) +
                                                  " cannot be decoded (DCMTK: " + cond.text() +
                                                  ").");
        }
        if (!colour_model.empty() && colour_model != "MONOCHROME1" &&
            colour_model != "MONOCHROME2") {
            Fail(ErrorCode::kInvalidArgument,
                 o.display + ": frame " + std::to_string(f) + " decodes to colour (" +
                     Printable(colour_model, 16) + "), not a scalar image.");
        }
        while (wanted && next < frame_slots.size() && frame_slots[next].first == f) {
            const std::size_t slot = frame_slots[next].second;
            std::uint8_t* dst = volume->data.data() + slot * samples * out_size;
            const double slope = slot_slope[slot], intercept = slot_intercept[slot];
            switch (fmt.bits_allocated) {
                case 8:
                    ConvertFrame<std::uint8_t>(target, samples, fmt, dst, to_float, slope,
                                               intercept);
                    break;
                case 16:
                    ConvertFrame<std::uint16_t>(target, samples, fmt, dst, to_float, slope,
                                                intercept);
                    break;
                default:
                    ConvertFrame<std::uint32_t>(target, samples, fmt, dst, to_float, slope,
                                                intercept);
                    break;
            }
            ++next;
        }
    }
}

std::string SeriesSummary(const Scan& scan, const std::vector<std::size_t>& objs) {
    const ObjectInfo& o = scan.objects[objs.front()];
    return std::to_string(objs.size()) + (objs.size() == 1 ? " file, " : " files, ") +
           (o.series_description.empty() ? std::string("no description") : o.series_description);
}

// The header pass over a file or a folder: every object's records, and warnings about what was
// skipped. Throws when nothing there is a DICOM image.
Scan ScanDicom(const fs::path& path, const ReadOptions& options,
               std::vector<std::string>* warnings_out) {
    InitDcmtk();
    std::error_code ec;
    if (!fs::exists(path, ec)) {
        Fail(ErrorCode::kNotFound, path.string() + ": no such file or folder.");
    }
    Scan scan;
    scan.root = path;
    scan.folder = fs::is_directory(path, ec);
    std::vector<std::string>& warnings = *warnings_out;
    if (!scan.folder && !fs::is_regular_file(path, ec)) {
        Fail(ErrorCode::kInvalidArgument,
             path.string() + ": neither a folder nor a regular file; nothing to read as DICOM.");
    }

    try {
        if (scan.folder) {
            const FileScan files = CollectFiles(path);
            if (files.loops > 0) {
                warnings.push_back(path.string() + ": " + std::to_string(files.loops) +
                                   " folder(s) reached again through symbolic links were "
                                   "visited once.");
            }
            if (files.too_deep > 0) {
                warnings.push_back(path.string() + ": " + std::to_string(files.too_deep) +
                                   " folder(s) nested deeper than " + std::to_string(kMaxDepth) +
                                   " levels were not scanned.");
            }
            for (const fs::path& p : files.files) {
                const ParseResult r =
                    ParseObject(p, Display(scan, p), options.limits, &scan.objects, &scan.frames);
                switch (r.kind) {
                    case Kind::kNotDicom:
                        ++scan.non_dicom;
                        break;
                    case Kind::kNonImage:
                        ++scan.non_image;
                        break;
                    case Kind::kUnreadable:
                        if (scan.unreadable.size() < kMaxListed) {
                            scan.unreadable.push_back(Display(scan, p) + ": " + r.reason);
                        }
                        ++scan.unreadable_count;
                        break;
                    case Kind::kImage:
                        break;
                }
            }
        } else {
            const std::string name = path.string();
            const ParseResult r =
                ParseObject(path, name, options.limits, &scan.objects, &scan.frames);
            switch (r.kind) {
                case Kind::kNotDicom:
                    Fail(ErrorCode::kInvalidArgument,
                         name +
                             ": not a DICOM file (no DICM marker after the 128-byte preamble "
                             "and no DICOM data set at its start).");
                case Kind::kUnreadable:
                    Fail(ErrorCode::kInvalidArgument, name + ": " + r.reason + ".");
                case Kind::kNonImage:
                    Fail(ErrorCode::kInvalidArgument,
                         name + ": a DICOM file without image pixel data" +
                             (r.modality.empty() ? std::string()
                                                 : " (Modality " + r.modality + ")") +
                             "; nothing to load as a volume.");
                case Kind::kImage:
                    break;
            }
        }
    } catch (const std::bad_alloc&) {
        Fail(ErrorCode::kResourceExhausted,
             path.string() + ": out of memory while reading DICOM headers.");
    }

    if (scan.objects.empty()) {
        std::vector<std::string> parts;
        if (scan.non_image > 0) {
            parts.push_back(std::to_string(scan.non_image) +
                            " DICOM file(s) without image pixel data");
        }
        if (scan.unreadable_count > 0) {
            parts.push_back(std::to_string(scan.unreadable_count) +
                            " unreadable DICOM file(s), first " + scan.unreadable.front());
        }
        if (scan.non_dicom > 0) {
            parts.push_back(std::to_string(scan.non_dicom) + " non-DICOM file(s)");
        }
        std::string msg = path.string() + ": no DICOM images found";
        for (std::size_t n = 0; n < parts.size(); ++n) msg += (n ? ", " : " (") + parts[n];
        Fail(ErrorCode::kNotFound, msg + (parts.empty() ? "" : ")") + ".");
    }
    if (scan.unreadable_count > 0) {
        std::string msg =
            "skipped " + std::to_string(scan.unreadable_count) + " unreadable DICOM file(s): ";
        for (std::size_t n = 0; n < scan.unreadable.size(); ++n) {
            msg += (n ? "; " : "") + scan.unreadable[n];
        }
        warnings.push_back(msg + (scan.unreadable_count > scan.unreadable.size() ? "; ..." : "") +
                           ".");
    }
    if (scan.non_image > 0) {
        warnings.push_back("skipped " + std::to_string(scan.non_image) +
                           " DICOM file(s) without image pixel data (reports, RT plans, ...).");
    }
    if (scan.non_dicom > 0) {
        warnings.push_back("ignored " + std::to_string(scan.non_dicom) + " non-DICOM file(s).");
    }
    return scan;
}

// Series: objects grouped by SeriesInstanceUID (objects are in path order), copies of one SOP
// instance dropped, frames grouped into stacks.
std::map<std::string, SeriesEntry> GroupSeries(const Scan& scan) {
    std::map<std::string, SeriesEntry> series;
    for (std::size_t n = 0; n < scan.objects.size(); ++n) {
        series[scan.objects[n].series_uid].objects.push_back(n);
    }
    for (auto& [uid, entry] : series) BuildSeries(scan, &entry);
    return series;
}

// Voxels of a series' largest stack.
std::uint64_t StackVoxels(const Scan& scan, const SeriesEntry& e) {
    if (e.stacks.empty()) return 0;
    const FrameInfo& rep = scan.frames[static_cast<std::size_t>(e.stacks[e.best_stack].front())];
    const ObjectInfo& o = scan.objects[rep.object];
    return std::uint64_t{o.rows} * o.cols * e.BestSize();
}

// Dose grids, segmentations and other derived grids are not what a reader opens first.
bool DerivedGrid(const Scan& scan, const SeriesEntry& e) {
    const std::string& m = scan.objects[e.objects.front()].modality;
    return m == "RTDOSE" || m == "SEG" || m == "REG" || m == "RTSTRUCT";
}

// The series loaded when none is named: among the loadable ones, image series before derived
// grids, then the most slices, then the most voxels, then the most frames. Empty when none loads.
std::string PreferredSeries(const Scan& scan, const std::map<std::string, SeriesEntry>& series) {
    const SeriesEntry* best = nullptr;
    std::string best_uid;
    auto key = [&](const SeriesEntry& e) {
        return std::make_tuple(!DerivedGrid(scan, e), e.BestSize(), StackVoxels(scan, e), e.frames);
    };
    for (const auto& [uid, entry] : series) {
        if (entry.stacks.empty()) continue;
        if (best == nullptr || key(entry) > key(*best)) {
            best = &entry;
            best_uid = uid;
        }
    }
    return best_uid;
}

}  // namespace

std::vector<DicomSeriesInfo> ListDicomSeries(const fs::path& path, const ReadOptions& options) {
    std::vector<std::string> warnings;
    const Scan scan = ScanDicom(path, options, &warnings);
    const auto series = GroupSeries(scan);
    const std::string preferred = PreferredSeries(scan, series);
    std::vector<DicomSeriesInfo> out;
    for (const auto& [uid, entry] : series) {
        const ObjectInfo& o = scan.objects[entry.objects.front()];
        DicomSeriesInfo info;
        info.uid = uid;
        info.description = o.series_description;
        info.modality = o.modality;
        info.images = static_cast<std::int64_t>(entry.objects.size() - entry.copies);
        info.loadable = !entry.stacks.empty();
        if (info.loadable) {
            const auto& stack = entry.stacks[entry.best_stack];
            const FrameInfo& rep = scan.frames[static_cast<std::size_t>(stack.front())];
            const ObjectInfo& ro = scan.objects[rep.object];
            // The slices the load would give (duplicate positions merged, missing ones filled).
            std::vector<std::string> ignored;
            const Layout layout = Arrange(scan, stack, 0, uid, &ignored);
            info.dims = {ro.cols, ro.rows, static_cast<std::int64_t>(layout.slot_frame.size())};
        } else {
            info.problem = entry.first_unloadable;
        }
        info.preferred = uid == preferred;
        out.push_back(std::move(info));
    }
    // The preferred first, then by size, as a chooser lists them.
    std::stable_sort(out.begin(), out.end(),
                     [](const DicomSeriesInfo& a, const DicomSeriesInfo& b) {
                         const auto va = a.dims[0] * a.dims[1] * a.dims[2],
                                    vb = b.dims[0] * b.dims[1] * b.dims[2];
                         return std::make_tuple(a.preferred, a.loadable, a.dims[2], va) >
                                std::make_tuple(b.preferred, b.loadable, b.dims[2], vb);
                     });
    return out;
}

Volume ReadDicomSeries(const fs::path& path, const ReadOptions& options) {
    std::vector<std::string> warnings;
    const Scan scan = ScanDicom(path, options, &warnings);
    std::map<std::string, SeriesEntry> series = GroupSeries(scan);

    std::string chosen_uid;
    if (!options.series_uid.empty()) {
        const auto it = series.find(options.series_uid);
        if (it == series.end()) {
            std::string msg = path.string() + ": no series " + Printable(options.series_uid) +
                              "; the images belong to ";
            std::size_t listed = 0;
            for (const auto& [uid, entry] : series) {
                if (listed++ == kMaxListed) {
                    msg += ", ...";
                    break;
                }
                msg += (listed > 1 ? ", " : "") + SeriesLabel(uid) + " (" +
                       SeriesSummary(scan, entry.objects) + ")";
            }
            Fail(ErrorCode::kNotFound, msg + ".");
        }
        if (it->second.stacks.empty()) {
            Fail(it->second.unloadable_code, it->second.first_unloadable + ".");
        }
        chosen_uid = it->first;
    } else {
        chosen_uid = PreferredSeries(scan, series);
        if (chosen_uid.empty()) {
            // Nothing loadable: report the problem of the largest series.
            std::size_t most = 0;
            for (const auto& [uid, entry] : series) {
                if (entry.objects.size() > most) {
                    most = entry.objects.size();
                    chosen_uid = uid;
                }
            }
            Fail(series[chosen_uid].unloadable_code, series[chosen_uid].first_unloadable + ".");
        }
    }
    {
        std::size_t listed = 0, more = 0;
        for (const auto& [uid, entry] : series) {
            if (uid == chosen_uid) continue;
            if (listed == kMaxListed) {
                ++more;
                continue;
            }
            ++listed;
            std::string reason;
            if (entry.stacks.empty()) reason = ": cannot be loaded: " + entry.first_unloadable;
            warnings.push_back("skipped series " + SeriesLabel(uid) + " (" +
                               SeriesSummary(scan, entry.objects) + ")" + reason + ".");
        }
        if (more > 0) {
            warnings.push_back("skipped " + std::to_string(more) + " more series.");
        }
    }

    const SeriesEntry& chosen = series[chosen_uid];
    const std::string what =
        scan.folder ? path.string() + ": series " + SeriesLabel(chosen_uid) : path.string();
    if (chosen.copies > 0) {
        warnings.push_back(what + ": ignored " + std::to_string(chosen.copies) +
                           " extra copy(ies) of SOP instances already read.");
    }
    if (chosen.unloadable > 0) {
        warnings.push_back(what + ": skipped " + std::to_string(chosen.unloadable) +
                           " image(s) that cannot be loaded (first: " + chosen.first_unloadable +
                           ").");
    }
    const std::vector<std::int64_t>& stack = chosen.stacks[chosen.best_stack];
    {
        std::set<std::uint32_t> noted;
        for (const std::int64_t f : stack) {
            const std::uint32_t object = scan.frames[static_cast<std::size_t>(f)].object;
            if (!noted.insert(object).second) continue;
            for (const std::string& note : scan.objects[object].notes) {
                warnings.push_back(note + ".");
            }
        }
    }
    {
        std::size_t excluded = chosen.overflow.size();
        std::string labels;
        std::size_t listed = 0;
        for (std::size_t s = 0; s < chosen.stacks.size(); ++s) {
            if (s == chosen.best_stack) continue;
            excluded += chosen.stacks[s].size();
            if (listed++ < 3) {
                const FrameInfo& rep =
                    scan.frames[static_cast<std::size_t>(chosen.stacks[s].front())];
                labels += (labels.empty() ? "" : "; ") + StackLabel(scan.objects[rep.object], rep);
            }
        }
        if (excluded > 0) {
            const FrameInfo& rep = scan.frames[static_cast<std::size_t>(stack.front())];
            warnings.push_back(what + ": excluded " + std::to_string(excluded) +
                               " image(s) whose size or orientation differs from the " +
                               std::to_string(stack.size()) + " slices loaded (" +
                               StackLabel(scan.objects[rep.object], rep) + "): " + labels +
                               (listed > 3 ? "; ..." : "") + " (a localizer or another stack).");
        }
    }

    Layout layout =
        Arrange(scan, stack, options.frame, what, &warnings, options.missing_slices_nearest);

    // Pixel format, spacing and rescale of the chosen slices.
    const FrameInfo& first = scan.frames[static_cast<std::size_t>(stack.front())];
    const ObjectInfo& first_object = scan.objects[first.object];
    PixelFormat fmt;
    fmt.bits_allocated = first_object.bits_allocated;
    fmt.is_signed = first_object.is_signed;
    fmt.bits_stored = first_object.bits_stored;
    fmt.high_bit = first_object.high_bit;
    const std::size_t slots = layout.slot_frame.size();
    std::vector<double> slot_slope(slots, 1.0), slot_intercept(slots, 0.0);
    bool rescale_differs = false, spacing_differs = false, format_differs = false;
    std::uint64_t decoded_bytes = 0, compressed_bytes = 0;
    std::set<std::uint32_t> objects_used;
    double ref_slope = 0, ref_intercept = 0;
    bool have_ref = false;
    for (std::size_t k = 0; k < slots; ++k) {
        if (layout.slot_frame[k] < 0) continue;
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(layout.slot_frame[k])];
        const ObjectInfo& o = scan.objects[fi.object];
        double slope = fi.slope;
        if (slope == 0.0) slope = 1.0;  // a zero slope is a writer's bug; keep the values
        slot_slope[k] = slope;
        slot_intercept[k] = fi.intercept;
        if (!have_ref) {
            ref_slope = slope;
            ref_intercept = fi.intercept;
            have_ref = true;
        } else if (std::abs(slope - ref_slope) > 1e-9 * std::max(1.0, std::abs(ref_slope)) ||
                   std::abs(fi.intercept - ref_intercept) >
                       1e-9 * std::max(1.0, std::abs(ref_intercept))) {
            rescale_differs = true;
        }
        for (int a = 0; a < 2; ++a) {
            if (std::abs(fi.pixel_spacing[a] - first.pixel_spacing[a]) >
                1e-4 * std::max(1.0, first.pixel_spacing[a])) {
                spacing_differs = true;
            }
        }
        if (o.bits_stored != fmt.bits_stored || o.high_bit != fmt.high_bit) format_differs = true;
        if (o.encapsulated && objects_used.insert(fi.object).second) {
            decoded_bytes += o.frame_bytes * static_cast<std::uint64_t>(o.frames);
            compressed_bytes += o.compressed_bytes;
        }
    }
    if (format_differs) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": BitsStored/HighBit differ between the slices of the series.");
    }
    if (first.slope == 0.0) {
        warnings.push_back(what + ": RescaleSlope 0 is invalid; used 1.");
    }
    const bool to_float = rescale_differs;
    Volume volume;
    volume.type = to_float ? ScalarType::kF32 : NativeType(fmt.bits_allocated, fmt.is_signed);
    if (to_float) {
        warnings.push_back(what +
                           ": RescaleSlope/RescaleIntercept differ between slices; converted to "
                           "f32 with each slice's rescale applied.");
    } else {
        volume.slope = ref_slope;
        volume.intercept = ref_intercept;
    }
    if (spacing_differs) {
        warnings.push_back(what + ": PixelSpacing differs between slices; used the first slice's.");
    }
    if (first_object.photometric == "MONOCHROME1") {
        warnings.push_back(what +
                           ": MONOCHROME1: low values are meant to display bright; values are "
                           "kept as stored.");
    }
    // spacing[0] runs along a row (across columns): DICOM's column spacing, PixelSpacing[1].
    double ps_cols = first.pixel_spacing[1], ps_rows = first.pixel_spacing[0];
    if (!first.has_pixel_spacing || !(ps_cols > 0) || !(ps_rows > 0) || ps_cols > kMaxMm ||
        ps_rows > kMaxMm) {
        warnings.push_back(what + ": PixelSpacing is missing or invalid; used 1 mm.");
        ps_cols = ps_rows = 1;
    } else if (first.imager_spacing) {
        warnings.push_back(what +
                           ": no PixelSpacing; used ImagerPixelSpacing (at the detector, not the "
                           "patient).");
    }
    if (!(layout.slice_spacing > 0) || !(layout.slice_spacing < kMaxMm)) {
        warnings.push_back(what + ": the slice spacing is invalid; used 1 mm.");
        layout.slice_spacing = 1;
    }
    volume.dims = {first_object.cols, first_object.rows, static_cast<std::int64_t>(slots)};
    volume.spacing = {ps_cols, ps_rows, layout.slice_spacing};
    volume.origin = layout.origin;
    volume.axes = layout.axes;
    volume.frames = layout.time_frames;
    volume.frame = layout.time_frames > 1 ? options.frame : 0;
    volume.modality = first_object.modality;
    volume.identity = first_object.identity;
    volume.identity.instances = static_cast<std::int64_t>(chosen.objects.size() - chosen.copies);
    const std::string desc = first_object.series_description;
    volume.description = "DICOM series " + (desc.empty() ? std::string() : desc + " ") + "(" +
                         std::to_string(slots) + (slots == 1 ? " slice" : " slices") +
                         (layout.time_frames > 1 ? ", frame " + std::to_string(options.frame) +
                                                       " of " + std::to_string(layout.time_frames)
                                                 : std::string()) +
                         ")";

    // Validate before allocating: the volume, and compressed data against its claimed size.
    const std::uint64_t bytes = CheckedVoxelBytes(volume.dims, volume.type, options.limits, what);
    if (static_cast<double>(decoded_bytes) >
        kMaxCompressionRatio * static_cast<double>(compressed_bytes) +
            static_cast<double>(kCompressionAllowance)) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": " + std::to_string(compressed_bytes) +
                 " bytes of compressed pixel data claim to decode to " +
                 std::to_string(decoded_bytes) + " bytes; the header is not believed.");
    }
    try {
        volume.data.reserve(static_cast<std::size_t>(bytes));
        AdviseHugePages(volume.data.data(), static_cast<std::size_t>(bytes));
        volume.data.resize(static_cast<std::size_t>(bytes));
    } catch (const std::bad_alloc&) {
        Fail(ErrorCode::kResourceExhausted,
             what + ": out of memory for " + std::to_string(bytes) + " bytes of voxels.");
    }

    // Pixels: one object at a time, its frames in order.
    std::map<std::uint32_t, std::vector<std::pair<std::uint32_t, std::size_t>>> by_object;
    std::vector<bool> filled_slot(slots, false);
    for (std::size_t k = 0; k < slots; ++k) {
        if (layout.slot_frame[k] < 0) {
            filled_slot[k] = true;
            continue;
        }
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(layout.slot_frame[k])];
        by_object[fi.object].push_back({fi.frame, k});
    }
    // Objects decode independently (each into its own slots) on a few threads: a series is
    // hundreds of files, and reading and decoding them is most of a load.
    std::vector<std::pair<std::uint32_t, std::vector<std::pair<std::uint32_t, std::size_t>>*>> jobs;
    for (auto& [object, frame_slots] : by_object) {
        std::sort(frame_slots.begin(), frame_slots.end());
        jobs.push_back({object, &frame_slots});
    }
    std::atomic<std::size_t> next_job{0};
    std::atomic<bool> failed{false};
    std::mutex error_mutex;
    std::exception_ptr error;
    auto decode = [&] {
        std::vector<std::uint8_t> scratch;
        try {
            for (std::size_t j = next_job++; j < jobs.size() && !failed; j = next_job++) {
                PixelFormat object_fmt = fmt;
                const ObjectInfo& o = scan.objects[jobs[j].first];
                object_fmt.swap_words = o.big_endian && !o.encapsulated && fmt.bits_allocated == 32;
                DecodeObject(o, *jobs[j].second, object_fmt, to_float, slot_slope, slot_intercept,
                             options.limits, &scratch, &volume);
            }
        } catch (...) {
            std::lock_guard<std::mutex> lock(error_mutex);
            if (!error) error = std::current_exception();
            failed = true;
        }
    };
    const std::size_t threads = std::min<std::size_t>(
        {kMaxDecodeThreads, std::max(1u, std::thread::hardware_concurrency()),
         (jobs.size() + kObjectsPerDecodeThread - 1) / kObjectsPerDecodeThread});
    std::vector<std::thread> pool;
    try {
        for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(decode);
    } catch (const std::system_error&) {
        // No more threads to be had: the ones started and this one do the work.
    }
    decode();
    for (auto& t : pool) t.join();
    if (error) {
        try {
            std::rethrow_exception(error);
        } catch (const std::bad_alloc&) {
            Fail(ErrorCode::kResourceExhausted,
                 what + ": out of memory while decoding pixel data.");
        }
    }
    if (std::find(filled_slot.begin(), filled_slot.end(), true) == filled_slot.end()) {
        // Nothing missing.
    } else if (options.missing_slices_nearest) {
        const std::size_t per_slice = static_cast<std::size_t>(volume.dims[0] * volume.dims[1]);
        FillSlicesNearest(&volume.data, per_slice * ScalarSize(volume.type), filled_slot);
    } else {
        const std::size_t per_slice = static_cast<std::size_t>(volume.dims[0] * volume.dims[1]);
        switch (volume.type) {
            case ScalarType::kU8:
                FillSlices<std::uint8_t>(&volume.data, per_slice, filled_slot);
                break;
            case ScalarType::kI8:
                FillSlices<std::int8_t>(&volume.data, per_slice, filled_slot);
                break;
            case ScalarType::kU16:
                FillSlices<std::uint16_t>(&volume.data, per_slice, filled_slot);
                break;
            case ScalarType::kI16:
                FillSlices<std::int16_t>(&volume.data, per_slice, filled_slot);
                break;
            case ScalarType::kU32:
                FillSlices<std::uint32_t>(&volume.data, per_slice, filled_slot);
                break;
            case ScalarType::kI32:
                FillSlices<std::int32_t>(&volume.data, per_slice, filled_slot);
                break;
            default:
                FillSlices<float>(&volume.data, per_slice, filled_slot);
                break;
        }
    }
    volume.warnings = std::move(warnings);
    volume.Validate(what);
    return volume;
}

}  // namespace surlens::io
