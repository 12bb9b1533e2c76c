// Small vector and matrix types for the shared core (host and device).
#pragma once

#include "renderer/core/hd.h"

namespace surlens::core {

// Precision-preserving math (no silent float -> double promotion).
SURLENS_HD SURLENS_INLINE float Sqrt(float x) { return sqrtf(x); }
SURLENS_HD SURLENS_INLINE double Sqrt(double x) { return sqrt(x); }
SURLENS_HD SURLENS_INLINE float Floor(float x) { return floorf(x); }
SURLENS_HD SURLENS_INLINE double Floor(double x) { return floor(x); }
SURLENS_HD SURLENS_INLINE float Ceil(float x) { return ceilf(x); }
SURLENS_HD SURLENS_INLINE double Ceil(double x) { return ceil(x); }
SURLENS_HD SURLENS_INLINE float Exp(float x) { return expf(x); }
SURLENS_HD SURLENS_INLINE double Exp(double x) { return exp(x); }
SURLENS_HD SURLENS_INLINE float Log1p(float x) { return log1pf(x); }
SURLENS_HD SURLENS_INLINE double Log1p(double x) { return log1p(x); }
SURLENS_HD SURLENS_INLINE float Pow(float x, float y) { return powf(x, y); }
SURLENS_HD SURLENS_INLINE double Pow(double x, double y) { return pow(x, y); }
SURLENS_HD SURLENS_INLINE float Abs(float x) { return fabsf(x); }
SURLENS_HD SURLENS_INLINE double Abs(double x) { return fabs(x); }
#if defined(__CUDA_ARCH__)
SURLENS_HD SURLENS_INLINE bool IsFinite(float x) { return isfinite(x); }
SURLENS_HD SURLENS_INLINE bool IsFinite(double x) { return isfinite(x); }
#else
SURLENS_HD SURLENS_INLINE bool IsFinite(float x) { return std::isfinite(x); }
SURLENS_HD SURLENS_INLINE bool IsFinite(double x) { return std::isfinite(x); }
#endif

template <typename T>
struct V3 {
    T x, y, z;
    SURLENS_HD SURLENS_INLINE T operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};

template <typename T>
struct V4 {
    T x, y, z, w;
};

template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> operator+(V3<T> a, V3<T> b) {
    return {a.x + b.x, a.y + b.y, a.z + b.z};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> operator-(V3<T> a, V3<T> b) {
    return {a.x - b.x, a.y - b.y, a.z - b.z};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> operator-(V3<T> a) {
    return {-a.x, -a.y, -a.z};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> operator*(V3<T> a, T s) {
    return {a.x * s, a.y * s, a.z * s};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> operator*(T s, V3<T> a) {
    return {a.x * s, a.y * s, a.z * s};
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> Mul(V3<T> a, V3<T> b) {
    return {a.x * b.x, a.y * b.y, a.z * b.z};
}
template <typename T>
SURLENS_HD SURLENS_INLINE T Dot(V3<T> a, V3<T> b) {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> Cross(V3<T> a, V3<T> b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <typename T>
SURLENS_HD SURLENS_INLINE T Length(V3<T> a) {
    return Sqrt(Dot(a, a));
}
template <typename T>
SURLENS_HD SURLENS_INLINE V3<T> Normalize(V3<T> a) {
    const T l = Length(a);
    return l > T(0) ? a * (T(1) / l) : V3<T>{T(0), T(0), T(0)};
}
template <typename T>
SURLENS_HD SURLENS_INLINE T Min(T a, T b) {
    return a < b ? a : b;
}
template <typename T>
SURLENS_HD SURLENS_INLINE T Max(T a, T b) {
    return a > b ? a : b;
}
template <typename T>
SURLENS_HD SURLENS_INLINE T Clamp(T v, T lo, T hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}
template <typename U, typename T>
SURLENS_HD SURLENS_INLINE V3<U> Cast(V3<T> a) {
    return {static_cast<U>(a.x), static_cast<U>(a.y), static_cast<U>(a.z)};
}

// Row-major 3x3 matrix.
template <typename T>
struct M3 {
    T m[9];
    SURLENS_HD SURLENS_INLINE V3<T> operator*(V3<T> v) const {
        return {m[0] * v.x + m[1] * v.y + m[2] * v.z, m[3] * v.x + m[4] * v.y + m[5] * v.z,
                m[6] * v.x + m[7] * v.y + m[8] * v.z};
    }
    // Transpose times v.
    SURLENS_HD SURLENS_INLINE V3<T> TMul(V3<T> v) const {
        return {m[0] * v.x + m[3] * v.y + m[6] * v.z, m[1] * v.x + m[4] * v.y + m[7] * v.z,
                m[2] * v.x + m[5] * v.y + m[8] * v.z};
    }
    template <typename U>
    SURLENS_HD SURLENS_INLINE M3<U> As() const {
        M3<U> r;
        for (int i = 0; i < 9; ++i) r.m[i] = static_cast<U>(m[i]);
        return r;
    }
};

}  // namespace surlens::core
