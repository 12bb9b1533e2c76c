// surlens-bench: the CSV files and the chart.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "bench/bench_results.h"

namespace surlens::gridbench {

// results.csv: one row per setting (timings, samples, PSNR/SSIM/max error, bytes).
void WriteResultsCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all,
                     const std::string& backend, const std::string& device, int frames, bool cuda);

// speed_accuracy.svg: frame time against error, one curve per knob, Pareto front marked.
void WriteSvg(const std::filesystem::path& path, const std::vector<CaseResult>& all,
              const std::string& device, int frames, bool cuda, bool quick);

// convergence.csv: the reference against itself at half its step.
void WriteConvergenceCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all);

// costs.csv: what each scene costs: host bytes, skipped samples, pixels.
void WriteCostsCsv(const std::filesystem::path& path, const std::vector<CaseResult>& all);

}  // namespace surlens::gridbench
