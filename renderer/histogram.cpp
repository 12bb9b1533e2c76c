#include "renderer/histogram.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

namespace surlens {

namespace {

template <typename S>
void Bin(const Volume& v, Histogram* h) {
    const S* p = v.As<S>();
    const std::uint64_t n = v.VoxelCount();
    const double bins = static_cast<double>(h->counts.size());
    const double width = h->hi - h->lo;
    const double scale = width > 0 ? bins / width : 0.0;
    const std::size_t last = h->counts.size() - 1;
    auto bin_of = [&](double x) {
        const double b = (x - h->lo) * scale;
        const std::size_t idx = b <= 0 ? 0 : static_cast<std::size_t>(b);
        return idx > last ? last : idx;
    };
    if constexpr (std::is_integral_v<S> && sizeof(S) <= 2) {
        // Count stored values first (one increment per voxel), then bin the distinct values.
        constexpr std::int64_t offset =
            std::is_signed_v<S> ? -static_cast<std::int64_t>(std::numeric_limits<S>::min()) : 0;
        std::vector<std::uint64_t> raw(static_cast<std::size_t>(1) << (8 * sizeof(S)), 0);
        for (std::uint64_t i = 0; i < n; ++i)
            ++raw[static_cast<std::size_t>(static_cast<std::int64_t>(p[i]) + offset)];
        for (std::size_t r = 0; r < raw.size(); ++r) {
            if (!raw[r]) continue;
            const double x =
                static_cast<double>(static_cast<std::int64_t>(r) - offset) * v.slope + v.intercept;
            h->counts[bin_of(x)] += raw[r];
        }
        return;
    }
    for (std::uint64_t i = 0; i < n; ++i) {
        const double x = static_cast<double>(p[i]) * v.slope + v.intercept;
        if (!std::isfinite(x)) {
            ++h->non_finite;
            continue;
        }
        ++h->counts[bin_of(x)];
    }
}

}  // namespace

Histogram ComputeHistogram(const Volume& v, int bins) {
    Histogram h;
    const auto range = v.ValueRange();
    h.lo = range[0];
    h.hi = range[1];
    h.counts.assign(static_cast<std::size_t>(bins < 1 ? 1 : bins), 0);
    VisitScalarType(v.type, [&](auto zero) { Bin<decltype(zero)>(v, &h); });
    std::uint64_t total = 0;
    for (auto c : h.counts) total += c;
    // Background: a large population at the bottom of the range.
    const double width = h.hi - h.lo;
    const double bg = h.lo + 0.02 * width;
    std::uint64_t below = 0;
    for (std::size_t i = 0; i < h.counts.size(); ++i) {
        const double bin_hi =
            h.lo + width * static_cast<double>(i + 1) / static_cast<double>(h.counts.size());
        if (bin_hi > bg + 1e-12) break;
        below += h.counts[i];
    }
    if (h.counts[0] * 10 >= total && total > 0) {
        h.background = below > 0 ? bg : h.lo;
    } else {
        h.background = h.lo - 1.0;  // nothing is background
    }
    return h;
}

double Histogram::Percentile(double fraction) const {
    if (counts.empty() || !(hi > lo)) return lo;
    const double width = BinWidth();
    std::uint64_t total = 0;
    std::size_t first = 0;
    for (std::size_t i = 0; i < counts.size(); ++i) {
        const double bin_lo = lo + width * static_cast<double>(i);
        if (bin_lo < background) {
            first = i + 1;
            continue;
        }
        total += counts[i];
    }
    if (total == 0) return lo;
    const double target = std::clamp(fraction, 0.0, 1.0) * static_cast<double>(total);
    double acc = 0;
    for (std::size_t i = first; i < counts.size(); ++i) {
        const double c = static_cast<double>(counts[i]);
        if (acc + c >= target && c > 0) {
            const double f = (target - acc) / c;
            return lo + width * (static_cast<double>(i) + f);
        }
        acc += c;
    }
    return hi;
}

}  // namespace surlens
