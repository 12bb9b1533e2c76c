// Internal helpers shared by the mesh modules: edge tables and vertex adjacency.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "renderer/mesh/mesh.h"

namespace surlens::mesh::detail {

// Every triangle edge, grouped by its lower vertex: for vertex a, entries
// [offsets[a], offsets[a + 1]) hold (other << 1) | forward, sorted, where other > a is the
// edge's higher vertex and forward is 1 when the triangle runs a -> other.
struct EdgeTable {
    std::vector<std::uint64_t> offsets;
    std::vector<std::uint64_t> entries;
};
EdgeTable BuildEdgeTable(const Mesh& mesh);

// Symmetric vertex adjacency in CSR form: the neighbours of v are
// list[offsets[v] .. offsets[v + 1]), ascending.
struct Adjacency {
    std::vector<std::uint64_t> offsets;
    std::vector<std::uint32_t> list;
};
Adjacency BuildAdjacency(const Mesh& mesh, const EdgeTable& edges);

// Vertices on an edge used by only one triangle.
std::vector<std::uint8_t> BoundaryVertices(const Mesh& mesh, const EdgeTable& edges);

// Drops vertices no triangle uses (keeps the order of the rest) and the matching normals.
void DropUnusedVertices(Mesh* mesh);

}  // namespace surlens::mesh::detail
