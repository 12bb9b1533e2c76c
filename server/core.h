// What every part of the daemon shares: configuration, the volume store, the renderer, the worker
// pools, metrics, admission (authentication, session limit, shutdown) and the Asio context that
// serves HTTP/WebSocket and the schedulers' timers.
#pragma once

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <memory>
#include <string>
#include <string_view>

#include "renderer/renderer.h"
#include "server/config.h"
#include "server/convert.h"
#include "server/dicom_archive.h"
#include "server/errors.h"
#include "server/metrics.h"
#include "server/paths.h"
#include "server/task_pool.h"
#include "server/volume_store.h"

namespace surlens::server {

using Clock = std::chrono::steady_clock;

class Core {
  public:
    // Creates the renderer (throws kUnavailable for an unusable --backend) and the pools; the
    // store is opened by Daemon::Start.
    explicit Core(Config config);
    Core(const Core&) = delete;
    Core& operator=(const Core&) = delete;

    const Config config;
    const FrameLimits limits;
    std::vector<std::string> root_problems;  // filled by `roots` (declared first on purpose)
    DataRoots roots;
    VolumeStore store;
    DicomArchive dicom_archive;  // received and retrieved DICOM instances (opened with the store)
    std::string backend_line;    // CreateRenderer's `why`
    std::unique_ptr<Renderer> renderer;
    Metrics metrics;

  private:
    std::atomic<int> sessions_{0};   // before io: sessions ending during io's destruction use it
    std::atomic<int> mesh_jobs_{0};  // queued or running on mesh_pool

  public:
    boost::asio::io_context io;
    // Declared last: destroyed (joined) first, while everything their jobs use still exists.
    TaskPool render_pool;
    TaskPool job_pool;
    TaskPool mesh_pool;  // meshes only, so that long extractions never hold up loads and uploads

    std::atomic<bool> draining{false};

    bool TokenRequired() const { return !config.token.empty(); }
    // True when `authorization` is "Bearer <token>" (constant-time comparison) or no token is set.
    bool TokenOk(std::string_view authorization) const;
    // The same for a bare token (WebSocket hello).
    bool BareTokenOk(std::string_view token) const;

    // UNAVAILABLE while draining; UNAUTHENTICATED without the token.
    ApiStatus Admit(std::string_view authorization) const;

    // Counts an error for /metrics and returns it.
    ApiStatus Count(ApiStatus s);

    // A slot among --max-sessions; RESOURCE_EXHAUSTED (or UNAVAILABLE while draining) when full.
    class SessionSlot {
      public:
        SessionSlot() = default;
        explicit SessionSlot(Core* core) : core_(core) {}
        SessionSlot(SessionSlot&& o) noexcept : core_(o.core_) { o.core_ = nullptr; }
        SessionSlot& operator=(SessionSlot&& o) noexcept;
        SessionSlot(const SessionSlot&) = delete;
        SessionSlot& operator=(const SessionSlot&) = delete;
        ~SessionSlot() { Release(); }
        void Release();
        bool held() const { return core_ != nullptr; }

      private:
        Core* core_ = nullptr;
    };
    // Throws ApiError when no slot is free.
    SessionSlot AcquireSession();

    // One of the mesh_workers + max_mesh_queue places of mesh jobs, held from SubmitMesh until the
    // job releases it (once its mesh is made, before answering) or ends.
    class MeshSlot {
      public:
        explicit MeshSlot(std::atomic<int>* count) : count_(count) {}
        MeshSlot(const MeshSlot&) = delete;
        MeshSlot& operator=(const MeshSlot&) = delete;
        ~MeshSlot() { Release(); }
        void Release() {
            if (count_) --*count_;
            count_ = nullptr;
        }

      private:
        std::atomic<int>* count_;
    };
    // Queues a mesh job (gRPC ExtractMesh, HTTP .../mesh) on mesh_pool unless mesh_workers +
    // max_mesh_queue jobs are already queued or running; false (the job dropped) when busy or
    // draining. `job` must not throw.
    bool SubmitMesh(std::function<void(MeshSlot&)> job);
    int MeshJobs() const { return mesh_jobs_.load(); }

    std::string BackendName() const { return renderer->Name(); }
};

}  // namespace surlens::server
