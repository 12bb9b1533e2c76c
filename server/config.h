// The daemon's configuration: command-line flags, each also settable through an environment
// variable SURLENS_<FLAG_IN_CAPS> (flags win), with defaults that make a bare `surlens-server`
// serve the demo volume on localhost.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "renderer/renderer.h"

namespace surlens::server {

struct Config {
    std::string host = "127.0.0.1";
    int grpc_port = 50051;
    int http_port = 8080;
    std::vector<std::filesystem::path> data_roots;  // empty after parsing: the repo's data/
    std::filesystem::path state_dir;
    std::filesystem::path web_root;
    std::filesystem::path token_file;
    std::string token;  // from the token file or SURLENS_TOKEN; empty: no authentication
    bool demo = true;
    std::filesystem::path demo_path;  // empty: Colin27 from the data folder
    Backend backend = Backend::kAuto;
    std::filesystem::path tls_cert, tls_key;
    std::vector<std::string> allow_origins;
    int max_sessions = 64;
    // Admission limits against one client holding the daemon (issue 13, security review).
    double hello_timeout_s = 5;         // an unauthenticated WebSocket must send hello by then
    int max_sessions_per_address = 16;  // sessions (gRPC streams + WebSockets) per client address
    int max_uploads = 4;                // UploadVolume streams at once
    // Upload bytes on disk at once, all uploads together.
    std::uint64_t max_upload_spool_bytes = 16ull << 30;
    int max_width = 4096, max_height = 4096;
    std::uint64_t max_volume_bytes = 8ull << 30;      // voxel bytes of one volume and upload size
    std::uint64_t max_message_bytes = 64ull << 20;    // gRPC messages (upload chunks, requests)
    std::uint64_t max_ws_message_bytes = 1ull << 20;  // WebSocket control messages
    double max_update_rate = 60;                      // scene updates rendered per session per s
    int still_delay_ms = 150;
    // Unsent bytes the kernel may hold per HTTP/WebSocket connection (TCP_NOTSENT_LOWAT; 0: the
    // kernel's default, which lets seconds of frames queue on a slow link).
    int send_lowat_bytes = 16384;
    // Two-pass stills for views whose interactive frame takes at least this long (-1: never).
    int progressive_still_ms = 20;
    // Interactive frames a view's link should carry per second; slower links get cheaper frames
    // (server/view_scheduler.h). 0: off.
    double link_target_fps = 24;
    bool h264 = true;  // --no-h264: streamed views never get H.264 frames
    // Frames rendered at once; 0: chosen for the backend (DaemonContext::render_workers): 2 on
    // the CPU backend, whose frames already use every core, and one per core up to 8 on CUDA.
    int render_workers = 0;
    // Frames of more pixels are large: at most render_workers - 1 (at least 1) render at once.
    std::int64_t large_frame_pixels = 2097152;
    int job_workers = 2;
    int mesh_workers = 1;                           // meshes extracted at once (gRPC and HTTP)
    int max_mesh_queue = 4;                         // mesh requests waiting for a worker
    std::uint64_t max_mesh_triangles = 50'000'000;  // larger surfaces are refused
    int http_threads = 2;
    std::uint64_t cache_bytes = 8ull << 30;  // voxel bytes kept in memory by the volume store
    double drain_timeout_s = 10;
    std::filesystem::path ports_file;  // written with the bound ports once listening

    // PACS query/retrieve (docs/PACS.md): at most one of the two.
    std::string pacs_dicomweb;                   // DICOMweb base URL, http(s)://host:port/prefix
    std::string pacs_dimse_ae, pacs_dimse_host;  // --pacs-dimse AE@host:port
    int pacs_dimse_port = 0;
    std::filesystem::path pacs_credentials;
    std::string pacs_authorization;  // Authorization header value from the credentials file

    // The DICOM storage node (C-ECHO and C-STORE SCP, server/dicom_scp.h): off while
    // dicom_port < 0.
    int dicom_port = -1;
    std::string ae_title = "SURLENS";
    std::filesystem::path dicom_peers;  // who may send: "AE_TITLE HOST PORT" lines
    bool dicom_accept_any = false;      // any calling AE title (a lab, never a hospital network)
    double dicom_quiet_s = 3;           // a series becomes a volume after this quiet time
    int dicom_max_associations = 8;
    std::uint64_t dicom_max_instance_bytes = 1ull << 30;
    std::uint64_t dicom_quota_bytes = 0;  // bytes under <state>/dicom; 0: no quota
    bool Dicom() const { return dicom_port >= 0; }

    bool Tls() const { return !tls_cert.empty(); }
};

// The outcome of parsing: run the daemon, or exit with `exit_code` after printing `message`
// (the help text on stdout for --help, an error on stderr otherwise).
struct ParseResult {
    bool run = false;
    int exit_code = 0;
    std::string message;
};

using GetEnv = std::function<const char*(const char*)>;

// Parses flags and environment into `config`, fills defaults that depend on the file system
// (state dir, data root, web root, demo volume) and reads the token file. `exe` is argv[0]'s
// resolved path, used to find the repository's web-client/ and data/ folders.
ParseResult ParseConfig(const std::vector<std::string>& args, const GetEnv& getenv,
                        const std::filesystem::path& exe, Config* config);

// The --help text.
std::string HelpText();

}  // namespace surlens::server
