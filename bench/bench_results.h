// surlens-bench: what one case's measurement yields, as the outputs read it.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "bench/bench_settings.h"
#include "renderer/calibration.h"
#include "renderer/image.h"
#include "tests/support/scenes.h"

namespace surlens::gridbench {

// Reference convergence: halving the step must change the image by at most this RMSE.
constexpr double kConvergedRmse = 0.25;

// One setting's measurement: the displayed frame against the reference.
struct Row {
    Setting s;
    double step_mm = 0, et = 0, res = 0;
    int render_w = 0, render_h = 0;
    double median_ms = 0, p90_ms = 0, render_ms = 0, encode_ms = 0;
    std::uint64_t samples = 0, skipped = 0;
    ImageDiff d;
    std::size_t bytes = 0;
    double p99_error = 0;  // 99th percentile of the per-pixel max |R, G, B| error, 8-bit levels
    bool preint = false;   // pre-integrated classification in effect
    bool pareto = false;
    double Rmse() const { return std::max(d.rmse, 0.02); }  // chart floor: identical -> 0.02
};

struct Convergence {
    double ref_step_mm = 0, half_step_mm = 0, ref_ms = 0, half_ms = 0;
    ImageDiff f;            // float images, reference against half its step
    ImageDiff b8;           // the same after rounding to 8 bits
    double max_diff_f = 0;  // max |ref - half| over R, G, B in 8-bit levels, unrounded
    int halvings = 0;       // times the reference quality's step was halved to converge
    double p99 = 0;         // 99th-percentile per-pixel difference ref vs half, 8-bit levels
    double closed_form_alpha_err = -1;  // sphere: max |alpha_ref - alpha_exact| (interior)
};

struct CaseResult {
    bench::Case c;  // with the rendered width and height
    std::vector<Row> rows;
    Convergence conv;
    std::uint64_t native_bytes = 0, grid_bytes = 0;
    TfClass tf_class = TfClass::kSmooth;
};

}  // namespace surlens::gridbench
