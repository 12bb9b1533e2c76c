// Requests against the catalogue: finds the volumes a request names in the store (an unknown or
// empty id is refused naming the field: NOT_FOUND or INVALID_ARGUMENT), checks the label overlay
// against its volume, and hands the rest to the pure translation in server/convert.h. The Check*
// functions need no voxels (cheap enough for network threads); the *FromProto functions load them.
#pragma once

#include <cstdint>

#include "server/convert.h"
#include "server/volume_store.h"

namespace surlens::server {

void CheckScene(const pb::Scene& scene, const VolumeStore& store, const FrameLimits& limits);
Scene SceneFromProto(const pb::Scene& scene, VolumeStore& store, const FrameLimits& limits,
                     Quality quality);

void CheckSlice(const pb::SliceRequest& req, const VolumeStore& store, const FrameLimits& limits);
SliceJob SliceFromProto(const pb::SliceRequest& req, VolumeStore& store, const FrameLimits& limits);

void CheckProbe(const pb::ProbeRequest& req, const VolumeStore& store);
void CheckRoiStats(const pb::RoiStatsRequest& req, const VolumeStore& store);

void CheckMeshRequest(const pb::ExtractMeshRequest& req, const VolumeStore& store);
MeshJob MeshFromProto(const pb::ExtractMeshRequest& req, VolumeStore& store,
                      std::uint64_t max_triangles);

}  // namespace surlens::server
