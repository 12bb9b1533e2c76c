// DICOM reader (renderer/io/dicom_internal.h): the header pass over one file.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dccodec.h"
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfcache.h"
#include "dcmtk/dcmdata/dcpixel.h"
#include "dcmtk/dcmdata/dcpixseq.h"
#include "dcmtk/dcmdata/dcpxitem.h"
#include "dcmtk/dcmdata/dcxfer.h"
#include "renderer/error.h"
#include "renderer/io/dicom_internal.h"
#include "renderer/io/dicom_text.h"
#include "renderer/vec3.h"
#include "zlib.h"

namespace surlens::io::dicom {

namespace {

// Bounds of the header pass.
constexpr std::size_t kMaxFrameRecords = 1u << 20;  // frames over all image objects
constexpr std::int64_t kMaxFramesPerObject = 1 << 20;

std::string ConditionText(const OFCondition& cond) {
    if (cond == EC_StreamNotifyClient) {
        return "the file is truncated (it ends inside an element; DCMTK: " +
               std::string(cond.text()) + ")";
    }
    return "DCMTK cannot parse it (" + std::string(cond.text()) + ")";
}

constexpr const char* kDeflatedUid = "1.2.840.10008.1.2.1.99";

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

}  // namespace

using vec3::Add;
using vec3::Cross;
using vec3::Scale;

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

LoadedObject::~LoadedObject() {
    if (!temp_.empty()) {
        std::error_code ec;
        fs::remove(temp_, ec);
    }
}

std::string LoadedObject::Load(const fs::path& path, const Sniff& sniff, const ReadLimits& limits) {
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

std::string LoadedObject::Inflate(const fs::path& path, const Sniff& sniff,
                                  const ReadLimits& limits) {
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
    temp_ = fs::temp_directory_path(ec) / ("surlens-inflated-" + std::to_string(::getpid()) + "-" +
                                           std::to_string(counter.fetch_add(1)) + ".dcm");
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

}  // namespace surlens::io::dicom
