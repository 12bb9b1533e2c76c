// The domain camera, in patient space (LPS mm), and the helpers a viewer needs.
#pragma once

#include <utility>

#include "renderer/volume.h"

namespace surlens {

struct Camera {
    bool orthographic = false;
    Vec3d position{0, -500, 0};
    Vec3d focal_point{0, 0, 0};
    Vec3d view_up{0, 0, 1};
    double view_angle_deg = 30.0;   // perspective: vertical field of view
    double parallel_scale = 100.0;  // orthographic: half the view height in mm
    double near_mm = 0.0;           // ray distances from the eye; 0 / inf: no clipping
    double far_mm = 1e30;
};

// Bounding box of the volume in patient space (voxel centres' extent).
struct Bounds {
    Vec3d lo, hi;
    Vec3d Centre() const;
    double Radius() const;  // half the diagonal
};
Bounds VolumeBounds(const Volume& v);

// Looks at the patient's face (anterior view, camera in front at -P), head up (+S), framing the
// whole volume with a small margin.
Camera DefaultCamera(const Volume& v, bool orthographic = false);

// Rotations about the focal point: azimuth about view_up, elevation about the right axis.
void Azimuth(Camera& c, double degrees);
void Elevation(Camera& c, double degrees);
// Zoom > 1 magnifies (narrower angle / smaller parallel scale).
void Zoom(Camera& c, double factor);
// Moves camera and focal point in the view plane by (dx, dy) millimetres.
void Pan(Camera& c, double dx_mm, double dy_mm);
// Moves the camera towards the focal point by a factor (> 1 closer).
void Dolly(Camera& c, double factor);

// Left and right eye cameras for stereo, eyes separated by `separation_mm`, converging at the focal
// point (toe-in, as VTK does for anaglyph). A separation that is not positive means the default:
// 1/30 of the distance from the eye to the focal point.
std::pair<Camera, Camera> StereoEyes(const Camera& c, double separation_mm);

// Unit vectors of the view: forward (eye to focal point), right, up (orthonormal).
void ViewBasis(const Camera& c, Vec3d* forward, Vec3d* right, Vec3d* up);

// Checks the camera is usable (finite, distinct eye and focal point, up not parallel to the view);
// throws kInvalidArgument naming the field.
void ValidateCamera(const Camera& c);

}  // namespace surlens
