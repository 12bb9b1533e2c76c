// 2-D slices through a volume with window/level: axial, coronal, sagittal and oblique panes.
#pragma once

#include <memory>

#include "renderer/image.h"
#include "renderer/scene.h"

namespace surlens {

enum class SliceOrientation { kAxial, kCoronal, kSagittal, kOblique };

// A plane in patient space (LPS mm) shown on screen: `right` and `up` span it, the pane's height
// covers `fov_mm`, its centre is `centre`.
struct SlicePlane {
    Vec3d centre{0, 0, 0};
    Vec3d right{1, 0, 0};
    Vec3d up{0, 0, 1};
    double fov_mm = 200;
};

// Radiological conventions: axial seen from the feet (patient left on screen right, anterior up),
// coronal seen from the front (left on the right, superior up), sagittal seen from the patient's
// left (anterior on screen left, superior up). `centre` defaults to the volume's centre; fov fits
// the volume.
SlicePlane StandardSlicePlane(const Volume& v, SliceOrientation o, const Vec3d* centre = nullptr);
// An oblique plane through `centre` with `normal`, screen-up as close to `up` as the plane allows.
SlicePlane ObliqueSlicePlane(const Volume& v, const Vec3d& centre, const Vec3d& normal,
                             const Vec3d& up);

// The voxel whose footprint (half a voxel around its centre) holds patient point `p` (LPS mm): the
// voxel a slice pane shows there. False outside the volume.
bool VoxelAt(const Volume& v, const Vec3d& p, std::array<std::int64_t, 3>* ijk);

struct WindowLevel {
    double window = 0;  // 0: from the 1st..99th percentile of the volume
    double level = 0;
};

// Trilinear samples in real units, mapped to grey by window/level; outside the volume is black.
// Labels (same grid), when given, are blended over with their colours (nearest sampling).
Image RenderSlice(const Volume& v, const SlicePlane& plane, WindowLevel wl, int width, int height,
                  const Volume* labels = nullptr, const LabelColours* colours = nullptr);

// A label map drawn by label: nearest sampling (never interpolated across labels), each voxel its
// label's colour from `own` times its opacity, over black; the background (0), hidden labels and
// values without a colour are black. An overlay blends over as in RenderSlice.
Image RenderLabelSlice(const Volume& v, const SlicePlane& plane, const LabelColours& own, int width,
                       int height, const Volume* labels = nullptr,
                       const LabelColours* colours = nullptr);

}  // namespace surlens
