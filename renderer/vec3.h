// Arithmetic on the host's 3-vectors (Vec3d: patient-space points and directions in LPS mm), one
// set for every host file. The ray-marching core has its own, device-compiled V3<T>
// (renderer/core/vec.h); the mesh code keeps its float vertex type (renderer/mesh/).
#pragma once

#include <cmath>

#include "renderer/volume.h"

namespace surlens::vec3 {

inline Vec3d Add(const Vec3d& a, const Vec3d& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3d Sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3d Scale(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline double Dot(const Vec3d& a, const Vec3d& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
inline Vec3d Cross(const Vec3d& a, const Vec3d& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double Norm(const Vec3d& a) { return std::sqrt(Dot(a, a)); }
// `a` scaled to length 1; the zero vector stays zero (callers check for it).
inline Vec3d Unit(const Vec3d& a) {
    const double n = Norm(a);
    return n > 0 ? Scale(a, 1.0 / n) : Vec3d{0, 0, 0};
}
// `v` turned by `angle` radians about the unit axis `k`, right-handed (Rodrigues' formula).
inline Vec3d Rotate(const Vec3d& v, const Vec3d& k, double angle) {
    const double c = std::cos(angle), s = std::sin(angle);
    return Add(Add(Scale(v, c), Scale(Cross(k, v), s)), Scale(k, Dot(k, v) * (1 - c)));
}

}  // namespace surlens::vec3
