// Proto <-> domain translation, in one place. Proto types stop here: the renderer never sees them,
// and every default a proto3 zero stands for is decided here (and documented next to it). Pure:
// nothing here looks a volume up; server/resolve.h finds the volumes a request names and calls
// these.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "renderer/calibration.h"
#include "renderer/io/reader.h"
#include "renderer/mesh/mesh.h"
#include "renderer/renderer.h"
#include "renderer/slice.h"
#include "server/volume_entry.h"
#include "surlens/v1/surlens.pb.h"

namespace surlens::server {

namespace pb = ::surlens::v1;

// Frame sizes the daemon accepts (--max-frame).
struct FrameLimits {
    int max_width = 4096;
    int max_height = 4096;
};

// Volumes.
pb::ScalarType ToProto(ScalarType t);
void ToProto(const Vec3d& v, pb::Vec3* out);  // LPS mm
void ToProto(const Histogram& h, pb::Histogram* out);
// A transfer function as explicit points and lighting (`preset` left empty): the inverse of what
// SceneFromProto reads from a scene without a preset name.
void ToProto(const TransferFunction& tf, pb::TransferFunction* out);
// The histogram and the label table are filled only when `with_histogram` (GetVolume). `dicom`
// (UIDs and identifying fields) is set for DICOM series; its patient fields only after
// SetPatientFieldsShown(true).
void ToProto(const VolumeEntry& e, bool with_histogram, pb::VolumeInfo* out);
void ToProto(const io::DicomSeriesInfo& s, pb::DicomSeriesInfo* out);
// Whether VolumeInfo.dicom carries the patient fields (name, ID, birth date, sex); set once by the
// daemon at start-up (server/pacs_service.h: PatientFieldsAllowed). Off until then.
void SetPatientFieldsShown(bool shown);

// Quality: UNSPECIFIED means still.
Quality FromProto(pb::Quality q);
pb::Quality ToProto(Quality q);

// How a frame is encoded: PNG for still/reference and JPEG (quality 85) for interactive, unless
// the settings name a format; jpeg_quality 0 means 85.
struct Encoding {
    bool png = true;
    bool h264 = false;      // a streamed view's moving frame (server/h264_stream.h)
    int jpeg_quality = 85;  // H.264: the rate factor follows it (H264CrfForJpegQuality)
};
Encoding EncodingFor(const pb::RenderSettings& s, Quality quality);
pb::ImageFormat ToProto(const Encoding& e);

// Every enum field set anywhere in `m` (recursively) against its enum's values: an unknown number
// (proto3 keeps them, e.g. mode = 99) throws kInvalidArgument naming the field as
// "<prefix>.field.path" and the valid names. CheckScene, CheckSlice and CheckMeshRequest call it.
void CheckEnums(const google::protobuf::Message& m, const std::string& prefix);
// The valid names of an enum, ", "-separated.
std::string EnumNames(const google::protobuf::EnumDescriptor& e);

// Checks what can be checked without the volume (enums, viewport size against the limits, the
// encoding); throws surlens::Error naming the field. Cheap enough for network threads.
void CheckScene(const pb::Scene& scene, const FrameLimits& limits);

// The domain scene for a proto scene at `quality`. Defaults: width/height 0 -> 512; camera unset
// (or its position and focal point unset) -> DefaultCamera of the volume, view_angle_deg 0 -> 30,
// parallel_scale 0 -> the default camera's; transfer function: the named preset (none: MR-Default,
// or CT-Bone for CT data) with any given colour/opacity/gradient points replacing the preset's,
// shading weights 0 -> the preset's; a label-map volume without a transfer function renders as
// labels. Throws surlens::Error naming the field. `entry` describes `volume` (header, histogram,
// value range); `scene.volume_id` and `scene.labels_id` are not looked at (the overlay is the
// resolver's, server/resolve.h).
Scene SceneFromProto(const pb::Scene& scene, std::shared_ptr<const Volume> volume,
                     const VolumeEntry& entry, const FrameLimits& limits, Quality quality);

void ToProto(const RenderStats& s, double encode_ms, double total_ms, pb::FrameStats* out);

// A rendered and encoded 3-D frame of `scene` as a Frame for pane "3d": size, format, bytes, and
// the statistics (`stats.quality` set by the caller; the backend `backend` when the renderer named
// none; the encoder and JPEG quality), with the error its quality level is expected to show
// (renderer/calibration.h) over `value_range` when given, or, when `target` is given (the scene
// had a target_error), the chosen setting's and whether it meets the target. `total_ms`: the
// request's time so far.
void ToProto(const EncodedFrame& ef, const Encoding& enc, RenderStats stats, const Scene& scene,
             const std::array<double, 2>* value_range, const TargetChoice* target, double total_ms,
             const std::string& backend, pb::Frame* out);

// Slice panes. Defaults: width/height 0 -> 256, orientation unset -> axial, centre unset -> the
// volume's centre, field_of_view_mm 0 -> fits the volume, window 0 -> the 1st..99th percentile.
// A label-map volume is drawn by label (its table's colours, nearest sampling; window ignored).
struct SliceJob {
    std::shared_ptr<const Volume> volume, labels;
    LabelColours colours;      // the overlay's
    bool by_label = false;     // the volume is a label map
    LabelColours own_colours;  // its colours when by_label
    SlicePlane plane;
    WindowLevel wl;
    int width = 256, height = 256;
};
// Without the volume: enums, size, pane name, slab.
void CheckSlice(const pb::SliceRequest& req, const FrameLimits& limits);
// The job for `volume` (described by `entry`); the label overlay is left to the resolver.
SliceJob SliceFromProto(const pb::SliceRequest& req, std::shared_ptr<const Volume> volume,
                        const VolumeEntry& entry, const FrameLimits& limits);

// Probes (the voxel under the viewer's cursor). CheckProbe needs no voxels: a finite point.
// ProbeReplyFor answers from the voxels: the nearest voxel (VoxelAt), its value, and for a label
// map the value's name from the table.
void CheckProbe(const pb::ProbeRequest& req);
pb::ProbeReply ProbeReplyFor(const pb::ProbeRequest& req, const Volume& volume);

// ROI statistics (an ellipse in a slice pane's plane, renderer/slice.h EllipseStats). CheckRoiStats
// needs no voxels: the plane given.
void CheckRoiStats(const pb::RoiStatsRequest& req);
pb::RoiStatsReply RoiStatsReplyFor(const pb::RoiStatsRequest& req, const Volume& volume);

// Meshes. crop is an inclusive voxel-index box {i0, j0, k0, i1, j1, k1}.
struct MeshJob {
    std::shared_ptr<const Volume> volume;
    mesh::ExtractOptions extract;
    int smooth_passes = 0;
    std::uint64_t decimate_to = 0;
    bool largest_component = false;
    mesh::MeshFormat format = mesh::MeshFormat::kStl;
    const char* extension = ".stl";
};
// Checks everything that needs no voxels (the iso-value against the entry's value range, the crop
// box against its dims, smoothing, decimation, the format); throws surlens::Error naming the
// field. Cheap enough for network threads.
void CheckMeshRequest(const pb::ExtractMeshRequest& req, const VolumeEntry& entry);
// ".stl" (also for UNSPECIFIED), ".ply", ".obj".
const char* MeshExtension(pb::MeshFormat format);
// CheckMeshRequest, then the job for `volume` (described by `entry`). Defaults: format
// UNSPECIFIED -> STL, smooth_passes 0 and decimate_to 0 -> none, crop empty -> the whole volume.
MeshJob MeshFromProto(const pb::ExtractMeshRequest& req, std::shared_ptr<const Volume> volume,
                      const VolumeEntry& entry, std::uint64_t max_triangles);

}  // namespace surlens::server
