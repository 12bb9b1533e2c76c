#include "server/pacs_client.h"

#include <cstdlib>
#include <stdexcept>

#include "server/dicomweb_client.h"
#include "server/pacs_dimse.h"

namespace surlens::server {

namespace {

class DicomWebPacs final : public PacsClient {
  public:
    explicit DicomWebPacs(const Config& c) : client_(c.pacs_dicomweb, c.pacs_authorization) {}

    std::vector<pb::StudyRecord> SearchStudies(const pb::SearchStudiesRequest& req) override {
        return client_.SearchStudies(req);
    }
    std::vector<pb::SeriesRecord> SearchSeries(const std::string& study_uid,
                                               const std::string& series_uid) override {
        return client_.SearchSeries(study_uid, series_uid);
    }
    Retrieved RetrieveSeries(const std::string& study_uid, const std::string& series_uid,
                             DicomArchive& archive, const Progress& progress) override {
        const auto s = client_.RetrieveSeries(study_uid, series_uid, archive, progress);
        return {s.parts, s.bytes};
    }
    std::string Display() const override { return "DICOMweb " + client_.display(); }

  private:
    DicomWebClient client_;
};

}  // namespace

std::unique_ptr<PacsClient> MakePacsClient(const Config& config) {
    if (!config.pacs_dicomweb.empty()) return std::make_unique<DicomWebPacs>(config);
    if (!config.pacs_dimse_ae.empty()) {
        // DCMTK leaves Nagle's algorithm on unless TCP_NODELAY is set before it opens a socket:
        // with it on, every small PDU waits for an ACK (30x slower on loopback).
        setenv("TCP_NODELAY", "1", 0);
        if (!config.Dicom()) {
            throw std::runtime_error(
                "--pacs-dimse needs --dicom-port: the PACS sends the images it is asked for "
                "(C-MOVE) to SurLens's own storage node (docs/PACS.md).");
        }
        return MakeDimseClient(config.ae_title, config.pacs_dimse_ae, config.pacs_dimse_host,
                               config.pacs_dimse_port);
    }
    return nullptr;
}

}  // namespace surlens::server
