// The configured PACS, whichever protocol it speaks: DICOMweb (server/dicomweb_client.h) or DIMSE
// C-FIND/C-MOVE (server/pacs_dimse.h). Blocking; run on a worker. Errors as DicomWebClient's.
// Retrieved instances go into the daemon's one DICOM archive (server/dicom_archive.h).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "server/config.h"
#include "server/dicom_archive.h"
#include "surlens/v1/surlens.pb.h"

namespace surlens::server {

namespace pb = ::surlens::v1;

class PacsClient {
  public:
    virtual ~PacsClient() = default;

    virtual std::vector<pb::StudyRecord> SearchStudies(const pb::SearchStudiesRequest& req) = 0;
    // The study's series; with `series_uid`, that one only (empty when the PACS lacks it).
    virtual std::vector<pb::SeriesRecord> SearchSeries(const std::string& study_uid,
                                                       const std::string& series_uid = {}) = 0;

    struct Retrieved {
        std::uint64_t images = 0, bytes = 0;
    };
    // (images archived so far, bytes received so far)
    using Progress = std::function<void(std::uint64_t images, std::uint64_t bytes)>;
    // Retrieves every image of the series into `archive`, each stored as it arrives. On an error
    // the images stored before it stay archived (each is a whole instance) but the series is not
    // assembled: the caller makes a volume only after a complete retrieve.
    virtual Retrieved RetrieveSeries(const std::string& study_uid, const std::string& series_uid,
                                     DicomArchive& archive, const Progress& progress) = 0;

    // "DICOMweb https://host:port/prefix" or "DIMSE AE@host:port", for messages.
    virtual std::string Display() const = 0;
};

// The PACS of --pacs-dicomweb or --pacs-dimse, or null when none is configured. Throws
// std::runtime_error for an unusable configuration (checked once at start-up by the daemon).
std::unique_ptr<PacsClient> MakePacsClient(const Config& config);

}  // namespace surlens::server
