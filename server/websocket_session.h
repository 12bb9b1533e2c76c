// One interactive browser session on /ws (docs/PROTOCOL.md): ClientMessage JSON in, ServerMessage
// JSON, "SLF1" binary frames and "SLM1" binary movies out. The 3-D view and every slice pane have
// their own ViewScheduler (latest wins, one frame in flight each); the write queue holds text
// replies in order and at most one frame per pane, and a client that stops reading is disconnected
// rather than buffered for.
#pragma once

#include <atomic>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <string>

#include "server/listener.h"
#include "server/view_scheduler.h"

namespace surlens::server {

// The binary frame message: "SLF1", header length (u32 LE), Frame JSON without image, image.
std::string EncodeFrameMessage(pb::Frame frame);
struct MovieFile;
// The binary movie message: "SLM1", header length (u32 LE), MovieChunk JSON without data, the
// MP4 file.
std::string EncodeMovieMessage(const MovieFile& movie, std::uint64_t request_id);
// ServerMessage -> JSON text.
std::string ServerMessageJson(const pb::ServerMessage& m);

template <class Stream>
class WebSocketSession final : public WsSessionBase {
  public:
    WebSocketSession(Stream&& stream, std::shared_ptr<SharedState> state);
    ~WebSocketSession() override;

    // Accepts the upgrade. `authed`: the handshake carried the daemon's bearer token (or none is
    // needed); `address`: the client's IP address (ClientAddressKey). A session takes a slot
    // (--max-sessions, --max-sessions-per-address) only once authenticated; until then it has
    // --hello-timeout-s to send hello.
    void Run(beast::http::request<beast::http::string_body> req, bool authed, std::string address);
    void CloseForShutdown() override;
    void NotifyIfAuthenticated(std::shared_ptr<const std::string> json) override;

  private:
    struct Out {
        std::string data;
        bool binary = false;
        std::string pane;        // frames: the pane whose scheduler waits for this write
        bool done_hook = false;  // call that scheduler's WriteDone after writing
        // A newer frame of the pane may take its place while it waits; never an H.264 frame,
        // which the client's decoder needs for the frames after it.
        bool replaceable = true;
    };

    std::shared_ptr<WebSocketSession> Self();
    void OnAccept(beast::error_code ec);
    void DoRead();
    void OnRead(beast::error_code ec, std::size_t bytes);
    // One client message: parsed (Parse), admitted (Admitted: hello and the token), dispatched by
    // kind (Dispatch) to the handlers below. A refusal is sent as an error message.
    void Handle(const std::string& text);
    bool Parse(const std::string& text, pb::ClientMessage* m);
    bool Admitted(const pb::ClientMessage& m);
    void Dispatch(pb::ClientMessage& m);
    void Update(pb::SceneUpdate* update);
    void Slice(pb::SliceRequest* slice);
    void ListVolumes();
    void GetVolume(const std::string& id);
    void LoadVolume(const pb::LoadVolumeRequest& req);
    void Enqueue(Out out);
    void DoWrite();
    void OnWrite(beast::error_code ec, std::size_t bytes);
    void SendMessage(const pb::ServerMessage& m);
    void SendError(const ApiStatus& s, std::uint64_t update_id = 0);
    void SendHello();
    // Takes the session slot; false (the client told why, the socket closing) when none is free.
    bool TakeSlot();
    void StartHelloDeadline();
    void CloseWith(beast::websocket::close_code code, const std::string& reason);
    void DoClose();
    void End();  // stop schedulers, release the session slot
    std::shared_ptr<ViewScheduler> SchedulerFor(const std::string& pane, bool create);
    // A slow request (a load, a folder's series) on the job pool: `job` posts its messages with
    // `post(message, finished)`, finished = true on the last one; an exception becomes an error
    // message. At most kMaxLoadsPerSession run per session.
    using JobPost = std::function<void(pb::ServerMessage, bool finished)>;
    // `thumbnail`: counted apart (kMaxThumbnailsPerSession), so that a panel's thumbnails never
    // hold up a load.
    void StartJob(const char* what, std::function<void(DaemonContext&, const JobPost&)> job,
                  bool thumbnail = false);
    void ThumbnailJob(const pb::ThumbnailRequest& req);
    void Probe(const pb::ProbeRequest& req);
    // At most kMaxPicksPerSession picks run at once for a session; more are refused.
    void Pick(const pb::PickRequest& req);
    // At most kMaxRoisPerSession run at once.
    void RoiStats(const pb::RoiStatsRequest& req);
    // One movie at a time per session, on the long-job pool; progress messages, then SLM1.
    void ExportMovie(const pb::MovieRequest& req);
    // Runs `work` on the job pool and sends the message it fills (or its exception, as an error
    // carrying `request_id`) on this session's strand; `running`, when given, counts the job
    // while it runs.
    void RunOnJobPool(std::uint64_t request_id, std::function<void(pb::ServerMessage*)> work,
                      int WebSocketSession::*running = nullptr);

    beast::websocket::stream<Stream> ws_;
    beast::flat_buffer buffer_;
    std::shared_ptr<SharedState> state_;
    DaemonContext& core_;
    DaemonContext::SessionSlot slot_;
    DaemonContext::SessionSlot
        hello_wait_;  // while unauthenticated: a place among those waiting for hello
    std::string address_;
    net::steady_timer hello_deadline_;
    bool authed_ = false;
    bool ended_ = false;
    bool closing_ = false;
    std::map<std::string, std::shared_ptr<ViewScheduler>> views_;  // "3d" and slice panes
    std::deque<Out> queue_;
    bool writing_ = false;
    std::uint64_t written_total_ = 0;         // bytes the socket accepted (frames and messages)
    std::atomic<std::uint64_t> sequence_{0};  // set on render workers
    int loads_running_ = 0;
    int thumbnails_running_ = 0;
    int picks_running_ = 0;
    int rois_running_ = 0;
    // The movie being made: its request and the flag that cancels it (set by cancelMovie and
    // when the session ends).
    std::shared_ptr<std::atomic<bool>> movie_cancel_;
    std::uint64_t movie_request_ = 0;
    beast::websocket::close_code close_code_ = beast::websocket::close_code::normal;
    std::string close_reason_;
};

extern template class WebSocketSession<PlainStream>;
extern template class WebSocketSession<TlsStream>;

}  // namespace surlens::server
