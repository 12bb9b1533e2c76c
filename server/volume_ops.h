// Loading volumes into the store, shared by the gRPC VolumeService and the WebSocket session.
// Runs on the job pool (reading a file is slow); throws surlens::Error like the readers.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "server/core.h"

namespace surlens::server {

// fraction 0..1 and a stage: "reading", "storing", "done".
using ProgressFn = std::function<void(double fraction, const char* stage)>;

// Resolves the request's path inside the data roots (NOT_FOUND otherwise), reads it and stores it.
// Error messages name the request's path, never the daemon's absolute path.
std::shared_ptr<const VolumeEntry> LoadFromDataRoot(Core& core, const pb::LoadVolumeRequest& req,
                                                    const ProgressFn& progress = {});

// The DICOM series of the request's path inside the data roots (NOT_FOUND otherwise).
void ListSeriesInDataRoot(Core& core, const pb::ListSeriesRequest& req,
                          pb::ListSeriesResponse* out);

// Reads an uploaded file (a temporary file; its extension picks the reader) and stores it under
// `name`. Messages name `name`, not the temporary file.
std::shared_ptr<const VolumeEntry> LoadUploadedFile(Core& core, const std::filesystem::path& file,
                                                    const std::string& name);

// Reads any file the operator named (--demo) and stores it.
std::shared_ptr<const VolumeEntry> LoadLocalFile(Core& core, const std::filesystem::path& file);

}  // namespace surlens::server
