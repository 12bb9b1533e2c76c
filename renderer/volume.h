// The domain model of a scalar volume at native precision.
//
// Geometry (LPS, millimetres, as DICOM and ITK): voxel index (i, j, k) has its centre at
//     origin + axes[0] * spacing[0] * i + axes[1] * spacing[1] * j + axes[2] * spacing[2] * k
// where axes[n] is the unit direction of index axis n in patient space (L = +x, P = +y, S = +z).
// Values: stored samples are converted to real units (HU for CT) by value * slope + intercept.
// Memory layout: i fastest, then j, then k; one frame of the source (pick it when reading).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace surlens {

enum class ScalarType : std::uint8_t { kU8, kI8, kU16, kI16, kU32, kI32, kF32, kF64 };

std::size_t ScalarSize(ScalarType type);

// Calls f(S{}) with S the C++ type that holds `type`'s voxels (std::uint8_t ... double) and returns
// what f returns: one place maps the enum to types, e.g.
//     VisitScalarType(v.type, [&](auto zero) { Use(v.As<decltype(zero)>()); });
template <typename F>
decltype(auto) VisitScalarType(ScalarType type, F&& f) {
    switch (type) {
        case ScalarType::kU8:
            return f(std::uint8_t{});
        case ScalarType::kI8:
            return f(std::int8_t{});
        case ScalarType::kU16:
            return f(std::uint16_t{});
        case ScalarType::kI16:
            return f(std::int16_t{});
        case ScalarType::kU32:
            return f(std::uint32_t{});
        case ScalarType::kI32:
            return f(std::int32_t{});
        case ScalarType::kF32:
            return f(float{});
        case ScalarType::kF64:
            break;
    }
    return f(double{});
}
const char* ScalarTypeName(ScalarType type);  // "u8", "i16", "f32", ...
bool ParseScalarType(const std::string& name, ScalarType* type);
bool IsFloatType(ScalarType type);

using Vec3d = std::array<double, 3>;
using Dims3 = std::array<std::int64_t, 3>;

// Bounds applied by every reader before it allocates anything.
struct ReadLimits {
    std::int64_t max_dim = 65536;           // per axis
    std::uint64_t max_voxels = 1ull << 34;  // 16 Gi voxels
    std::uint64_t max_bytes = 24ull << 30;  // 24 GiB of voxel data
};

// One label of a label map, from the colour table or label file beside it (renderer/io/labels.h).
struct LabelInfo {
    std::int64_t value = 0;                          // the voxel value (real units), 0..65535
    std::string name;                                // empty when the table gives only a colour
    std::array<std::uint8_t, 4> rgba{0, 0, 0, 255};  // opacity 0: hidden
    // Spelled out: nvcc compiles this header as C++17 (no defaulted comparisons).
    bool operator==(const LabelInfo& o) const {
        return value == o.value && name == o.name && rgba == o.rgba;
    }
};

// The fixed, distinguishable colour of label value `n` where no table gives one (golden-angle hues;
// 0 and below: transparent). RGBA in 0..1. LabelColours::Default and the label readers share it.
std::array<float, 4> DefaultLabelColour(int n);

// Who and what a DICOM series is, read from its first image (empty for other formats). The patient
// fields are identifiers: readers never copy them into description, warnings or errors, and the
// server decides who may see them.
struct DicomIdentity {
    std::string study_uid, series_uid;
    std::string patient_name, patient_id, birth_date, sex;  // birth date: YYYYMMDD
    std::string study_date, study_description, accession;   // study date: YYYYMMDD
    std::string series_description;
    std::int64_t series_number = 0;
    std::int64_t instances = 0;  // image objects of the series that the reader found

    bool Empty() const { return study_uid.empty() && series_uid.empty(); }
};

class Volume {
  public:
    Dims3 dims{0, 0, 0};
    Vec3d spacing{1, 1, 1};
    Vec3d origin{0, 0, 0};
    std::array<Vec3d, 3> axes{Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};
    ScalarType type = ScalarType::kU8;
    double slope = 1.0;
    double intercept = 0.0;
    std::int64_t frames = 1;  // frames in the source (4-D data)
    std::int64_t frame = 0;   // the frame held here
    bool is_label_map = false;
    // A label map's table, sorted by value, one entry per value; empty when none was found (the
    // renderer then uses LabelColours::Default). label_source names the files it came from.
    std::vector<LabelInfo> label_table;
    std::string label_source;  // e.g. "aal.nii.lut + aal.nii.txt"
    std::string description;   // format and source, e.g. "NIfTI-1 ch2.nii.gz"
    std::string modality;      // "CT", "MR", ... when the source says
    std::vector<std::string> warnings;
    DicomIdentity identity;  // DICOM only; part of the server's content id (server/volume_store.h)

    // Voxel bytes, i fastest; size == VoxelCount() * ScalarSize(type).
    std::vector<std::uint8_t> data;

    std::uint64_t VoxelCount() const {
        return static_cast<std::uint64_t>(dims[0]) * static_cast<std::uint64_t>(dims[1]) *
               static_cast<std::uint64_t>(dims[2]);
    }
    std::uint64_t ByteCount() const { return VoxelCount() * ScalarSize(type); }

    // Stored value at a linear index, as double (no rescale).
    double StoredAt(std::uint64_t index) const;
    // Real value (after rescale) at voxel (i, j, k).
    double ValueAt(std::int64_t i, std::int64_t j, std::int64_t k) const {
        return StoredAt(static_cast<std::uint64_t>(i + dims[0] * (j + dims[1] * k))) * slope +
               intercept;
    }
    // Patient position (LPS mm) of the centre of voxel (i, j, k) (fractional indices allowed).
    Vec3d IndexToLps(double i, double j, double k) const;

    // Min and max real values over finite voxels; {0, 0} for an empty volume.
    std::array<double, 2> ValueRange() const;

    template <typename T>
    const T* As() const {
        return reinterpret_cast<const T*>(data.data());
    }

    // Throws ErrorCode::kInvalidArgument naming `what` if dims, spacing, axes or data size are
    // inconsistent.
    void Validate(const std::string& what) const;
};

// The entry of `table` (sorted by value) for a voxel value, or nullptr; non-integer values have
// none.
const LabelInfo* FindLabel(const std::vector<LabelInfo>& table, double value);

// Checks dims and type against limits before any allocation; returns the byte count.
// `what` names the file in the error message.
std::uint64_t CheckedVoxelBytes(const Dims3& dims, ScalarType type, const ReadLimits& limits,
                                const std::string& what);

}  // namespace surlens
