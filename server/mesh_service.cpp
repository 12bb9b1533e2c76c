// MeshService.ExtractMesh: the shared mesh pipeline (mesh_job.h) on a mesh worker, into a file in
// the state folder's temporary folder, streamed back in 1 MiB chunks (read one at a time, so a
// large mesh never sits in memory twice).
#include <fstream>
#include <optional>

#include "server/grpc_util.h"
#include "server/mesh_job.h"
#include "server/resolve.h"
#include "server/services.h"

namespace surlens::server {

namespace {

constexpr std::size_t kChunkBytes = 1u << 20;

class MeshReactor final : public grpc::ServerWriteReactor<pb::MeshChunk> {
  public:
    MeshReactor(DaemonContext& core, grpc::CallbackServerContext* ctx,
                const pb::ExtractMeshRequest* req)
        : core_(core), ctx_(ctx) {
        const ApiStatus s = AdmitCall(core_, ctx);
        if (!s.ok()) {
            finished_ = true;
            Finish(s.ToGrpc());
            return;
        }
        try {
            CheckMeshRequest(*req, core_.store);  // no voxels: refused before it takes a slot
        } catch (...) {
            finished_ = true;
            Finish(core_.Count(StatusOf(std::current_exception())).ToGrpc());
            return;
        }
        const bool queued =
            core_.SubmitMesh([this, req](DaemonContext::MeshSlot& slot) { Extract(*req, slot); });
        if (!queued) {
            finished_ = true;
            Finish(core_.Count(MeshRefusal(core_)).ToGrpc());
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
    void Extract(const pb::ExtractMeshRequest& req, DaemonContext::MeshSlot& slot) {
        ApiStatus status;
        MeshFile file;
        try {
            file = RunMeshJob(core_, req, MeshApi::kGrpc, [this] {
                std::lock_guard<std::mutex> lock(mutex_);
                return cancelled_;
            });
        } catch (...) {
            status = core_.Count(StatusOf(std::current_exception()));
        }
        slot.Release();  // the mesh is made; streaming it back needs no mesh worker
        // This runs on a mesh worker, not in a gRPC reaction: once Finish is called, OnDone may
        // delete the reactor on another thread, so Finish is called after the lock is released.
        std::optional<ApiStatus> finish;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!status.ok() || cancelled_) {
                finish = cancelled_ ? ApiStatus{grpc::StatusCode::CANCELLED, "cancelled."} : status;
            } else {
                file_ = std::move(file);
                in_.open(file_.path, std::ios::binary);
                if (!in_) {
                    finish = core_.Count({grpc::StatusCode::INTERNAL,
                                          "the mesh file could not be read back on the daemon."});
                } else {
                    first_ = true;
                    if (file_.decimate_floor > 0) {
                        // Sent with the first chunk: decimate_to was not reached (mesh_job.h).
                        ctx_->AddInitialMetadata("x-surlens-decimate-floor",
                                                 std::to_string(file_.decimate_floor));
                    }
                    triangles_ = file_.stats.triangles;
                    area_ = file_.stats.area_mm2;
                    volume_ = file_.stats.volume_mm3;
                    WriteNextLocked();  // the first chunk always writes: no Finish here
                }
            }
            if (finish && finished_) finish.reset();
            if (finish) finished_ = true;
        }
        if (finish) Finish(finish->ToGrpc());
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
        file_.Remove();
    }

    DaemonContext& core_;
    grpc::CallbackServerContext* ctx_;
    std::mutex mutex_;
    pb::MeshChunk chunk_;
    MeshFile file_;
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
