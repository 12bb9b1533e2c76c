// Loading volumes into the store, shared by the gRPC VolumeService and the WebSocket session.
// Runs on the job pool (reading a file is slow); throws surlens::Error like the readers.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "server/daemon_context.h"

namespace surlens::server {

// fraction 0..1 and a stage: "reading", "storing", "frames" (all_frames), "done".
using ProgressFn = std::function<void(double fraction, const char* stage)>;

// Resolves the request's path inside the data roots (NOT_FOUND otherwise), reads it and stores it.
// Error messages name the request's path, never the daemon's absolute path. With all_frames, a
// 4-D file's frames are each read and stored (the file read once per frame), grouped under frame
// 0's content id (VolumeEntry::frame_group); the answer is the requested frame's entry.
inline constexpr std::int64_t kMaxFramesPerLoad = 512;
std::shared_ptr<const VolumeEntry> LoadFromDataRoot(DaemonContext& core,
                                                    const pb::LoadVolumeRequest& req,
                                                    const ProgressFn& progress = {});

// The DICOM series of the request's path inside the data roots (NOT_FOUND otherwise).
void ListSeriesInDataRoot(DaemonContext& core, const pb::ListSeriesRequest& req,
                          pb::ListSeriesResponse* out);

// Reads an uploaded file (a temporary file; its extension picks the reader) and stores it under
// `name`. Messages name `name`, not the temporary file.
std::shared_ptr<const VolumeEntry> LoadUploadedFile(DaemonContext& core,
                                                    const std::filesystem::path& file,
                                                    const std::string& name);

// The bytes of an upload's start that CheckUploadHead looks at.
constexpr std::size_t kUploadHeadBytes = 132;
// Whether the first kUploadHeadBytes of an upload named `name` (its extension picks the reader)
// can be that format: NIfTI/Analyze's header size (348 or 540, either byte order), the gzip
// magic of .nii.gz, DICOM's "DICM" at 128 (or a group 0002/0008 tag at 0), a text header for
// .mha/.mhd and XML for .vti. Throws kInvalidArgument naming the upload and the format when they
// cannot, or when the extension has no reader, so that an upload of other bytes is refused at
// its first chunk rather than after it has been spooled whole.
void CheckUploadHead(const std::string& name, std::string_view head);

// Reads any file the operator named (--demo) and stores it.
std::shared_ptr<const VolumeEntry> LoadLocalFile(DaemonContext& core,
                                                 const std::filesystem::path& file);

}  // namespace surlens::server
