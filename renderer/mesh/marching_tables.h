// What every isosurface backend shares with the CPU extractor in marching.cpp: the marching-
// tetrahedra case tables, the vertex placement rule, the validation of the options and the last
// step. A backend that uses these produces the same mesh (the same vertices and triangles, possibly
// in another order) as mesh::ExtractIsosurface.
#pragma once

#include "renderer/mesh/mesh.h"

namespace surlens::mesh {

// A vertex never sits closer than this fraction of its edge to a sample, so samples that equal
// the iso-value exactly do not create coincident vertices or zero-area triangles.
inline constexpr double kMinEdgeFraction = 0.01;

// Edges of a tetrahedron (pairs of its vertices 0..3).
inline constexpr int kTetEdges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};

struct TetCase {
    int count = 0;      // 0, 3 (triangle) or 4 (quad, cyclic order)
    int edges[4] = {};  // tet edge indices
};

// The Freudenthal split of a cell into 6 tetrahedra around its (0,0,0)-(1,1,1) diagonal. Cube
// corners are numbered bit 0 x, bit 1 y, bit 2 z; cases[tet][m] has bit v of m set when tet vertex
// v is inside, and is oriented so the right-hand normal points to the outside vertices. A quad
// (count 4) is split along its shorter diagonal: (0,1,2)+(0,2,3) when |q0-q2| <= |q1-q3|, else
// (1,2,3)+(1,3,0); triangles are reversed when the index -> LPS map has a negative determinant.
struct MarchingTables {
    int corners[6][4];
    TetCase cases[6][16];
};
const MarchingTables& GetMarchingTables();

// Validates the volume and options (the errors ExtractIsosurface documents) and returns the
// voxel box to mesh: the crop box, or the whole volume.
CropBox ResolveExtraction(const Volume& volume, const ExtractOptions& options);

// The last step of every backend: an empty surface is an error; computes normals.
void FinishExtraction(const ExtractOptions& options, Mesh* mesh);

}  // namespace surlens::mesh
