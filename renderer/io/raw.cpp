// Headerless raw volumes: the layout comes from a RawHeader given by the user (command line or
// API). The file is read as plain bytes (never gunzipped: voxel data may start with any bytes).
#include <cmath>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"

namespace surlens::io {

namespace fs = std::filesystem;

Volume ReadRaw(const fs::path& path, const RawHeader& header, const ReadOptions& options) {
    const std::string name = path.filename().string();
    std::error_code ec;
    if (!fs::exists(path, ec)) Fail(ErrorCode::kNotFound, path.string() + ": no such file.");
    if (fs::is_directory(path, ec)) {
        Fail(ErrorCode::kInvalidArgument, name + ": is a folder, not a raw file.");
    }
    Volume vol;
    vol.dims = header.dims;
    vol.type = header.type;
    vol.spacing = header.spacing;
    vol.origin = header.origin;
    for (int a = 0; a < 3; ++a) {
        if (!(header.spacing[a] > 0) || !std::isfinite(header.spacing[a])) {
            Fail(ErrorCode::kInvalidArgument,
                 name + ": the raw header's spacing along axis " + std::to_string(a) + " is " +
                     std::to_string(header.spacing[a]) + "; it must be positive.");
        }
    }
    const std::uint64_t bytes = CheckedVoxelBytes(vol.dims, vol.type, options.limits, name);

    PlainFile file(path, name);
    const std::uint64_t size = file.size();
    if (header.offset > size) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": the header offset " + std::to_string(header.offset) +
                 " is past the end of the file (" + std::to_string(size) + " bytes).");
    }
    const std::uint64_t avail = size - header.offset;
    if (avail < bytes) {
        Fail(ErrorCode::kInvalidArgument,
             name + ": the file is truncated: it holds " + std::to_string(avail) +
                 " bytes after the offset where " + std::to_string(vol.dims[0]) + "x" +
                 std::to_string(vol.dims[1]) + "x" + std::to_string(vol.dims[2]) + " " +
                 ScalarTypeName(vol.type) + " voxels need " + std::to_string(bytes) + ".");
    }
    if (avail > bytes) {
        vol.warnings.push_back(name + ": " + std::to_string(avail - bytes) +
                               " trailing bytes after the voxels were ignored; check the "
                               "dimensions, type and offset.");
    }
    vol.data.resize(static_cast<std::size_t>(bytes));
    file.ReadAt(header.offset, vol.data.data(), vol.data.size(), "voxels");
    if (header.big_endian == HostIsLittleEndian()) {
        SwapBytesInPlace(vol.data.data(), static_cast<std::size_t>(vol.VoxelCount()),
                         ScalarSize(vol.type));
    }
    vol.description = "raw " + name;
    vol.Validate(name);
    return vol;
}

}  // namespace surlens::io
