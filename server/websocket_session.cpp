#include "server/websocket_session.h"

#include <google/protobuf/util/json_util.h>
#include <linux/sockios.h>
#include <sys/ioctl.h>

#include <boost/asio/post.hpp>
#include <boost/json.hpp>
#include <cstring>
#include <sstream>

#include "renderer/transfer_function.h"
#include "server/frames.h"
#include "server/mesh_job.h"
#include "server/movie_job.h"
#include "server/pacs_service.h"
#include "server/resolve.h"
#include "server/thumbnail.h"
#include "server/volume_ops.h"

namespace surlens::server {

namespace websocket = beast::websocket;
namespace http = beast::http;

namespace {

constexpr std::size_t kMaxQueued = 512;  // messages waiting for a client that stopped reading
constexpr std::size_t kMaxPanes = 16;
constexpr int kMaxLoadsPerSession = 2;
constexpr int kMaxThumbnailsPerSession = 2;
constexpr int kMaxPicksPerSession = 2;
constexpr int kMaxRoisPerSession = 2;
// Movie progress messages: at most one per this many milliseconds (and the last frame's).
constexpr int kMovieProgressMs = 100;

std::string ToJson(const google::protobuf::Message& m) {
    google::protobuf::util::JsonPrintOptions o;
    o.always_print_primitive_fields = true;
    std::string out;
    const auto st = google::protobuf::util::MessageToJsonString(m, &out, o);
    if (!st.ok()) Fail(ErrorCode::kInternal, "JSON encoding failed: " + std::string(st.message()));
    return out;
}

// Enum fields given by name must name a value: the JSON parser, told to ignore unknown fields
// (newer clients), would otherwise drop an unknown name and render with the default. Unknown
// numbers pass here and are refused by CheckEnums (convert.h) with the rest of the request.
void CheckJsonEnums(const boost::json::value& v, const google::protobuf::Descriptor* d,
                    const std::string& path) {
    using google::protobuf::FieldDescriptor;
    if (!v.is_object()) return;
    for (const auto& kv : v.as_object()) {
        const std::string key(kv.key());
        const FieldDescriptor* f = d->FindFieldByName(key);
        for (int i = 0; !f && i < d->field_count(); ++i) {
            if (d->field(i)->json_name() == key) f = d->field(i);
        }
        if (!f) continue;
        // update.scene.settings.mode reads as scene.settings.mode, as gRPC's checks name it.
        const std::string p = path.empty() && f->name() == "update" ? ""
                              : path.empty()                        ? f->name()
                                                                    : path + "." + f->name();
        auto one = [&](const boost::json::value& x) {
            if (f->type() == FieldDescriptor::TYPE_ENUM && x.is_string()) {
                const std::string name(x.as_string());
                if (!f->enum_type()->FindValueByName(name)) {
                    Fail(ErrorCode::kInvalidArgument,
                         p + ": \"" + Excerpt(name, 40) + "\" is not a " + f->enum_type()->name() +
                             "; give one of " + EnumNames(*f->enum_type()) + ".");
                }
            } else if (f->type() == FieldDescriptor::TYPE_MESSAGE) {
                CheckJsonEnums(x, f->message_type(), p);
            }
        };
        if (f->is_repeated() && kv.value().is_array()) {
            for (const auto& x : kv.value().as_array()) one(x);
        } else {
            one(kv.value());
        }
    }
}

}  // namespace

namespace {

// magic, the header's length (u32 LE), the header, the body.
std::string BinaryMessage(const char* magic, const std::string& header, const std::string& body) {
    const auto h = static_cast<std::uint32_t>(header.size());
    std::string out;
    out.reserve(8 + header.size() + body.size());
    out += magic;
    for (int b = 0; b < 4; ++b) out += static_cast<char>((h >> (8 * b)) & 0xff);
    out += header;
    out += body;
    return out;
}

}  // namespace

std::string EncodeFrameMessage(pb::Frame frame) {
    std::string image = std::move(*frame.mutable_image());
    frame.clear_image();
    return BinaryMessage("SLF1", ToJson(frame), image);
}

std::string EncodeMovieMessage(const MovieFile& f, std::uint64_t request_id) {
    return BinaryMessage("SLM1", ToJson(MovieHeader(f, request_id)), f.bytes);
}

std::string ServerMessageJson(const pb::ServerMessage& m) { return ToJson(m); }

template <class Stream>
WebSocketSession<Stream>::WebSocketSession(Stream&& stream, std::shared_ptr<SharedState> state)
    : ws_(std::move(stream)),
      state_(std::move(state)),
      core_(state_->core()),
      hello_deadline_(ws_.get_executor()) {}

template <class Stream>
WebSocketSession<Stream>::~WebSocketSession() {
    End();
}

template <class Stream>
std::shared_ptr<WebSocketSession<Stream>> WebSocketSession<Stream>::Self() {
    return std::static_pointer_cast<WebSocketSession>(shared_from_this());
}

template <class Stream>
void WebSocketSession<Stream>::Run(http::request<http::string_body> req, bool authed,
                                   std::string address) {
    authed_ = authed;
    address_ = std::move(address);
    state_->Join(this);
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.idle_timeout = std::chrono::seconds(120);  // pings keep a quiet browser alive
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "surlens-server"); }));
    ws_.read_message_max(core_.config.max_ws_message_bytes);
    ws_.async_accept(req, beast::bind_front_handler(&WebSocketSession::OnAccept, Self()));
}

template <class Stream>
void WebSocketSession<Stream>::OnAccept(beast::error_code ec) {
    if (ec) return End();
    if (authed_) {
        if (!TakeSlot()) return;
    } else {
        try {
            hello_wait_ = core_.AcquireHelloWait(address_);
        } catch (...) {
            SendError(core_.Count(StatusOf(std::current_exception())));
            CloseWith(websocket::close_code::try_again_later,
                      "too many connections waiting for hello from your address");
            return;
        }
        StartHelloDeadline();
    }
    SendHello();
    DoRead();
}

template <class Stream>
bool WebSocketSession<Stream>::TakeSlot() {
    try {
        slot_ = core_.AcquireSession(address_);
    } catch (...) {
        // Browsers cannot read an HTTP refusal of a WebSocket: say why, then close.
        const ApiStatus s = core_.Count(StatusOf(std::current_exception()));
        SendError(s);
        const bool per_address = s.message.find("per-address") != std::string::npos;
        CloseWith(core_.draining ? websocket::close_code::going_away
                                 : websocket::close_code::try_again_later,
                  core_.draining ? "the daemon is shutting down"
                  : per_address  ? "too many sessions from your address"
                                 : "too many sessions");
        return false;
    }
    return true;
}

template <class Stream>
void WebSocketSession<Stream>::StartHelloDeadline() {
    hello_deadline_.expires_after(
        std::chrono::milliseconds(static_cast<long long>(core_.config.hello_timeout_s * 1000)));
    hello_deadline_.async_wait([self = Self()](beast::error_code ec) {
        if (ec || self->authed_ || self->closing_ || self->ended_) return;
        std::ostringstream why;
        why << "no hello with the token within " << self->core_.config.hello_timeout_s
            << " s of connecting (--hello-timeout-s); reconnect and send {\"hello\": "
               "{\"token\": \"...\"}} first.";
        self->SendError(self->core_.Count({grpc::StatusCode::UNAUTHENTICATED, why.str()}));
        self->CloseWith(websocket::close_code::policy_error, "no hello in time");
    });
}

template <class Stream>
void WebSocketSession<Stream>::DoRead() {
    ws_.async_read(buffer_, beast::bind_front_handler(&WebSocketSession::OnRead, Self()));
}

template <class Stream>
void WebSocketSession<Stream>::OnRead(beast::error_code ec, std::size_t) {
    if (ec) {
        if (ec == websocket::error::message_too_big) core_.metrics.Error("RESOURCE_EXHAUSTED");
        return End();  // closed, timed out, or over read_message_max (Beast sends 1009)
    }
    if (!ws_.got_text()) {
        SendError(core_.Count({grpc::StatusCode::INVALID_ARGUMENT,
                               "binary messages are not accepted; send ClientMessage JSON text."}));
    } else {
        Handle(beast::buffers_to_string(buffer_.data()));
    }
    buffer_.consume(buffer_.size());
    if (!closing_ && !ended_) DoRead();
}

namespace {

// The update id an error about `m` answers (0 for messages that carry none).
std::uint64_t UpdateIdOf(const pb::ClientMessage& m) {
    return m.kind_case() == pb::ClientMessage::kUpdate  ? m.update().update_id()
           : m.kind_case() == pb::ClientMessage::kSlice ? m.slice().update_id()
                                                        : 0;
}

}  // namespace

template <class Stream>
void WebSocketSession<Stream>::Handle(const std::string& text) {
    pb::ClientMessage m;
    if (!Parse(text, &m) || !Admitted(m)) return;
    Dispatch(m);
}

template <class Stream>
bool WebSocketSession<Stream>::Parse(const std::string& text, pb::ClientMessage* m) {
    google::protobuf::util::JsonParseOptions opts;
    opts.ignore_unknown_fields = true;  // newer clients may send fields this daemon ignores
    auto st = google::protobuf::util::JsonStringToMessage(text, m, opts);
    if (!st.ok()) {
        const std::string why = Excerpt(std::string(st.message()), 200);
        SendError(core_.Count({grpc::StatusCode::INVALID_ARGUMENT,
                               "message: not a ClientMessage in proto3 JSON (" + why + ")."}));
        return false;
    }
    boost::system::error_code jec;
    const boost::json::value v = boost::json::parse(text, jec);
    try {
        if (!jec) CheckJsonEnums(v, pb::ClientMessage::descriptor(), "");
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), UpdateIdOf(*m));
        return false;
    }
    return true;
}

template <class Stream>
bool WebSocketSession<Stream>::Admitted(const pb::ClientMessage& m) {
    if (m.kind_case() == pb::ClientMessage::kHello) {
        if (core_.BareTokenOk(m.hello().token())) {
            if (!authed_) {
                authed_ = true;
                hello_deadline_.cancel();
                hello_wait_.Release();
                if (!TakeSlot()) return false;
            }
            SendHello();
        } else {
            SendError(core_.Count({grpc::StatusCode::UNAUTHENTICATED,
                                   "hello: the token is not the daemon's; check the token you "
                                   "were given."}));
            CloseWith(websocket::close_code::policy_error, "bad token");
        }
        return false;
    }
    if (!authed_) {
        SendError(core_.Count({grpc::StatusCode::UNAUTHENTICATED,
                               "this daemon requires a token: send {\"hello\": {\"token\": "
                               "\"...\"}} first."}),
                  UpdateIdOf(m));
        return false;
    }
    return true;
}

template <class Stream>
void WebSocketSession<Stream>::Dispatch(pb::ClientMessage& m) {
    switch (m.kind_case()) {
        case pb::ClientMessage::kUpdate:
            Update(m.mutable_update());
            return;
        case pb::ClientMessage::kSlice:
            Slice(m.mutable_slice());
            return;
        case pb::ClientMessage::kListVolumes:
            ListVolumes();
            return;
        case pb::ClientMessage::kGetVolume:
            GetVolume(m.get_volume().id());
            return;
        case pb::ClientMessage::kLoadVolume:
            LoadVolume(m.load_volume());
            return;
        case pb::ClientMessage::kListSeries:
            StartJob("listSeries",
                     [req = m.list_series()](DaemonContext& core, const JobPost& post) {
                         pb::ServerMessage out;
                         ListSeriesInDataRoot(core, req, out.mutable_series());
                         post(std::move(out), true);
                     });
            return;
        case pb::ClientMessage::kProbe:
            Probe(m.probe());
            return;
        case pb::ClientMessage::kPick:
            Pick(m.pick());
            return;
        case pb::ClientMessage::kRoiStats:
            RoiStats(m.roi_stats());
            return;
        case pb::ClientMessage::kExportMovie:
            ExportMovie(m.export_movie());
            return;
        case pb::ClientMessage::kCancelMovie:
            // The job stops before its next frame and answers with a CANCELLED error.
            if (movie_cancel_ && (m.cancel_movie().request_id() == 0 ||
                                  m.cancel_movie().request_id() == movie_request_)) {
                movie_cancel_->store(true);
            }
            return;
        case pb::ClientMessage::kSearchStudies:
            StartJob("searchStudies",
                     [req = m.search_studies()](DaemonContext& core, const JobPost& post) {
                         pb::ServerMessage out;
                         *out.mutable_study_results() = SearchStudies(core, req);
                         post(std::move(out), true);
                     });
            return;
        case pb::ClientMessage::kSearchSeries:
            StartJob("searchSeries",
                     [req = m.search_series()](DaemonContext& core, const JobPost& post) {
                         pb::ServerMessage out;
                         *out.mutable_series_results() = SearchSeries(core, req);
                         post(std::move(out), true);
                     });
            return;
        case pb::ClientMessage::kThumbnail:
            ThumbnailJob(m.thumbnail());
            return;
        case pb::ClientMessage::kPing: {
            // Answered at once on this strand, whatever the render workers are doing.
            pb::ServerMessage pong;
            pong.mutable_pong();
            Enqueue(Out{ServerMessageJson(pong), false, "", false});
            return;
        }
        default:
            SendError(core_.Count({grpc::StatusCode::INVALID_ARGUMENT,
                                   "message: empty; send one of hello, update, slice, "
                                   "listVolumes, getVolume, loadVolume, listSeries, "
                                   "searchStudies, searchSeries, thumbnail, ping, probe, pick, "
                                   "roiStats, exportMovie, cancelMovie."}));
            return;
    }
}

template <class Stream>
void WebSocketSession<Stream>::Update(pb::SceneUpdate* update) {
    const std::uint64_t id = update->update_id();
    try {
        CheckScene(update->scene(), core_.store, core_.limits);
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), id);
        return;
    }
    ViewRequest r;
    r.update_id = id;
    r.scene = std::make_shared<const pb::Scene>(std::move(*update->mutable_scene()));
    SchedulerFor("3d", true)->Update(std::move(r));
}

template <class Stream>
void WebSocketSession<Stream>::Slice(pb::SliceRequest* slice) {
    const std::uint64_t id = slice->update_id();
    std::shared_ptr<ViewScheduler> view;
    try {
        CheckSlice(*slice, core_.store, core_.limits);
        view = SchedulerFor(SlicePaneName(*slice), true);
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), id);
        return;
    }
    ViewRequest r;
    r.update_id = id;
    r.slice = std::make_shared<const pb::SliceRequest>(std::move(*slice));
    view->Update(std::move(r));
}

template <class Stream>
void WebSocketSession<Stream>::ListVolumes() {
    pb::ServerMessage out;
    out.mutable_volumes();  // set even when the store is empty: {"volumes": {}}
    for (const auto& e : core_.store.List()) {
        ToProto(*e, false, out.mutable_volumes()->add_volumes());
    }
    for (auto& w : core_.store.Notices()) out.mutable_volumes()->add_warnings(std::move(w));
    SendMessage(out);
}

template <class Stream>
void WebSocketSession<Stream>::GetVolume(const std::string& id) {
    try {
        pb::ServerMessage out;
        ToProto(*core_.store.Info(id), true, out.mutable_volume());
        SendMessage(out);
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())));
    }
}

template <class Stream>
void WebSocketSession<Stream>::LoadVolume(const pb::LoadVolumeRequest& req) {
    StartJob("loadVolume", [req](DaemonContext& core, const JobPost& post) {
        auto entry = LoadRequested(
            core, req,
            [&post](double f, const char* stage) {
                if (std::string(stage) == "done") return;
                pb::ServerMessage p;
                p.mutable_progress()->set_fraction(f);
                p.mutable_progress()->set_stage(stage);
                post(std::move(p), false);
            },
            [&post](pb::LoadProgress&& preview) {
                pb::ServerMessage p;
                *p.mutable_progress() = std::move(preview);
                post(std::move(p), false);
            });
        pb::ServerMessage done;
        done.mutable_progress()->set_fraction(1.0);
        done.mutable_progress()->set_stage("done");
        ToProto(*entry, false, done.mutable_progress()->mutable_volume());
        post(std::move(done), false);
        pb::ServerMessage info;
        ToProto(*entry, true, info.mutable_volume());
        post(std::move(info), true);
    });
}

template <class Stream>
std::shared_ptr<ViewScheduler> WebSocketSession<Stream>::SchedulerFor(const std::string& pane,
                                                                      bool create) {
    auto it = views_.find(pane);
    if (it != views_.end()) return it->second;
    if (!create) return nullptr;
    if (views_.size() >= kMaxPanes) {
        Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
               "slice.pane: at most " + std::to_string(kMaxPanes) + " panes per session.");
    }
    std::weak_ptr<WsSessionBase> weak = weak_from_this();
    auto executor = ws_.get_executor();
    ViewScheduler::Hooks hooks;
    hooks.deliver = [weak, executor, pane](pb::Frame&& f) {
        auto base = weak.lock();
        if (!base) return;
        auto self = std::static_pointer_cast<WebSocketSession>(base);
        f.set_sequence(++self->sequence_);
        Out out;
        out.replaceable = f.format() != pb::IMAGE_FORMAT_H264;
        out.data = EncodeFrameMessage(std::move(f));  // on the render worker, not the strand
        out.binary = true;
        out.pane = pane;
        out.done_hook = true;
        net::post(executor,
                  [self, out = std::move(out)]() mutable { self->Enqueue(std::move(out)); });
    };
    hooks.failed = [weak, executor, pane](const ApiStatus& s, std::uint64_t update_id) {
        auto base = weak.lock();
        if (!base) return;
        auto self = std::static_pointer_cast<WebSocketSession>(base);
        pb::ServerMessage m;
        m.mutable_error()->set_code(StatusCodeName(s.code));
        m.mutable_error()->set_message(BoundedMessage(s.message));
        m.mutable_error()->set_update_id(update_id);
        Out out;
        out.data = ServerMessageJson(m);
        out.pane = pane;
        out.done_hook = true;
        net::post(executor,
                  [self, out = std::move(out)]() mutable { self->Enqueue(std::move(out)); });
    };
    const bool still = pane == "3d";
    auto view = ViewScheduler::Create(core_, ViewScheduler::OptionsFor(core_.config, still),
                                      std::move(hooks));
    views_[pane] = view;
    return view;
}

template <class Stream>
void WebSocketSession<Stream>::ThumbnailJob(const pb::ThumbnailRequest& req) {
    const std::uint64_t id = req.request_id();
    if (thumbnails_running_ >= kMaxThumbnailsPerSession) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "thumbnail: this session already waits for " +
                                   std::to_string(kMaxThumbnailsPerSession) +
                                   " thumbnails; ask for the next when one has come."}),
                  id);
        return;
    }
    StartJob(
        "thumbnail",
        [req, id](DaemonContext& core, const JobPost& post) {
            pb::ServerMessage out;
            try {
                *out.mutable_thumbnail() = MakeThumbnail(core, req);
            } catch (...) {
                // The request id goes with the error, so that the page knows which series failed.
                const ApiStatus s = core.Count(StatusOf(std::current_exception()));
                out.mutable_error()->set_code(StatusCodeName(s.code));
                out.mutable_error()->set_message(BoundedMessage(s.message));
                out.mutable_error()->set_update_id(id);
            }
            post(std::move(out), true);
        },
        true);
}

template <class Stream>
void WebSocketSession<Stream>::StartJob(const char* what,
                                        std::function<void(DaemonContext&, const JobPost&)> job,
                                        bool thumbnail) {
    if (!thumbnail && loads_running_ >= kMaxLoadsPerSession) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               std::string(what) + ": this session already runs " +
                                   std::to_string(kMaxLoadsPerSession) +
                                   " loads or listings; wait for one to finish."}));
        return;
    }
    std::weak_ptr<WsSessionBase> weak = weak_from_this();
    auto executor = ws_.get_executor();
    JobPost post = [weak, executor, thumbnail](pb::ServerMessage m, bool finished) {
        net::post(executor, [weak, m = std::move(m), finished, thumbnail] {
            auto base = weak.lock();
            if (!base) return;
            auto self = std::static_pointer_cast<WebSocketSession>(base);
            if (finished) (thumbnail ? self->thumbnails_running_ : self->loads_running_)--;
            if (m.kind_case() == pb::ServerMessage::kError) {
                self->Enqueue(Out{ServerMessageJson(m), false, "", false});
            } else {
                self->SendMessage(m);
            }
        });
    };
    DaemonContext* core = &core_;
    const bool queued = core_.job_pool.Submit([core, job = std::move(job), post] {
        try {
            job(*core, post);
        } catch (...) {
            const ApiStatus s = core->Count(StatusOf(std::current_exception()));
            pb::ServerMessage m;
            m.mutable_error()->set_code(StatusCodeName(s.code));
            m.mutable_error()->set_message(BoundedMessage(s.message));
            post(std::move(m), true);
        }
    });
    if (!queued) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "the daemon's job queue is full; retry shortly."}));
        return;
    }
    (thumbnail ? thumbnails_running_ : loads_running_)++;
}

// Answered on the strand when the voxels are in memory (they are while a pane shows them), else
// on the job pool, which reads them, so that no network thread waits for a disk.
template <class Stream>
void WebSocketSession<Stream>::Probe(const pb::ProbeRequest& req) {
    try {
        CheckProbe(req, core_.store);
        if (auto volume = core_.store.InMemory(req.volume_id())) {
            pb::ServerMessage out;
            *out.mutable_probe() = ProbeReplyFor(req, *volume);
            SendMessage(out);
            return;
        }
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), req.request_id());
        return;
    }
    DaemonContext* core = &core_;
    RunOnJobPool(req.request_id(), [core, req](pb::ServerMessage* out) {
        *out->mutable_probe() = ProbeReplyFor(req, *core->store.Get(req.volume_id()));
    });
}

template <class Stream>
void WebSocketSession<Stream>::RunOnJobPool(std::uint64_t request_id,
                                            std::function<void(pb::ServerMessage*)> work,
                                            int WebSocketSession::*running) {
    std::weak_ptr<WsSessionBase> weak = weak_from_this();
    auto executor = ws_.get_executor();
    DaemonContext* core = &core_;
    const bool queued =
        core_.job_pool.Submit([core, request_id, work = std::move(work), weak, executor, running] {
            pb::ServerMessage out;
            try {
                work(&out);
            } catch (...) {
                const ApiStatus s = core->Count(StatusOf(std::current_exception()));
                out.Clear();
                out.mutable_error()->set_code(StatusCodeName(s.code));
                out.mutable_error()->set_message(BoundedMessage(s.message));
                out.mutable_error()->set_update_id(request_id);
            }
            net::post(executor, [weak, running, out = std::move(out)] {
                auto base = weak.lock();
                if (!base) return;
                auto self = std::static_pointer_cast<WebSocketSession>(base);
                if (running) --((*self).*running);
                self->SendMessage(out);
            });
        });
    if (!queued) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "the daemon's job queue is full; retry shortly."}),
                  request_id);
        return;
    }
    if (running) ++(this->*running);
}

template <class Stream>
void WebSocketSession<Stream>::RoiStats(const pb::RoiStatsRequest& req) {
    if (rois_running_ >= kMaxRoisPerSession) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "roiStats: this session already has " +
                                   std::to_string(kMaxRoisPerSession) +
                                   " ROIs being measured; wait for an answer."}),
                  req.request_id());
        return;
    }
    try {
        CheckRoiStats(req, core_.store);
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), req.request_id());
        return;
    }
    DaemonContext* core = &core_;
    RunOnJobPool(
        req.request_id(),
        [core, req](pb::ServerMessage* out) {
            *out->mutable_roi_stats() = RoiStatsReplyFor(req, *core->store.Get(req.volume_id()));
        },
        &WebSocketSession::rois_running_);
}

template <class Stream>
void WebSocketSession<Stream>::ExportMovie(const pb::MovieRequest& req) {
    const std::uint64_t id = req.request_id();
    if (movie_cancel_) {
        SendError(core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                               "exportMovie: this session is already making a movie; wait for "
                               "it, or send cancelMovie."}),
                  id);
        return;
    }
    try {
        CheckMovieRequest(req, core_);
    } catch (...) {
        SendError(core_.Count(StatusOf(std::current_exception())), id);
        return;
    }
    auto cancel = std::make_shared<std::atomic<bool>>(false);
    std::weak_ptr<WsSessionBase> weak = weak_from_this();
    auto executor = ws_.get_executor();
    DaemonContext* core = &core_;
    const bool queued = core_.SubmitMesh([core, req, id, cancel, weak,
                                          executor](DaemonContext::MeshSlot& slot) {
        // Posted to the session's strand; dropped once the session is gone.
        const auto to_session = [weak, executor](std::function<void(WebSocketSession&)> f) {
            net::post(executor, [weak, f = std::move(f)] {
                auto base = weak.lock();
                if (!base) return;
                f(*std::static_pointer_cast<WebSocketSession>(base));
            });
        };
        auto last = Clock::now() - std::chrono::seconds(1);
        std::string movie;
        pb::ServerMessage error;
        try {
            const MovieFile f = RunMovieJob(
                *core, req,
                [&](int done, int frames) {
                    const auto now = Clock::now();
                    if (done < frames && now - last < std::chrono::milliseconds(kMovieProgressMs))
                        return;
                    last = now;
                    pb::ServerMessage p;
                    p.mutable_movie_progress()->set_request_id(id);
                    p.mutable_movie_progress()->set_frames_done(done);
                    p.mutable_movie_progress()->set_frames(frames);
                    to_session([p = std::move(p)](WebSocketSession& s) { s.SendMessage(p); });
                },
                [&cancel] { return cancel->load(); });
            slot.Release();
            movie = EncodeMovieMessage(f, id);
        } catch (...) {
            const ApiStatus s = core->Count(StatusOf(std::current_exception()));
            error.mutable_error()->set_code(StatusCodeName(s.code));
            error.mutable_error()->set_message(BoundedMessage(s.message));
            error.mutable_error()->set_update_id(id);
        }
        to_session([movie = std::move(movie), error = std::move(error)](WebSocketSession& s) {
            s.movie_cancel_.reset();
            if (error.has_error()) {
                s.SendMessage(error);
            } else {
                s.Enqueue(Out{movie, true, "movie", false});
            }
        });
    });
    if (!queued) {
        SendError(core_.Count(MeshRefusal(core_)), id);
        return;
    }
    movie_cancel_ = std::move(cancel);
    movie_request_ = id;
}

template <class Stream>
void WebSocketSession<Stream>::Pick(const pb::PickRequest& req) {
    if (picks_running_ >= kMaxPicksPerSession) {
        SendError(
            core_.Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                         "pick: this session already has " + std::to_string(kMaxPicksPerSession) +
                             " picks running; wait for an answer."}),
            req.request_id());
        return;
    }
    DaemonContext* core = &core_;
    RunOnJobPool(
        req.request_id(),
        [core, req](pb::ServerMessage* out) { *out->mutable_pick() = PickScene(*core, req); },
        &WebSocketSession::picks_running_);
}

template <class Stream>
void WebSocketSession<Stream>::SendMessage(const pb::ServerMessage& m) {
    Enqueue(Out{ServerMessageJson(m), false, "", false});
}

template <class Stream>
void WebSocketSession<Stream>::SendError(const ApiStatus& s, std::uint64_t update_id) {
    pb::ServerMessage m;
    m.mutable_error()->set_code(StatusCodeName(s.code));
    m.mutable_error()->set_message(BoundedMessage(s.message));
    m.mutable_error()->set_update_id(update_id);
    SendMessage(m);
}

template <class Stream>
void WebSocketSession<Stream>::SendHello() {
    pb::ServerMessage m;
    pb::ServerHello* h = m.mutable_hello();
    h->set_backend(core_.BackendName());
    h->set_version(SURLENS_VERSION);
    for (const auto& p : PresetNames()) h->add_presets(p);
    h->set_max_width(core_.limits.max_width);
    h->set_max_height(core_.limits.max_height);
    h->set_token_required(core_.TokenRequired());
    h->set_authenticated(authed_);
    h->set_still_delay_ms(core_.config.still_delay_ms);
    if (core_.H264()) h->add_video_codecs("h264");
    SendMessage(m);
}

template <class Stream>
void WebSocketSession<Stream>::Enqueue(Out out) {
    if (ended_ || closing_) return;
    if (out.binary && out.replaceable) {
        // Newest frame per pane: replace one still waiting (never the one being written).
        for (std::size_t i = writing_ ? 1 : 0; i < queue_.size(); ++i) {
            if (queue_[i].binary && queue_[i].replaceable && queue_[i].pane == out.pane) {
                queue_[i].data = std::move(out.data);
                return;
            }
        }
    }
    if (queue_.size() >= kMaxQueued) {
        core_.metrics.Error("RESOURCE_EXHAUSTED");
        closing_ = true;
        close_code_ = websocket::close_code::policy_error;
        close_reason_ = "client not reading";
        queue_.resize(writing_ ? 1 : 0);  // keep only the message being written
        if (!writing_) DoClose();
        return;
    }
    queue_.push_back(std::move(out));
    if (!writing_) DoWrite();
}

template <class Stream>
void WebSocketSession<Stream>::DoWrite() {
    writing_ = true;
    const Out& front = queue_.front();
    ws_.binary(front.binary);
    ws_.async_write(net::buffer(front.data),
                    beast::bind_front_handler(&WebSocketSession::OnWrite, Self()));
}

template <class Stream>
void WebSocketSession<Stream>::OnWrite(beast::error_code ec, std::size_t bytes) {
    writing_ = false;
    if (ec) return End();
    core_.metrics.BytesSent(bytes);
    written_total_ += bytes;
    Out done = std::move(queue_.front());
    queue_.pop_front();
    if (done.done_hook) {
        if (auto view = SchedulerFor(done.pane, false)) {
            // What the socket still holds tells the scheduler how fast this client's link is.
            std::optional<LinkSample> link;
            int queued = 0;
            if (::ioctl(beast::get_lowest_layer(ws_).socket().native_handle(), SIOCOUTQNSD,
                        &queued) == 0 &&
                queued >= 0) {
                link = LinkSample{written_total_, static_cast<std::uint64_t>(queued)};
            }
            view->WriteDone(link);
        }
    }
    if (ended_) return;
    if (!queue_.empty()) {
        DoWrite();
    } else if (closing_) {
        DoClose();
    }
}

template <class Stream>
void WebSocketSession<Stream>::CloseWith(websocket::close_code code, const std::string& reason) {
    if (closing_ || ended_) return;
    closing_ = true;
    close_code_ = code;
    close_reason_ = reason;
    if (!writing_ && queue_.empty()) DoClose();
}

template <class Stream>
void WebSocketSession<Stream>::DoClose() {
    for (auto& [pane, view] : views_) view->Close();
    ws_.async_close(websocket::close_reason(close_code_, close_reason_),
                    [self = Self()](beast::error_code) { self->End(); });
}

template <class Stream>
void WebSocketSession<Stream>::CloseForShutdown() {
    net::post(ws_.get_executor(), [self = Self()] {
        self->CloseWith(websocket::close_code::going_away, "the daemon is shutting down");
    });
}

template <class Stream>
void WebSocketSession<Stream>::NotifyIfAuthenticated(std::shared_ptr<const std::string> json) {
    net::post(ws_.get_executor(), [self = Self(), json = std::move(json)] {
        if (!self->authed_ || self->closing_ || self->ended_) return;
        self->Enqueue(Out{*json, false, "", false});
    });
}

template <class Stream>
void WebSocketSession<Stream>::End() {
    if (ended_) return;
    ended_ = true;
    for (auto& [pane, view] : views_) view->Close();
    if (movie_cancel_) movie_cancel_->store(true);
    hello_deadline_.cancel();
    hello_wait_.Release();
    slot_.Release();
    state_->Leave(this);
}

template class WebSocketSession<PlainStream>;
template class WebSocketSession<TlsStream>;

}  // namespace surlens::server
