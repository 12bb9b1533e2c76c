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
    // A thick slab (0: a thin slice): each pixel projects, by `slab_mode` (MIP, MinIP or average),
    // the samples along the normal (right x up) at the plane and every voxel step up to
    // slab_mm / 2 on each side (SlabStepsFor). RenderSlice only; a label map has no slab.
    double slab_mm = 0;
    BlendMode slab_mode = BlendMode::kMip;
};

inline constexpr double kMaxSlabMm = 300;
// Samples on each side of the plane at most; a thicker slab samples more sparsely.
inline constexpr int kMaxSlabHalfSamples = 512;

// How a slab is sampled: one voxel step is the spacing of the index axis most aligned with the
// normal (the viewer's scroll step), so an axis-aligned slab through voxel centres samples voxel
// centres only, and its MIP is the maximum over those voxels. Throws kInvalidArgument for a
// thickness outside 0..kMaxSlabMm or a mode that is not a projection.
struct SlabSteps {
    Vec3d normal{0, 0, 1};
    double step_mm = 1;
    int half_count = 0;  // samples at k * step_mm for k in -half_count..half_count
};
SlabSteps SlabStepsFor(const Volume& v, const SlicePlane& plane);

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

// Trilinear samples in real units (or their slab projection), mapped to grey by window/level;
// outside the volume is black.
// Labels (same grid), when given, are blended over with their colours (nearest sampling).
Image RenderSlice(const Volume& v, const SlicePlane& plane, WindowLevel wl, int width, int height,
                  const Volume* labels = nullptr, const LabelColours* colours = nullptr);

// A label map drawn by label: nearest sampling (never interpolated across labels), each voxel its
// label's colour from `own` times its opacity, over black; the background (0), hidden labels and
// values without a colour are black. An overlay blends over as in RenderSlice.
Image RenderLabelSlice(const Volume& v, const SlicePlane& plane, const LabelColours& own, int width,
                       int height, const Volume* labels = nullptr,
                       const LabelColours* colours = nullptr);

// Statistics of an ellipse ROI in a plane: through `centre`, spanned by `right` and `up` (made
// unit and orthogonal), semi-axes in mm along them. The plane is sampled on a grid: along a
// direction that lies on a voxel axis, that axis's spacing on voxel centres (so an axial ellipse
// on an axial volume counts exactly the voxels whose centres fall inside it), else the smallest
// spacing from the centre; each grid point takes its nearest voxel's real value (VoxelAt, as a
// pane shows it). Points outside the volume are left out and mark the result partial.
struct RoiStats {
    std::uint64_t samples = 0;
    double mean = 0, sd = 0, min = 0, max = 0;  // sd: population (divides by samples)
    double area_mm2 = 0;                        // pi * a * b
    bool partial = false;
    double grid_right_mm = 0, grid_up_mm = 0;
};
inline constexpr double kMaxRoiSamples = 16777216;
RoiStats EllipseStats(const Volume& v, const Vec3d& centre, const Vec3d& right, const Vec3d& up,
                      double radius_right_mm, double radius_up_mm);

}  // namespace surlens
