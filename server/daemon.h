// The daemon's life: start (store, renderer, gRPC, HTTP, demo volume), serve, drain on a signal.
#pragma once

#include <grpcpp/grpcpp.h>

#include <boost/asio/ssl/context.hpp>
#include <cstddef>
#include <memory>
#include <ostream>
#include <string>
#include <thread>
#include <vector>

#include "server/config.h"

namespace surlens::server {

class DaemonContext;
class DicomScp;
class Listener;
class SharedState;
class VolumeServiceImpl;
class RenderServiceImpl;
class MeshServiceImpl;
class PacsServiceImpl;

class Daemon {
  public:
    explicit Daemon(Config config);
    ~Daemon();
    Daemon(const Daemon&) = delete;
    Daemon& operator=(const Daemon&) = delete;

    // Opens everything and starts listening; throws std::exception with a sentence for the
    // operator when something cannot start (a port in use, unreadable TLS files, a bad state
    // folder, --backend cuda without a device). `out` gets the start-up lines (URL, backend).
    void Start(std::ostream& out);

    int grpc_port() const { return grpc_port_; }
    int dicom_port() const { return dicom_port_; }  // -1: off
    int http_port() const { return http_port_; }

    // Stops accepting sessions, lets running frames finish (at most --drain-timeout-s), closes
    // everything. Returns true when everything finished in time; false when work was still
    // running at the deadline (the caller then exits without waiting for it).
    bool Drain(std::ostream& log);

  private:
    // Start's steps, in order: the store and the DICOM archive (returns the volumes found), gRPC
    // (returns the PACS line of the start-up message), HTTP and WebSocket, the DICOM node
    // (returns its line; empty when off), the start-up lines, the demo volume on the job pool.
    std::size_t OpenState();
    std::string StartGrpc(const std::string& cert, const std::string& key);
    void StartHttp(const std::string& cert, const std::string& key);
    std::string StartDicom();
    void PrintStartup(std::ostream& out, std::size_t volumes, const std::string& pacs_line,
                      const std::string& dicom_line);
    void LoadDemo();

    Config config_;
    std::unique_ptr<DaemonContext> core_;
    std::unique_ptr<DicomScp> dicom_;
    std::unique_ptr<VolumeServiceImpl> volume_service_;
    std::unique_ptr<RenderServiceImpl> render_service_;
    std::unique_ptr<MeshServiceImpl> mesh_service_;
    std::unique_ptr<PacsServiceImpl> pacs_service_;
    std::unique_ptr<grpc::Server> grpc_;
    std::unique_ptr<boost::asio::ssl::context> tls_;
    std::shared_ptr<SharedState> state_;
    std::shared_ptr<Listener> listener_;
    std::unique_ptr<boost::asio::executor_work_guard<boost::asio::io_context::executor_type>> work_;
    std::vector<std::thread> io_threads_;
    int grpc_port_ = 0, http_port_ = 0, dicom_port_ = -1;
    bool drained_ = false;
};

}  // namespace surlens::server
