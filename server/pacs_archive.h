// The daemon's DICOM archive as query/retrieve sees it: the layout shared with the C-STORE
// receiver (server/dicom_archive.h),
//     <state>/dicom/<StudyInstanceUID>/<SeriesInstanceUID>/<SOPInstanceUID>.dcm
// each instance written to <state>/tmp first and renamed into place (so nothing half-written is
// ever in the archive, and storing the same instance twice is idempotent). UIDs are validated
// before they name anything: digits and dots, 1..64 characters, no empty component.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "renderer/volume.h"

namespace surlens::server {

bool ValidDicomUid(std::string_view uid);

// <state>/dicom, <state>/dicom/<study>/<series>. Throw kInvalidArgument for invalid UIDs.
std::filesystem::path ArchiveRoot(const std::filesystem::path& state_dir);
std::filesystem::path ArchiveSeriesDir(const std::filesystem::path& state_dir,
                                       const std::string& study_uid, const std::string& series_uid);

struct InstanceUids {
    std::string study, series, sop;
};

// The UIDs of the DICOM file `file` (its header only). Throws kInvalidArgument (naming `what`)
// when it is not DICOM or its UIDs are missing or invalid, and when `want_study`/`want_series`
// are given and differ.
InstanceUids ReadInstanceUids(const std::filesystem::path& file, const std::string& what,
                              const std::string& want_study = {},
                              const std::string& want_series = {});

// Renames `file` (in <state>/tmp) into the archive as uids.sop; throws kUnavailable when the
// archive cannot be written.
void ArchiveFile(const std::filesystem::path& state_dir, const std::filesystem::path& file,
                 const InstanceUids& uids);

// The images of one retrieve, held in <state>/tmp until the whole series has arrived: Commit()
// renames them all into the archive; otherwise the destructor removes them, so a retrieve that
// fails half-way leaves the archive as it was (a half series is never taken for a complete one).
class RetrieveStaging {
  public:
    RetrieveStaging(std::filesystem::path state_dir, std::filesystem::path tmp_dir,
                    std::string study_uid, std::string series_uid);
    ~RetrieveStaging();
    RetrieveStaging(const RetrieveStaging&) = delete;
    RetrieveStaging& operator=(const RetrieveStaging&) = delete;

    // A fresh temporary path for the next image.
    std::filesystem::path NewFile();
    // The image at `file` (from NewFile) is complete: checks it belongs to the series.
    void Add(const std::filesystem::path& file, const std::string& what);
    void Discard(const std::filesystem::path& file);
    std::size_t size() const { return files_.size(); }
    void Commit();

  private:
    std::filesystem::path state_dir_, tmp_dir_;
    std::string study_, series_;
    std::vector<std::pair<std::filesystem::path, InstanceUids>> files_;
    bool committed_ = false;
};

// The .dcm files of one archived series (0 when absent).
std::int64_t ArchivedInstances(const std::filesystem::path& state_dir, const std::string& study_uid,
                               const std::string& series_uid);

// One archived series with the identity read from one of its files (the patient fields included).
struct ArchivedSeries {
    DicomIdentity identity;
    std::string modality;
    std::int64_t files = 0;
};
// Every series in the archive (at most `max_series`), or those of one study.
std::vector<ArchivedSeries> ScanArchive(const std::filesystem::path& state_dir,
                                        const std::string& study_uid = {},
                                        std::size_t max_series = 10000);

}  // namespace surlens::server
