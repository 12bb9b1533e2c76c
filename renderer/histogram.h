// Histograms of real values, percentiles over the non-background voxels.
#pragma once

#include <cstdint>
#include <vector>

#include "renderer/volume.h"

namespace surlens {

struct Histogram {
    double lo = 0, hi = 0;              // real-value range covered (the volume's value range)
    std::vector<std::uint64_t> counts;  // equal-width bins over [lo, hi]
    std::uint64_t non_finite = 0;       // NaN and +-Inf voxels (not binned)
    double background = 0;              // values <= this count as background for percentiles

    double BinWidth() const {
        return counts.empty() ? 0 : (hi - lo) / static_cast<double>(counts.size());
    }
    // Value below which `fraction` (0..1) of the non-background voxels lie.
    double Percentile(double fraction) const;
};

// Bins over the volume's finite value range. Background: the minimum value plus 2 % of the range
// when at least 10 % of voxels lie there (air around a head, zeros outside a skull-stripped brain).
Histogram ComputeHistogram(const Volume& v, int bins = 256);

}  // namespace surlens
