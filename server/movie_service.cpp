// RenderService.ExportMovie: the shared movie pipeline (movie_job.h) on a long-job worker,
// streaming a progress message per frame, then the MP4 in 1 MiB chunks.
#include "server/grpc_util.h"
#include "server/mesh_job.h"
#include "server/movie_job.h"
#include "server/services.h"

namespace surlens::server {

namespace {

constexpr std::size_t kMovieChunkBytes = 1u << 20;

void PushFile(QueuedWriter<pb::MovieChunk>* w, std::uint64_t request_id, const MovieFile& f) {
    for (std::size_t at = 0; at == 0 || at < f.bytes.size(); at += kMovieChunkBytes) {
        pb::MovieChunk c;
        if (at == 0) {
            c = MovieHeader(f, request_id);
        } else {
            c.set_request_id(request_id);
            c.set_frames_done(f.frames);
            c.set_frames(f.frames);
        }
        c.set_data(f.bytes.substr(at, kMovieChunkBytes));
        w->Push(std::move(c));
    }
}

}  // namespace

grpc::ServerWriteReactor<pb::MovieChunk>* RenderServiceImpl::ExportMovie(
    grpc::CallbackServerContext* ctx, const pb::MovieRequest* req) {
    auto* w = new QueuedWriter<pb::MovieChunk>(core_);
    const ApiStatus admitted = AdmitCall(core_, ctx);
    if (!admitted.ok()) {
        w->Close(admitted);
        return w;
    }
    try {
        CheckMovieRequest(*req, core_);  // no voxels: refused before it takes a slot
    } catch (...) {
        w->Close(StatusOf(std::current_exception()));
        return w;
    }
    // The request lives until the call finishes, which is not before Close.
    const bool queued = core_.SubmitMesh([this, w, req](DaemonContext::MeshSlot& slot) {
        ApiStatus status;
        try {
            const MovieFile f = RunMovieJob(
                core_, *req,
                [w, req](int done, int frames) {
                    pb::MovieChunk c;
                    c.set_request_id(req->request_id());
                    c.set_frames_done(done);
                    c.set_frames(frames);
                    w->Push(std::move(c));
                },
                [w] { return w->Dead(); });
            slot.Release();  // streaming the file back needs no long-job worker
            PushFile(w, req->request_id(), f);
        } catch (...) {
            status = StatusOf(std::current_exception());
        }
        w->Close(status);
    });
    if (!queued) w->Close(MeshRefusal(core_));
    return w;
}

}  // namespace surlens::server
