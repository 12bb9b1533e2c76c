// Voxel samplers over a plain array (host memory, or device memory for the CUDA backend's
// software-trilinear path). Coordinates are index space: voxel centres at integers; positions are
// clamped to [0, n-1] so the border voxels extend to the box faces.
#pragma once

#include <cstdint>
#include <type_traits>

#include "renderer/core/vec.h"

namespace surlens::core {

// b - a as T. Stored integers of at most 16 bits are subtracted as int first: exact in float, so
// the result is the same as converting both, with one conversion instead of two.
template <typename S, typename T>
SURLENS_HD SURLENS_INLINE T StoredDiff(S b, S a) {
    if constexpr (std::is_integral_v<S> && sizeof(S) <= 2) {
        return static_cast<T>(static_cast<int>(b) - static_cast<int>(a));
    } else {
        return static_cast<T>(b) - static_cast<T>(a);
    }
}

template <typename S, typename T>
struct GridSampler {
    const S* data;
    int nx, ny, nz;

    SURLENS_HD SURLENS_INLINE T Voxel(int i, int j, int k) const {
        i = Clamp(i, 0, nx - 1);
        j = Clamp(j, 0, ny - 1);
        k = Clamp(k, 0, nz - 1);
        return static_cast<T>(
            data[i + static_cast<std::int64_t>(nx) * (j + static_cast<std::int64_t>(ny) * k)]);
    }

    // Trilinear interpolation.
    SURLENS_HD SURLENS_INLINE T Sample(V3<T> p) const {
        const T x = Clamp(p.x, T(0), static_cast<T>(nx - 1));
        const T y = Clamp(p.y, T(0), static_cast<T>(ny - 1));
        const T z = Clamp(p.z, T(0), static_cast<T>(nz - 1));
        const int i = Min(static_cast<int>(x), Max(nx - 2, 0));
        const int j = Min(static_cast<int>(y), Max(ny - 2, 0));
        const int k = Min(static_cast<int>(z), Max(nz - 2, 0));
        const T fx = x - static_cast<T>(i), fy = y - static_cast<T>(j), fz = z - static_cast<T>(k);
        const std::int64_t sx = nx > 1 ? 1 : 0;
        const std::int64_t sy = ny > 1 ? nx : 0;
        const std::int64_t sz = nz > 1 ? static_cast<std::int64_t>(nx) * ny : 0;
        const S* b =
            data + i + static_cast<std::int64_t>(nx) * (j + static_cast<std::int64_t>(ny) * k);
        const T c000 = static_cast<T>(b[0]), c100 = static_cast<T>(b[sx]);
        const T c010 = static_cast<T>(b[sy]), c110 = static_cast<T>(b[sx + sy]);
        const T c001 = static_cast<T>(b[sz]), c101 = static_cast<T>(b[sx + sz]);
        const T c011 = static_cast<T>(b[sy + sz]), c111 = static_cast<T>(b[sx + sy + sz]);
        const T c00 = c000 + (c100 - c000) * fx, c10 = c010 + (c110 - c010) * fx;
        const T c01 = c001 + (c101 - c001) * fx, c11 = c011 + (c111 - c011) * fx;
        const T c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
        return c0 + (c1 - c0) * fz;
    }

    // Gradient in index space by central differences (v[i+1] - v[i-1]) / 2, interpolated
    // trilinearly at p: the same as differencing trilinear samples one voxel apart, from the 32
    // voxels around the cell instead of 48 fetches.
    SURLENS_HD SURLENS_INLINE V3<T> IndexGradient(V3<T> p) const {
        const T x = Clamp(p.x, T(0), static_cast<T>(nx - 1));
        const T y = Clamp(p.y, T(0), static_cast<T>(ny - 1));
        const T z = Clamp(p.z, T(0), static_cast<T>(nz - 1));
        const int i = Min(static_cast<int>(x), Max(nx - 2, 0));
        const int j = Min(static_cast<int>(y), Max(ny - 2, 0));
        const int k = Min(static_cast<int>(z), Max(nz - 2, 0));
        const T fx = x - static_cast<T>(i), fy = y - static_cast<T>(j), fz = z - static_cast<T>(k);
        const T wx[2] = {T(1) - fx, fx}, wy[2] = {T(1) - fy, fy}, wz[2] = {T(1) - fz, fz};
        if (i >= 1 && j >= 1 && k >= 1 && i + 2 < nx && j + 2 < ny && k + 2 < nz) {
            // Inside: no clamping, fixed strides from the cell's first voxel.
            const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
            const S* c0 = data + i + sy * j + sz * k;
            V3<T> g{T(0), T(0), T(0)};
            for (int c = 0; c < 2; ++c) {
                for (int b = 0; b < 2; ++b) {
                    const S* row = c0 + sy * b + sz * c;
                    const T wyz = wy[b] * wz[c];
                    for (int a = 0; a < 2; ++a) {
                        const S* e = row + a;
                        const T w = wx[a] * wyz;
                        g.x += w * StoredDiff<S, T>(e[1], e[-1]);
                        g.y += w * StoredDiff<S, T>(e[sy], e[-sy]);
                        g.z += w * StoredDiff<S, T>(e[sz], e[-sz]);
                    }
                }
            }
            return g * T(0.5);
        }
        // Clamped coordinates -1, 0, +1, +2 around the cell on each axis.
        const int xs[4] = {Max(i - 1, 0), i, Min(i + 1, nx - 1), Min(i + 2, nx - 1)};
        const int ys[4] = {Max(j - 1, 0), j, Min(j + 1, ny - 1), Min(j + 2, ny - 1)};
        const int zs[4] = {Max(k - 1, 0), k, Min(k + 1, nz - 1), Min(k + 2, nz - 1)};
        const std::int64_t sy = nx, sz = static_cast<std::int64_t>(nx) * ny;
        auto at = [&](int a, int b, int c) {
            return static_cast<T>(data[xs[a] + sy * ys[b] + sz * zs[c]]);
        };
        V3<T> g{T(0), T(0), T(0)};
        for (int c = 0; c < 2; ++c) {
            for (int b = 0; b < 2; ++b) {
                for (int a = 0; a < 2; ++a) {
                    const T w = wx[a] * wy[b] * wz[c];
                    g.x += w * (at(a + 2, b + 1, c + 1) - at(a, b + 1, c + 1));
                    g.y += w * (at(a + 1, b + 2, c + 1) - at(a + 1, b, c + 1));
                    g.z += w * (at(a + 1, b + 1, c + 2) - at(a + 1, b + 1, c));
                }
            }
        }
        return g * T(0.5);
    }

    // Nearest voxel (label maps).
    SURLENS_HD SURLENS_INLINE T Nearest(V3<T> p) const {
        return Voxel(static_cast<int>(Floor(p.x + T(0.5))), static_cast<int>(Floor(p.y + T(0.5))),
                     static_cast<int>(Floor(p.z + T(0.5))));
    }
};

// The label sampler when there is no label overlay (every backend's).
template <typename T>
struct NoLabels {
    template <typename V>
    SURLENS_HD SURLENS_INLINE T Nearest(V) const {
        return T(0);
    }
};

// Adapts a sampler so that Sample() is nearest-neighbour (label volumes rendered alone).
template <typename Base>
struct NearestSampler {
    Base base;
    template <typename V>
    SURLENS_HD SURLENS_INLINE auto Sample(V p) const {
        return base.Nearest(p);
    }
};

}  // namespace surlens::core
