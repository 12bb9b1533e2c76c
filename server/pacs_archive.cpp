#include "server/pacs_archive.h"

#include <algorithm>
#include <mutex>
#include <random>
#include <sstream>
#include <system_error>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "renderer/error.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

std::string Printable(const OFString& in, std::size_t max_len) {
    std::string out;
    for (std::size_t n = 0; n < in.size() && out.size() < max_len; ++n) {
        const unsigned char c = static_cast<unsigned char>(in[n]);
        out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    while (!out.empty() && out.front() == ' ') out.erase(out.begin());
    return out;
}

std::string Get(DcmItem* ds, const DcmTagKey& tag, std::size_t max_len = 64) {
    OFString v;
    if (ds == nullptr || ds->findAndGetOFString(tag, v).bad()) return {};
    return Printable(v, max_len);
}

// The header of a DICOM file up to its pixel data, or false.
bool LoadHeader(const fs::path& file, DcmFileFormat* ff) {
    return ff
        ->loadFileUntilTag(file.c_str(), EXS_Unknown, EGL_noChange, 4096, ERM_autoDetect,
                           DCM_PixelData)
        .good();
}

}  // namespace

bool ValidDicomUid(std::string_view uid) {
    if (uid.empty() || uid.size() > 64 || uid.front() == '.' || uid.back() == '.') return false;
    char prev = 0;
    for (char c : uid) {
        if (c != '.' && (c < '0' || c > '9')) return false;
        if (c == '.' && prev == '.') return false;
        prev = c;
    }
    return true;
}

fs::path ArchiveRoot(const fs::path& state_dir) { return state_dir / "dicom"; }

fs::path ArchiveSeriesDir(const fs::path& state_dir, const std::string& study_uid,
                          const std::string& series_uid) {
    if (!ValidDicomUid(study_uid)) {
        Fail(ErrorCode::kInvalidArgument,
             "study_uid: not a DICOM UID (digits and dots, at most 64 characters).");
    }
    if (!ValidDicomUid(series_uid)) {
        Fail(ErrorCode::kInvalidArgument,
             "series_uid: not a DICOM UID (digits and dots, at most 64 characters).");
    }
    return ArchiveRoot(state_dir) / study_uid / series_uid;
}

InstanceUids ReadInstanceUids(const fs::path& file, const std::string& what,
                              const std::string& want_study, const std::string& want_series) {
    DcmFileFormat ff;
    if (!LoadHeader(file, &ff)) Fail(ErrorCode::kInvalidArgument, what + ": not a DICOM file.");
    DcmDataset* ds = ff.getDataset();
    InstanceUids u{Get(ds, DCM_StudyInstanceUID), Get(ds, DCM_SeriesInstanceUID),
                   Get(ds, DCM_SOPInstanceUID)};
    if (!ValidDicomUid(u.study) || !ValidDicomUid(u.series) || !ValidDicomUid(u.sop)) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": its Study, Series or SOP Instance UID is missing or invalid.");
    }
    if ((!want_study.empty() && u.study != want_study) ||
        (!want_series.empty() && u.series != want_series)) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": belongs to another series than the one asked for.");
    }
    return u;
}

void ArchiveFile(const fs::path& state_dir, const fs::path& file, const InstanceUids& u) {
    const fs::path dir = ArchiveSeriesDir(state_dir, u.study, u.series);
    if (!ValidDicomUid(u.sop)) Fail(ErrorCode::kInvalidArgument, "not a SOP Instance UID.");
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (!ec) fs::rename(file, dir / (u.sop + ".dcm"), ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable,
             "the DICOM archive cannot be written (" + ec.message() + ").");
    }
}

RetrieveStaging::RetrieveStaging(fs::path state_dir, fs::path tmp_dir, std::string study_uid,
                                 std::string series_uid)
    : state_dir_(std::move(state_dir)),
      tmp_dir_(std::move(tmp_dir)),
      study_(std::move(study_uid)),
      series_(std::move(series_uid)) {
    ArchiveSeriesDir(state_dir_, study_, series_);  // validates both UIDs
}

RetrieveStaging::~RetrieveStaging() {
    if (committed_) return;
    std::error_code ec;
    for (const auto& entry : files_) fs::remove(entry.first, ec);
}

fs::path RetrieveStaging::NewFile() {
    static std::mutex m;
    static std::mt19937_64 rng(std::random_device{}());
    std::lock_guard<std::mutex> lock(m);
    std::ostringstream s;
    s << "retrieve-" << std::hex << rng() << ".part";
    return tmp_dir_ / s.str();
}

void RetrieveStaging::Add(const fs::path& file, const std::string& what) {
    try {
        InstanceUids u = ReadInstanceUids(file, what, study_, series_);
        files_.emplace_back(file, std::move(u));
    } catch (...) {
        Discard(file);
        throw;
    }
}

void RetrieveStaging::Discard(const fs::path& file) {
    std::error_code ec;
    fs::remove(file, ec);
}

void RetrieveStaging::Commit() {
    for (const auto& entry : files_) ArchiveFile(state_dir_, entry.first, entry.second);
    committed_ = true;
}

std::int64_t ArchivedInstances(const fs::path& state_dir, const std::string& study_uid,
                               const std::string& series_uid) {
    std::error_code ec;
    const fs::path dir = ArchiveSeriesDir(state_dir, study_uid, series_uid);
    std::int64_t n = 0;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        if (it->path().extension() == ".dcm" && it->is_regular_file(ec)) ++n;
    }
    return n;
}

std::vector<ArchivedSeries> ScanArchive(const fs::path& state_dir, const std::string& study_uid,
                                        std::size_t max_series) {
    std::vector<ArchivedSeries> out;
    std::error_code ec;
    std::vector<fs::path> studies;
    if (!study_uid.empty()) {
        if (!ValidDicomUid(study_uid)) return out;
        studies.push_back(ArchiveRoot(state_dir) / study_uid);
    } else {
        for (fs::directory_iterator it(ArchiveRoot(state_dir), ec), end; !ec && it != end;
             it.increment(ec)) {
            if (ValidDicomUid(it->path().filename().string()) && it->is_directory(ec)) {
                studies.push_back(it->path());
            }
        }
    }
    std::sort(studies.begin(), studies.end());
    for (const auto& sdir : studies) {
        std::vector<fs::path> series;
        for (fs::directory_iterator it(sdir, ec), end; !ec && it != end; it.increment(ec)) {
            if (ValidDicomUid(it->path().filename().string()) && it->is_directory(ec)) {
                series.push_back(it->path());
            }
        }
        std::sort(series.begin(), series.end());
        for (const auto& dir : series) {
            if (out.size() >= max_series) return out;
            ArchivedSeries a;
            fs::path sample;
            for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
                if (it->path().extension() != ".dcm" || !it->is_regular_file(ec)) continue;
                ++a.files;
                if (sample.empty() || it->path() < sample) sample = it->path();
            }
            if (a.files == 0) continue;
            DcmFileFormat ff;
            if (!LoadHeader(sample, &ff)) continue;
            DcmDataset* ds = ff.getDataset();
            DicomIdentity& id = a.identity;
            id.study_uid = sdir.filename().string();
            id.series_uid = dir.filename().string();
            id.patient_name = Get(ds, DCM_PatientName, 324);
            id.patient_id = Get(ds, DCM_PatientID);
            id.birth_date = Get(ds, DCM_PatientBirthDate, 8);
            id.sex = Get(ds, DCM_PatientSex, 16);
            id.study_date = Get(ds, DCM_StudyDate, 8);
            id.study_description = Get(ds, DCM_StudyDescription);
            id.accession = Get(ds, DCM_AccessionNumber, 16);
            id.series_description = Get(ds, DCM_SeriesDescription);
            Sint32 number = 0;
            if (ds->findAndGetSint32(DCM_SeriesNumber, number).good()) id.series_number = number;
            id.instances = a.files;
            a.modality = Get(ds, DCM_Modality, 16);
            out.push_back(std::move(a));
        }
    }
    return out;
}

}  // namespace surlens::server
