#include "tests/integration/harness.h"

#include <fcntl.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "tests/prerequisites.h"

extern char** environ;

namespace surlens::itest {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;

// Build-time paths, each overridable from the environment so that the binaries run on another
// machine (the GPU machine gets a copy of the binaries, not of the build tree).
namespace {
std::string EnvOr(const char* name, const char* fallback) {
    const char* v = std::getenv(name);
    return v && *v ? v : fallback;
}
fs::path ScratchRoot() {
    return fs::path(EnvOr("SURLENS_TEST_SCRATCH", SURLENS_BINARY_DIR "/test-scratch")) /
           "integration";
}
}  // namespace

fs::path DataDir() { return fs::path(EnvOr("SURLENS_DATA_DIR", SURLENS_DATA_DIR)); }

std::string ServerBin() { return EnvOr("SURLENS_TEST_SERVER_BIN", SURLENS_SERVER_BIN); }

fs::path Scratch(const std::string& name) {
    const fs::path dir = ScratchRoot() / name;
    std::error_code ec;
    fs::remove_all(dir, ec);
    fs::create_directories(dir);
    return dir;
}

std::string ReadFile(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// ---------------------------------------------------------------------------------------------
// Daemon

Daemon::Daemon(const std::string& name, DaemonOptions o) : name_(name) {
    scratch_ = ScratchRoot() / name;
    std::error_code ec;
    fs::create_directories(scratch_, ec);
    state_dir_ = o.state_dir.empty() ? scratch_ / "state" : o.state_dir;
    if (o.state_dir.empty()) fs::remove_all(state_dir_, ec);  // each run starts empty
    log_path_ = scratch_ / ("daemon-" + std::to_string(::getpid()) + "-" +
                            std::to_string(Clock::now().time_since_epoch().count()) + ".log");
    ports_path_ = scratch_ / "ports.json";
    fs::remove(ports_path_, ec);
    Spawn(o);
    WaitReady(o);
}

Daemon::~Daemon() {
    if (pid_ > 0 && exit_status_ < 0) Kill();
}

void Daemon::Spawn(const DaemonOptions& o) {
    std::vector<std::string> args = o.wrapper;
    args.insert(args.end(), {ServerBin(), "--state-dir", state_dir_.string()});
    std::map<std::string, std::string> env;
    for (char** e = environ; *e; ++e) {
        const std::string kv = *e;
        const auto eq = kv.find('=');
        if (eq == std::string::npos || kv.rfind("SURLENS_", 0) == 0) continue;
        env[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
    if (o.ports_from_env) {
        env["SURLENS_GRPC_PORT"] = "0";
        env["SURLENS_HTTP_PORT"] = "0";
        env["SURLENS_PORTS_FILE"] = ports_path_.string();
    } else {
        args.insert(args.end(),
                    {"--grpc-port", "0", "--http-port", "0", "--ports-file", ports_path_.string()});
    }
    if (o.add_data_root) args.insert(args.end(), {"--data-root", DataDir().string()});
    bool demo = false;
    for (const auto& a : o.args) demo = demo || a == "--demo";
    if (!demo) args.push_back("--no-demo");
    args.insert(args.end(), o.args.begin(), o.args.end());
    for (const auto& [k, v] : o.env) env[k] = v;

    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<std::string> envs;
    for (const auto& [k, v] : env) envs.push_back(k + "=" + v);
    std::vector<char*> envp;
    for (auto& e : envs) envp.push_back(e.data());
    envp.push_back(nullptr);

    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    const int rc = o.wrapper.empty()
                       ? posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), envp.data())
                       : posix_spawnp(&pid_, argv[0], &fa, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) {
        pid_ = -1;
        throw std::runtime_error("cannot start " + ServerBin() + ": " + std::strerror(rc));
    }
}

bool Daemon::Running() {
    if (pid_ <= 0 || exit_status_ >= 0) return false;
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
        exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return false;
    }
    return true;
}

void Daemon::WaitReady(const DaemonOptions& o) {
    if (!o.expect_start) return;
    const auto deadline = Clock::now() + 60s;
    while (Clock::now() < deadline) {
        if (!Running()) {
            ADD_FAILURE() << "surlens-server exited with " << exit_status_ << " during start-up:\n"
                          << Log();
            throw std::runtime_error("daemon did not start");
        }
        if (fs::exists(ports_path_)) {
            const std::string text = ReadFile(ports_path_);
            const auto g = text.find("\"grpc\":"), h = text.find("\"http\":");
            if (g != std::string::npos && h != std::string::npos) {
                grpc_port_ = std::stoi(text.substr(g + 7));
                http_port_ = std::stoi(text.substr(h + 7));
                break;
            }
        }
        std::this_thread::sleep_for(10ms);
    }
    if (http_port_ == 0) {
        ADD_FAILURE() << "surlens-server wrote no ports file:\n" << Log();
        throw std::runtime_error("daemon did not start");
    }
    while (Clock::now() < deadline) {
        auto r = HttpRequest(http_port_, "/healthz", "GET", {}, o.tls_ca);
        if (r && r->status == 200) return;
        if (!Running()) break;
        std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "surlens-server never answered /healthz:\n" << Log();
    throw std::runtime_error("daemon not healthy");
}

std::shared_ptr<grpc::Channel> Daemon::Channel() const { return Channel(grpc::ChannelArguments()); }

std::shared_ptr<grpc::Channel> Daemon::Channel(grpc::ChannelArguments args) const {
    args.SetMaxReceiveMessageSize(256 << 20);
    return grpc::CreateCustomChannel(grpc_target(), grpc::InsecureChannelCredentials(), args);
}
std::unique_ptr<pb::VolumeService::Stub> Daemon::Volumes() const {
    return pb::VolumeService::NewStub(Channel());
}
std::unique_ptr<pb::RenderService::Stub> Daemon::Renders() const {
    return pb::RenderService::NewStub(Channel());
}
std::unique_ptr<pb::MeshService::Stub> Daemon::Meshes() const {
    return pb::MeshService::NewStub(Channel());
}

int Daemon::WaitExit(std::chrono::milliseconds wait) {
    const auto deadline = Clock::now() + wait;
    while (Running() && Clock::now() < deadline) std::this_thread::sleep_for(10ms);
    if (Running()) {
        Kill();
        return -1;
    }
    return exit_status_;
}

int Daemon::Terminate(std::chrono::milliseconds wait) {
    if (!Running()) return exit_status_;
    ::kill(pid_, SIGTERM);
    return WaitExit(wait);
}

void Daemon::Kill() {
    if (!Running()) return;
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    exit_status_ = 128 + SIGKILL;
}

std::string Daemon::Log() const { return ReadFile(log_path_); }

// ---------------------------------------------------------------------------------------------
// gRPC helpers

std::unique_ptr<grpc::ClientContext> Ctx(std::chrono::milliseconds deadline,
                                         const std::string& token) {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->set_deadline(std::chrono::system_clock::now() + deadline);
    if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
    return ctx;
}

pb::VolumeInfo LoadOrDie(pb::VolumeService::Stub& stub, const std::string& path,
                         const std::string& token) {
    pb::LoadVolumeRequest req;
    req.set_path(path);
    pb::VolumeInfo info;
    auto ctx = Ctx(60s, token);
    const grpc::Status s = stub.LoadVolume(ctx.get(), req, &info);
    if (!s.ok()) {
        ADD_FAILURE() << "LoadVolume(" << path << "): " << s.error_code() << " "
                      << s.error_message();
        throw std::runtime_error("LoadVolume failed");
    }
    return info;
}

pb::Scene SmallScene(const std::string& volume_id, int width, int height, pb::Quality quality) {
    pb::Scene s;
    s.set_volume_id(volume_id);
    s.set_width(width);
    s.set_height(height);
    s.mutable_settings()->set_quality(quality);
    return s;
}

// ---------------------------------------------------------------------------------------------
// HTTP

namespace {

// Runs `io` until `done` or the deadline; true when done.
template <class Pred>
bool RunUntil(net::io_context& io, Pred done, std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (!done()) {
        if (io.stopped()) io.restart();
        const auto left = deadline - Clock::now();
        if (left <= Clock::duration::zero()) return false;
        io.run_one_for(left);
    }
    return true;
}

template <class Stream, class Request>
std::optional<HttpResponse> Roundtrip(net::io_context& io, Stream& stream, Request& req,
                                      const std::string& method, std::uint64_t body_limit,
                                      std::chrono::milliseconds timeout) {
    bool done = false;
    beast::error_code ec;
    http::async_write(stream, req, [&](beast::error_code e, std::size_t) {
        ec = e;
        done = true;
    });
    if (!RunUntil(
            io, [&] { return done; }, 10s) ||
        ec)
        return std::nullopt;
    beast::flat_buffer buf;
    buf.reserve(64 << 10);  // Beast reads as much as the buffer has room for (512 bytes at least)
    http::response_parser<http::string_body> parser;
    parser.body_limit(body_limit);
    if (method == "HEAD") parser.skip(true);
    done = false;
    http::async_read(stream, buf, parser, [&](beast::error_code e, std::size_t) {
        ec = e;
        done = true;
    });
    if (!RunUntil(
            io, [&] { return done; }, timeout) ||
        ec)
        return std::nullopt;
    HttpResponse r;
    auto& res = parser.get();
    r.status = static_cast<int>(res.result_int());
    r.body = std::move(res.body());
    for (const auto& f : res) {
        std::string name(f.name_string());
        for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        r.headers[name] = std::string(f.value());
    }
    return r;
}

template <class Stream>
std::optional<HttpResponse> Exchange(net::io_context& io, Stream& stream, int port,
                                     const std::string& target, const std::string& method,
                                     const std::map<std::string, std::string>& headers) {
    http::request<http::empty_body> req{http::string_to_verb(method), target, 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
    req.set(http::field::connection, "close");
    for (const auto& [k, v] : headers) req.set(k, v);
    return Roundtrip(io, stream, req, method, 512u << 20, 20s);
}

}  // namespace

std::optional<HttpResponse> HttpRequest(int port, const std::string& target,
                                        const std::string& method,
                                        const std::map<std::string, std::string>& headers,
                                        const fs::path& ca) {
    net::io_context io;
    const tcp::endpoint ep(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port));
    beast::error_code ec;
    if (ca.empty()) {
        beast::tcp_stream stream(io);
        stream.connect(ep, ec);
        if (ec) return std::nullopt;
        return Exchange(io, stream, port, target, method, headers);
    }
    net::ssl::context ctx(net::ssl::context::tls_client);
    ctx.load_verify_file(ca.string(), ec);
    if (ec) return std::nullopt;
    ctx.set_verify_mode(net::ssl::verify_peer);
    beast::ssl_stream<beast::tcp_stream> stream(io, ctx);
    beast::get_lowest_layer(stream).connect(ep, ec);
    if (ec) return std::nullopt;
    bool done = false;
    stream.async_handshake(net::ssl::stream_base::client, [&](beast::error_code e) {
        ec = e;
        done = true;
    });
    if (!RunUntil(
            io, [&] { return done; }, 10s) ||
        ec)
        return std::nullopt;
    return Exchange(io, stream, port, target, method, headers);
}

std::optional<HttpResponse> HttpPost(int port, const std::string& target, const std::string& body,
                                     const std::map<std::string, std::string>& headers,
                                     std::chrono::milliseconds timeout) {
    net::io_context io;
    const tcp::endpoint ep(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port));
    beast::error_code ec;
    beast::tcp_stream stream(io);
    stream.connect(ep, ec);
    if (ec) return std::nullopt;
    http::request<http::string_body> req{http::verb::post, target, 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
    req.set(http::field::connection, "close");
    req.set(http::field::content_type, "application/json");
    for (const auto& [k, v] : headers) req.set(k, v);
    req.body() = body;
    req.prepare_payload();
    return Roundtrip(io, stream, req, "POST", 512u << 20, timeout);
}

// ---------------------------------------------------------------------------------------------
// WebSocket

// The client's state, over a plain or a TLS stream.
struct WsClient::Impl {
    virtual ~Impl() = default;
    net::io_context io;
    beast::flat_buffer buf;
    bool reading = false;
    bool closed = false;
    std::deque<Message> inbox;

    virtual void StartRead() = 0;
    virtual void AsyncWrite(const std::string& text, std::function<void(beast::error_code)> cb) = 0;
    virtual bool Handshake(int port, const WsConnectOptions& o, std::string* error) = 0;
    int close_code = 0;
    std::string close_reason;
    virtual void CloseSocket() = 0;
};

namespace {

template <class Next>
struct WsImpl final : WsClient::Impl {
    net::ssl::context tls{net::ssl::context::tls_client};
    websocket::stream<Next> ws;

    WsImpl() : ws(MakeNext()) {}
    Next MakeNext() {
        if constexpr (std::is_same_v<Next, beast::tcp_stream>) {
            return Next(io);
        } else {
            return Next(io, tls);
        }
    }

    void StartRead() override {
        if (reading || closed) return;
        reading = true;
        ws.async_read(buf, [this](beast::error_code ec, std::size_t) {
            reading = false;
            if (ec) {
                closed = true;
                close_code = static_cast<int>(ws.reason().code);
                close_reason = std::string(ws.reason().reason.c_str());
                return;
            }
            inbox.push_back({ws.got_binary(), beast::buffers_to_string(buf.data())});
            buf.consume(buf.size());
            StartRead();
        });
    }

    void AsyncWrite(const std::string& text, std::function<void(beast::error_code)> cb) override {
        ws.text(true);
        ws.async_write(net::buffer(text),
                       [cb = std::move(cb)](beast::error_code e, std::size_t) { cb(e); });
    }

    template <class Op>
    bool Run(Op op, beast::error_code* ec) {
        bool done = false;
        op([&](beast::error_code e) {
            *ec = e;
            done = true;
        });
        return RunUntil(
            io, [&] { return done; }, 10s);
    }

    bool Handshake(int port, const WsConnectOptions& o, std::string* error) override {
        const std::string origin = o.origin, authorization = o.authorization;
        beast::error_code ec;
        auto& tcp_layer = beast::get_lowest_layer(ws);
        if (!o.local_address.empty()) {
            const auto local = net::ip::make_address(o.local_address, ec);
            if (!ec) tcp_layer.socket().open(local.is_v6() ? tcp::v6() : tcp::v4(), ec);
            if (!ec) tcp_layer.socket().bind(tcp::endpoint(local, 0), ec);
            if (ec) {
                if (error) *error = "cannot bind " + o.local_address + ": " + ec.message();
                return false;
            }
        }
        tcp_layer.connect(
            tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)),
            ec);
        if (ec) {
            if (error) *error = ec.message();
            return false;
        }
        tcp_layer.socket().set_option(tcp::no_delay(true), ec);
        if constexpr (!std::is_same_v<Next, beast::tcp_stream>) {
            const bool ok = Run(
                [&](auto cb) {
                    ws.next_layer().async_handshake(net::ssl::stream_base::client, cb);
                },
                &ec);
            if (!ok || ec) {
                if (error) *error = "TLS handshake failed: " + ec.message();
                return false;
            }
        }
        ws.set_option(
            websocket::stream_base::decorator([origin, authorization](websocket::request_type& r) {
                if (!origin.empty()) r.set(http::field::origin, origin);
                if (!authorization.empty()) r.set(http::field::authorization, authorization);
            }));
        ws.read_message_max(256u << 20);
        websocket::response_type res;
        const bool ok = Run(
            [&](auto cb) {
                ws.async_handshake(
                    res, o.host.empty() ? "127.0.0.1:" + std::to_string(port) : o.host, "/ws", cb);
            },
            &ec);
        if (!ok) {
            if (error) *error = "handshake timed out";
            return false;
        }
        if (ec) {
            if (error) *error = std::to_string(res.result_int()) + " " + ec.message();
            return false;
        }
        StartRead();
        return true;
    }

    void CloseSocket() override {
        beast::error_code ec;
        beast::get_lowest_layer(ws).socket().close(ec);
    }
};

}  // namespace

WsClient::WsClient() = default;
WsClient::~WsClient() {
    if (impl_) impl_->CloseSocket();
}

bool WsClient::Connect(int port, const std::string& origin, const std::string& authorization,
                       std::string* error, const fs::path& ca) {
    WsConnectOptions o;
    o.origin = origin;
    o.authorization = authorization;
    o.ca = ca;
    return Connect(port, o, error);
}

int WsClient::CloseCode() const { return impl_ ? impl_->close_code : 0; }
std::string WsClient::CloseReason() const { return impl_ ? impl_->close_reason : ""; }

bool WsClient::Connect(int port, const WsConnectOptions& o, std::string* error) {
    const fs::path& ca = o.ca;
    if (ca.empty()) {
        impl_ = std::make_unique<WsImpl<beast::tcp_stream>>();
    } else {
        auto tls = std::make_unique<WsImpl<beast::ssl_stream<beast::tcp_stream>>>();
        beast::error_code ec;
        tls->tls.load_verify_file(ca.string(), ec);
        tls->tls.set_verify_mode(net::ssl::verify_peer);
        if (ec) {
            if (error) *error = "cannot read " + ca.string();
            return false;
        }
        impl_ = std::move(tls);
    }
    return impl_->Handshake(port, o, error);
}

void WsClient::SendText(const std::string& text) {
    if (!impl_) return;
    bool done = false;
    beast::error_code ec;
    impl_->AsyncWrite(text, [&](beast::error_code e) {
        ec = e;
        done = true;
    });
    RunUntil(
        impl_->io, [&] { return done; }, 10s);
    if (ec) closed_ = true;
}

std::optional<WsClient::Message> WsClient::Read(std::chrono::milliseconds timeout) {
    if (!impl_) return std::nullopt;
    impl_->StartRead();
    RunUntil(
        impl_->io, [&] { return !impl_->inbox.empty() || impl_->closed; }, timeout);
    if (impl_->inbox.empty()) {
        closed_ = impl_->closed;
        return std::nullopt;
    }
    Message m = std::move(impl_->inbox.front());
    impl_->inbox.pop_front();
    return m;
}

std::optional<WsFrame> ParseWsFrame(const std::string& data) {
    if (data.size() < 8 || data.compare(0, 4, "SLF1") != 0) return std::nullopt;
    std::uint32_t h = 0;
    for (int b = 0; b < 4; ++b) {
        h |= static_cast<std::uint32_t>(
                 static_cast<unsigned char>(data[4 + static_cast<std::size_t>(b)]))
             << (8 * b);
    }
    if (8 + static_cast<std::size_t>(h) > data.size()) return std::nullopt;
    WsFrame f;
    if (!google::protobuf::util::JsonStringToMessage(data.substr(8, h), &f.header).ok()) {
        return std::nullopt;
    }
    f.image = data.substr(8 + h);
    return f;
}

std::optional<pb::ServerMessage> ParseServerMessage(const std::string& text) {
    pb::ServerMessage m;
    if (!google::protobuf::util::JsonStringToMessage(text, &m).ok()) return std::nullopt;
    return m;
}

std::string ToJson(const google::protobuf::Message& m) {
    std::string out;
    (void)google::protobuf::util::MessageToJsonString(m, &out);
    return out;
}

std::optional<double> MetricValue(const std::string& text, const std::string& sample) {
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind(sample + " ", 0) == 0) return std::stod(line.substr(sample.size() + 1));
    }
    return std::nullopt;
}

bool MakeSelfSignedCert(const fs::path& cert, const fs::path& key) {
    if (auto have = test::Have({test::kOpenssl}); !have) {
        ADD_FAILURE() << have.message();
        return false;
    }
    const std::string cmd =
        "openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=localhost "
        "-addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout '" +
        key.string() + "' -out '" + cert.string() + "' >/dev/null 2>&1";
    return std::system(cmd.c_str()) == 0 && fs::exists(cert) && fs::exists(key);
}

}  // namespace surlens::itest
