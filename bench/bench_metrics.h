// surlens-bench: error and timing statistics.
#pragma once

#include <vector>

#include "bench/bench_results.h"
#include "renderer/image.h"
#include "renderer/scene.h"
#include "tests/support/scenes.h"

namespace surlens::gridbench {

// Nearest-rank percentile (p in 0..1) of a sample.
double Percentile(std::vector<double> v, double p);
double Median(const std::vector<double>& v);

// Max |a - b| over R, G, B in 8-bit levels, unrounded.
double MaxDiff(const ImageF& a, const ImageF& b);

// Max |alpha - closed form| of the sphere phantom's reference `f` of scene `s`, away from the rim.
double SphereCheck(const Scene& s, const ImageF& f, const bench::Case& c);

// Marks the rows no other row beats in both median frame time and RMSE.
void MarkPareto(std::vector<Row>* rows);

}  // namespace surlens::gridbench
