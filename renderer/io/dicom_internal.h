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
//
// The reader's parts, all in namespace surlens::io::dicom except the public entry points (declared
// in renderer/io/reader.h and renderer/io/dicom_text.h); this header is what they share:
//   dicom_dcmtk.cpp   DCMTK set-up and small helpers (attribute access, text, numbers);
//   dicom_header.cpp  the header pass over one file: sniffing, parsing (deflated data sets
//                     inflated within a bound), the checks, the frame records with their geometry;
//   dicom_scan.cpp    the header pass over a path: the bounded folder walk, skipped-file warnings;
//   dicom_pixels.cpp  the pixel pass: an object's frames decoded into the volume, sample
//                     conversion, missing slices filled;
//   dicom_series.cpp  series assembly: grouping, the series and stack chosen, slice order and
//                     spacing, ListDicomSeries and ReadDicomSeries.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcitem.h"
#include "dcmtk/dcmdata/dctagkey.h"
#include "dcmtk/ofstd/ofstring.h"
#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/volume.h"

namespace surlens::io::dicom {

namespace fs = std::filesystem;

// Decoded bytes may exceed compressed bytes by this factor (plus a fixed allowance) before the
// claim is refused: blank slices compress very well, but a 1 KiB file claiming gigabytes is not
// believed.
constexpr double kMaxCompressionRatio = 1000.0;
constexpr std::uint64_t kCompressionAllowance = 64ull << 20;
constexpr std::size_t kMaxListed = 10;  // series or files named in one message

// ---------------------------------------------------------------------------------------------
// DCMTK set-up and small helpers (dicom_dcmtk.cpp).

// Registers DCMTK's decoders once (thread-safe) and silences its own logging (problems are
// reported through surlens::Error and Volume::warnings instead). Throws kInternal when DCMTK's
// data dictionary is not loaded.
void InitDcmtk();

// `v` with `digits` significant digits, for messages.
std::string Fmt(double v, int digits = 4);

// DICOM strings may be in any character set: keep printable ASCII (so descriptions stay valid
// UTF-8 for the API), trim padding, bound the length.
std::string Printable(const OFString& in, std::size_t max_len = 64);

// Reads `n` finite numbers of a multi-valued DS/FD attribute; false if absent or malformed.
bool GetDoubles(DcmItem* item, const DcmTagKey& tag, double* out, unsigned long n);
bool GetDouble(DcmItem* item, const DcmTagKey& tag, double* out);

// First item of a sequence in `item`, or null.
DcmItem* SequenceItem(DcmItem* item, const DcmTagKey& seq);

// All items of a sequence in order (iterated in O(n): DcmSequenceOfItems::getItem is O(index)).
std::vector<DcmItem*> SequenceItems(DcmItem* item, const DcmTagKey& seq, std::size_t max_items);

// Row/column direction cosines, orthonormalised; false if absent or degenerate.
bool GetOrientation(DcmItem* item, Vec3d* row, Vec3d* col);

// ---------------------------------------------------------------------------------------------
// Records of the header pass (dicom_header.cpp).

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

// What the first bytes of a file say.
struct Sniff {
    bool dicm = false;      // DICM after the 128-byte preamble
    bool dataset = false;   // no preamble, but it starts like a data set (group 0002 or 0008)
    bool deflated = false;  // meta header names Deflated Explicit VR Little Endian
    std::uint64_t dataset_offset = 0;  // deflated: where the compressed data set starts
    std::uint64_t file_size = 0;
    bool Candidate() const { return dicm || dataset; }
};

Sniff SniffFile(const fs::path& path);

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
    ~LoadedObject();

    // Empty on success, else why the file cannot be parsed.
    std::string Load(const fs::path& path, const Sniff& sniff, const ReadLimits& limits);
    DcmDataset* dataset() { return file_.getDataset(); }

  private:
    std::string Inflate(const fs::path& path, const Sniff& sniff, const ReadLimits& limits);

    DcmFileFormat file_;
    fs::path temp_;
};

// Parses one file's header into `objects`/`frames`. Large values (pixel data) stay on disk.
ParseResult ParseObject(const fs::path& path, const std::string& display, const ReadLimits& limits,
                        std::vector<ObjectInfo>* objects, std::vector<FrameInfo>* frames);

// ---------------------------------------------------------------------------------------------
// The header pass over a file or a folder (dicom_scan.cpp).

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

// The header pass over a file or a folder: every object's records, and warnings about what was
// skipped. Throws when nothing there is a DICOM image.
Scan ScanDicom(const fs::path& path, const ReadOptions& options,
               std::vector<std::string>* warnings_out);

// ---------------------------------------------------------------------------------------------
// Pixel decoding and conversion (dicom_pixels.cpp).

struct PixelFormat {
    unsigned bits_allocated = 16;
    unsigned bits_stored = 16;
    unsigned high_bit = 15;
    bool is_signed = false;
    bool swap_words = false;  // 32-bit samples of a big-endian file read as 16-bit words
};

// Decodes the chosen frames of one object into their slots of `volume` (only those: objects
// decode concurrently into one volume).
void DecodeObject(
    const ObjectInfo& o,
    const std::vector<std::pair<std::uint32_t, std::size_t>>& frame_slots,  // sorted by frame
    const PixelFormat& fmt, bool to_float, const std::vector<double>& slot_slope,
    const std::vector<double>& slot_intercept, const ReadLimits& limits,
    std::vector<std::uint8_t>* scratch, Volume* volume);

// Fills the slots marked in `filled_slot` (gaps in the stack, left blank by DecodeObject): with
// the series minimum, or with a copy of the nearest slice that is there when `nearest`
// (ReadOptions::missing_slices_nearest).
void FillMissingSlices(Volume* volume, const std::vector<bool>& filled_slot, bool nearest);

// Large voxel buffers: ask for transparent huge pages before first touch (where THP is in
// "madvise" mode this turns ~25000 page faults per 100 MB into ~50). Advisory only.
void AdviseHugePages(void* data, std::size_t bytes);

// The volume's scalar type for native samples of `bits` (8, 16 or 32).
ScalarType NativeType(unsigned bits, bool is_signed);

}  // namespace surlens::io::dicom
