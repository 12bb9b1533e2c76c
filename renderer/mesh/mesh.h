// Isosurface meshes: extraction from a Volume, cleanup, smoothing, decimation, statistics and
// export (STL, PLY, OBJ). Surgeons plan and print from these surfaces, so every step keeps the
// mesh closed and consistently oriented when it starts that way.
//
// Conventions: positions are patient coordinates (LPS, millimetres); triangles are wound
// counter-clockwise seen from outside (right-hand normal points out of the solid); the solid is
// the set of voxels whose real value (stored * slope + intercept) is >= the iso-value.
// Everything here is deterministic: the same input and options give the same bytes, whatever the
// number of threads.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "renderer/volume.h"

namespace surlens::mesh {

using Vec3f = std::array<float, 3>;
using Triangle = std::array<std::uint32_t, 3>;

struct Mesh {
    std::vector<Vec3f> positions;     // LPS mm
    std::vector<Vec3f> normals;       // unit, outward, one per position (empty until computed)
    std::vector<Triangle> triangles;  // indices into positions, counter-clockwise from outside
};

// Inclusive voxel-index box [lo[0], hi[0]] x [lo[1], hi[1]] x [lo[2], hi[2]].
struct CropBox {
    std::array<std::int64_t, 3> lo{0, 0, 0};
    std::array<std::int64_t, 3> hi{0, 0, 0};
};

struct ExtractOptions {
    double iso_value = 0.0;                     // real units (after slope/intercept)
    std::optional<CropBox> crop;                // unset: the whole volume
    int threads = 2;                            // worker threads (the result does not depend on it)
    std::uint64_t max_triangles = 200'000'000;  // over this: kResourceExhausted
};

// Marching tetrahedra over the Freudenthal (Kuhn) 6-tetrahedron split of every cell, which is
// consistent across cells, so the surface has no cracks and no ambiguous cases. Vertices are
// welded by lattice-edge id, so the mesh is indexed and a closed 2-manifold: voxels outside the
// volume (or the crop box) count as below the iso-value, which closes surfaces at the border half
// a voxel beyond the last voxel centre. Computes normals. Throws kInvalidArgument for an iso-value
// outside the data range, a bad crop box or an empty surface; kResourceExhausted past
// max_triangles.
Mesh ExtractIsosurface(const Volume& volume, const ExtractOptions& options);

// Number of connected components (triangles connected through shared vertices).
std::size_t CountComponents(const Mesh& mesh);
// Keeps the component with the most triangles (ties: the one holding the lowest triangle index);
// drops unused vertices and keeps normals in step.
void KeepLargestComponent(Mesh* mesh);

struct SmoothOptions {
    int passes = 10;      // one pass = a lambda step then a mu step
    double lambda = 0.5;  // > 0
    double mu = -0.53;    // < -lambda: the pair does not shrink the surface
    int threads = 2;
};
// Throws kInvalidArgument naming the bad option (negative passes, lambda <= 0, mu >= -lambda...).
void ValidateSmoothOptions(const SmoothOptions& options);
// Taubin lambda/mu smoothing with uniform (umbrella) weights; boundary vertices stay fixed.
// Recomputes normals.
void TaubinSmooth(Mesh* mesh, const SmoothOptions& options);

struct DecimateOptions {
    std::uint64_t target_triangles = 0;  // >= 4
    int threads = 2;                     // for costing edges (the result does not depend on it)
};
void ValidateDecimateOptions(const DecimateOptions& options);
// Quadric-error-metric edge collapse (Garland & Heckbert), cheapest first in sorted passes, down
// to at most target_triangles (or as close as the checks allow). A collapse is refused when it
// would break manifoldness (link condition, valence-3 neighbours), touch a boundary, or flip or
// crush a triangle, so a closed mesh stays closed. Recomputes normals.
void Decimate(Mesh* mesh, const DecimateOptions& options);

// Area-weighted vertex normals (unit; zero-area neighbourhoods get (0, 0, 0)).
void ComputeNormals(Mesh* mesh);

struct MeshStats {
    std::uint64_t triangles = 0;
    std::uint64_t vertices = 0;  // referenced by at least one triangle
    double area_mm2 = 0.0;
    double volume_mm3 = 0.0;                 // divergence theorem; > 0 for outward orientation
    std::uint64_t edges = 0;                 // distinct undirected edges
    std::uint64_t boundary_edges = 0;        // used by one triangle
    std::uint64_t non_manifold_edges = 0;    // used by three or more triangles
    std::uint64_t misoriented_edges = 0;     // used twice in the same direction
    std::uint64_t degenerate_triangles = 0;  // a repeated index or zero area
    // Closed, manifold and consistently oriented: every edge used exactly twice, once each way.
    bool Watertight() const {
        return triangles > 0 && boundary_edges == 0 && non_manifold_edges == 0 &&
               misoriented_edges == 0;
    }
};
MeshStats ComputeStats(const Mesh& mesh);

enum class MeshFormat { kStl, kPly, kObj };
// By extension (.stl, .ply, .obj, case-insensitive); throws kInvalidArgument otherwise.
MeshFormat FormatForPath(const std::filesystem::path& path);
// Binary STL (facet normals from the geometry), binary little-endian PLY with vertex normals, or
// OBJ with vn. Throws kInvalidArgument if the file cannot be written or the mesh is too large for
// the format.
void WriteMesh(const Mesh& mesh, const std::filesystem::path& path);
void WriteStl(const Mesh& mesh, const std::filesystem::path& path);
void WritePly(const Mesh& mesh, const std::filesystem::path& path);
void WriteObj(const Mesh& mesh, const std::filesystem::path& path);

}  // namespace surlens::mesh
