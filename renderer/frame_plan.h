// From a Scene to the core's FrameParams: the work every backend shares before its pixel loop.
// The plan owns the host copies of the tables; a GPU backend uploads them and swaps the pointers.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "renderer/core/params.h"
#include "renderer/scene.h"

namespace surlens {

// Per-volume acceleration data, computed once per volume and cached by backends.
struct BlockGrid {
    int block = 8;
    int bx = 0, by = 0, bz = 0;
    std::vector<float> minmax;  // 2 per block, stored units, including the +1 border voxels
    double finite_min = 0, finite_max = 0;  // stored units, over all finite voxels
    static BlockGrid Build(const Volume& v, int block = 8);
    // The volume's finite value range in real units (what Volume::ValueRange computes, for free).
    std::array<double, 2> ValueRange(const Volume& v) const;
};

// Step, resolution and termination a quality level implies for a volume.
struct QualityParams {
    double step_mm;
    double resolution_scale;
    double early_termination;
    bool double_precision;
    int tf_table_size;
};
QualityParams ResolveQuality(const Scene& scene);

template <typename T>
struct FramePlan {
    core::FrameParams<T> params{};
    std::vector<core::V4<float>> tf_table;
    std::vector<float> alpha_step;  // tf_table's opacity corrected for one step
    // Pre-integration (composite; empty when off): 3 per tf_table entry, see core::PreintView.
    std::vector<core::V4<float>> preint_table;
    std::vector<float> grad_table;
    std::vector<core::V4<float>> label_table;
    std::vector<int> next_visible;      // composite: see core::BlockVisible (tf size + 1 entries)
    std::vector<std::uint8_t> visible;  // per block of the BlockGrid (when computed on the host)
    bool needs_visibility = false;  // composite/iso with skipping: params.skip.visible must be set
    QualityParams quality{};
    int render_width = 0, render_height = 0;  // after the resolution scale
};

// Builds the plan for one eye's camera (stereo renders call it twice). `grid` may be null (no
// empty-space skipping; the value range is then computed from the voxels). Pointers in params refer
// to the plan's own vectors and grid->minmax. With host_visibility false the per-block visibility
// is left to the backend (needs_visibility says when; the CUDA backend runs core::BlockVisible in a
// kernel) and params.skip.visible stays null.
template <typename T>
void BuildFramePlan(const Scene& scene, const Camera& camera, const BlockGrid* grid,
                    FramePlan<T>* plan, bool host_visibility = true);

// Whether a scene's frames use pre-integrated classification: composite only (not label maps),
// RenderSettings::preintegration on, or auto with a sharp TF (ClassifyTransferFunction over the
// volume's real value range) below the reference level.
bool ResolvePreintegration(const Scene& scene, const std::array<double, 2>& value_range);

// The iso value in real units that a scene asks for (settings, else a quarter into the TF's
// visible part of the value range).
double ResolveIsoValue(const Scene& scene, const std::array<double, 2>& value_range);

}  // namespace surlens
