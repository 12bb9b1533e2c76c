// Volume readers. Every reader validates its header before allocating, bounds every size by
// ReadOptions::limits and throws surlens::Error with one sentence naming the file and the problem.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "renderer/volume.h"

namespace surlens::io {

// Header for headerless raw files, given on the command line.
struct RawHeader {
    Dims3 dims{0, 0, 0};
    ScalarType type = ScalarType::kU8;
    Vec3d spacing{1, 1, 1};
    Vec3d origin{0, 0, 0};
    bool big_endian = false;
    std::uint64_t offset = 0;  // bytes to skip before the voxels
};

// A folder of 2-D slices (PNG/JPEG/TIFF) stacked in natural sort order.
struct StackOptions {
    Vec3d spacing{1, 1, 1};
};

struct ReadOptions {
    ReadLimits limits;
    std::int64_t frame = 0;             // 4-D data: which frame to load
    std::string series_uid;             // DICOM: the series to load (empty: the largest)
    std::optional<RawHeader> raw;       // set: read the file as raw with this header
    std::optional<StackOptions> stack;  // set: read a folder as an image stack
    // Read the label table beside a file of integers (renderer/io/labels.h): off for files whose
    // folder is not the user's (uploads spooled to a temporary folder).
    bool label_sidecars = true;
    // DICOM: fill a missing slice (a whole-slice gap in the stack) with a copy of the nearest slice
    // that is there instead of the series minimum: for previews of a series still arriving
    // (server/load_preview.h), where most slices are yet to come. Never for a volume.
    bool missing_slices_nearest = false;
};

// Picks the reader by what `path` is: a folder (DICOM series, or an image stack when
// options.stack is set, or when it holds only 2-D images), or a file by its extension
// (.nii, .nii.gz, .hdr/.img, .mha, .mhd, .vti, .dcm, anything with options.raw). A file of
// integers with a label table beside it (AttachLabelSidecars) comes back as a label map with it.
Volume ReadVolume(const std::filesystem::path& path, const ReadOptions& options = {});

Volume ReadNifti(const std::filesystem::path& path, const ReadOptions& options);
Volume ReadDicomSeries(const std::filesystem::path& path, const ReadOptions& options);
Volume ReadMetaImage(const std::filesystem::path& path, const ReadOptions& options);
Volume ReadVti(const std::filesystem::path& path, const ReadOptions& options);
Volume ReadRaw(const std::filesystem::path& path, const RawHeader& header,
               const ReadOptions& options);
Volume ReadImageStack(const std::filesystem::path& folder, const StackOptions& stack,
                      const ReadOptions& options);

// One series of a DICOM file or folder, as a chooser lists it.
struct DicomSeriesInfo {
    std::string uid;  // SeriesInstanceUID (empty when the files lack one)
    std::string description, modality;
    std::int64_t images = 0;  // image objects (files), copies of one instance counted once
    Dims3 dims{0, 0, 0};      // of the stack that loads: columns, rows, slices
    bool loadable = false;    // false: `problem` says why
    std::string problem;
    bool preferred = false;  // what ReadDicomSeries loads when no series is named
};
// Every image series under `path` (a DICOM file or folder), the preferred first: image series
// before derived grids (RT dose, segmentations), then the most slices, then the most voxels.
std::vector<DicomSeriesInfo> ListDicomSeries(const std::filesystem::path& path,
                                             const ReadOptions& options = {});

// True if `folder` holds 2-D images (png, jpg, jpeg, tif, tiff) and no DICOM files.
bool LooksLikeImageStack(const std::filesystem::path& folder);

}  // namespace surlens::io
