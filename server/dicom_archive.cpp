#include "server/dicom_archive.h"

#include <boost/json.hpp>
#include <chrono>
#include <fstream>
#include <sstream>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcdict.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcxfer.h"
#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "server/random_name.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

std::string Get(DcmItem& item, const DcmTagKey& tag) {
    OFString v;
    if (item.findAndGetOFString(tag, v).bad()) return {};
    std::string s = v.c_str();
    while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
    return s;
}

// Checks the image pixel module of a native (uncompressed) data set: the pixel data must hold
// every frame. Empty when fine, else the problem in one sentence.
std::string CheckPixels(DcmDataset& ds, E_TransferSyntax xfer) {
    DcmElement* pixels = nullptr;
    if (ds.findAndGetElement(DCM_PixelData, pixels).bad() || !pixels) return {};  // not an image
    Uint16 rows = 0, cols = 0, bits = 0, spp = 1;
    ds.findAndGetUint16(DCM_Rows, rows);
    ds.findAndGetUint16(DCM_Columns, cols);
    ds.findAndGetUint16(DCM_BitsAllocated, bits);
    if (ds.findAndGetUint16(DCM_SamplesPerPixel, spp).bad()) spp = 1;
    if (rows == 0 || cols == 0 || bits == 0) {
        return "the image has pixel data but no Rows, Columns or BitsAllocated.";
    }
    const DcmXfer x(xfer);
    if (x.isEncapsulated() || bits % 8 != 0) return {};
    Sint32 frames = 1;
    if (ds.findAndGetSint32(DCM_NumberOfFrames, frames).bad() || frames < 1) frames = 1;
    const std::uint64_t want =
        std::uint64_t{rows} * cols * spp * (bits / 8u) * static_cast<std::uint64_t>(frames);
    if (pixels->getLength() < want) {
        return "the pixel data holds " + std::to_string(pixels->getLength()) +
               " bytes, fewer than " + "Rows x Columns x frames need (" + std::to_string(want) +
               ").";
    }
    return {};
}

std::uint64_t SumFiles(const fs::path& root) {
    std::uint64_t total = 0;
    std::error_code ec;
    for (fs::recursive_directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec)) {
        std::error_code e2;
        if (it->is_regular_file(e2)) total += it->file_size(e2);
    }
    return total;
}

}  // namespace

bool IsDicomUid(std::string_view uid) {
    if (uid.empty() || uid.size() > 64) return false;
    std::size_t start = 0;
    while (true) {
        const std::size_t dot = uid.find('.', start);
        const std::string_view part =
            uid.substr(start, dot == std::string_view::npos ? std::string_view::npos : dot - start);
        if (part.empty()) return false;
        if (part.size() > 1 && part[0] == '0') return false;
        for (char c : part) {
            if (c < '0' || c > '9') return false;
        }
        if (dot == std::string_view::npos) return true;
        start = dot + 1;
    }
}

DicomArchive::DicomArchive(const fs::path& state_dir, VolumeStore& store,
                           std::uint64_t max_volume_bytes, std::uint64_t quota_bytes)
    : root_(state_dir / "dicom"),
      tmp_(state_dir / "tmp"),
      store_(store),
      max_volume_bytes_(max_volume_bytes),
      quota_(quota_bytes) {}

void DicomArchive::Open() {
    std::error_code ec;
    fs::create_directories(root_, ec);
    if (!ec) fs::create_directories(tmp_, ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable,
             "DICOM archive: cannot create " + root_.string() + " (" + ec.message() + ").");
    }
    const std::uint64_t sum = SumFiles(root_);
    std::lock_guard<std::mutex> lock(mutex_);
    stored_ = sum;
}

fs::path DicomArchive::NewTempPath() const { return tmp_ / ("dicom-" + RandomHex() + ".part"); }

fs::path DicomArchive::SeriesDir(const std::string& study, const std::string& series) const {
    if (!IsDicomUid(study)) {
        Fail(ErrorCode::kInvalidArgument,
             "the Study Instance UID is not a DICOM UID (digits and dots, at most 64).");
    }
    if (!IsDicomUid(series)) {
        Fail(ErrorCode::kInvalidArgument,
             "the Series Instance UID is not a DICOM UID (digits and dots, at most 64).");
    }
    return root_ / study / series;
}

DicomArchive::StoreResult DicomArchive::StoreFile(const fs::path& temp_file,
                                                  const DicomInstanceIds& expect) {
    StoreResult r;
    std::error_code ec;
    struct Remove {
        const fs::path& p;
        ~Remove() {
            std::error_code e;
            fs::remove(p, e);
        }
    } remove_temp{temp_file};

    r.bytes = fs::file_size(temp_file, ec);
    if (ec) {
        r.status = StoreStatus::kIoError;
        r.message = "the received instance could not be read back (" + ec.message() + ").";
        return r;
    }
    if (!dcmDataDict.isDictionaryLoaded()) {
        r.status = StoreStatus::kIoError;
        r.message = "DCMTK's data dictionary is not loaded (install dcmtk's dicom.dic).";
        return r;
    }
    DcmFileFormat file;
    // Values over 4 KiB stay on disk: only the attributes checked here are read.
    const OFCondition c =
        file.loadFile(temp_file.c_str(), EXS_Unknown, EGL_noChange, 4096, ERM_autoDetect);
    DcmDataset* ds = file.getDataset();
    if (c.bad() || !ds) {
        r.status = StoreStatus::kInvalid;
        r.message = std::string("not a readable DICOM data set (") + c.text() + ").";
        return r;
    }
    r.ids.sop_class = Get(*ds, DCM_SOPClassUID);
    r.ids.sop = Get(*ds, DCM_SOPInstanceUID);
    r.ids.study = Get(*ds, DCM_StudyInstanceUID);
    r.ids.series = Get(*ds, DCM_SeriesInstanceUID);
    const struct {
        const std::string& v;
        const char* name;
    } uids[] = {{r.ids.sop_class, "SOP Class UID"},
                {r.ids.sop, "SOP Instance UID"},
                {r.ids.study, "Study Instance UID"},
                {r.ids.series, "Series Instance UID"}};
    for (const auto& u : uids) {
        if (!IsDicomUid(u.v)) {
            r.status = StoreStatus::kInvalid;
            r.message = std::string("the ") + u.name +
                        (u.v.empty() ? " is missing." : " is not a DICOM UID.");
            return r;
        }
    }
    if ((!expect.sop.empty() && expect.sop != r.ids.sop) ||
        (!expect.sop_class.empty() && expect.sop_class != r.ids.sop_class)) {
        r.status = StoreStatus::kMismatch;
        r.message = "the data set's SOP class or instance differs from the C-STORE request's.";
        return r;
    }
    if ((!expect.study.empty() && expect.study != r.ids.study) ||
        (!expect.series.empty() && expect.series != r.ids.series)) {
        r.status = StoreStatus::kMismatch;
        r.message = "the instance belongs to another series than the one asked for.";
        return r;
    }
    if (const std::string p = CheckPixels(*ds, ds->getOriginalXfer()); !p.empty()) {
        r.status = StoreStatus::kInvalid;
        r.message = p;
        return r;
    }
    file.clear();  // closes the file before the rename

    const fs::path dir = root_ / r.ids.study / r.ids.series;
    const fs::path final_path = dir / (r.ids.sop + ".dcm");
    std::lock_guard<std::mutex> lock(mutex_);
    if (fs::exists(final_path, ec)) {
        r.status = StoreStatus::kDuplicate;
        return r;
    }
    if (quota_ && stored_ + r.bytes > quota_) {
        r.status = StoreStatus::kQuota;
        r.message = "the DICOM archive is at its quota (" + std::to_string(quota_) +
                    " bytes); free space or raise --dicom-quota-bytes.";
        return r;
    }
    fs::create_directories(dir, ec);
    if (!ec) fs::rename(temp_file, final_path, ec);
    if (ec) {
        r.status = StoreStatus::kIoError;
        r.message = "the instance could not be stored (" + ec.message() + ").";
        return r;
    }
    stored_ += r.bytes;
    r.status = StoreStatus::kStored;
    return r;
}

DicomArchive::StoreResult DicomArchive::StoreInstance(std::string_view bytes) {
    const fs::path tmp = NewTempPath();
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        out.close();
        if (!out) {
            std::error_code ec;
            fs::remove(tmp, ec);
            StoreResult r;
            r.status = StoreStatus::kIoError;
            r.message = "the instance could not be written to " + tmp_.string() + ".";
            return r;
        }
    }
    return StoreFile(tmp);
}

std::shared_ptr<const VolumeEntry> DicomArchive::AssembleSeries(const std::string& study,
                                                                const std::string& series,
                                                                AssembleTimes* times) {
    const fs::path dir = SeriesDir(study, series);
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) {
        Fail(ErrorCode::kNotFound, "no instance of that series has been received.");
    }
    std::lock_guard<std::mutex> lock(assemble_mutex_);
    io::ReadOptions o;
    o.limits.max_bytes = max_volume_bytes_;
    o.series_uid = series;
    using Ms = std::chrono::duration<double, std::milli>;
    const auto t0 = std::chrono::steady_clock::now();
    Volume v;
    try {
        v = io::ReadDicomSeries(dir, o);
    } catch (const Error& e) {
        std::string m = e.what();
        for (const std::string& real : {dir.string() + "/", dir.string()}) {
            for (auto p = m.find(real); p != std::string::npos; p = m.find(real)) {
                m.replace(p, real.size(), real.back() == '/' ? "" : "received series");
            }
        }
        Fail(e.code(), m);
    }
    const auto t1 = std::chrono::steady_clock::now();
    auto r = store_.Put(std::move(v), series);
    if (times) {
        times->read_ms = Ms(t1 - t0).count();
        times->store_ms = Ms(std::chrono::steady_clock::now() - t1).count();
        times->created = r.created;
    }
    // The record of the last assembly (written atomically; read by AssembledId).
    boost::json::object o2;
    o2["volume"] = r.entry->id;
    o2["created"] = r.created;
    const fs::path rec = dir / ".assembled";
    const fs::path tmp = tmp_ / ("dicom-" + RandomHex() + ".assembled");
    {
        std::ofstream out(tmp, std::ios::trunc);
        out << boost::json::serialize(o2) << "\n";
    }
    fs::rename(tmp, rec, ec);
    if (ec) fs::remove(tmp, ec);
    return r.entry;
}

std::string DicomArchive::AssembledId(const std::string& study, const std::string& series) const {
    std::ifstream in(SeriesDir(study, series) / ".assembled");
    if (!in) return {};
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    boost::system::error_code ec;
    const auto v = boost::json::parse(text, ec);
    if (ec || !v.is_object()) return {};
    const auto* id = v.as_object().if_contains("volume");
    return id && id->is_string() ? std::string(id->as_string().c_str()) : std::string();
}

std::uint64_t DicomArchive::StoredBytes() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stored_;
}

}  // namespace surlens::server
