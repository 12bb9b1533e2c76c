// Integration-test harness: the real surlens-server as a child process, plus small real clients
// (gRPC channels, Beast HTTP(S) GET, a Beast WebSocket client) and helpers over them.
#pragma once

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "surlens/v1/surlens.grpc.pb.h"

namespace surlens::itest {

namespace fs = std::filesystem;
namespace pb = ::surlens::v1;
using namespace std::chrono_literals;

// The data folder scripts/setup.sh fills, and a fresh scratch folder per test.
fs::path DataDir();
// The daemon binary under test (SURLENS_TEST_SERVER_BIN overrides the build's).
std::string ServerBin();
fs::path Scratch(const std::string& name);  // name: usually the test's name

struct DaemonOptions {
    fs::path state_dir;                      // empty: <scratch>/state
    std::vector<std::string> args;           // extra flags
    std::map<std::string, std::string> env;  // extra environment (SURLENS_* is cleared first)
    bool ports_from_env = false;             // pass ports/ports-file through SURLENS_* variables
    bool add_data_root = true;               // --data-root <repo data>
    std::string token;         // sent by the harness's own health probe (HTTP is open)
    fs::path tls_ca;           // set: the daemon serves TLS; probe over HTTPS
    bool expect_start = true;  // false: the test checks a start-up failure
    // Run the daemon through this command line (e.g. {"unshare", "-rm", "sh", "-c", "...",
    // "sh"}): the daemon's own argv follows it, and the wrapper must exec it (same pid).
    std::vector<std::string> wrapper;
};

class Daemon {
  public:
    // Starts the daemon and waits until /healthz answers (fails the test otherwise).
    Daemon(const std::string& name, DaemonOptions options = {});
    ~Daemon();  // SIGKILL if still running
    Daemon(const Daemon&) = delete;
    Daemon& operator=(const Daemon&) = delete;

    int grpc_port() const { return grpc_port_; }
    int http_port() const { return http_port_; }
    pid_t pid() const { return pid_; }
    const fs::path& state_dir() const { return state_dir_; }
    const fs::path& scratch() const { return scratch_; }
    std::string grpc_target() const { return "127.0.0.1:" + std::to_string(grpc_port_); }

    std::shared_ptr<grpc::Channel> Channel() const;  // insecure
    std::shared_ptr<grpc::Channel> Channel(grpc::ChannelArguments args) const;
    std::unique_ptr<pb::VolumeService::Stub> Volumes() const;
    std::unique_ptr<pb::RenderService::Stub> Renders() const;
    std::unique_ptr<pb::MeshService::Stub> Meshes() const;

    // SIGTERM, then waits at most `wait`; returns the exit status (-1 on timeout, killed then;
    // 128 + signal when killed by a signal).
    int Terminate(std::chrono::milliseconds wait = 20s);
    void Kill();  // SIGKILL and reap
    // For start-up failures: waits for the process to exit by itself.
    int WaitExit(std::chrono::milliseconds wait);
    bool Running();
    std::string Log() const;  // stdout + stderr so far

  private:
    void Spawn(const DaemonOptions& o);
    void WaitReady(const DaemonOptions& o);

    std::string name_;
    fs::path scratch_, state_dir_, log_path_, ports_path_;
    pid_t pid_ = -1;
    int grpc_port_ = 0, http_port_ = 0;
    int exit_status_ = -1;
};

// A client context with a deadline and, optionally, the bearer token.
std::unique_ptr<grpc::ClientContext> Ctx(std::chrono::milliseconds deadline = 30s,
                                         const std::string& token = "");

// Loads a path relative to the data root; fails the test on error.
pb::VolumeInfo LoadOrDie(pb::VolumeService::Stub& stub, const std::string& path,
                         const std::string& token = "");

// A small scene of `volume_id` at width x height.
pb::Scene SmallScene(const std::string& volume_id, int width, int height,
                     pb::Quality quality = pb::QUALITY_STILL);

struct HttpResponse {
    int status = 0;
    std::string body;
    std::map<std::string, std::string> headers;  // lower-case names
};
// GET (or another method) over plain HTTP/1.1, or HTTPS when `ca` is given (verified against it).
std::optional<HttpResponse> HttpRequest(int port, const std::string& target,
                                        const std::string& method = "GET",
                                        const std::map<std::string, std::string>& headers = {},
                                        const fs::path& ca = {});

// POST `body` over plain HTTP/1.1 (Content-Type application/json unless `headers` set one),
// waiting at most `timeout` for the whole answer (bodies up to 512 MiB).
std::optional<HttpResponse> HttpPost(int port, const std::string& target, const std::string& body,
                                     const std::map<std::string, std::string>& headers = {},
                                     std::chrono::milliseconds timeout = 120s);

// How WsClient connects: headers a browser (or an attacker) sends, and the local address.
struct WsConnectOptions {
    std::string origin;         // Origin header ("": none)
    std::string authorization;  // Authorization header ("": none)
    std::string host;           // Host header ("": 127.0.0.1:PORT)
    std::string local_address;  // bind the client socket here first, e.g. "127.0.0.2"
    fs::path ca;                // TLS (wss://) verified against this CA
};

// A WebSocket client for /ws on 127.0.0.1.
class WsClient {
  public:
    WsClient();
    ~WsClient();
    bool Connect(int port, const WsConnectOptions& options, std::string* error = nullptr);
    // Handshake with optional Origin and Authorization headers, over TLS (wss://, verified against
    // `ca`) when `ca` is given; false with `error` set when the daemon refuses (e.g. "403").
    bool Connect(int port, const std::string& origin = "", const std::string& authorization = "",
                 std::string* error = nullptr, const fs::path& ca = {});
    void SendText(const std::string& text);
    struct Message {
        bool binary = false;
        std::string data;
    };
    // The next message, or nullopt after `timeout` (or when the socket closed).
    std::optional<Message> Read(std::chrono::milliseconds timeout = 10s);
    bool Closed() const { return closed_; }
    // The close frame the daemon sent (code 0 when none arrived).
    int CloseCode() const;
    std::string CloseReason() const;

    struct Impl;

  private:
    std::unique_ptr<Impl> impl_;
    bool closed_ = false;
};

// Reads messages until one satisfies `pred` (skipping others); nullopt after the timeout or once
// the socket closed.
template <class Pred>
std::optional<WsClient::Message> ReadUntil(
    WsClient& ws, Pred pred, std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
        auto m = ws.Read(std::chrono::duration_cast<std::chrono::milliseconds>(
            deadline - std::chrono::steady_clock::now()));
        if (!m) return std::nullopt;
        if (pred(*m)) return m;
    }
    return std::nullopt;
}

// An "SLF1" binary frame message split into its Frame header and image bytes.
struct WsFrame {
    pb::Frame header;
    std::string image;
};
std::optional<WsFrame> ParseWsFrame(const std::string& data);
// A ServerMessage JSON text.
std::optional<pb::ServerMessage> ParseServerMessage(const std::string& text);
// Proto3 JSON of a message (as a browser sends it).
std::string ToJson(const google::protobuf::Message& m);

// The value of an unlabelled or labelled sample in Prometheus text ("name{labels}"); nullopt when
// absent.
std::optional<double> MetricValue(const std::string& text, const std::string& sample);

// Reads a whole file.
std::string ReadFile(const fs::path& p);

// Writes a self-signed certificate for localhost / 127.0.0.1 with the openssl CLI; false when the
// tool is missing.
bool MakeSelfSignedCert(const fs::path& cert, const fs::path& key);

}  // namespace surlens::itest
