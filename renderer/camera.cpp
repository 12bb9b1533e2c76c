#include "renderer/camera.h"

#include <algorithm>
#include <cmath>

#include "renderer/error.h"
#include "renderer/vec3.h"

namespace surlens {

namespace {

using namespace vec3;  // this file is arithmetic on Vec3d
constexpr double kDeg = 3.14159265358979323846 / 180.0;

}  // namespace

Vec3d Bounds::Centre() const {
    return {(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
}
double Bounds::Radius() const { return Norm(Sub(hi, lo)) / 2; }

Bounds VolumeBounds(const Volume& v) {
    Bounds b{{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}};
    for (int corner = 0; corner < 8; ++corner) {
        const Vec3d p = v.IndexToLps((corner & 1) ? static_cast<double>(v.dims[0] - 1) : 0.0,
                                     (corner & 2) ? static_cast<double>(v.dims[1] - 1) : 0.0,
                                     (corner & 4) ? static_cast<double>(v.dims[2] - 1) : 0.0);
        for (int a = 0; a < 3; ++a) {
            b.lo[a] = std::min(b.lo[a], p[a]);
            b.hi[a] = std::max(b.hi[a], p[a]);
        }
    }
    return b;
}

void ViewBasis(const Camera& c, Vec3d* forward, Vec3d* right, Vec3d* up) {
    *forward = Unit(Sub(c.focal_point, c.position));
    *right = Unit(Cross(*forward, c.view_up));
    *up = Cross(*right, *forward);
}

Camera DefaultCamera(const Volume& v, bool orthographic) {
    const Bounds b = VolumeBounds(v);
    Camera c;
    c.orthographic = orthographic;
    c.focal_point = b.Centre();
    const double r = std::max(b.Radius(), 1.0);
    // Distance so that the bounding sphere fits the vertical field of view with a 5 % margin.
    const double half = c.view_angle_deg * kDeg / 2;
    const double dist = 1.05 * r / std::sin(half);
    c.position = Add(c.focal_point, Vec3d{0, -dist, 0});  // anterior is -y in LPS
    c.view_up = {0, 0, 1};                                // superior
    c.parallel_scale = 1.05 * r;
    return c;
}

void Azimuth(Camera& c, double degrees) {
    Vec3d f, r, u;
    ViewBasis(c, &f, &r, &u);
    const Vec3d offset = Sub(c.position, c.focal_point);
    c.position = Add(c.focal_point, Rotate(offset, u, degrees * kDeg));
}

void Elevation(Camera& c, double degrees) {
    Vec3d f, r, u;
    ViewBasis(c, &f, &r, &u);
    const Vec3d offset = Sub(c.position, c.focal_point);
    // Positive elevation moves the camera up: rotate about -right.
    const Vec3d axis = Scale(r, -1.0);
    c.position = Add(c.focal_point, Rotate(offset, axis, degrees * kDeg));
    c.view_up = Rotate(u, axis, degrees * kDeg);
}

void Zoom(Camera& c, double factor) {
    if (!(factor > 0) || !std::isfinite(factor)) {
        Fail(ErrorCode::kInvalidArgument, "zoom must be a positive number.");
    }
    if (c.orthographic) {
        c.parallel_scale /= factor;
    } else {
        const double half = std::atan(std::tan(c.view_angle_deg * kDeg / 2) / factor);
        c.view_angle_deg = std::clamp(2 * half / kDeg, 0.01, 179.0);
    }
}

void Pan(Camera& c, double dx_mm, double dy_mm) {
    Vec3d f, r, u;
    ViewBasis(c, &f, &r, &u);
    const Vec3d delta = Add(Scale(r, dx_mm), Scale(u, dy_mm));
    c.position = Add(c.position, delta);
    c.focal_point = Add(c.focal_point, delta);
}

void Dolly(Camera& c, double factor) {
    if (!(factor > 0) || !std::isfinite(factor)) {
        Fail(ErrorCode::kInvalidArgument, "dolly must be a positive number.");
    }
    const Vec3d offset = Sub(c.position, c.focal_point);
    c.position = Add(c.focal_point, Scale(offset, 1.0 / factor));
}

std::pair<Camera, Camera> StereoEyes(const Camera& c, double separation_mm) {
    if (!(separation_mm > 0)) separation_mm = Norm(Sub(c.focal_point, c.position)) / 30.0;
    Vec3d f, r, u;
    ViewBasis(c, &f, &r, &u);
    Camera left = c, right = c;
    left.position = Add(c.position, Scale(r, -separation_mm / 2));
    right.position = Add(c.position, Scale(r, separation_mm / 2));
    return {left, right};
}

void ValidateCamera(const Camera& c) {
    auto finite = [](const Vec3d& v) {
        return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
    };
    if (!finite(c.position) || !finite(c.focal_point) || !finite(c.view_up)) {
        Fail(ErrorCode::kInvalidArgument,
             "camera: position, focal point and view-up must be finite.");
    }
    const Vec3d d = Sub(c.focal_point, c.position);
    if (Norm(d) < 1e-9) {
        Fail(ErrorCode::kInvalidArgument, "camera: the position and the focal point coincide.");
    }
    if (Norm(Cross(Unit(d), Unit(c.view_up))) < 1e-6) {
        Fail(ErrorCode::kInvalidArgument, "camera: view-up is parallel to the view direction.");
    }
    if (!c.orthographic && !(c.view_angle_deg > 0 && c.view_angle_deg < 180)) {
        Fail(ErrorCode::kInvalidArgument,
             "camera: the view angle must lie between 0 and 180 degrees.");
    }
    if (c.orthographic && !(c.parallel_scale > 0 && std::isfinite(c.parallel_scale))) {
        Fail(ErrorCode::kInvalidArgument, "camera: the parallel scale must be positive.");
    }
    if (!(c.near_mm >= 0) || !(c.far_mm > c.near_mm)) {
        Fail(ErrorCode::kInvalidArgument,
             "camera: the clipping range must satisfy 0 <= near < far.");
    }
}

}  // namespace surlens
