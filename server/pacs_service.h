// Query/retrieve for the API: the gRPC PacsService, the same searches for the WebSocket, and
// LoadVolume by Study/Series Instance UID (the local archive first, else the configured PACS).
//
// Patient fields (name, ID, birth date, sex) leave the daemon only when PatientFieldsAllowed: the
// daemon has a token (every caller is authenticated). Logs carry
// counts, sizes and times, never a patient field or UID.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>

#include "server/daemon_context.h"
#include "server/load_preview.h"
#include "server/volume_ops.h"
#include "surlens/v1/surlens.grpc.pb.h"

namespace surlens::server {

bool PatientFieldsAllowed(const Config& config);

// Studies / series from the PACS and the archive, merged by UID. A PACS that does not answer is a
// warning in the response when the archive may still answer (source ALL), an error otherwise.
pb::SearchStudiesResponse SearchStudies(DaemonContext& core, const pb::SearchStudiesRequest& req);
pb::SearchSeriesResponse SearchSeries(DaemonContext& core, const pb::SearchSeriesRequest& req);

// LoadVolume for every caller: by path (LoadFromDataRoot) or, with `study_uid` set and `path`
// empty, the archived series when complete (every image the PACS lists is there), else retrieved
// from the PACS first. Stages: "querying", "retrieving" (fraction grows per image), "reading",
// "storing", "done". A failed retrieve lists no volume; the images that arrived stay archived
// and a retry fetches the series again.
// With preview_width/height set and `preview` given, a retrieve sends previews of the images
// received so far through `preview` (server/load_preview.h).
std::shared_ptr<const VolumeEntry> LoadRequested(DaemonContext& core,
                                                 const pb::LoadVolumeRequest& req,
                                                 const ProgressFn& progress = {},
                                                 const PreviewFn& preview = {});

class PacsServiceImpl final : public pb::PacsService::CallbackService {
  public:
    explicit PacsServiceImpl(DaemonContext& core) : core_(core) {}

    grpc::ServerUnaryReactor* SearchStudies(grpc::CallbackServerContext* ctx,
                                            const pb::SearchStudiesRequest* req,
                                            pb::SearchStudiesResponse* resp) override;
    grpc::ServerUnaryReactor* SearchSeries(grpc::CallbackServerContext* ctx,
                                           const pb::SearchSeriesRequest* req,
                                           pb::SearchSeriesResponse* resp) override;
    grpc::ServerUnaryReactor* GetThumbnail(grpc::CallbackServerContext* ctx,
                                           const pb::ThumbnailRequest* req,
                                           pb::Thumbnail* resp) override;

  private:
    DaemonContext& core_;
};

}  // namespace surlens::server
