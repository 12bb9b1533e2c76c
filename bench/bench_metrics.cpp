#include "bench/bench_metrics.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>

namespace surlens::gridbench {

double Percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const std::size_t r = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return v[std::min(v.size() - 1, r == 0 ? 0 : r - 1)];
}

double Median(const std::vector<double>& v) { return Percentile(v, 0.5); }

double MaxDiff(const ImageF& a, const ImageF& b) {
    double m = 0;
    for (std::size_t p = 0; p < a.PixelCount() && p < b.PixelCount(); ++p)
        for (int c = 0; c < 3; ++c)
            m = std::max(
                m, 255.0 * std::abs(static_cast<double>(a.rgba[p * 4 + c]) - b.rgba[p * 4 + c]));
    return m;
}

double SphereCheck(const Scene& s, const ImageF& f, const bench::Case& c) {
    const double R = c.sphere_radius_mm, sigma = c.sphere_sigma;
    const double px = 2 * s.camera.parallel_scale / s.height;
    double worst = 0;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const double dx = (x + 0.5 - s.width / 2.0) * px, dz = (s.height / 2.0 - y - 0.5) * px;
            const double d2 = dx * dx + dz * dz;
            if (d2 > (R - 1.5) * (R - 1.5)) continue;
            const double expected = 1 - std::exp(-sigma * 2 * std::sqrt(R * R - d2));
            worst = std::max(worst, std::abs(f.Pixel(x, y)[3] - expected));
        }
    return worst;
}

void MarkPareto(std::vector<Row>* rows) {
    for (Row& a : *rows) {
        bool dominated = false;
        for (const Row& b : *rows) {
            if (&a == &b) continue;
            if (b.median_ms <= a.median_ms && b.Rmse() <= a.Rmse() &&
                (b.median_ms < a.median_ms || b.Rmse() < a.Rmse())) {
                dominated = true;
                break;
            }
        }
        a.pareto = !dominated;
    }
}

}  // namespace surlens::gridbench
