// The one mesh pipeline behind MeshService.ExtractMesh (gRPC) and POST /api/v1/volumes/{id}/mesh
// (HTTP): the request's checks, the voxels, extraction, largest component, smoothing,
// decimation, statistics and the file, written to the store's temporary folder. Both APIs queue
// it with DaemonContext::SubmitMesh and run it on a mesh worker, never on a gRPC or Asio thread.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "renderer/mesh/mesh.h"
#include "server/daemon_context.h"

namespace surlens::server {

// A mesh file in the store's temporary folder; removed when the MeshFile is destroyed (a reader
// that opened it first may go on reading: the file lives until it is closed).
class MeshFile {
  public:
    MeshFile() = default;
    ~MeshFile() { Remove(); }
    MeshFile(MeshFile&& o) noexcept;
    MeshFile& operator=(MeshFile&& o) noexcept;
    MeshFile(const MeshFile&) = delete;
    MeshFile& operator=(const MeshFile&) = delete;
    void Remove();

    std::filesystem::path path;
    std::uint64_t bytes = 0;  // the file's size
    mesh::MeshStats stats;    // of the mesh written
    mesh::MeshFormat format = mesh::MeshFormat::kStl;
    std::string extension;  // ".stl", ".ply", ".obj"
    double ms = 0;          // the whole job
    // Set when decimate_to was asked for and not reached: the triangles the decimator stopped at.
    // It never breaks the surface's topology, so each closed component keeps at least a
    // tetrahedron's 4 triangles and each handle a few more (the floor); reported to clients as
    // X-SurLens-Decimate-Floor (HTTP) and x-surlens-decimate-floor metadata (gRPC).
    std::uint64_t decimate_floor = 0;
};

enum class MeshApi { kGrpc, kHttp };

// Runs the pipeline on the calling thread (a mesh worker). `cancelled`, when given, is asked
// between the steps (a gRPC client that went away): the job then stops with CANCELLED. Throws
// what the steps throw (surlens::Error, ApiError, std::bad_alloc); counts the job in /metrics.
MeshFile RunMeshJob(DaemonContext& core, const pb::ExtractMeshRequest& req, MeshApi api,
                    const std::function<bool()>& cancelled = {});

// Why DaemonContext::SubmitMesh said no (to a mesh or a movie): UNAVAILABLE while draining,
// RESOURCE_EXHAUSTED when busy.
ApiStatus MeshRefusal(const DaemonContext& core);

// A download name: the volume's name without its file extensions (or its description, or its
// id's first 12 digits), "-iso" and the iso-value, the extension; only [A-Za-z0-9._-], e.g.
// "ch2better-iso40.stl".
std::string MeshFileName(const VolumeEntry& entry, double iso_value, const std::string& extension);
// The volume part of a download's name (meshes, movies): "ch2better".
std::string DownloadStem(const VolumeEntry& entry);

}  // namespace surlens::server
