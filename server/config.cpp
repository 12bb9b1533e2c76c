#include "server/config.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

#include "server/dicomweb_client.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

struct Flag {
    const char* name;  // without the leading dashes
    const char* arg;   // value placeholder; nullptr: a switch
    const char* help;
    bool repeatable = false;
};

const std::vector<Flag>& Flags() {
    static const std::vector<Flag> flags = {
        {"host", "ADDR", "address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)"},
        {"grpc-port", "N", "gRPC port (default 50051; 0 picks a free port)"},
        {"http-port", "N", "HTTP/WebSocket port (default 8080; 0 picks a free port)"},
        {"data-root", "DIR",
         "folder that LoadVolume paths are relative to; repeatable (environment: a ':'-separated "
         "list). Default: the repository's data/ folder. Top-level symbolic links in a root count "
         "as roots too; any other path leaving every root is refused",
         true},
        {"state-dir", "DIR",
         "where loaded volumes are kept across restarts (default ~/.cache/surlens, or "
         "./.surlens-state without $HOME)"},
        {"web-root", "DIR", "static files for the browser (default: the repository's web-client/)"},
        {"token-file", "FILE",
         "file holding the bearer token clients must send (SURLENS_TOKEN gives the token itself)"},
        {"no-demo", nullptr, "do not load the demo volume at start-up"},
        {"demo", "PATH",
         "demo volume to load at start-up (default: data/mricron/ch2better.nii.gz)"},
        {"backend", "NAME", "renderer: auto (CUDA when a device is present), cpu or cuda"},
        {"tls-cert", "FILE", "PEM certificate chain: serve gRPC and HTTPS/WSS over TLS"},
        {"tls-key", "FILE", "PEM private key for --tls-cert"},
        {"allow-origin", "ORIGIN",
         "WebSocket Origin allowed besides the daemon's own host, e.g. https://viewer.example; "
         "repeatable (environment: a ','-separated list)",
         true},
        {"max-sessions", "N",
         "interactive sessions (gRPC streams + WebSockets) at once (default 64)"},
        {"hello-timeout-s", "S",
         "with a token set, how long a WebSocket that has not authenticated may wait before "
         "sending hello; it holds no session slot meanwhile and is closed after (default 5)"},
        {"max-sessions-per-address", "N",
         "interactive sessions one client address may hold at once, so that one client cannot "
         "take every slot; also the WebSockets one address may have waiting for their hello "
         "(default 16)"},
        {"max-uploads", "N", "UploadVolume streams received at once; more are refused (default 4)"},
        {"max-upload-spool-bytes", "BYTES",
         "upload bytes held on disk at once, all uploads together, while they arrive and are "
         "read; an upload that would pass it is refused (default 16G)"},
        {"max-frame", "WxH", "largest frame a client may ask for (default 4096x4096)"},
        {"max-volume-bytes", "BYTES",
         "largest volume (voxel bytes) and largest upload; K, M, G suffixes (default 8G)"},
        {"max-message-bytes", "BYTES", "largest gRPC message (default 64M)"},
        {"max-ws-message-bytes", "BYTES", "largest WebSocket message from a client (default 1M)"},
        {"max-update-rate", "N",
         "scene updates rendered per session per second; more are coalesced (default 60)"},
        {"still-delay-ms", "MS",
         "quiet time after the last update before the lossless still frame (default 150)"},
        {"send-lowat-bytes", "BYTES",
         "unsent bytes the kernel may hold per HTTP/WebSocket connection before a frame counts "
         "as written, so that a slow link gets the newest frame instead of a queue of old ones "
         "(TCP_NOTSENT_LOWAT; default 16K; 0: the kernel's default)"},
        {"progressive-still-ms", "MS",
         "a view whose last interactive frame took at least MS to render gets its still frame in "
         "two passes: first at full resolution with the interactive step, then the refined still; "
         "a new update cancels a still in flight either way (default 20; 0: always two passes; "
         "off: one pass)"},
        {"no-h264", nullptr,
         "never send H.264 moving frames: the hello does not offer them, views that ask get "
         "JPEG, and FFmpeg is not loaded at start (movies still load it)"},
        {"link-target-fps", "FPS",
         "interactive frames per second a view's link should carry: where writing a frame takes "
         "longer, the next frames get a lower JPEG quality and then a smaller render, and they "
         "come back as the link keeps up; the still is never reduced (default 24; 0: off)"},
        {"render-workers", "N",
         "frames rendered at once (default: 2 on the CPU backend, one per core up to 8 on "
         "CUDA)"},
        {"large-frame-pixels", "N",
         "frames of more pixels than this are large: they render on at most render-workers - 1 "
         "workers at once (1 with --render-workers 1), their tiles interleaved with other "
         "frames', so small frames keep their latency while huge ones run (default 2097152, "
         "about 1920x1080)"},
        {"job-workers", "N",
         "volume loads, uploads, PACS searches and retrieves, and data-root listings at once "
         "(default 2)"},
        {"mesh-workers", "N",
         "isosurface meshes extracted at once, for gRPC and HTTP together (default 1)"},
        {"max-mesh-queue", "N",
         "mesh requests that may wait for a mesh worker; more are refused as busy (default 4)"},
        {"max-mesh-triangles", "N",
         "largest mesh, in triangles, before smoothing and decimation (default 50000000)"},
        {"http-threads", "N", "threads serving HTTP and WebSockets (default 2)"},
        {"cache-bytes", "BYTES", "voxel bytes the volume store keeps in memory (default 8G)"},
        {"drain-timeout-s", "S",
         "on SIGTERM/SIGINT, how long running frames may take to finish (default 10)"},
        {"ports-file", "FILE", "write the bound ports as JSON to FILE once listening"},
        {"pacs-dicomweb", "URL",
         "DICOMweb PACS to search (QIDO-RS) and retrieve series from (WADO-RS), e.g. "
         "https://pacs.example/dicom-web (docs/PACS.md)"},
        {"pacs-dimse", "AE@HOST:PORT",
         "DIMSE PACS without DICOMweb: C-FIND to search, C-MOVE to retrieve into --dicom-port "
         "(docs/PACS.md)"},
        {"pacs-credentials", "FILE",
         "credentials for --pacs-dicomweb: one line 'basic USER:PASSWORD' or 'bearer TOKEN'"},
        {"dicom-port", "N",
         "run a DICOM storage node (C-ECHO, C-STORE) on this port of --host (0 picks a free "
         "port; default: off)"},
        {"ae-title", "AE", "the DICOM node's AE title (default SURLENS)"},
        {"dicom-peers", "FILE",
         "the DICOM nodes that may send, one 'AE_TITLE HOST PORT' per line (see docs/PACS.md)"},
        {"dicom-accept-any", nullptr,
         "accept any calling AE title from any host (a lab setting; default: the peers file only)"},
        {"dicom-quiet-s", "S",
         "a received series becomes a volume once its senders are done and no instance came for "
         "this long (default 3)"},
        {"dicom-max-associations", "N", "DICOM associations served at once (default 8)"},
        {"dicom-max-instance-bytes", "BYTES",
         "largest DICOM instance received; a larger one ends its association (default 1G)"},
        {"dicom-quota-bytes", "BYTES",
         "bytes the received instances may occupy; more are answered A700 (default: no quota)"},
        {"help", nullptr, "print this help and exit"},
    };
    return flags;
}

std::string EnvName(const std::string& flag) {
    std::string s = "SURLENS_";
    for (char c : flag) {
        s += c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    }
    return s;
}

const Flag* FindFlag(const std::string& name) {
    for (const auto& f : Flags()) {
        if (name == f.name) return &f;
    }
    return nullptr;
}

std::string Trim(const std::string& s) {
    std::size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return s.substr(a, b - a);
}

std::vector<std::string> Split(const std::string& s, char sep) {
    std::vector<std::string> out;
    std::string cur;
    std::istringstream in(s);
    while (std::getline(in, cur, sep)) {
        cur = Trim(cur);
        if (!cur.empty()) out.push_back(cur);
    }
    return out;
}

class BadValue : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

std::int64_t ParseInt(const std::string& flag, const std::string& v, std::int64_t lo,
                      std::int64_t hi) {
    std::int64_t x = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), x);
    if (r.ec != std::errc() || r.ptr != v.data() + v.size() || x < lo || x > hi) {
        throw BadValue("--" + flag + ": '" + v + "' is not a whole number in " +
                       std::to_string(lo) + ".." + std::to_string(hi) + ".");
    }
    return x;
}

double ParseDouble(const std::string& flag, const std::string& v, double lo, double hi) {
    double x = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), x);
    if (r.ec != std::errc() || r.ptr != v.data() + v.size() || !(x >= lo && x <= hi)) {
        std::ostringstream m;
        m << "--" << flag << ": '" << v << "' is not a number in " << lo << ".." << hi << ".";
        throw BadValue(m.str());
    }
    return x;
}

std::uint64_t ParseBytes(const std::string& flag, const std::string& v) {
    std::string digits = v;
    std::uint64_t mult = 1;
    if (!digits.empty()) {
        const char c = static_cast<char>(std::toupper(static_cast<unsigned char>(digits.back())));
        if (c == 'K' || c == 'M' || c == 'G' || c == 'T') {
            mult = c == 'K'   ? 1ull << 10
                   : c == 'M' ? 1ull << 20
                   : c == 'G' ? 1ull << 30
                              : 1ull << 40;
            digits.pop_back();
        }
    }
    std::uint64_t x = 0;
    const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), x);
    if (digits.empty() || r.ec != std::errc() || r.ptr != digits.data() + digits.size() || x == 0 ||
        x > (std::numeric_limits<std::uint64_t>::max() / mult)) {
        throw BadValue("--" + flag + ": '" + v +
                       "' is not a positive byte count (digits with an optional K, M, G or T).");
    }
    return x * mult;
}

int ParsePort(const std::string& flag, const std::string& v) {
    return static_cast<int>(ParseInt(flag, v, 0, 65535));
}

void Apply(const std::string& name, const std::string& value, Config* c) {
    if (name == "host") {
        if (value.empty()) throw BadValue("--host: the address is empty.");
        c->host = value;
    } else if (name == "grpc-port") {
        c->grpc_port = ParsePort(name, value);
    } else if (name == "http-port") {
        c->http_port = ParsePort(name, value);
    } else if (name == "data-root") {
        c->data_roots.emplace_back(value);
    } else if (name == "state-dir") {
        c->state_dir = value;
    } else if (name == "web-root") {
        c->web_root = value;
    } else if (name == "token-file") {
        c->token_file = value;
    } else if (name == "no-demo") {
        c->demo = false;
    } else if (name == "no-h264") {
        c->h264 = false;
    } else if (name == "demo") {
        c->demo_path = value;
    } else if (name == "backend") {
        if (!ParseBackend(value, &c->backend)) {
            throw BadValue("--backend: '" + value + "' is not one of auto, cpu, cuda.");
        }
    } else if (name == "tls-cert") {
        c->tls_cert = value;
    } else if (name == "tls-key") {
        c->tls_key = value;
    } else if (name == "allow-origin") {
        c->allow_origins.push_back(value);
    } else if (name == "max-sessions") {
        c->max_sessions = static_cast<int>(ParseInt(name, value, 1, 100000));
    } else if (name == "hello-timeout-s") {
        c->hello_timeout_s = ParseDouble(name, value, 0.1, 3600);
    } else if (name == "max-sessions-per-address") {
        c->max_sessions_per_address = static_cast<int>(ParseInt(name, value, 1, 100000));
    } else if (name == "max-uploads") {
        c->max_uploads = static_cast<int>(ParseInt(name, value, 1, 100000));
    } else if (name == "max-upload-spool-bytes") {
        c->max_upload_spool_bytes = ParseBytes(name, value);
    } else if (name == "max-frame") {
        const auto x = value.find_first_of("xX");
        if (x == std::string::npos) throw BadValue("--max-frame: '" + value + "' is not WxH.");
        c->max_width = static_cast<int>(ParseInt(name, value.substr(0, x), 1, 16384));
        c->max_height = static_cast<int>(ParseInt(name, value.substr(x + 1), 1, 16384));
    } else if (name == "max-volume-bytes") {
        c->max_volume_bytes = ParseBytes(name, value);
    } else if (name == "max-message-bytes") {
        c->max_message_bytes = ParseBytes(name, value);
        if (c->max_message_bytes > (1ull << 31) - 1) {
            throw BadValue("--max-message-bytes: gRPC messages are limited to 2 GiB.");
        }
    } else if (name == "max-ws-message-bytes") {
        c->max_ws_message_bytes = ParseBytes(name, value);
    } else if (name == "max-update-rate") {
        c->max_update_rate = ParseDouble(name, value, 0.1, 10000);
    } else if (name == "still-delay-ms") {
        c->still_delay_ms = static_cast<int>(ParseInt(name, value, 0, 600000));
    } else if (name == "send-lowat-bytes") {
        const std::uint64_t b = value == "0" ? 0 : ParseBytes(name, value);
        if (b > (64u << 20)) throw BadValue("--send-lowat-bytes: at most 64M.");
        c->send_lowat_bytes = static_cast<int>(b);
    } else if (name == "progressive-still-ms") {
        c->progressive_still_ms =
            value == "off" ? -1 : static_cast<int>(ParseInt(name, value, 0, 600000));
    } else if (name == "link-target-fps") {
        c->link_target_fps = ParseDouble(name, value, 0, 240);
    } else if (name == "render-workers") {
        c->render_workers = static_cast<int>(ParseInt(name, value, 1, 256));
    } else if (name == "large-frame-pixels") {
        c->large_frame_pixels = ParseInt(name, value, 1, std::int64_t{16384} * 16384);
    } else if (name == "job-workers") {
        c->job_workers = static_cast<int>(ParseInt(name, value, 1, 256));
    } else if (name == "mesh-workers") {
        c->mesh_workers = static_cast<int>(ParseInt(name, value, 1, 256));
    } else if (name == "max-mesh-queue") {
        c->max_mesh_queue = static_cast<int>(ParseInt(name, value, 0, 100000));
    } else if (name == "max-mesh-triangles") {
        c->max_mesh_triangles = static_cast<std::uint64_t>(ParseInt(name, value, 1, 1'000'000'000));
    } else if (name == "http-threads") {
        c->http_threads = static_cast<int>(ParseInt(name, value, 1, 256));
    } else if (name == "cache-bytes") {
        c->cache_bytes = ParseBytes(name, value);
    } else if (name == "drain-timeout-s") {
        c->drain_timeout_s = ParseDouble(name, value, 0, 3600);
    } else if (name == "ports-file") {
        c->ports_file = value;
    } else if (name == "pacs-dicomweb") {
        if (value.rfind("http://", 0) != 0 && value.rfind("https://", 0) != 0) {
            throw BadValue("--pacs-dicomweb: '" + value + "' is not an http:// or https:// URL.");
        }
        c->pacs_dicomweb = value;
    } else if (name == "pacs-dimse") {
        const auto at = value.find('@');
        const auto colon = value.rfind(':');
        if (at == std::string::npos || at == 0 || at > 16 || colon == std::string::npos ||
            colon < at + 2) {
            throw BadValue("--pacs-dimse: '" + value +
                           "' is not AE@HOST:PORT (an AE title of 1..16 characters).");
        }
        for (char ch : value.substr(0, at)) {
            if (!std::isprint(static_cast<unsigned char>(ch)) || ch == '\\') {
                throw BadValue("--pacs-dimse: the AE title holds characters DICOM does not allow.");
            }
        }
        c->pacs_dimse_ae = value.substr(0, at);
        c->pacs_dimse_host = value.substr(at + 1, colon - at - 1);
        c->pacs_dimse_port = static_cast<int>(ParseInt(name, value.substr(colon + 1), 1, 65535));
    } else if (name == "pacs-credentials") {
        c->pacs_credentials = value;
    } else if (name == "dicom-port") {
        c->dicom_port = ParsePort(name, value);
    } else if (name == "ae-title") {
        c->ae_title = value;
        if (value.empty() || value.size() > 16 || value.find('\\') != std::string::npos ||
            value.find_first_not_of(' ') == std::string::npos) {
            throw BadValue("--ae-title: '" + value +
                           "' is not an AE title (1 to 16 characters, no backslash).");
        }
    } else if (name == "dicom-peers") {
        c->dicom_peers = value;
    } else if (name == "dicom-accept-any") {
        c->dicom_accept_any = true;
    } else if (name == "dicom-quiet-s") {
        c->dicom_quiet_s = ParseDouble(name, value, 0, 3600);
    } else if (name == "dicom-max-associations") {
        c->dicom_max_associations = static_cast<int>(ParseInt(name, value, 1, 1000));
    } else if (name == "dicom-max-instance-bytes") {
        c->dicom_max_instance_bytes = ParseBytes(name, value);
    } else if (name == "dicom-quota-bytes") {
        c->dicom_quota_bytes = ParseBytes(name, value);
    }
}

bool Truthy(const std::string& v) {
    std::string s;
    for (char ch : v) s += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return s == "1" || s == "true" || s == "yes" || s == "on";
}

// The first existing `relative` under the baked-in source folder or a parent of the executable.
std::optional<fs::path> FindRepoPath(const fs::path& exe, const fs::path& relative) {
    std::vector<fs::path> bases;
#ifdef SURLENS_SOURCE_DIR
    bases.emplace_back(SURLENS_SOURCE_DIR);
#endif
    std::error_code ec;
    fs::path dir = exe.parent_path();
    for (int up = 0; up < 5 && !dir.empty(); ++up) {
        bases.push_back(dir);
        if (dir == dir.parent_path()) break;
        dir = dir.parent_path();
    }
    for (const auto& b : bases) {
        const fs::path p = b / relative;
        if (fs::exists(p, ec)) return p;
    }
    return std::nullopt;
}

}  // namespace

std::string HelpText() {
    std::ostringstream o;
    o << "usage: surlens-server [options]\n\n"
         "The SurLens render daemon: gRPC (VolumeService, RenderService, MeshService, health,\n"
         "reflection) and HTTP (the browser client, /ws, /healthz, /metrics).\n"
         "Every option can also be set through the environment variable shown; flags win.\n\n";
    for (const auto& f : Flags()) {
        o << "  --" << f.name << (f.arg ? std::string(" ") + f.arg : "") << "\n";
        std::string text = std::string(f.help) + ".";
        if (std::string(f.name) != "help") text += " [" + EnvName(f.name) + "]";
        // Wrapped at 80 columns under a 6-space indent.
        std::istringstream words(text);
        std::string word, line;
        while (words >> word) {
            if (!line.empty() && line.size() + 1 + word.size() > 74) {
                o << "      " << line << "\n";
                line.clear();
            }
            line += (line.empty() ? "" : " ") + word;
        }
        if (!line.empty()) o << "      " << line << "\n";
    }
    o << "  SURLENS_TOKEN\n      the bearer token itself (instead of --token-file).\n\n"
         "With no options: listens on 127.0.0.1 (gRPC 50051, HTTP 8080), keeps volumes in\n"
         "~/.cache/surlens, serves the repository's data/ and web-client/ folders and loads the\n"
         "Colin27 demo volume. Exit status: 0 after a clean shutdown (SIGTERM/SIGINT), 1 when\n"
         "start-up fails (a port in use, a bad option, unreadable TLS files), 2 for usage "
         "errors.\n";
    return o.str();
}

ParseResult ParseConfig(const std::vector<std::string>& args, const GetEnv& getenv,
                        const fs::path& exe, Config* config) {
    ParseResult result;
    Config& c = *config;
    try {
        // Environment first, then flags (which win; repeatable flags replace the environment's
        // list rather than adding to it).
        for (const auto& f : Flags()) {
            if (std::string(f.name) == "help") continue;
            const char* v = getenv(EnvName(f.name).c_str());
            if (!v || !*v) continue;
            const std::string value = v;
            if (!f.arg) {
                if (Truthy(value)) Apply(f.name, "", &c);
            } else if (std::string(f.name) == "data-root") {
                for (const auto& p : Split(value, ':')) Apply(f.name, p, &c);
            } else if (std::string(f.name) == "allow-origin") {
                for (const auto& p : Split(value, ',')) Apply(f.name, p, &c);
            } else {
                Apply(f.name, value, &c);
            }
        }
        if (const char* t = getenv("SURLENS_TOKEN"); t && *t) c.token = Trim(t);

        bool flag_roots = false, flag_origins = false;
        for (std::size_t i = 0; i < args.size(); ++i) {
            std::string a = args[i];
            if (a.rfind("--", 0) != 0) {
                result.exit_code = 2;
                result.message = "unexpected argument '" + a + "' (see --help).";
                return result;
            }
            a = a.substr(2);
            std::optional<std::string> value;
            if (const auto eq = a.find('='); eq != std::string::npos) {
                value = a.substr(eq + 1);
                a = a.substr(0, eq);
            }
            const Flag* f = FindFlag(a);
            if (!f) {
                result.exit_code = 2;
                result.message = "unknown option --" + a + " (see --help).";
                return result;
            }
            if (a == "help") {
                result.exit_code = 0;
                result.message = HelpText();
                return result;
            }
            if (f->arg && !value) {
                if (i + 1 >= args.size()) {
                    result.exit_code = 2;
                    result.message = "--" + a + " needs a value (" + f->arg + ").";
                    return result;
                }
                value = args[++i];
            }
            if (!f->arg && value) {
                result.exit_code = 2;
                result.message = "--" + a + " takes no value.";
                return result;
            }
            if (a == "data-root" && !flag_roots) {
                c.data_roots.clear();
                flag_roots = true;
            }
            if (a == "allow-origin" && !flag_origins) {
                c.allow_origins.clear();
                flag_origins = true;
            }
            if (a == "token-file") c.token.clear();
            Apply(a, value.value_or(""), &c);
        }
    } catch (const BadValue& e) {
        result.exit_code = 2;
        result.message = e.what();
        return result;
    }

    // Defaults that depend on the file system.
    if (c.state_dir.empty()) {
        const char* home = getenv("HOME");
        c.state_dir = (home && *home) ? fs::path(home) / ".cache" / "surlens"
                                      : fs::current_path() / ".surlens-state";
    }
    if (c.data_roots.empty()) {
        if (auto p = FindRepoPath(exe, "data")) c.data_roots.push_back(*p);
    }
    if (c.web_root.empty()) {
        if (auto p = FindRepoPath(exe, "web-client")) c.web_root = *p;
    }
    if (c.demo && c.demo_path.empty()) {
        for (const auto& root : c.data_roots) {
            std::error_code ec;
            const fs::path p = root / "mricron" / "ch2better.nii.gz";
            if (fs::exists(p, ec)) {
                c.demo_path = p;
                break;
            }
        }
        if (c.demo_path.empty()) {
            if (auto p = FindRepoPath(exe, "data/mricron/ch2better.nii.gz")) c.demo_path = *p;
        }
    }
    if (c.tls_cert.empty() != c.tls_key.empty()) {
        result.exit_code = 2;
        result.message = "--tls-cert and --tls-key go together: give both or neither.";
        return result;
    }
    if (!c.token_file.empty()) {
        std::ifstream in(c.token_file, std::ios::binary);
        if (!in) {
            result.exit_code = 1;
            result.message = "--token-file: cannot read " + c.token_file.string() + ".";
            return result;
        }
        std::string token((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        if (token.size() > 4096) {
            result.exit_code = 1;
            result.message = "--token-file: the token is longer than 4096 bytes.";
            return result;
        }
        c.token = Trim(token);
        if (c.token.empty()) {
            result.exit_code = 1;
            result.message = "--token-file: " + c.token_file.string() + " is empty.";
            return result;
        }
    }
    if (!c.pacs_dicomweb.empty() && !c.pacs_dimse_ae.empty()) {
        result.exit_code = 2;
        result.message = "--pacs-dicomweb and --pacs-dimse: configure one PACS, not both.";
        return result;
    }
    if (!c.pacs_credentials.empty()) {
        if (c.pacs_dicomweb.empty()) {
            result.exit_code = 2;
            result.message = "--pacs-credentials is for --pacs-dicomweb; give the URL too.";
            return result;
        }
        try {
            c.pacs_authorization = ReadPacsCredentials(c.pacs_credentials);
        } catch (const std::exception& e) {
            result.exit_code = 1;
            result.message = e.what();
            return result;
        }
    }
    for (char ch : c.token) {
        if (!std::isgraph(static_cast<unsigned char>(ch))) {
            result.exit_code = 1;
            result.message = "the token holds spaces or control characters; use printable ASCII.";
            return result;
        }
    }
    result.run = true;
    return result;
}

}  // namespace surlens::server
