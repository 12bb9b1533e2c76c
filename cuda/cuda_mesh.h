// Isosurface extraction on the GPU: the CPU extractor's marching tetrahedra (renderer/mesh/
// marching_tables.h), run over the volume already resident as a 3-D texture. Internal to cuda/.
#pragma once

#include <cuda_runtime.h>

#include "cuda/cuda_renderer.h"
#include "renderer/mesh/mesh.h"

namespace surlens::cuda {

// Lattices above this many samples (padded crop box) are meshed by the CPU extractor instead:
// vertex and triangle offsets are 32-bit (at most 12 triangles per cell).
constexpr std::uint64_t kMaxGpuMeshSamples = 350'000'000;

// Meshes `box` of `volume`, whose voxels `array` holds at native precision (f64 volumes as f32:
// their vertices can differ from the CPU's in the 7th digit). Same vertices and triangles as
// mesh::ExtractIsosurface up to order: vertices sorted by lattice edge, triangles by cell. Throws
// kResourceExhausted when the GPU memory it needs is not free or past options.max_triangles.
mesh::Mesh ExtractOnDevice(cudaArray_t array, const Volume& volume,
                           const mesh::ExtractOptions& options, const mesh::CropBox& box,
                           GpuMeshTimings* timings);

}  // namespace surlens::cuda
