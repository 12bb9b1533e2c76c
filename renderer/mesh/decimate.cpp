// Decimation by quadric-error-metric edge collapse (M. Garland and P. Heckbert, "Surface
// simplification using quadric error metrics", SIGGRAPH 1997).
//
// Each vertex carries the sum of the (area-weighted) squared-distance quadrics of the planes of
// its triangles; an edge collapses to the point that minimises the summed quadric of its two
// ends, cheapest edges first. Rather than a priority queue (whose random memory accesses
// dominate on meshes of millions of triangles), the work runs in passes, as meshoptimizer's
// simplifier does: each pass costs every edge, sorts them, and collapses in that order the ones
// whose ends no earlier collapse of the pass has touched (their costs are still exact), up to
// the number of collapses still needed and a cost limit of 1.5 x the cost of that many-th
// cheapest edge, so a pass does not run into expensive edges while cheaper ones wait for the
// next.
// A collapse is made only when it keeps the mesh a manifold and keeps every surviving triangle
// facing the same way:
//   - the edge has exactly two triangles and its ends share exactly two neighbours (the link
//     condition), and neither opposite vertex has valence 3 (which would fold two triangles
//     onto each other);
//   - no end lies on a boundary (open meshes keep their outline);
//   - no triangle around the edge turns by more than ~78 degrees or loses its area.
// So a closed, consistently oriented mesh stays closed and oriented. Deterministic: edges sort by
// (cost, index) and collapses run sequentially; edge costs are computed over threads, each edge
// by itself.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "renderer/error.h"
#include "renderer/mesh/mesh.h"
#include "renderer/mesh/topology.h"

namespace surlens::mesh {

namespace {

constexpr double kMinCosine = 0.2;  // largest allowed turn of a triangle normal: acos(0.2)
constexpr int kMaxPasses = 1000;    // bounds the work when few collapses are allowed

struct V3 {
    double x = 0, y = 0, z = 0;
};
inline V3 operator-(const V3& a, const V3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator+(const V3& a, const V3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator*(double s, const V3& a) { return {s * a.x, s * a.y, s * a.z}; }
inline double Dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 Cross(const V3& a, const V3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// Symmetric 4x4 quadric: a00 a01 a02 a03 a11 a12 a13 a22 a23 a33.
struct Quadric {
    double q[10] = {};
    void AddPlane(const V3& n, double d, double w) {
        const double v[4] = {n.x, n.y, n.z, d};
        int k = 0;
        for (int i = 0; i < 4; ++i) {
            for (int j = i; j < 4; ++j) q[k++] += w * v[i] * v[j];
        }
    }
    Quadric& operator+=(const Quadric& o) {
        for (int k = 0; k < 10; ++k) q[k] += o.q[k];
        return *this;
    }
    double Eval(const V3& p) const {
        const double x = p.x, y = p.y, z = p.z;
        return q[0] * x * x + 2 * q[1] * x * y + 2 * q[2] * x * z + 2 * q[3] * x + q[4] * y * y +
               2 * q[5] * y * z + 2 * q[6] * y + q[7] * z * z + 2 * q[8] * z + q[9];
    }
    // Minimiser of Eval, if the 3x3 system is well conditioned.
    bool Optimum(V3* out) const {
        const double a = q[0], b = q[1], c = q[2], d = q[4], e = q[5], f = q[7];
        const double det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c);
        const double scale = std::abs(a) + std::abs(d) + std::abs(f);
        if (!(scale > 0) || std::abs(det) <= 1e-9 * scale * scale * scale) return false;
        const double rx = -q[3], ry = -q[6], rz = -q[8];
        // Cramer's rule on the symmetric system.
        const double x =
            (rx * (d * f - e * e) - b * (ry * f - e * rz) + c * (ry * e - d * rz)) / det;
        const double y =
            (a * (ry * f - e * rz) - rx * (b * f - e * c) + c * (b * rz - ry * c)) / det;
        const double z =
            (a * (d * rz - ry * e) - b * (b * rz - ry * c) + rx * (b * e - d * c)) / det;
        if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return false;
        *out = {x, y, z};
        return true;
    }
};

class Decimator {
  public:
    explicit Decimator(Mesh* mesh) : mesh_(mesh) {
        const std::size_t nv = mesh->positions.size();
        pos_.resize(nv);
        for (std::size_t v = 0; v < nv; ++v) {
            pos_[v] = {mesh->positions[v][0], mesh->positions[v][1], mesh->positions[v][2]};
        }
        tris_ = mesh->triangles;
        tri_alive_.assign(tris_.size(), 1);
        vert_alive_.assign(nv, 1);
        quadric_.resize(nv);
        vt_.resize(nv);
        {
            // Exact sizes, allocated in vertex order: neighbouring vertices' lists sit close in
            // memory, which matters more than anything else for speed here.
            std::vector<std::uint32_t> count(nv, 0);
            for (const Triangle& t : tris_) {
                for (std::uint32_t v : t) ++count[v];
            }
            for (std::size_t v = 0; v < nv; ++v) vt_[v].reserve(count[v] + 4);
        }
        const detail::EdgeTable edges = detail::BuildEdgeTable(*mesh);
        locked_ = detail::BoundaryVertices(*mesh, edges);
        for (std::size_t t = 0; t < tris_.size(); ++t) {
            const V3 p0 = pos_[tris_[t][0]];
            const V3 n = Cross(pos_[tris_[t][1]] - p0, pos_[tris_[t][2]] - p0);
            const double len = std::sqrt(Dot(n, n));
            for (std::uint32_t v : tris_[t]) vt_[v].push_back(static_cast<std::uint32_t>(t));
            if (!(len > 0)) continue;
            const V3 un = (1.0 / len) * n;
            for (std::uint32_t v : tris_[t]) quadric_[v].AddPlane(un, -Dot(un, p0), 0.5 * len);
        }
    }

    void Run(std::uint64_t target_triangles, int threads) {
        std::uint64_t alive = tris_.size();
        std::vector<std::array<std::uint32_t, 2>> edges;
        std::vector<float> costs;
        std::vector<std::uint64_t> order;
        std::vector<std::uint8_t> touched(pos_.size(), 0);
        bool limit_cost = true;
        int passes = 0;
        while (alive > target_triangles) {
            // Every live edge between two free vertices, once: in a consistently oriented
            // manifold each interior edge is run once each way, so take the lower -> higher run.
            edges.clear();
            for (std::size_t t = 0; t < tris_.size(); ++t) {
                if (!tri_alive_[t]) continue;
                const Triangle& tri = tris_[t];
                for (int k = 0; k < 3; ++k) {
                    const std::uint32_t a = tri[k], b = tri[(k + 1) % 3];
                    if (a < b && !locked_[a] && !locked_[b]) edges.push_back({a, b});
                }
            }
            if (edges.empty()) break;
            CostEdges(edges, threads, &costs);
            // A non-negative float orders like its bit pattern; the index breaks ties.
            order.resize(edges.size());
            for (std::size_t e = 0; e < edges.size(); ++e) {
                std::uint32_t bits;
                std::memcpy(&bits, &costs[e], 4);
                order[e] = (static_cast<std::uint64_t>(bits) << 32) | e;
            }
            std::sort(order.begin(), order.end());
            const std::uint64_t goal = (alive - target_triangles + 1) / 2;
            const float limit = limit_cost && goal < order.size()
                                    ? 1.5f * costs[order[goal] & 0xffffffffu]
                                    : std::numeric_limits<float>::max();
            // Cheapest first; an edge next to a collapse made earlier in this pass waits for the
            // next pass, when its cost is computed again.
            std::fill(touched.begin(), touched.end(), std::uint8_t{0});
            std::uint64_t collapsed = 0;
            for (const std::uint64_t key : order) {
                if (alive <= target_triangles) break;
                const std::size_t e = key & 0xffffffffu;
                if (costs[e] > limit) break;
                const std::uint32_t u = edges[e][0], v = edges[e][1];
                if (touched[u] || touched[v]) continue;
                V3 target;
                Evaluate(u, v, &target);
                if (!CanCollapse(u, v, target)) continue;
                alive -= Collapse(u, v, target);
                touched[u] = touched[v] = 1;
                ++collapsed;
            }
            // A pass that made little progress under the cost limit (its cheap edges were
            // refused) runs the next one without it; nothing left to collapse ends the work.
            if (collapsed == 0 && !limit_cost) break;
            limit_cost = collapsed * 8 >= goal;
            if (++passes >= kMaxPasses) break;
        }
        // Write back.
        std::size_t out = 0;
        for (std::size_t t = 0; t < tris_.size(); ++t) {
            if (tri_alive_[t]) mesh_->triangles[out++] = tris_[t];
        }
        mesh_->triangles.resize(out);
        for (std::size_t v = 0; v < pos_.size(); ++v) {
            mesh_->positions[v] = {static_cast<float>(pos_[v].x), static_cast<float>(pos_[v].y),
                                   static_cast<float>(pos_[v].z)};
        }
        mesh_->normals.clear();
        detail::DropUnusedVertices(mesh_);
        ComputeNormals(mesh_);
    }

  private:
    void CostEdges(const std::vector<std::array<std::uint32_t, 2>>& edges, int threads,
                   std::vector<float>* costs) const {
        costs->resize(edges.size());
        auto range = [&](std::size_t begin, std::size_t end) {
            V3 target;
            for (std::size_t e = begin; e < end; ++e) {
                const double c = Evaluate(edges[e][0], edges[e][1], &target);
                // Non-negative and finite, so that the bit pattern orders like the value.
                (*costs)[e] = c < 3e38 ? static_cast<float>(c) : 3e38f;
            }
        };
        const std::size_t n = edges.size();
        const std::size_t workers = std::min<std::size_t>(std::max(1, threads), n / 65536 + 1);
        std::vector<std::thread> pool;
        const std::size_t chunk = (n + workers - 1) / workers;
        for (std::size_t t = 1; t < workers; ++t) {
            pool.emplace_back(range, std::min(n, t * chunk), std::min(n, (t + 1) * chunk));
        }
        range(0, std::min(n, chunk));
        for (auto& th : pool) th.join();
    }

    // Cost and position of collapsing edge (u, v).
    double Evaluate(std::uint32_t u, std::uint32_t v, V3* target) const {
        Quadric q = quadric_[u];
        q += quadric_[v];
        const V3 a = pos_[u], b = pos_[v];
        const V3 mid = 0.5 * (a + b);
        const V3 d = b - a;
        const double len2 = Dot(d, d);
        V3 best = mid;
        double cost = q.Eval(mid);
        V3 opt;
        if (q.Optimum(&opt)) {
            const V3 off = opt - mid;
            // Far from the edge the quadric is flat in some direction: not a good place.
            if (Dot(off, off) <= len2) {
                best = opt;
                cost = q.Eval(opt);
            }
        }
        if (best.x == mid.x && best.y == mid.y && best.z == mid.z) {
            const double ca = q.Eval(a), cb = q.Eval(b);
            if (ca < cost) {
                cost = ca;
                best = a;
            }
            if (cb < cost) {
                cost = cb;
                best = b;
            }
        }
        *target = best;
        return std::max(0.0, cost);
    }

    // Live triangles of v: a collapse takes dead triangles out of every list at once.
    const std::vector<std::uint32_t>& Live(std::uint32_t v) const { return vt_[v]; }

    static void Erase(std::vector<std::uint32_t>* list, std::uint32_t t) {
        auto it = std::find(list->begin(), list->end(), t);
        if (it != list->end()) list->erase(it);
    }

    void Neighbours(std::uint32_t v, std::vector<std::uint32_t>* out) {
        out->clear();
        for (std::uint32_t t : Live(v)) {
            for (std::uint32_t w : tris_[t]) {
                if (w != v) out->push_back(w);
            }
        }
        std::sort(out->begin(), out->end());
        out->erase(std::unique(out->begin(), out->end()), out->end());
    }

    static bool Has(const Triangle& t, std::uint32_t v) {
        return t[0] == v || t[1] == v || t[2] == v;
    }

    bool CanCollapse(std::uint32_t u, std::uint32_t v, const V3& p) {
        std::uint32_t opposite[2];
        int shared = 0;
        for (std::uint32_t t : Live(u)) {
            if (!Has(tris_[t], v)) continue;
            if (shared == 2) return false;  // more than two triangles on the edge
            const Triangle& tri = tris_[t];
            opposite[shared++] = tri[0] != u && tri[0] != v   ? tri[0]
                                 : tri[1] != u && tri[1] != v ? tri[1]
                                                              : tri[2];
        }
        if (shared != 2 || opposite[0] == opposite[1]) return false;
        // Link condition: the ends share exactly the two opposite vertices.
        Neighbours(u, &nbr_u_);
        Neighbours(v, &nbr_v_);
        common_.clear();
        std::set_intersection(nbr_u_.begin(), nbr_u_.end(), nbr_v_.begin(), nbr_v_.end(),
                              std::back_inserter(common_));
        if (common_.size() != 2) return false;
        for (std::uint32_t w : opposite) {
            if (Live(w).size() <= 3) return false;
        }
        // No triangle that survives may flip, turn too far or collapse to a line.
        for (std::uint32_t end : {u, v}) {
            const std::uint32_t other = end == u ? v : u;
            for (std::uint32_t t : Live(end)) {
                const Triangle& tri = tris_[t];
                if (Has(tri, other)) continue;
                V3 q[3], r[3];
                for (int k = 0; k < 3; ++k) {
                    q[k] = pos_[tri[k]];
                    r[k] = tri[k] == end ? p : q[k];
                }
                const V3 n0 = Cross(q[1] - q[0], q[2] - q[0]);
                const V3 e1 = r[1] - r[0], e2 = r[2] - r[0];
                const V3 n1 = Cross(e1, e2);
                const double l0 = std::sqrt(Dot(n0, n0)), l1 = std::sqrt(Dot(n1, n1));
                const double scale = Dot(e1, e1) + Dot(e2, e2);
                if (!(l1 > 1e-10 * scale)) return false;
                if (l0 > 0 && Dot(n0, n1) < kMinCosine * l0 * l1) return false;
            }
        }
        return true;
    }

    // Moves u to p, removes v; returns the number of triangles removed.
    std::uint64_t Collapse(std::uint32_t u, std::uint32_t v, const V3& p) {
        std::uint64_t removed = 0;
        for (std::uint32_t t : vt_[v]) {
            Triangle& tri = tris_[t];
            if (Has(tri, u)) {
                tri_alive_[t] = 0;
                ++removed;
                for (std::uint32_t w : tri) {
                    if (w != v) Erase(&vt_[w], t);
                }
                continue;
            }
            for (std::uint32_t& w : tri) {
                if (w == v) w = u;
            }
            vt_[u].push_back(t);
        }
        std::vector<std::uint32_t>().swap(vt_[v]);
        vert_alive_[v] = 0;
        pos_[u] = p;
        quadric_[u] += quadric_[v];
        return removed;
    }

    Mesh* mesh_;
    std::vector<V3> pos_;
    std::vector<Triangle> tris_;
    std::vector<std::uint8_t> tri_alive_, vert_alive_, locked_;
    std::vector<Quadric> quadric_;
    std::vector<std::vector<std::uint32_t>> vt_;
    std::vector<std::uint32_t> nbr_u_, nbr_v_, common_;
};

}  // namespace

void ValidateDecimateOptions(const DecimateOptions& options) {
    if (options.threads < 1 || options.threads > 256) {
        Fail(ErrorCode::kInvalidArgument, "mesh decimation: threads must be between 1 and 256.");
    }
    if (options.target_triangles < 4) {
        Fail(ErrorCode::kInvalidArgument,
             "mesh decimation: the target must be at least 4 triangles (got " +
                 std::to_string(options.target_triangles) + ").");
    }
}

void Decimate(Mesh* mesh, const DecimateOptions& options) {
    ValidateDecimateOptions(options);
    if (mesh->triangles.size() <= options.target_triangles) {
        ComputeNormals(mesh);
        return;
    }
    if (mesh->triangles.size() > (std::uint64_t{1} << 31)) {
        Fail(ErrorCode::kResourceExhausted,
             "mesh decimation: more than 2^31 triangles; crop or decimate in parts.");
    }
    const std::size_t nv = mesh->positions.size();
    for (const Triangle& t : mesh->triangles) {
        if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
            Fail(ErrorCode::kInvalidArgument, "mesh: a triangle refers to a missing vertex.");
        }
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
            Fail(ErrorCode::kInvalidArgument,
                 "mesh decimation: a triangle repeats a vertex; the mesh is degenerate.");
        }
    }
    Decimator decimator(mesh);
    decimator.Run(options.target_triangles, options.threads);
}

}  // namespace surlens::mesh
