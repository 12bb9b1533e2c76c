// The gRPC services, on the callback API: unary methods through DefaultReactor, streams through
// reactors that own themselves. Slow work (reading files, rendering, meshing) runs on the core's
// pools, never on gRPC threads.
#pragma once

#include <grpcpp/grpcpp.h>

#include "server/daemon_context.h"
#include "surlens/v1/surlens.grpc.pb.h"

namespace surlens::server {

class VolumeServiceImpl final : public pb::VolumeService::CallbackService {
  public:
    explicit VolumeServiceImpl(DaemonContext& core) : core_(core) {}

    grpc::ServerUnaryReactor* LoadVolume(grpc::CallbackServerContext* ctx,
                                         const pb::LoadVolumeRequest* req,
                                         pb::VolumeInfo* resp) override;
    grpc::ServerWriteReactor<pb::LoadProgress>* LoadVolumeWithProgress(
        grpc::CallbackServerContext* ctx, const pb::LoadVolumeRequest* req) override;
    grpc::ServerReadReactor<pb::UploadVolumeChunk>* UploadVolume(grpc::CallbackServerContext* ctx,
                                                                 pb::VolumeInfo* resp) override;
    grpc::ServerUnaryReactor* ListVolumes(grpc::CallbackServerContext* ctx,
                                          const pb::ListVolumesRequest* req,
                                          pb::ListVolumesResponse* resp) override;
    grpc::ServerUnaryReactor* GetVolume(grpc::CallbackServerContext* ctx,
                                        const pb::GetVolumeRequest* req,
                                        pb::VolumeInfo* resp) override;
    grpc::ServerUnaryReactor* DeleteVolume(grpc::CallbackServerContext* ctx,
                                           const pb::DeleteVolumeRequest* req,
                                           pb::DeleteVolumeResponse* resp) override;
    grpc::ServerUnaryReactor* ListSeries(grpc::CallbackServerContext* ctx,
                                         const pb::ListSeriesRequest* req,
                                         pb::ListSeriesResponse* resp) override;

  private:
    DaemonContext& core_;
};

class RenderServiceImpl final : public pb::RenderService::CallbackService {
  public:
    explicit RenderServiceImpl(DaemonContext& core) : core_(core) {}

    grpc::ServerUnaryReactor* Render(grpc::CallbackServerContext* ctx, const pb::RenderRequest* req,
                                     pb::Frame* resp) override;
    grpc::ServerUnaryReactor* Pick(grpc::CallbackServerContext* ctx, const pb::PickRequest* req,
                                   pb::PickReply* resp) override;
    grpc::ServerUnaryReactor* RoiStats(grpc::CallbackServerContext* ctx,
                                       const pb::RoiStatsRequest* req,
                                       pb::RoiStatsReply* resp) override;
    // movie_service.cpp
    grpc::ServerWriteReactor<pb::MovieChunk>* ExportMovie(grpc::CallbackServerContext* ctx,
                                                          const pb::MovieRequest* req) override;
    grpc::ServerBidiReactor<pb::SceneUpdate, pb::Frame>* Stream(
        grpc::CallbackServerContext* ctx) override;

  private:
    DaemonContext& core_;
};

class MeshServiceImpl final : public pb::MeshService::CallbackService {
  public:
    explicit MeshServiceImpl(DaemonContext& core) : core_(core) {}

    grpc::ServerWriteReactor<pb::MeshChunk>* ExtractMesh(
        grpc::CallbackServerContext* ctx, const pb::ExtractMeshRequest* req) override;

  private:
    DaemonContext& core_;
};

}  // namespace surlens::server
