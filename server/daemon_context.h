// What every part of the daemon shares: configuration, the volume store, the renderer, the worker
// pools, metrics, admission (authentication, session limit, shutdown) and the Asio context that
// serves HTTP/WebSocket and the schedulers' timers.
#pragma once

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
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

// The key one client address counts under for --max-sessions-per-address: the address in its
// canonical text, IPv4-mapped IPv6 addresses as IPv4 ("::ffff:10.0.0.1" -> "10.0.0.1").
std::string ClientAddressKey(std::string_view ip);

// The render workers of a daemon whose --render-workers is `configured` (0: not given) on this
// backend with this many cores (see DaemonContext::render_workers).
int RenderWorkers(int configured, Backend backend, unsigned cores);

class DaemonContext {
  public:
    // Creates the renderer (throws kUnavailable for an unusable --backend) and the pools; the
    // store is opened by Daemon::Start.
    explicit DaemonContext(Config config);
    DaemonContext(const DaemonContext&) = delete;
    DaemonContext& operator=(const DaemonContext&) = delete;

    const Config config;
    const FrameLimits limits;
    std::vector<std::string> root_problems;  // filled by `roots` (declared first on purpose)
    DataRoots roots;
    VolumeStore store;
    DicomArchive dicom_archive;  // received and retrieved DICOM instances (opened with the store)
    std::string backend_line;    // CreateRenderer's `why`
    // Why streamed views cannot have H.264 frames (server/x264.h: FFmpeg is loaded at start for
    // this); empty when they can.
    const std::string h264_problem;
    bool H264() const { return h264_problem.empty(); }
    std::unique_ptr<Renderer> renderer;
    // --render-workers, or when it is not given the backend's default: 2 on the CPU backend (each
    // frame already renders on every core) and one per core up to 8 on CUDA, where frames mostly
    // wait on the host (plan, encode, copy) and more of them overlap.
    const int render_workers;
    Metrics metrics;

  private:
    // Before io: sessions ending during io's destruction use them.
    std::mutex sessions_mutex_;
    int sessions_ = 0;
    std::map<std::string, int, std::less<>> sessions_by_address_;
    std::map<std::string, int, std::less<>> hello_waits_by_address_;  // AcquireHelloWait
    std::atomic<int> mesh_jobs_{0};  // queued or running on mesh_pool

  public:
    boost::asio::io_context io;
    // Declared last: destroyed (joined) first, while everything their jobs use still exists.
    TaskPool render_pool;  // large frames (LargeFrame) on at most render_workers - 1 workers
    TaskPool job_pool;
    TaskPool mesh_pool;  // meshes only, so that long extractions never hold up loads and uploads

    std::atomic<bool> draining{false};
    // Uploads being received or read (--max-uploads) and their bytes on disk
    // (--max-upload-spool-bytes); kept by volume_service.cpp's UploadReactor.
    std::atomic<int> uploads{0};
    std::atomic<std::uint64_t> upload_spool_bytes{0};

    // Whether a frame of width x height is large (--large-frame-pixels): render_pool keeps
    // workers free of those for small frames.
    bool LargeFrame(std::int64_t width, std::int64_t height) const {
        return width * height > config.large_frame_pixels;
    }

    bool TokenRequired() const { return !config.token.empty(); }
    // True when `authorization` is "Bearer <token>" (constant-time comparison) or no token is set.
    bool TokenOk(std::string_view authorization) const;
    // The same for a bare token (WebSocket hello).
    bool BareTokenOk(std::string_view token) const;

    // UNAVAILABLE while draining; UNAUTHENTICATED without the token.
    ApiStatus Admit(std::string_view authorization) const;

    // Counts an error for /metrics and returns it.
    ApiStatus Count(ApiStatus s);

    // A slot among --max-sessions, of which one client address holds at most
    // --max-sessions-per-address; RESOURCE_EXHAUSTED (or UNAVAILABLE while draining) when full.
    class SessionSlot {
      public:
        SessionSlot() = default;
        SessionSlot(DaemonContext* core, std::string address, bool hello_wait = false)
            : core_(core), address_(std::move(address)), hello_wait_(hello_wait) {}
        SessionSlot(SessionSlot&& o) noexcept
            : core_(o.core_), address_(std::move(o.address_)), hello_wait_(o.hello_wait_) {
            o.core_ = nullptr;
        }
        SessionSlot& operator=(SessionSlot&& o) noexcept;
        SessionSlot(const SessionSlot&) = delete;
        SessionSlot& operator=(const SessionSlot&) = delete;
        ~SessionSlot() { Release(); }
        void Release();
        bool held() const { return core_ != nullptr; }

      private:
        DaemonContext* core_ = nullptr;
        std::string address_;
        bool hello_wait_ = false;  // an AcquireHelloWait place, not a session
    };
    // `address`: the client's IP address without the port ("" when unknown: counted together).
    // Throws ApiError when no slot is free for it.
    SessionSlot AcquireSession(std::string_view address);
    // A place for a WebSocket that waits for its hello (a token is required and was not sent with
    // the handshake): it holds no session slot, only this until the hello or the hello deadline;
    // one address holds at most --max-sessions-per-address of them, so that one client cannot
    // keep a flood of unauthenticated sockets open. Throws RESOURCE_EXHAUSTED when over.
    SessionSlot AcquireHelloWait(std::string_view address);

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
