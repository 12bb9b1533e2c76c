// Taubin lambda/mu smoothing (G. Taubin, "A signal processing approach to fair surface design",
// SIGGRAPH 1995): a shrinking Laplacian step (lambda > 0) followed by an inflating one
// (mu < -lambda) is a low-pass filter that removes the staircase of the voxel grid without the
// shrinkage of plain Laplacian smoothing. Uniform (umbrella) weights; each step reads the old
// positions only (Jacobi), so splitting vertices over threads gives the same result.
#include <algorithm>
#include <cmath>
#include <sstream>
#include <thread>

#include "renderer/error.h"
#include "renderer/mesh/mesh.h"
#include "renderer/mesh/topology.h"

namespace surlens::mesh {

namespace {
constexpr int kMaxPasses = 100000;

std::string Num(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
}
}  // namespace

void ValidateSmoothOptions(const SmoothOptions& options) {
    if (options.passes < 0 || options.passes > kMaxPasses) {
        Fail(ErrorCode::kInvalidArgument,
             "mesh smoothing: the number of passes must be between 0 and " +
                 std::to_string(kMaxPasses) + " (got " + std::to_string(options.passes) + ").");
    }
    if (!(std::isfinite(options.lambda) && options.lambda > 0 && options.lambda <= 1)) {
        Fail(ErrorCode::kInvalidArgument,
             "mesh smoothing: lambda must be in (0, 1] (got " + Num(options.lambda) + ").");
    }
    if (!(std::isfinite(options.mu) && options.mu < -options.lambda && options.mu >= -1)) {
        Fail(ErrorCode::kInvalidArgument,
             "mesh smoothing: mu must be in [-1, -lambda) so that the filter does not shrink "
             "the surface (got " +
                 Num(options.mu) + " with lambda " + Num(options.lambda) + ").");
    }
    if (options.threads < 1 || options.threads > 256) {
        Fail(ErrorCode::kInvalidArgument, "mesh smoothing: threads must be between 1 and 256.");
    }
}

void TaubinSmooth(Mesh* mesh, const SmoothOptions& options) {
    ValidateSmoothOptions(options);
    if (options.passes == 0 || mesh->triangles.empty()) {
        ComputeNormals(mesh);
        return;
    }
    const detail::EdgeTable edges = detail::BuildEdgeTable(*mesh);
    const detail::Adjacency adj = detail::BuildAdjacency(*mesh, edges);
    const std::vector<std::uint8_t> boundary = detail::BoundaryVertices(*mesh, edges);
    const std::size_t nv = mesh->positions.size();
    std::vector<double> cur(nv * 3), next(nv * 3);
    for (std::size_t v = 0; v < nv; ++v) {
        for (int a = 0; a < 3; ++a) cur[v * 3 + a] = mesh->positions[v][a];
    }
    const int threads = static_cast<int>(
        std::max<std::size_t>(1, std::min<std::size_t>(options.threads, nv / 4096 + 1)));

    auto step_range = [&](double factor, std::size_t begin, std::size_t end) {
        for (std::size_t v = begin; v < end; ++v) {
            const std::uint64_t b = adj.offsets[v], e = adj.offsets[v + 1];
            if (boundary[v] || b == e) {
                for (int a = 0; a < 3; ++a) next[v * 3 + a] = cur[v * 3 + a];
                continue;
            }
            double mean[3] = {0, 0, 0};
            for (std::uint64_t n = b; n < e; ++n) {
                const std::size_t w = adj.list[n];
                for (int a = 0; a < 3; ++a) mean[a] += cur[w * 3 + a];
            }
            const double inv = 1.0 / static_cast<double>(e - b);
            for (int a = 0; a < 3; ++a) {
                const double p = cur[v * 3 + a];
                next[v * 3 + a] = p + factor * (mean[a] * inv - p);
            }
        }
    };
    auto step = [&](double factor) {
        if (threads == 1) {
            step_range(factor, 0, nv);
        } else {
            std::vector<std::thread> pool;
            const std::size_t chunk = (nv + threads - 1) / threads;
            for (int t = 1; t < threads; ++t) {
                const std::size_t b = std::min(nv, chunk * t), e = std::min(nv, chunk * (t + 1));
                pool.emplace_back([&, b, e] { step_range(factor, b, e); });
            }
            step_range(factor, 0, std::min(nv, chunk));
            for (auto& th : pool) th.join();
        }
        cur.swap(next);
    };
    for (int pass = 0; pass < options.passes; ++pass) {
        step(options.lambda);
        step(options.mu);
    }
    for (std::size_t v = 0; v < nv; ++v) {
        for (int a = 0; a < 3; ++a) mesh->positions[v][a] = static_cast<float>(cur[v * 3 + a]);
    }
    ComputeNormals(mesh);
}

}  // namespace surlens::mesh
