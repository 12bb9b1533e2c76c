// surlens-bench: summary.md, the results as markdown tables (also printed): the reference's
// convergence, the quality levels, pre-integration, Pareto fronts, costs, the calibration rows for
// renderer/calibration.cpp and the mechanical Pareto choice of the levels.
#pragma once

#include <string>
#include <vector>

#include "bench/bench_results.h"

namespace surlens::gridbench {

// `targets` (a --targets run): the convergence and the error targets only.
std::string Summary(const std::vector<CaseResult>& all, const std::string& device,
                    const std::string& command, int frames, bool cuda, bool targets);

// Rows of knob "target" whose calibration said the target is met and whose delivered error
// misses it.
int MissedTargets(const std::vector<CaseResult>& all);

}  // namespace surlens::gridbench
