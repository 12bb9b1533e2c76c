#include "renderer/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "renderer/error.h"

namespace surlens {

std::array<float, 4> DefaultLabelColour(int n) {
    if (n <= 0) return {0, 0, 0, 0};
    // Golden-angle hues at fixed saturation and value: neighbours differ.
    const double h = std::fmod(n * 137.50776405, 360.0) / 60.0;
    const double s = 0.65, v = 0.95;
    const double cc = v * s, x = cc * (1 - std::fabs(std::fmod(h, 2.0) - 1)), m = v - cc;
    double r = 0, g = 0, b = 0;
    switch (static_cast<int>(h)) {
        case 0:
            r = cc;
            g = x;
            break;
        case 1:
            r = x;
            g = cc;
            break;
        case 2:
            g = cc;
            b = x;
            break;
        case 3:
            g = x;
            b = cc;
            break;
        case 4:
            r = x;
            b = cc;
            break;
        default:
            r = cc;
            b = x;
            break;
    }
    return {static_cast<float>(r + m), static_cast<float>(g + m), static_cast<float>(b + m), 1.0f};
}

std::size_t ScalarSize(ScalarType type) {
    switch (type) {
        case ScalarType::kU8:
        case ScalarType::kI8:
            return 1;
        case ScalarType::kU16:
        case ScalarType::kI16:
            return 2;
        case ScalarType::kU32:
        case ScalarType::kI32:
        case ScalarType::kF32:
            return 4;
        case ScalarType::kF64:
            return 8;
    }
    return 1;
}

namespace {
constexpr const char* kTypeNames[] = {"u8", "i8", "u16", "i16", "u32", "i32", "f32", "f64"};
}

const char* ScalarTypeName(ScalarType type) { return kTypeNames[static_cast<int>(type)]; }

bool ParseScalarType(const std::string& name, ScalarType* type) {
    for (int n = 0; n < 8; ++n) {
        if (name == kTypeNames[n]) {
            *type = static_cast<ScalarType>(n);
            return true;
        }
    }
    return false;
}

bool IsFloatType(ScalarType type) { return type == ScalarType::kF32 || type == ScalarType::kF64; }

namespace {
template <typename T>
double Load(const std::uint8_t* p, std::uint64_t index) {
    T v;
    std::memcpy(&v, p + index * sizeof(T), sizeof(T));
    return static_cast<double>(v);
}
}  // namespace

double Volume::StoredAt(std::uint64_t index) const {
    const std::uint8_t* p = data.data();
    return VisitScalarType(type, [&](auto zero) { return Load<decltype(zero)>(p, index); });
}

Vec3d Volume::IndexToLps(double i, double j, double k) const {
    const double ijk[3] = {i * spacing[0], j * spacing[1], k * spacing[2]};
    Vec3d p = origin;
    for (int a = 0; a < 3; ++a) {
        for (int c = 0; c < 3; ++c) p[c] += axes[a][c] * ijk[a];
    }
    return p;
}

namespace {
template <typename T>
void MinMax(const Volume& v, double* lo, double* hi) {
    const T* p = v.As<T>();
    const std::uint64_t n = v.VoxelCount();
    T mn = std::numeric_limits<T>::max();
    T mx = std::numeric_limits<T>::lowest();
    bool any = false;
    for (std::uint64_t i = 0; i < n; ++i) {
        const T x = p[i];
        if constexpr (std::is_floating_point_v<T>) {
            if (!std::isfinite(x)) continue;
        }
        any = true;
        mn = x < mn ? x : mn;
        mx = x > mx ? x : mx;
    }
    if (!any) {
        *lo = *hi = 0.0;
        return;
    }
    *lo = static_cast<double>(mn);
    *hi = static_cast<double>(mx);
}
}  // namespace

std::array<double, 2> Volume::ValueRange() const {
    double lo = 0, hi = 0;
    if (VoxelCount() == 0 || data.size() < ByteCount()) return {0.0, 0.0};
    VisitScalarType(type, [&](auto zero) { MinMax<decltype(zero)>(*this, &lo, &hi); });
    double a = lo * slope + intercept, b = hi * slope + intercept;
    if (a > b) std::swap(a, b);
    return {a, b};
}

std::uint64_t CheckedVoxelBytes(const Dims3& dims, ScalarType type, const ReadLimits& limits,
                                const std::string& what) {
    for (int a = 0; a < 3; ++a) {
        if (dims[a] < 1) {
            Fail(ErrorCode::kInvalidArgument, what + ": dimension " + std::to_string(a) + " is " +
                                                  std::to_string(dims[a]) +
                                                  "; every dimension must be at least 1.");
        }
        if (dims[a] > limits.max_dim) {
            Fail(ErrorCode::kInvalidArgument,
                 what + ": dimension " + std::to_string(a) + " is " + std::to_string(dims[a]) +
                     ", over the limit of " + std::to_string(limits.max_dim) + " voxels per axis.");
        }
    }
    // Each factor is bounded by max_dim, which callers may raise: guard the products.
    std::uint64_t voxels = 0, bytes = 0;
    const bool overflow =
        __builtin_mul_overflow(static_cast<std::uint64_t>(dims[0]),
                               static_cast<std::uint64_t>(dims[1]), &voxels) ||
        __builtin_mul_overflow(voxels, static_cast<std::uint64_t>(dims[2]), &voxels);
    if (overflow || voxels > limits.max_voxels) {
        Fail(ErrorCode::kResourceExhausted,
             what + ": the header claims " + std::to_string(dims[0]) + "x" +
                 std::to_string(dims[1]) + "x" + std::to_string(dims[2]) +
                 " voxels, over the limit of " + std::to_string(limits.max_voxels) + ".");
    }
    if (__builtin_mul_overflow(voxels, static_cast<std::uint64_t>(ScalarSize(type)), &bytes) ||
        bytes > limits.max_bytes) {
        Fail(ErrorCode::kResourceExhausted,
             what + ": the volume would take " + std::to_string(bytes) +
                 " bytes, over the limit of " + std::to_string(limits.max_bytes) + " bytes.");
    }
    return bytes;
}

const LabelInfo* FindLabel(const std::vector<LabelInfo>& table, double value) {
    if (!std::isfinite(value) || value != std::floor(value)) return nullptr;
    const auto it = std::lower_bound(
        table.begin(), table.end(), value,
        [](const LabelInfo& l, double v) { return static_cast<double>(l.value) < v; });
    return it != table.end() && static_cast<double>(it->value) == value ? &*it : nullptr;
}

void Volume::Validate(const std::string& what) const {
    for (int a = 0; a < 3; ++a) {
        if (dims[a] < 1) Fail(ErrorCode::kInvalidArgument, what + ": a dimension is below 1.");
        if (!(std::isfinite(spacing[a]) && spacing[a] > 0)) {
            Fail(ErrorCode::kInvalidArgument,
                 what + ": voxel spacing must be positive and finite (axis " + std::to_string(a) +
                     " is " + std::to_string(spacing[a]) + ").");
        }
        double n2 = 0;
        for (int c = 0; c < 3; ++c) {
            if (!std::isfinite(axes[a][c]) || !std::isfinite(origin[c])) {
                Fail(ErrorCode::kInvalidArgument, what + ": the orientation is not finite.");
            }
            n2 += axes[a][c] * axes[a][c];
        }
        if (std::abs(n2 - 1.0) > 1e-3) {
            Fail(ErrorCode::kInvalidArgument, what + ": an index axis is not a unit vector.");
        }
    }
    // Axes must span 3-D space.
    const Vec3d& u = axes[0];
    const Vec3d& v = axes[1];
    const Vec3d& w = axes[2];
    const double det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
                       u[2] * (v[0] * w[1] - v[1] * w[0]);
    if (std::abs(det) < 1e-3) {
        Fail(ErrorCode::kInvalidArgument, what + ": the index axes are degenerate (collinear).");
    }
    if (!std::isfinite(slope) || !std::isfinite(intercept) || slope == 0.0) {
        Fail(ErrorCode::kInvalidArgument, what + ": the rescale slope/intercept is invalid.");
    }
    if (data.size() != ByteCount()) {
        Fail(ErrorCode::kInternal, what + ": voxel buffer size does not match the dimensions.");
    }
}

}  // namespace surlens
