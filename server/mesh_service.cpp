// MeshService.ExtractMesh: isosurface -> optional cleanup, smoothing, decimation -> a mesh file
// in the state folder's temporary folder -> streamed back in 1 MiB chunks (read one at a time, so
// a large mesh never sits in memory twice).
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>

#include "renderer/mesh/mesh.h"
#include "server/grpc_util.h"
#include "server/services.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kChunkBytes = 1u << 20;

class MeshReactor final : public grpc::ServerWriteReactor<pb::MeshChunk> {
  public:
    MeshReactor(Core& core, grpc::CallbackServerContext* ctx, const pb::ExtractMeshRequest* req)
        : core_(core) {
        const ApiStatus s = AdmitCall(core_, ctx);
        if (!s.ok()) {
            finished_ = true;
            Finish(s.ToGrpc());
            return;
        }
        const bool queued = core_.job_pool.Submit([this, req] { Extract(*req); });
        if (!queued) {
            finished_ = true;
            Finish(core_
                       .Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "the daemon's job queue is full (loads, uploads, meshes); retry "
                               "shortly."})
                       .ToGrpc());
        }
    }

    void OnWriteDone(bool ok) override {
        std::lock_guard<std::mutex> lock(mutex_);
        if (ok) core_.metrics.BytesSent(chunk_.ByteSizeLong());
        if (!ok || cancelled_) {
            FinishLocked({grpc::StatusCode::CANCELLED, "the client went away."});
            return;
        }
        WriteNextLocked();
    }

    void OnCancel() override {
        std::lock_guard<std::mutex> lock(mutex_);
        cancelled_ = true;
        // While extracting, the job finishes the call when it ends; while writing, OnWriteDone.
    }

    void OnDone() override {
        Cleanup();
        delete this;
    }

  private:
    void Extract(const pb::ExtractMeshRequest& req) {
        ApiStatus status;
        std::uint64_t triangles = 0;
        double area = 0, volume = 0;
        try {
            MeshJob job = MeshFromProto(req, core_.store);
            mesh::Mesh m = mesh::ExtractIsosurface(*job.volume, job.extract);
            if (job.largest_component) mesh::KeepLargestComponent(&m);
            if (job.smooth_passes > 0) {
                mesh::SmoothOptions so;
                so.passes = job.smooth_passes;
                mesh::TaubinSmooth(&m, so);
            }
            if (job.decimate_to > 0 && job.decimate_to < m.triangles.size()) {
                mesh::DecimateOptions d;
                d.target_triangles = job.decimate_to;
                mesh::Decimate(&m, d);
            }
            const mesh::MeshStats st = mesh::ComputeStats(m);
            triangles = st.triangles;
            area = st.area_mm2;
            volume = st.volume_mm3;
            std::ostringstream name;
            name << std::hex << std::random_device{}() << std::random_device{}();
            path_ = core_.store.TempDir() / ("mesh-" + name.str() + job.extension);
            mesh::WriteMesh(m, path_);
            std::cerr << "surlens-server: mesh of volume " << req.volume_id() << ": " << triangles
                      << " triangles\n";
        } catch (...) {
            status = core_.Count(StatusOf(std::current_exception()));
        }
        std::lock_guard<std::mutex> lock(mutex_);
        if (!status.ok() || cancelled_) {
            FinishLocked(cancelled_ ? ApiStatus{grpc::StatusCode::CANCELLED, "cancelled."}
                                    : status);
            return;
        }
        in_.open(path_, std::ios::binary);
        if (!in_) {
            FinishLocked(core_.Count({grpc::StatusCode::INTERNAL,
                                      "the mesh file could not be read back on the daemon."}));
            return;
        }
        first_ = true;
        triangles_ = triangles;
        area_ = area;
        volume_ = volume;
        WriteNextLocked();
    }

    void WriteNextLocked() {
        std::string buf(kChunkBytes, '\0');
        in_.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        const auto n = static_cast<std::size_t>(in_.gcount());
        if (n == 0 && !first_) {
            FinishLocked({});
            return;
        }
        buf.resize(n);
        chunk_.Clear();
        chunk_.set_data(std::move(buf));
        if (first_) {
            chunk_.set_triangles(triangles_);
            chunk_.set_area_mm2(area_);
            chunk_.set_volume_mm3(volume_);
            first_ = false;
        }
        StartWrite(&chunk_);
    }

    void FinishLocked(const ApiStatus& s) {
        if (finished_) return;
        finished_ = true;
        Finish(s.ToGrpc());
    }

    void Cleanup() {
        if (in_.is_open()) in_.close();
        if (!path_.empty()) {
            std::error_code ec;
            fs::remove(path_, ec);
        }
    }

    Core& core_;
    std::mutex mutex_;
    pb::MeshChunk chunk_;
    fs::path path_;
    std::ifstream in_;
    bool first_ = true, cancelled_ = false, finished_ = false;
    std::uint64_t triangles_ = 0;
    double area_ = 0, volume_ = 0;
};

}  // namespace

grpc::ServerWriteReactor<pb::MeshChunk>* MeshServiceImpl::ExtractMesh(
    grpc::CallbackServerContext* ctx, const pb::ExtractMeshRequest* req) {
    return new MeshReactor(core_, ctx, req);
}

}  // namespace surlens::server
