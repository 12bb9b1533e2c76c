#include "server/daemon.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <unistd.h>

#include <boost/asio/ip/tcp.hpp>
#include <boost/json.hpp>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

#include "renderer/cores.h"
#include "server/daemon_context.h"
#include "server/dicom_scp.h"
#include "server/listener.h"
#include "server/pacs_client.h"
#include "server/pacs_service.h"
#include "server/services.h"
#include "server/shared_state.h"
#include "server/volume_ops.h"
#include "server/websocket_session.h"

namespace surlens::server {

namespace fs = std::filesystem;
namespace net = boost::asio;

namespace {

std::string ReadText(const fs::path& p, const char* flag) {
    std::ifstream in(p, std::ios::binary);
    if (!in) throw std::runtime_error(std::string(flag) + ": cannot read " + p.string() + ".");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (s.empty()) throw std::runtime_error(std::string(flag) + ": " + p.string() + " is empty.");
    return s;
}

std::string HostPort(const std::string& host, int port) {
    const bool v6 = host.find(':') != std::string::npos;
    return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

net::ip::tcp::endpoint Resolve(net::io_context& io, const std::string& host, int port) {
    boost::system::error_code ec;
    const auto addr = net::ip::make_address(host, ec);
    if (!ec) return {addr, static_cast<unsigned short>(port)};
    net::ip::tcp::resolver resolver(io);
    auto results = resolver.resolve(host, std::to_string(port), ec);
    if (ec || results.empty()) {
        throw std::runtime_error("--host: cannot resolve '" + host + "' (" + ec.message() + ").");
    }
    return results.begin()->endpoint();
}

void WritePortsFile(const fs::path& path, int grpc_port, int http_port, int dicom_port) {
    boost::json::object o;
    o["grpc"] = grpc_port;
    o["http"] = http_port;
    if (dicom_port >= 0) o["dicom"] = dicom_port;
    o["pid"] = static_cast<std::int64_t>(getpid());
    const fs::path tmp = path.string() + ".tmp";
    {
        std::ofstream out(tmp, std::ios::trunc);
        out << boost::json::serialize(o) << "\n";
        if (!out) throw std::runtime_error("--ports-file: cannot write " + path.string() + ".");
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw std::runtime_error("--ports-file: cannot write " + path.string() + ".");
}

}  // namespace

Daemon::Daemon(Config config) : config_(std::move(config)) {}

Daemon::~Daemon() {
    if (core_ && !drained_) {
        std::ostringstream quiet;
        if (!Drain(quiet)) std::_Exit(1);  // a failed start with work still running
    }
}

void Daemon::Start(std::ostream& out) {
    try {
        core_ = std::make_unique<DaemonContext>(config_);
    } catch (const Error& e) {
        throw std::runtime_error(std::string("renderer: ") + e.what());
    }
    const std::size_t volumes = OpenState();
    std::string cert, key;
    if (config_.Tls()) {
        cert = ReadText(config_.tls_cert, "--tls-cert");
        key = ReadText(config_.tls_key, "--tls-key");
    }
    const std::string pacs_line = StartGrpc(cert, key);
    StartHttp(cert, key);
    const std::string dicom_line = StartDicom();
    if (!config_.ports_file.empty()) {
        WritePortsFile(config_.ports_file, grpc_port_, http_port_, dicom_port_);
    }
    PrintStartup(out, volumes, pacs_line, dicom_line);
    if (config_.demo) LoadDemo();
}

std::size_t Daemon::OpenState() {
    DaemonContext& core = *core_;
    for (const auto& p : core.root_problems) std::cerr << "surlens-server: warning: " << p << "\n";
    if (core.roots.roots().empty()) {
        std::cerr << "surlens-server: warning: no data root; LoadVolume will find nothing (give "
                     "--data-root, or run scripts/setup.sh for data/).\n";
    }
    std::vector<std::string> problems;
    std::size_t volumes = 0;
    try {
        volumes = core.store.Open(&problems);
    } catch (const Error& e) {
        throw std::runtime_error(e.what());
    }
    for (const auto& p : problems) std::cerr << "surlens-server: warning: " << p << "\n";
    try {
        core.dicom_archive.Open();
    } catch (const Error& e) {
        throw std::runtime_error(e.what());
    }
    return volumes;
}

std::string Daemon::StartGrpc(const std::string& cert, const std::string& key) {
    DaemonContext& core = *core_;
    volume_service_ = std::make_unique<VolumeServiceImpl>(core);
    render_service_ = std::make_unique<RenderServiceImpl>(core);
    mesh_service_ = std::make_unique<MeshServiceImpl>(core);
    // PACS query/retrieve: the configuration is checked here, once; each call makes its client.
    std::string pacs_line;
    try {
        if (auto pacs = MakePacsClient(config_)) pacs_line = "PACS: " + pacs->Display() + "\n";
    } catch (const std::exception& e) {
        throw std::runtime_error(e.what());
    }
    SetPatientFieldsShown(PatientFieldsAllowed(config_));
    pacs_service_ = std::make_unique<PacsServiceImpl>(core);
    grpc::EnableDefaultHealthCheckService(true);
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    // Without this, a second daemon on the same port would silently share it (SO_REUSEPORT).
    builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
    std::shared_ptr<grpc::ServerCredentials> creds;
    if (config_.Tls()) {
        grpc::SslServerCredentialsOptions o;
        o.pem_key_cert_pairs.push_back({key, cert});
        creds = grpc::SslServerCredentials(o);
    } else {
        creds = grpc::InsecureServerCredentials();
    }
    const std::string grpc_addr = HostPort(config_.host, config_.grpc_port);
    int selected = 0;
    builder.AddListeningPort(grpc_addr, creds, &selected);
    builder.SetMaxReceiveMessageSize(static_cast<int>(config_.max_message_bytes));
    builder.SetMaxSendMessageSize(static_cast<int>(std::min<std::uint64_t>(
        std::max<std::uint64_t>(config_.max_message_bytes, 256ull << 20), (1ull << 31) - 1)));
    builder.RegisterService(volume_service_.get());
    builder.RegisterService(render_service_.get());
    builder.RegisterService(mesh_service_.get());
    builder.RegisterService(pacs_service_.get());
    grpc_ = builder.BuildAndStart();
    if (!grpc_ || selected == 0) {
        grpc_.reset();
        throw std::runtime_error("gRPC: cannot listen on " + grpc_addr +
                                 " (the port is in use, the address is not local, or the TLS "
                                 "files are invalid); pick another port with --grpc-port.");
    }
    grpc_port_ = selected;
    grpc_->GetHealthCheckService()->SetServingStatus(true);
    return pacs_line;
}

void Daemon::StartHttp(const std::string& cert, const std::string& key) {
    DaemonContext& core = *core_;
    if (config_.Tls()) {
        tls_ = std::make_unique<net::ssl::context>(net::ssl::context::tls_server);
        tls_->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                          net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 |
                          net::ssl::context::no_tlsv1_1);
        boost::system::error_code ec;
        tls_->use_certificate_chain(net::buffer(cert), ec);
        if (ec)
            throw std::runtime_error("--tls-cert: not a PEM certificate (" + ec.message() + ").");
        tls_->use_private_key(net::buffer(key), net::ssl::context::pem, ec);
        if (ec)
            throw std::runtime_error("--tls-key: not a PEM private key (" + ec.message() + ").");
    }
    state_ = std::make_shared<SharedState>(core, tls_.get());
    listener_ = std::make_shared<Listener>(
        core.io, Resolve(core.io, config_.host, config_.http_port), state_);
    http_port_ = listener_->Port();
    state_->SetOwnOrigins(config_.host, http_port_);
    listener_->Run();
    work_ = std::make_unique<net::executor_work_guard<net::io_context::executor_type>>(
        core.io.get_executor());
    for (int i = 0; i < config_.http_threads; ++i) {
        io_threads_.emplace_back([&core] { core.io.run(); });
    }
}

std::string Daemon::StartDicom() {
    std::string dicom_line;
    if (config_.Dicom()) {
        DicomScpOptions o;
        o.host = config_.host;
        o.port = config_.dicom_port;
        o.ae_title = config_.ae_title;
        if (!config_.dicom_peers.empty()) o.peers = ReadDicomPeers(config_.dicom_peers);
        o.accept_any = config_.dicom_accept_any;
        o.quiet_s = config_.dicom_quiet_s;
        o.max_associations = config_.dicom_max_associations;
        o.max_instance_bytes = config_.dicom_max_instance_bytes;
        const std::size_t peers = o.peers.size();
        // Live arrivals: every authenticated viewer hears of a series that became a volume (the
        // patient fields follow ToProto's rule, as in every other VolumeInfo).
        std::weak_ptr<SharedState> weak_state = state_;
        auto on_volume = [weak_state](const VolumeEntry& e) {
            auto state = weak_state.lock();
            if (!state) return;
            pb::ServerMessage m;
            ToProto(e, false, m.mutable_series_arrived()->mutable_volume());
            state->NotifyAuthenticated(ServerMessageJson(m));
        };
        dicom_ = std::make_unique<DicomScp>(std::move(o), core_->dicom_archive, core_->metrics,
                                            std::move(on_volume));
        dicom_->Start();
        dicom_port_ = dicom_->Port();
        dicom_line = "DICOM " + config_.ae_title + " on " + HostPort(config_.host, dicom_port_) +
                     (config_.dicom_accept_any ? " (any calling AE accepted)"
                                               : " (" + std::to_string(peers) + " peers may send)");
        if (!config_.dicom_accept_any && peers == 0) {
            std::cerr << "surlens-server: warning: --dicom-port without --dicom-peers: every "
                         "association will be refused (give a peers file, or "
                         "--dicom-accept-any in a lab).\n";
        }
    }
    return dicom_line;
}

void Daemon::PrintStartup(std::ostream& out, std::size_t volumes, const std::string& pacs_line,
                          const std::string& dicom_line) {
    const DaemonContext& core = *core_;
    const char* scheme = config_.Tls() ? "https" : "http";
    const std::string url_host =
        config_.host == "0.0.0.0" || config_.host == "::" ? "127.0.0.1" : config_.host;
    out << "surlens-server " << SURLENS_VERSION << "\n"
        << core.backend_line << "\n"
        << "cores: " << UsableCores().cores << " (" << UsableCores().why << ")\n"
        << "render workers: " << core.render_workers
        << (config_.render_workers > 0 ? " (--render-workers)" : " (the backend's default)") << "\n"
        << (core.H264() ? "video: H.264 (libx264) for streamed views that ask for it"
                        : "video: no H.264 (" + core.h264_problem + "); streamed views get JPEG")
        << "\n"
        << "gRPC on " << HostPort(config_.host, grpc_port_) << (config_.Tls() ? " (TLS)" : "")
        << "; HTTP on " << HostPort(config_.host, http_port_) << "\n"
        << "state: " << config_.state_dir.string() << " (" << volumes << " volumes)"
        << (core.TokenRequired() ? "; token required" : "") << "\n"
        << pacs_line << "open " << scheme << "://" << HostPort(url_host, http_port_) << "/\n";
    if (!dicom_line.empty()) out << dicom_line << "\n";
    out.flush();
}

void Daemon::LoadDemo() {
    std::error_code ec;
    if (config_.demo_path.empty() || !fs::exists(config_.demo_path, ec)) {
        std::cerr << "surlens-server: warning: demo volume not found"
                  << (config_.demo_path.empty() ? "" : " at " + config_.demo_path.string())
                  << "; run scripts/setup.sh, pass --demo PATH, or --no-demo.\n";
        return;
    }
    DaemonContext& core = *core_;
    const fs::path demo = config_.demo_path;
    core.job_pool.Submit([&core, demo] {
        try {
            auto e = LoadLocalFile(core, demo);
            std::cout << "demo volume: " << e->id << "\n" << std::flush;
        } catch (const std::exception& x) {
            std::cerr << "surlens-server: warning: the demo volume did not load: " << x.what()
                      << "\n";
        }
    });
}

bool Daemon::Drain(std::ostream& log) {
    if (drained_ || !core_) return true;
    drained_ = true;
    DaemonContext& core = *core_;
    core.draining = true;
    if (grpc_) grpc_->GetHealthCheckService()->SetServingStatus(false);
    if (listener_) listener_->Stop();
    if (dicom_) {
        // No new associations; the running ones get a few seconds to finish their instance.
        const auto dicom_wait = std::chrono::milliseconds(
            static_cast<long>(std::min(config_.drain_timeout_s, 5.0) * 1000));
        if (!dicom_->Stop(dicom_wait)) {
            log << "surlens-server: DICOM associations still running at shutdown were cut off\n";
        }
    }
    const auto wait = std::chrono::milliseconds(static_cast<long>(config_.drain_timeout_s * 1000));
    log << "surlens-server: draining (" << core.render_pool.Pending() << " frames running)\n";
    log.flush();
    const auto t0 = std::chrono::steady_clock::now();
    const bool frames_done = core.render_pool.Drain(wait);
    const auto left = wait - std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::steady_clock::now() - t0);
    const bool jobs_done = core.job_pool.Drain(std::max(left, std::chrono::milliseconds(0)));
    const auto left_meshes = wait - std::chrono::duration_cast<std::chrono::milliseconds>(
                                        std::chrono::steady_clock::now() - t0);
    const bool meshes_done =
        core.mesh_pool.Drain(std::max(left_meshes, std::chrono::milliseconds(0)));
    if (!frames_done || !jobs_done || !meshes_done) {
        // Calls still rendering would hold gRPC's shutdown forever: leave them to the exit.
        log << "surlens-server: drain timed out after " << config_.drain_timeout_s << " s with "
            << core.render_pool.Pending() + core.job_pool.Pending() + core.mesh_pool.Pending()
            << " jobs unfinished\n";
        log.flush();
        return false;
    }
    if (grpc_) {
        grpc_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
        grpc_->Wait();
    }
    if (state_) {
        state_->CloseAll();
        for (int i = 0; i < 100 && state_->Sessions() > 0; ++i) {
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }
    work_.reset();
    core.io.stop();
    for (auto& t : io_threads_) t.join();
    io_threads_.clear();
    grpc_.reset();
    log << "surlens-server: stopped\n";
    log.flush();
    return true;
}

}  // namespace surlens::server
