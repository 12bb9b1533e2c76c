// VolumeService: load (from a data root, with or without progress), upload, list, get, delete.
#include <fstream>
#include <sstream>

#include "server/grpc_util.h"
#include "server/pacs_service.h"
#include "server/random_name.h"
#include "server/services.h"
#include "server/volume_ops.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

// Client stream of file chunks -> a temporary file in the state folder -> the readers -> store.
class UploadReactor final : public grpc::ServerReadReactor<pb::UploadVolumeChunk> {
  public:
    UploadReactor(DaemonContext& core, grpc::CallbackServerContext* ctx, pb::VolumeInfo* resp)
        : core_(core), resp_(resp) {
        const ApiStatus s = AdmitCall(core_, ctx);
        if (!s.ok()) {
            Finish(s.ToGrpc());
            return;
        }
        const int running = ++core_.uploads;
        counted_ = true;
        if (running > core_.config.max_uploads) {
            Fail({grpc::StatusCode::RESOURCE_EXHAUSTED,
                  "upload: the daemon already receives " + std::to_string(running - 1) +
                      " uploads (--max-uploads); retry when one has finished."});
            return;
        }
        StartRead(&chunk_);
    }

    void OnReadDone(bool ok) override {
        if (!ok) {
            EndOfUpload();
            return;
        }
        if (name_.empty()) {
            if (chunk_.file_name().empty()) {
                Fail({grpc::StatusCode::INVALID_ARGUMENT,
                      "upload: the first chunk must carry file_name (its extension picks the "
                      "reader, e.g. scan.nii.gz)."});
                return;
            }
            if (chunk_.file_name().find('\0') != std::string::npos) {
                Fail({grpc::StatusCode::INVALID_ARGUMENT,
                      "upload: file_name holds a NUL byte, which no file name may contain; send "
                      "the name without it."});
                return;
            }
            name_ = Excerpt(chunk_.file_name(), 255);
            path_ = core_.store.TempDir() / (RandomHex() + "-" + SafeFileName(name_));
            out_.open(path_, std::ios::binary | std::ios::trunc);
            if (!out_) {
                Fail({grpc::StatusCode::UNAVAILABLE,
                      "upload: the daemon cannot write to its state folder; tell its operator."});
                return;
            }
        }
        const std::string& data = chunk_.data();
        total_ += data.size();
        if (!head_checked_) {
            head_.append(
                data.substr(0, kUploadHeadBytes - std::min(head_.size(), kUploadHeadBytes)));
            if (head_.size() >= kUploadHeadBytes) {
                head_checked_ = true;
                try {
                    CheckUploadHead(name_, head_);
                } catch (...) {
                    Fail(StatusOf(std::current_exception()));
                    return;
                }
            }
        }
        if (total_ > core_.config.max_volume_bytes) {
            Fail({grpc::StatusCode::RESOURCE_EXHAUSTED,
                  "upload: the file is larger than this daemon's limit of " +
                      std::to_string(core_.config.max_volume_bytes) +
                      " bytes (--max-volume-bytes); upload a smaller volume."});
            return;
        }
        // The spool bound: bytes of every upload on disk at once.
        const std::uint64_t before = core_.upload_spool_bytes.fetch_add(data.size());
        spooled_ += data.size();
        if (before + data.size() > core_.config.max_upload_spool_bytes) {
            Fail({grpc::StatusCode::RESOURCE_EXHAUSTED,
                  "upload: the daemon holds " + std::to_string(before) +
                      " bytes of uploads already and its limit is " +
                      std::to_string(core_.config.max_upload_spool_bytes) +
                      " (--max-upload-spool-bytes); retry when others have finished."});
            return;
        }
        out_.write(data.data(), static_cast<std::streamsize>(data.size()));
        if (!out_) {
            Fail({grpc::StatusCode::RESOURCE_EXHAUSTED,
                  "upload: writing the file failed on the daemon (disk full?)."});
            return;
        }
        StartRead(&chunk_);
    }

    void OnDone() override {
        Cleanup();
        delete this;
    }

  private:
    void EndOfUpload() {
        if (name_.empty()) {
            Fail({grpc::StatusCode::INVALID_ARGUMENT,
                  "upload: no chunks arrived; send file_name and the file's bytes."});
            return;
        }
        out_.close();
        if (!out_) {
            Fail({grpc::StatusCode::RESOURCE_EXHAUSTED,
                  "upload: writing the file failed on the daemon (disk full?)."});
            return;
        }
        if (!head_checked_) {  // shorter than the head: checked with what there is
            try {
                CheckUploadHead(name_, head_);
            } catch (...) {
                Fail(StatusOf(std::current_exception()));
                return;
            }
        }
        const bool queued = core_.job_pool.Submit([this] {
            ApiStatus s;
            try {
                auto entry = LoadUploadedFile(core_, path_, name_);
                ToProto(*entry, false, resp_);
            } catch (...) {
                s = core_.Count(StatusOf(std::current_exception()));
            }
            Cleanup();
            Finish(s.ToGrpc());
        });
        if (!queued) Fail(kJobQueueFull);
    }

    void Fail(const ApiStatus& s) {
        Cleanup();
        Finish(core_.Count(s).ToGrpc());
    }

    void Cleanup() {
        if (counted_) {
            --core_.uploads;
            counted_ = false;
        }
        if (spooled_ > 0) {
            core_.upload_spool_bytes -= spooled_;
            spooled_ = 0;
        }
        if (out_.is_open()) out_.close();
        if (!path_.empty()) {
            std::error_code ec;
            fs::remove(path_, ec);
            path_.clear();
        }
    }

    DaemonContext& core_;
    pb::VolumeInfo* resp_;
    pb::UploadVolumeChunk chunk_;
    std::string name_;
    fs::path path_;
    std::ofstream out_;
    std::uint64_t total_ = 0;
    std::string head_;  // the first kUploadHeadBytes, for CheckUploadHead
    bool head_checked_ = false;
    bool counted_ = false;       // in core_.uploads
    std::uint64_t spooled_ = 0;  // this upload's part of core_.upload_spool_bytes
};

}  // namespace

grpc::ServerUnaryReactor* VolumeServiceImpl::LoadVolume(grpc::CallbackServerContext* ctx,
                                                        const pb::LoadVolumeRequest* req,
                                                        pb::VolumeInfo* resp) {
    return UnaryOnJobPool(core_, ctx, [this, req, resp] {
        auto entry = LoadRequested(core_, *req);
        ToProto(*entry, false, resp);
    });
}

grpc::ServerWriteReactor<pb::LoadProgress>* VolumeServiceImpl::LoadVolumeWithProgress(
    grpc::CallbackServerContext* ctx, const pb::LoadVolumeRequest* req) {
    auto* writer = new QueuedWriter<pb::LoadProgress>(core_);
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        writer->Close(s);
        return writer;
    }
    const bool queued = core_.job_pool.Submit([this, writer, req] {
        ApiStatus status;
        try {
            auto entry = LoadRequested(
                core_, *req,
                [writer](double f, const char* stage) {
                    if (std::string(stage) == "done") return;  // sent below, with the volume
                    pb::LoadProgress p;
                    p.set_fraction(f);
                    p.set_stage(stage);
                    writer->Push(std::move(p));
                },
                [writer](pb::LoadProgress&& p) { writer->Push(std::move(p)); });
            pb::LoadProgress last;
            last.set_fraction(1.0);
            last.set_stage("done");
            ToProto(*entry, false, last.mutable_volume());
            writer->Push(std::move(last));
        } catch (...) {
            status = StatusOf(std::current_exception());
        }
        writer->Close(status);
    });
    if (!queued) writer->Close(kJobQueueFull);
    return writer;
}

grpc::ServerReadReactor<pb::UploadVolumeChunk>* VolumeServiceImpl::UploadVolume(
    grpc::CallbackServerContext* ctx, pb::VolumeInfo* resp) {
    return new UploadReactor(core_, ctx, resp);
}

grpc::ServerUnaryReactor* VolumeServiceImpl::ListVolumes(grpc::CallbackServerContext* ctx,
                                                         const pb::ListVolumesRequest*,
                                                         pb::ListVolumesResponse* resp) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    for (const auto& e : core_.store.List()) ToProto(*e, false, resp->add_volumes());
    for (auto& w : core_.store.Notices()) resp->add_warnings(std::move(w));
    reactor->Finish(grpc::Status::OK);
    return reactor;
}

grpc::ServerUnaryReactor* VolumeServiceImpl::GetVolume(grpc::CallbackServerContext* ctx,
                                                       const pb::GetVolumeRequest* req,
                                                       pb::VolumeInfo* resp) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    try {
        ToProto(*core_.store.Info(req->id()), true, resp);
        reactor->Finish(grpc::Status::OK);
    } catch (...) {
        FinishWithCurrentException(core_, reactor);
    }
    return reactor;
}

grpc::ServerUnaryReactor* VolumeServiceImpl::DeleteVolume(grpc::CallbackServerContext* ctx,
                                                          const pb::DeleteVolumeRequest* req,
                                                          pb::DeleteVolumeResponse*) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    try {
        core_.store.Info(req->id());  // NOT_FOUND naming the id
        core_.store.Remove(req->id());
        std::cerr << "surlens-server: volume " << req->id() << " deleted\n";
        reactor->Finish(grpc::Status::OK);
    } catch (...) {
        FinishWithCurrentException(core_, reactor);
    }
    return reactor;
}

grpc::ServerUnaryReactor* VolumeServiceImpl::ListSeries(grpc::CallbackServerContext* ctx,
                                                        const pb::ListSeriesRequest* req,
                                                        pb::ListSeriesResponse* resp) {
    // Reading every header of a folder is slow: on the job pool, like a load.
    return UnaryOnJobPool(core_, ctx,
                          [this, req, resp] { ListSeriesInDataRoot(core_, *req, resp); });
}

}  // namespace surlens::server
