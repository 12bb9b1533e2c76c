// The daemon's archive of received DICOM instances (C-STORE, and series retrieved from a PACS),
// kept under the state folder and turned into volumes series by series.
//
// Layout (shared with the query/retrieve side):
//     <state>/dicom/<StudyInstanceUID>/<SeriesInstanceUID>/<SOPInstanceUID>.dcm
//     <state>/dicom/<StudyInstanceUID>/<SeriesInstanceUID>/.assembled   the last volume made
// Every UID is checked to be a DICOM UID (digits and dots, at most 64 characters), so it is a safe
// path component; anything else is refused. An instance is written to a temporary file in
// <state>/tmp (which the volume store empties at start-up) and renamed into place, so a kill -9
// leaves either the whole file or none of it; a second copy of an SOP instance is dropped (the
// first stays: storing is idempotent). An optional quota bounds the bytes under <state>/dicom.
// Every method is thread-safe.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "server/volume_store.h"

namespace surlens::server {

// True for a DICOM UID: 1..64 characters, digits and dots, no empty component, no leading zero in
// a multi-digit component (PS3.5 9.1).
bool IsDicomUid(std::string_view uid);

struct DicomInstanceIds {
    std::string study, series, sop, sop_class;
};

class DicomArchive {
  public:
    // quota_bytes 0: no quota. max_volume_bytes bounds an assembled volume like any load.
    DicomArchive(const std::filesystem::path& state_dir, VolumeStore& store,
                 std::uint64_t max_volume_bytes, std::uint64_t quota_bytes = 0);
    DicomArchive(const DicomArchive&) = delete;
    DicomArchive& operator=(const DicomArchive&) = delete;

    // Creates the folders and sums what is stored (for the quota). Throws kUnavailable.
    void Open();

    const std::filesystem::path& Root() const { return root_; }  // <state>/dicom
    const std::filesystem::path& TempDir() const { return tmp_; }
    // A fresh file name in TempDir() (the file is not created).
    std::filesystem::path NewTempPath() const;

    // <root>/<study>/<series>; throws kInvalidArgument when a UID is not a DICOM UID.
    std::filesystem::path SeriesDir(const std::string& study, const std::string& series) const;

    enum class StoreStatus {
        kStored,     // renamed into place
        kDuplicate,  // that SOP instance was already stored: the new copy was dropped
        kInvalid,    // not a DICOM file, UIDs missing or malformed, pixel data inconsistent
        kMismatch,   // the data set's SOP class, instance, study or series differs from `expect`
        kQuota,      // storing it would pass the quota
        kIoError,    // the file system refused (disk full, permissions)
    };
    struct StoreResult {
        StoreStatus status = StoreStatus::kInvalid;
        std::string message;  // one sentence for refusals; never patient data
        DicomInstanceIds ids;
        std::uint64_t bytes = 0;
        bool ok() const {
            return status == StoreStatus::kStored || status == StoreStatus::kDuplicate;
        }
    };

    // Checks `temp_file` (a DICOM Part 10 file, normally in TempDir()) and renames it into
    // place. `expect`: the SOP class and instance the sender announced (C-STORE request), or the
    // study and series a retrieve asked for; empty fields unchecked. The temporary file is gone
    // afterwards whatever the outcome.
    StoreResult StoreFile(const std::filesystem::path& temp_file,
                          const DicomInstanceIds& expect = {});
    // The same for a Part 10 file held in memory (e.g. one part of a WADO-RS response).
    StoreResult StoreInstance(std::string_view part10_bytes);

    // Reads the series folder with the DICOM folder reader (series picked by its UID) and puts
    // the volume into the store. Throws surlens::Error (kNotFound: no such series received).
    // Writes the series' .assembled record. `times` (optional): where the time went.
    struct AssembleTimes {
        double read_ms = 0;    // parsing the files into a volume
        double store_ms = 0;   // content id, histogram, writing it to the volume store
        bool created = false;  // false: the store had that volume already
    };
    std::shared_ptr<const VolumeEntry> AssembleSeries(const std::string& study,
                                                      const std::string& series,
                                                      AssembleTimes* times = nullptr);

    // The volume id last assembled from the series; empty when none.
    std::string AssembledId(const std::string& study, const std::string& series) const;

    std::uint64_t StoredBytes() const;
    std::uint64_t QuotaBytes() const { return quota_; }

  private:
    std::filesystem::path root_, tmp_;
    VolumeStore& store_;
    std::uint64_t max_volume_bytes_, quota_;
    mutable std::mutex mutex_;  // stored_ and the rename into place
    std::uint64_t stored_ = 0;
    std::mutex assemble_mutex_;  // one assembly at a time
};

}  // namespace surlens::server
