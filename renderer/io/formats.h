// The one table of volume file extensions: which reader takes a file, from its lower-case
// extension (LowerExtension). ReadVolume dispatches on it, LowerExtension keeps its compound
// suffixes, the label sidecars and download names strip it, and the daemon's upload check and
// error sentences list it.
//
// To add a file format: a VolumeFormat value, its rows here, the dispatch in reader.cpp
// ReadVolume, and its first-bytes check in server/volume_ops.cpp CheckUploadHead (the
// compiler's switch warnings point at both); see docs/ARCHITECTURE.md, "Adding a file reader".
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace surlens::io {

enum class VolumeFormat {
    kNifti,      // NIfTI-1/-2 and Analyze 7.5, single file or .hdr/.img pair, gzipped or not
    kMetaImage,  // ITK MetaImage, .mha (one file) or .mhd (+ data file)
    kVti,        // VTK XML ImageData
    kDicom,      // a DICOM file (its series is read), or a file without an extension
    kRaw,        // headerless voxels: needs a RawHeader (ReadOptions::raw)
};

struct VolumeExtension {
    const char* ext;  // lower case, without the leading dot
    VolumeFormat format;
    bool gzip;  // the whole file is gzip (starts with 1f 8b)
};

// Compound suffixes first, so that "a.nii.gz" matches "nii.gz" before "gz" could.
inline constexpr VolumeExtension kVolumeExtensions[] = {
    {"nii.gz", VolumeFormat::kNifti, true},   {"hdr.gz", VolumeFormat::kNifti, true},
    {"img.gz", VolumeFormat::kNifti, true},   {"nii", VolumeFormat::kNifti, false},
    {"hdr", VolumeFormat::kNifti, false},     {"img", VolumeFormat::kNifti, false},
    {"mha", VolumeFormat::kMetaImage, false}, {"mhd", VolumeFormat::kMetaImage, false},
    {"vti", VolumeFormat::kVti, false},       {"dcm", VolumeFormat::kDicom, false},
    {"ima", VolumeFormat::kDicom, false},     {"raw", VolumeFormat::kRaw, false},
};

// The table's row for a lower-case extension; "" (no extension) is a DICOM file. nullptr when no
// reader takes it.
inline const VolumeExtension* FindVolumeExtension(std::string_view ext) {
    static constexpr VolumeExtension kBare{"", VolumeFormat::kDicom, false};
    if (ext.empty()) return &kBare;
    for (const VolumeExtension& e : kVolumeExtensions) {
        if (ext == e.ext) return &e;
    }
    return nullptr;
}

// What error sentences offer: ".nii/.nii.gz/.hdr, .mha/.mhd, .vti".
inline constexpr const char* kReadableExtensions = ".nii/.nii.gz/.hdr, .mha/.mhd, .vti";

}  // namespace surlens::io
