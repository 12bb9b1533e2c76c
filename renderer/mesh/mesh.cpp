// Mesh topology, normals, statistics and connected components.
#include "renderer/mesh/mesh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "renderer/error.h"
#include "renderer/mesh/topology.h"

namespace surlens::mesh {

namespace detail {

namespace {
void CheckIndices(const Mesh& mesh) {
    const std::size_t n = mesh.positions.size();
    for (const Triangle& t : mesh.triangles) {
        if (t[0] >= n || t[1] >= n || t[2] >= n) {
            Fail(ErrorCode::kInvalidArgument, "mesh: a triangle refers to a missing vertex.");
        }
    }
}
}  // namespace

EdgeTable BuildEdgeTable(const Mesh& mesh) {
    CheckIndices(mesh);
    const std::size_t nv = mesh.positions.size();
    EdgeTable table;
    table.offsets.assign(nv + 1, 0);
    for (const Triangle& t : mesh.triangles) {
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[e], b = t[(e + 1) % 3];
            ++table.offsets[std::min(a, b) + 1];
        }
    }
    for (std::size_t v = 0; v < nv; ++v) table.offsets[v + 1] += table.offsets[v];
    table.entries.resize(table.offsets[nv]);
    std::vector<std::uint64_t> fill(table.offsets.begin(), table.offsets.end() - 1);
    for (const Triangle& t : mesh.triangles) {
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[e], b = t[(e + 1) % 3];
            const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);
            table.entries[fill[lo]++] = (static_cast<std::uint64_t>(hi) << 1) | (a < b ? 1u : 0u);
        }
    }
    for (std::size_t v = 0; v < nv; ++v) {
        std::sort(table.entries.begin() + static_cast<std::ptrdiff_t>(table.offsets[v]),
                  table.entries.begin() + static_cast<std::ptrdiff_t>(table.offsets[v + 1]));
    }
    return table;
}

Adjacency BuildAdjacency(const Mesh& mesh, const EdgeTable& edges) {
    const std::size_t nv = mesh.positions.size();
    Adjacency adj;
    adj.offsets.assign(nv + 1, 0);
    auto for_each_edge = [&](auto&& fn) {
        for (std::size_t a = 0; a < nv; ++a) {
            std::uint64_t prev = std::numeric_limits<std::uint64_t>::max();
            for (std::uint64_t n = edges.offsets[a]; n < edges.offsets[a + 1]; ++n) {
                const std::uint64_t b = edges.entries[n] >> 1;
                if (b == prev) continue;
                prev = b;
                fn(static_cast<std::uint32_t>(a), static_cast<std::uint32_t>(b));
            }
        }
    };
    for_each_edge([&](std::uint32_t a, std::uint32_t b) {
        ++adj.offsets[a + 1];
        ++adj.offsets[b + 1];
    });
    for (std::size_t v = 0; v < nv; ++v) adj.offsets[v + 1] += adj.offsets[v];
    adj.list.resize(adj.offsets[nv]);
    std::vector<std::uint64_t> fill(adj.offsets.begin(), adj.offsets.end() - 1);
    for_each_edge([&](std::uint32_t a, std::uint32_t b) {
        adj.list[fill[a]++] = b;
        adj.list[fill[b]++] = a;
    });
    for (std::size_t v = 0; v < nv; ++v) {
        std::sort(adj.list.begin() + static_cast<std::ptrdiff_t>(adj.offsets[v]),
                  adj.list.begin() + static_cast<std::ptrdiff_t>(adj.offsets[v + 1]));
    }
    return adj;
}

std::vector<std::uint8_t> BoundaryVertices(const Mesh& mesh, const EdgeTable& edges) {
    const std::size_t nv = mesh.positions.size();
    std::vector<std::uint8_t> boundary(nv, 0);
    for (std::size_t a = 0; a < nv; ++a) {
        const std::uint64_t end = edges.offsets[a + 1];
        for (std::uint64_t n = edges.offsets[a]; n < end;) {
            const std::uint64_t b = edges.entries[n] >> 1;
            std::uint64_t m = n;
            while (m < end && (edges.entries[m] >> 1) == b) ++m;
            if (m - n == 1) {
                boundary[a] = 1;
                boundary[b] = 1;
            }
            n = m;
        }
    }
    return boundary;
}

void DropUnusedVertices(Mesh* mesh) {
    CheckIndices(*mesh);
    const std::size_t nv = mesh->positions.size();
    constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
    std::vector<std::uint32_t> map(nv, kNone);
    for (const Triangle& t : mesh->triangles) {
        for (std::uint32_t v : t) map[v] = 0;
    }
    std::uint32_t next = 0;
    const bool has_normals = mesh->normals.size() == nv;
    for (std::size_t v = 0; v < nv; ++v) {
        if (map[v] == kNone) continue;
        map[v] = next;
        mesh->positions[next] = mesh->positions[v];
        if (has_normals) mesh->normals[next] = mesh->normals[v];
        ++next;
    }
    mesh->positions.resize(next);
    if (has_normals) {
        mesh->normals.resize(next);
    } else {
        mesh->normals.clear();
    }
    for (Triangle& t : mesh->triangles) {
        for (std::uint32_t& v : t) v = map[v];
    }
}

}  // namespace detail

namespace {

struct Vec3d3 {
    double x, y, z;
};
inline Vec3d3 Sub(const Vec3f& a, const Vec3f& b) {
    return {static_cast<double>(a[0]) - b[0], static_cast<double>(a[1]) - b[1],
            static_cast<double>(a[2]) - b[2]};
}
inline Vec3d3 Cross(const Vec3d3& a, const Vec3d3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

// Union-find over vertices; the root of a set is its lowest vertex index.
class DisjointSets {
  public:
    explicit DisjointSets(std::size_t n) : parent_(n) {
        std::iota(parent_.begin(), parent_.end(), std::uint32_t{0});
    }
    std::uint32_t Find(std::uint32_t v) {
        while (parent_[v] != v) {
            parent_[v] = parent_[parent_[v]];
            v = parent_[v];
        }
        return v;
    }
    void Union(std::uint32_t a, std::uint32_t b) {
        a = Find(a);
        b = Find(b);
        if (a == b) return;
        if (a < b) {
            parent_[b] = a;
        } else {
            parent_[a] = b;
        }
    }

  private:
    std::vector<std::uint32_t> parent_;
};

// Component root of every triangle.
std::vector<std::uint32_t> TriangleComponents(const Mesh& mesh) {
    const std::size_t nv = mesh.positions.size();
    for (const Triangle& t : mesh.triangles) {
        if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
            Fail(ErrorCode::kInvalidArgument, "mesh: a triangle refers to a missing vertex.");
        }
    }
    DisjointSets sets(nv);
    for (const Triangle& t : mesh.triangles) {
        sets.Union(t[0], t[1]);
        sets.Union(t[0], t[2]);
    }
    std::vector<std::uint32_t> comp(mesh.triangles.size());
    for (std::size_t n = 0; n < mesh.triangles.size(); ++n)
        comp[n] = sets.Find(mesh.triangles[n][0]);
    return comp;
}

}  // namespace

void ComputeNormals(Mesh* mesh) {
    const std::size_t nv = mesh->positions.size();
    for (const Triangle& t : mesh->triangles) {
        if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
            Fail(ErrorCode::kInvalidArgument, "mesh: a triangle refers to a missing vertex.");
        }
    }
    // Accumulated in place: a vertex sums a handful of face normals, float is plenty.
    mesh->normals.assign(nv, Vec3f{0, 0, 0});
    for (const Triangle& t : mesh->triangles) {
        const Vec3f& p0 = mesh->positions[t[0]];
        // |cross| is twice the area: the sum weights each face normal by its area.
        const Vec3d3 n = Cross(Sub(mesh->positions[t[1]], p0), Sub(mesh->positions[t[2]], p0));
        for (std::uint32_t v : t) {
            Vec3f& acc = mesh->normals[v];
            acc[0] += static_cast<float>(n.x);
            acc[1] += static_cast<float>(n.y);
            acc[2] += static_cast<float>(n.z);
        }
    }
    for (Vec3f& n : mesh->normals) {
        const double x = n[0], y = n[1], z = n[2];
        const double len = std::sqrt(x * x + y * y + z * z);
        if (len > 0 && std::isfinite(len)) {
            n = {static_cast<float>(x / len), static_cast<float>(y / len),
                 static_cast<float>(z / len)};
        } else {
            n = {0, 0, 0};
        }
    }
}

MeshStats ComputeStats(const Mesh& mesh) {
    MeshStats s;
    const detail::EdgeTable edges = detail::BuildEdgeTable(mesh);
    const std::size_t nv = mesh.positions.size();
    s.triangles = mesh.triangles.size();
    std::vector<std::uint8_t> used(nv, 0);
    // Accumulate about the bounding-box centre: keeps the divergence sum well conditioned far from
    // the origin.
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    bool first = true;
    for (const Triangle& t : mesh.triangles) {
        for (std::uint32_t v : t) {
            used[v] = 1;
            for (int a = 0; a < 3; ++a) {
                const double c = mesh.positions[v][a];
                if (first || c < lo[a]) lo[a] = c;
                if (first || c > hi[a]) hi[a] = c;
            }
            first = false;
        }
    }
    for (std::uint8_t u : used) s.vertices += u;
    const double cx = 0.5 * (lo[0] + hi[0]), cy = 0.5 * (lo[1] + hi[1]), cz = 0.5 * (lo[2] + hi[2]);
    double area = 0, volume = 0;
    for (const Triangle& t : mesh.triangles) {
        Vec3d3 p[3];
        for (int k = 0; k < 3; ++k) {
            const Vec3f& q = mesh.positions[t[k]];
            p[k] = {q[0] - cx, q[1] - cy, q[2] - cz};
        }
        const Vec3d3 e1{p[1].x - p[0].x, p[1].y - p[0].y, p[1].z - p[0].z};
        const Vec3d3 e2{p[2].x - p[0].x, p[2].y - p[0].y, p[2].z - p[0].z};
        const Vec3d3 n = Cross(e1, e2);
        const double a2 = std::sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
        area += 0.5 * a2;
        const Vec3d3 c12 = Cross(p[1], p[2]);
        volume += (p[0].x * c12.x + p[0].y * c12.y + p[0].z * c12.z) / 6.0;
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || a2 == 0.0) ++s.degenerate_triangles;
    }
    s.area_mm2 = area;
    s.volume_mm3 = volume;
    for (std::size_t a = 0; a < nv; ++a) {
        const std::uint64_t end = edges.offsets[a + 1];
        for (std::uint64_t n = edges.offsets[a]; n < end;) {
            const std::uint64_t b = edges.entries[n] >> 1;
            std::uint64_t m = n, forward = 0;
            while (m < end && (edges.entries[m] >> 1) == b) forward += edges.entries[m++] & 1;
            const std::uint64_t uses = m - n;
            ++s.edges;
            if (uses == 1) {
                ++s.boundary_edges;
            } else if (uses > 2) {
                ++s.non_manifold_edges;
            } else if (forward != 1) {
                ++s.misoriented_edges;
            }
            n = m;
        }
    }
    return s;
}

std::size_t CountComponents(const Mesh& mesh) {
    std::vector<std::uint32_t> comp = TriangleComponents(mesh);
    std::sort(comp.begin(), comp.end());
    return static_cast<std::size_t>(std::unique(comp.begin(), comp.end()) - comp.begin());
}

void KeepLargestComponent(Mesh* mesh) {
    if (mesh->triangles.empty()) return;
    const std::vector<std::uint32_t> comp = TriangleComponents(*mesh);
    const std::size_t nv = mesh->positions.size();
    std::vector<std::uint64_t> count(nv, 0);
    for (std::uint32_t c : comp) ++count[c];
    // Largest count; ties go to the component met first in triangle order.
    std::uint32_t best = comp[0];
    for (std::uint32_t c : comp) {
        if (count[c] > count[best]) best = c;
    }
    std::size_t out = 0;
    for (std::size_t n = 0; n < mesh->triangles.size(); ++n) {
        if (comp[n] == best) mesh->triangles[out++] = mesh->triangles[n];
    }
    mesh->triangles.resize(out);
    detail::DropUnusedVertices(mesh);
}

}  // namespace surlens::mesh
