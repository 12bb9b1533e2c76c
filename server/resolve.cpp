#include "server/resolve.h"

#include <string>

#include "renderer/error.h"
#include "server/errors.h"

namespace surlens::server {

namespace {

void CheckVolumeId(const char* field, const std::string& id, const VolumeStore& store) {
    if (id.empty()) {
        Fail(ErrorCode::kInvalidArgument,
             std::string(field) + ": empty; give the id of a loaded volume (ListVolumes).");
    }
    if (!store.Find(id)) {
        Fail(ErrorCode::kNotFound, std::string(field) + ": volume '" + Excerpt(id) +
                                       "' is not loaded; ListVolumes shows the ids, LoadVolume "
                                       "adds one.");
    }
}

std::shared_ptr<const Volume> Labels(const char* field, const std::string& id, const Volume& v,
                                     VolumeStore& store, LabelColours* colours) {
    CheckVolumeId(field, id, store);
    auto labels = store.Get(id);
    if (labels->dims != v.dims) {
        auto d = [](const Dims3& x) {
            return std::to_string(x[0]) + "x" + std::to_string(x[1]) + "x" + std::to_string(x[2]);
        };
        Fail(ErrorCode::kInvalidArgument, std::string(field) + ": the label volume's grid (" +
                                              d(labels->dims) + ") differs from the volume's (" +
                                              d(v.dims) + "); labels must share its grid.");
    }
    if (IsFloatType(labels->type)) {
        Fail(ErrorCode::kInvalidArgument,
             std::string(field) + ": a label volume must hold integers.");
    }
    *colours = LabelColours::For(*labels, store.Info(id)->value_range[1]);
    return labels;
}

}  // namespace

void CheckScene(const pb::Scene& scene, const VolumeStore& store, const FrameLimits& limits) {
    CheckScene(scene, limits);
    CheckVolumeId("scene.volume_id", scene.volume_id(), store);
    if (!scene.labels_id().empty()) CheckVolumeId("scene.labels_id", scene.labels_id(), store);
}

Scene SceneFromProto(const pb::Scene& p, VolumeStore& store, const FrameLimits& limits,
                     Quality quality) {
    CheckScene(p, store, limits);
    const auto entry = store.Info(p.volume_id());
    Scene s = SceneFromProto(p, store.Get(p.volume_id()), *entry, limits, quality);
    if (!p.labels_id().empty()) {
        s.labels = Labels("scene.labels_id", p.labels_id(), *s.volume, store, &s.label_colours);
        ValidateScene(s, RenderLimits{limits.max_width, limits.max_height});
    }
    return s;
}

void CheckSlice(const pb::SliceRequest& req, const VolumeStore& store, const FrameLimits& limits) {
    CheckSlice(req, limits);
    CheckVolumeId("slice.volume_id", req.volume_id(), store);
    if (!req.labels_id().empty()) CheckVolumeId("slice.labels_id", req.labels_id(), store);
}

SliceJob SliceFromProto(const pb::SliceRequest& req, VolumeStore& store,
                        const FrameLimits& limits) {
    CheckSlice(req, store, limits);
    const auto entry = store.Info(req.volume_id());
    SliceJob j = SliceFromProto(req, store.Get(req.volume_id()), *entry, limits);
    if (!req.labels_id().empty()) {
        j.labels = Labels("slice.labels_id", req.labels_id(), *j.volume, store, &j.colours);
    }
    return j;
}

void CheckProbe(const pb::ProbeRequest& req, const VolumeStore& store) {
    CheckVolumeId("probe.volume_id", req.volume_id(), store);
    CheckProbe(req);
}

void CheckRoiStats(const pb::RoiStatsRequest& req, const VolumeStore& store) {
    CheckVolumeId("roiStats.volume_id", req.volume_id(), store);
    CheckRoiStats(req);
}

void CheckMeshRequest(const pb::ExtractMeshRequest& req, const VolumeStore& store) {
    const auto entry = store.Find(req.volume_id());
    if (!entry) {
        CheckVolumeId("volume_id", req.volume_id(), store);  // throws: empty or not loaded
        Fail(ErrorCode::kNotFound, "volume_id: the volume was removed; load it again.");
    }
    CheckMeshRequest(req, *entry);
}

MeshJob MeshFromProto(const pb::ExtractMeshRequest& req, VolumeStore& store,
                      std::uint64_t max_triangles) {
    CheckMeshRequest(req, store);
    return MeshFromProto(req, store.Get(req.volume_id()), *store.Info(req.volume_id()),
                         max_triangles);
}

}  // namespace surlens::server
