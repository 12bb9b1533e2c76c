// What the daemon's catalogue (server/volume_store.h) knows about a volume without its voxels.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "renderer/histogram.h"
#include "renderer/volume.h"

namespace surlens::server {

// What the catalogue knows about a volume without its voxels.
struct VolumeEntry {
    std::string id;
    std::string name;     // file or folder name
    Volume header;        // every field of the volume but `data`
    Histogram histogram;  // 256 bins over value_range
    std::array<double, 2> value_range{0, 0};
    std::uint64_t native_bytes = 0;
    std::int64_t created_unix = 0;
    // 4-D frames loaded together (LoadVolumeRequest.all_frames): the content id of their frame 0;
    // empty for a volume loaded alone. Kept in meta.json.
    std::string frame_group;
};

}  // namespace surlens::server
