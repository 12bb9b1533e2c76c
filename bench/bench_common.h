// surlens-bench (the speed/accuracy grid): the small helpers its files share.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include "renderer/volume.h"

namespace surlens::gridbench {

using Clock = std::chrono::steady_clock;

inline double Ms(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

// printf-style formatting of one number.
inline std::string Fmt(const char* f, double v) {
    char b[64];
    std::snprintf(b, sizeof b, f, v);
    return b;
}

// The smallest voxel spacing, mm: the unit of the settings' steps in voxels.
inline double MinSpacing(const Volume& v) {
    return std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
}

}  // namespace surlens::gridbench
