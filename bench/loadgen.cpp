// surlens-loadgen: a load generator for the daemon's WebSocket (/ws, docs/PROTOCOL.md). It opens N
// sessions, loads or picks a volume, and drives each session as a person dragging the camera:
// scene updates at a fixed rate along a turning path for T seconds, then a pause that must end in a
// still frame. It records update-to-frame latency (matched by updateId, as the viewer's
// connection.js does), frames and bytes per second, frames out of order, and the time to the still
// (and to a full-resolution preview first pass, when the daemon sends one), per session and in
// total: DIR/summary.json, DIR/frames.csv, DIR/latency.svg (docs/BENCHMARKS.md). With --reconnect,
// a session whose connection drops mid-run (a daemon behind a proxy killed) connects again through
// the same URL, as the viewer does, sending back the proxy's affinity cookie; it counts the
// reconnects and the time from the drop to its first frame after it (docs/SCALE_OUT.md). Each
// session's last interactive frame is compared with the lossless still of the same camera that ends
// its pause (PSNR and 99th percentile error: what the pause's still corrects).
//
// It speaks the documented wire protocol only (JSON via Boost.JSON, "SLF1" binary frames); it links
// neither the server library nor the protos, only the renderer library for its PNG/JPEG decoders
// and bilinear resize. One thread, one io_context, every session async.
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/json.hpp>
#include <boost/json/src.hpp>  // header-only Boost.JSON, compiled once into this tool
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bench/svg.h"
#include "renderer/image.h"

namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace http = beast::http;
namespace json = boost::json;
namespace fs = std::filesystem;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using Ms = std::chrono::duration<double, std::milli>;

constexpr int kMaxSessions = 256;
constexpr double kMaxSeconds = 600;
constexpr double kSetupBudgetS = 60;  // connecting, authenticating and loading the volume
constexpr std::size_t kMaxFrameMessage = 256u << 20;

const char* const kUsage =
    R"(surlens-loadgen: drives N WebSocket sessions of a running SurLens daemon as
people dragging the camera, and measures what they get back.

This is a load tool: it makes the daemon render as fast as it can for every session. Point it at
your own daemon, on this machine (loopback addresses only, unless --allow-remote).

Usage:
  surlens-loadgen --url ws://HOST:PORT/ws --sessions N --seconds S --out DIR [options]

Options:
  --url URL               the daemon's WebSocket, ws://HOST:PORT/ws (plain ws:// only)
  --token-file FILE       the daemon's token (sent as {"hello": {"token": ...}})
  --sessions N            sessions at once, 1..256 (the daemon allows 16 per client address
                          unless started with a larger --max-sessions-per-address)
  --seconds S             how long each session drags, 0 < S <= 600
  --size WxH              frame size (default 256x256)
  --rate HZ               scene updates per second per session while dragging (default 120)
  --turn-deg-per-s D      how fast the camera turns about the volume (default 90)
  --bandwidth-mbit M      cap each session's reading to M Mbit/s (token bucket; a slow link)
  --format jpeg|h264      the moving frames' format asked for (default jpeg; h264: one H.264
                          stream per session, docs/PROTOCOL.md "H.264 frames", decoded with
                          ffmpeg for interactive_vs_still where ffmpeg is installed)
  --volume PATH           load PATH (relative to the daemon's data root); default: the first
                          volume of listVolumes
  --pause-ms MS           quiet time after the drag; the still frame must arrive (default 1000)
  --stall-ms MS           a session with updates outstanding and no frame for MS fails (default
                          10000)
  --reconnect N           a session whose connection drops during the drag or the pause (closed
                          or reset: a daemon behind a proxy killed) connects again through --url,
                          up to N times (default 0: a drop fails the session). As the viewer does,
                          it sends back the cookies the proxy set (its affinity cookie), says
                          hello, asks for its volume by id (loads --volume again where the daemon
                          lacks it) and goes on with a new update of its camera. A session not
                          back within --stall-ms of the drop fails; a stall (connection open, no
                          frames) fails as without --reconnect. summary.json lists each reconnect
                          (when, why, attempts, drop to open and to the first frame, cookies)
  --allow-remote          allow a daemon that is not on a loopback address
  --out DIR               writes DIR/summary.json, DIR/frames.csv, DIR/latency.svg

summary.json's interactive_vs_still (per session, and in total the worst: lowest psnr_db, highest
p99_error; null where not measured): the session's last interactive (not preview) frame of the
last camera sent before the pause against the lossless still that ends the pause, both of the same
update id, the interactive frame resized (bilinear) to the still's size as a viewer scales it to
its pane: psnr_db over R, G, B (8 bits; 99 when identical) and p99_error, the 99th percentile of
each pixel's max(|dR|, |dG|, |dB|) in 8-bit levels.

Exit status: 0 when every session got frames in order and its still frame (after reconnecting,
with --reconnect); 1 when the daemon refused (token, session limit), a session stalled or failed,
or the global deadline passed; 2 for a bad command line.
)";

// ---------------------------------------------------------------------------------------------
// Options

struct Options {
    std::string url, host, port, target;
    fs::path token_file;
    std::string token;
    int sessions = 0;
    double seconds = 0;
    int width = 256, height = 256;
    double rate = 120;
    double turn_deg_per_s = 90;
    double bandwidth_mbit = 0;  // 0: no cap
    bool h264 = false;          // --format h264
    std::string volume;
    int pause_ms = 1000;
    int stall_ms = 10000;
    int reconnect = 0;  // reconnects per session after a drop (0: a drop fails it)
    bool allow_remote = false;
    fs::path out;
};

struct UsageError {
    std::string message;
};

double ParseNumber(const std::string& flag, const std::string& v, double lo, double hi) {
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(x) || x < lo || x > hi) {
        std::ostringstream m;
        m << "--" << flag << ": '" << v << "' is not a number in " << lo << ".." << hi << ".";
        throw UsageError{m.str()};
    }
    return x;
}

int ParseInt(const std::string& flag, const std::string& v, int lo, int hi) {
    const double x = ParseNumber(flag, v, lo, hi);
    if (x != std::floor(x)) {
        throw UsageError{"--" + flag + ": '" + v + "' is not a whole number."};
    }
    return static_cast<int>(x);
}

std::string Trim(std::string s) {
    const auto a = s.find_first_not_of(" \t\r\n");
    if (a == std::string::npos) return "";
    const auto b = s.find_last_not_of(" \t\r\n");
    return s.substr(a, b - a + 1);
}

// ws://HOST[:PORT][/PATH]; HOST may be [v6].
void ParseUrl(Options& o) {
    const std::string& u = o.url;
    if (u.rfind("wss://", 0) == 0) {
        throw UsageError{
            "--url: wss:// is not supported; surlens-loadgen speaks plain ws:// "
            "(run it next to the daemon, on loopback)."};
    }
    if (u.rfind("ws://", 0) != 0) {
        throw UsageError{"--url: '" + u + "' is not a ws://HOST:PORT/ws URL."};
    }
    std::string rest = u.substr(5);
    const auto slash = rest.find('/');
    std::string authority = rest.substr(0, slash);
    o.target = slash == std::string::npos ? "/ws" : rest.substr(slash);
    if (authority.empty()) throw UsageError{"--url: no host in '" + u + "'."};
    if (authority.find('@') != std::string::npos) {
        throw UsageError{"--url: user names in the URL are not supported; use --token-file."};
    }
    if (authority.front() == '[') {
        const auto close = authority.find(']');
        if (close == std::string::npos) throw UsageError{"--url: unclosed '[' in '" + u + "'."};
        o.host = authority.substr(1, close - 1);
        const std::string tail = authority.substr(close + 1);
        o.port = tail.empty() ? "80" : tail.substr(1);
        if (!tail.empty() && tail.front() != ':')
            throw UsageError{"--url: bad port in '" + u + "'."};
    } else {
        const auto colon = authority.rfind(':');
        o.host = authority.substr(0, colon);
        o.port = colon == std::string::npos ? "80" : authority.substr(colon + 1);
    }
    ParseInt("url", o.port, 1, 65535);
}

Options ParseArgs(int argc, char** argv) {
    Options o;
    bool have_seconds = false;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        if (a == "--help" || a == "-h") {
            std::cout << kUsage;
            std::exit(0);
        }
        if (a.rfind("--", 0) != 0) throw UsageError{"unexpected argument '" + a + "'."};
        a = a.substr(2);
        std::string value;
        bool has_value = false;
        if (const auto eq = a.find('='); eq != std::string::npos) {
            value = a.substr(eq + 1);
            a = a.substr(0, eq);
            has_value = true;
        }
        if (a == "allow-remote") {
            o.allow_remote = true;
            continue;
        }
        if (!has_value) {
            if (i + 1 >= argc) throw UsageError{"--" + a + " needs a value."};
            value = argv[++i];
        }
        if (a == "url") {
            o.url = value;
        } else if (a == "token-file") {
            o.token_file = value;
        } else if (a == "sessions") {
            o.sessions = ParseInt(a, value, 1, kMaxSessions);
        } else if (a == "seconds") {
            o.seconds = ParseNumber(a, value, 0.001, kMaxSeconds);
            have_seconds = true;
        } else if (a == "size") {
            const auto x = value.find('x');
            if (x == std::string::npos) throw UsageError{"--size: '" + value + "' is not WxH."};
            o.width = ParseInt("size", value.substr(0, x), 16, 8192);
            o.height = ParseInt("size", value.substr(x + 1), 16, 8192);
        } else if (a == "rate") {
            o.rate = ParseNumber(a, value, 0.1, 1000);
        } else if (a == "turn-deg-per-s") {
            o.turn_deg_per_s = ParseNumber(a, value, 0, 3600);
        } else if (a == "bandwidth-mbit") {
            o.bandwidth_mbit = ParseNumber(a, value, 0.01, 100000);
        } else if (a == "format") {
            if (value != "jpeg" && value != "h264") {
                throw UsageError{"--format: '" + value + "' is neither jpeg nor h264."};
            }
            o.h264 = value == "h264";
        } else if (a == "volume") {
            o.volume = value;
        } else if (a == "pause-ms") {
            o.pause_ms = ParseInt(a, value, 0, 60000);
        } else if (a == "stall-ms") {
            o.stall_ms = ParseInt(a, value, 100, 600000);
        } else if (a == "reconnect") {
            o.reconnect = ParseInt(a, value, 0, 100);
        } else if (a == "out") {
            o.out = value;
        } else {
            throw UsageError{"unknown option --" + a + " (see --help)."};
        }
    }
    if (o.url.empty()) throw UsageError{"--url is required (ws://127.0.0.1:8080/ws)."};
    if (o.sessions == 0)
        throw UsageError{"--sessions is required (1.." + std::to_string(kMaxSessions) + ")."};
    if (!have_seconds) throw UsageError{"--seconds is required (at most 600)."};
    if (o.out.empty()) throw UsageError{"--out DIR is required."};
    ParseUrl(o);
    if (!o.token_file.empty()) {
        std::ifstream in(o.token_file, std::ios::binary);
        if (!in) throw UsageError{"--token-file: cannot read " + o.token_file.string() + "."};
        std::string t((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        if (t.size() > 4096) throw UsageError{"--token-file: the token is over 4096 bytes."};
        o.token = Trim(t);
        if (o.token.empty())
            throw UsageError{"--token-file: " + o.token_file.string() + " is empty."};
    }
    return o;
}

bool IsLoopback(const net::ip::address& a) {
    if (a.is_loopback()) return true;
    if (a.is_v6() && a.to_v6().is_v4_mapped()) {
        return net::ip::make_address_v4(net::ip::v4_mapped, a.to_v6()).is_loopback();
    }
    return false;
}

// ---------------------------------------------------------------------------------------------
// A TCP socket whose reads a token bucket paces: a session's slow link. Reads ask the socket for at
// most as many bytes as the bucket holds and wait for it to refill first, so the kernel's buffers
// fill and TCP flow control slows the daemon's writes, as a real slow link would.

class ThrottledSocket {
  public:
    using executor_type = tcp::socket::executor_type;
    using next_layer_type = tcp::socket;

    ThrottledSocket(net::io_context& io, double bytes_per_s)
        : socket_(io),
          timer_(io),
          rate_(bytes_per_s),
          capacity_(std::max(16384.0, bytes_per_s / 20)),
          tokens_(capacity_),
          last_(Clock::now()) {}

    executor_type get_executor() noexcept { return socket_.get_executor(); }
    tcp::socket& next_layer() noexcept { return socket_; }
    bool limited() const { return rate_ > 0; }

    template <class Buffers, class Token>
    auto async_write_some(const Buffers& buffers, Token&& token) {
        return socket_.async_write_some(buffers, std::forward<Token>(token));
    }

    template <class Buffers, class Token>
    auto async_read_some(const Buffers& buffers, Token&& token) {
        return net::async_compose<Token, void(beast::error_code, std::size_t)>(
            ReadOp<Buffers>{*this, buffers}, token, socket_);
    }

  private:
    void Refill() {
        const auto now = Clock::now();
        tokens_ = std::min(capacity_,
                           tokens_ + rate_ * std::chrono::duration<double>(now - last_).count());
        last_ = now;
    }

    template <class Buffers>
    struct ReadOp {
        ThrottledSocket& s;
        Buffers buffers;

        template <class Self>
        void operator()(Self& self) {
            Step(self);
        }
        template <class Self>
        void operator()(Self& self, beast::error_code ec) {  // the refill timer
            if (ec) return self.complete(ec, 0);
            Step(self);
        }
        template <class Self>
        void operator()(Self& self, beast::error_code ec, std::size_t n) {
            if (s.limited()) s.tokens_ -= static_cast<double>(n);
            self.complete(ec, n);
        }
        template <class Self>
        void Step(Self& self) {
            if (!s.limited()) return s.socket_.async_read_some(buffers, std::move(self));
            s.Refill();
            const double want = std::min(4096.0, s.capacity_);
            if (s.tokens_ < want) {
                const double wait_s = (want - s.tokens_) / s.rate_;
                s.timer_.expires_after(std::chrono::duration_cast<Clock::duration>(
                    std::chrono::duration<double>(wait_s)));
                return s.timer_.async_wait(std::move(self));
            }
            const auto allowed = static_cast<std::size_t>(s.tokens_);
            s.socket_.async_read_some(beast::buffers_prefix(allowed, buffers), std::move(self));
        }
    };

    tcp::socket socket_;
    net::steady_timer timer_;
    double rate_, capacity_, tokens_;
    Clock::time_point last_;
};

// The WebSocket close handshake ends on the TCP socket itself (Beast's customisation point).
template <class Handler>
void async_teardown(beast::role_type role, ThrottledSocket& s, Handler&& handler) {
    websocket::async_teardown(role, s.next_layer(), std::forward<Handler>(handler));
}

// ---------------------------------------------------------------------------------------------
// Results

struct FrameRow {
    int session = 0;
    std::uint64_t update_id = 0, sequence = 0;
    std::string quality;
    bool preview = false;
    std::size_t bytes = 0;
    double latency_ms = NAN;  // since its update was sent (NaN: not one of ours)
    double arrival_ms = 0;    // since the drag began
    // The daemon's own stats: rendering, encoding, and update applied to frame ready.
    double render_ms = NAN, encode_ms = NAN, server_ms = NAN;
    // JPEG quality and render width used, and the link the daemon measured (0: not limited).
    int jpeg_quality = 0, render_width = 0;
    double link_mbit = 0;
};

// Where an interactive frame's latency went, from the daemon's stats and the client's clock.
struct Split {
    std::vector<double> render, encode, queue, transit;
    void Add(const FrameRow& f) {
        if (!(f.server_ms >= 0) || !(f.render_ms >= 0) || !(f.encode_ms >= 0)) return;
        render.push_back(f.render_ms);
        encode.push_back(f.encode_ms);
        queue.push_back(std::max(0.0, f.server_ms - f.render_ms - f.encode_ms));
        // Update sent to applied, and frame ready to frame read: sockets, the event loop, sending.
        if (f.latency_ms >= 0) transit.push_back(std::max(0.0, f.latency_ms - f.server_ms));
    }
    void Merge(const Split& o) {
        render.insert(render.end(), o.render.begin(), o.render.end());
        encode.insert(encode.end(), o.encode.begin(), o.encode.end());
        queue.insert(queue.end(), o.queue.begin(), o.queue.end());
        transit.insert(transit.end(), o.transit.begin(), o.transit.end());
    }
};

struct Geometry {
    double cx = 0, cy = 0, cz = 0, radius = 100;
};

// Nearest rank, as connection.js `percentile`.
double Percentile(std::vector<double> v, double p) {
    if (v.empty()) return NAN;
    std::sort(v.begin(), v.end());
    const auto n = static_cast<double>(v.size());
    const auto idx = static_cast<std::size_t>(std::clamp(std::ceil(p * n) - 1, 0.0, n - 1));
    return v[idx];
}

std::uint64_t JsonU64(const json::value* v) {
    if (!v) return 0;
    if (v->is_string()) return std::strtoull(v->as_string().c_str(), nullptr, 10);
    if (v->is_uint64()) return v->as_uint64();
    if (v->is_int64()) return static_cast<std::uint64_t>(std::max<std::int64_t>(0, v->as_int64()));
    if (v->is_double()) return static_cast<std::uint64_t>(std::max(0.0, v->as_double()));
    return 0;
}

double JsonNum(const json::value* v, double dflt = 0) {
    if (!v) return dflt;
    if (v->is_double()) return v->as_double();
    if (v->is_int64()) return static_cast<double>(v->as_int64());
    if (v->is_uint64()) return static_cast<double>(v->as_uint64());
    if (v->is_string()) return std::strtod(v->as_string().c_str(), nullptr);
    return dflt;
}

std::string JsonStr(const json::value* v) {
    return v && v->is_string() ? std::string(v->as_string()) : std::string();
}

// ---------------------------------------------------------------------------------------------
// The last interactive frame against the still of the same camera (interactive_vs_still)

constexpr double kPsnrCapDb = 99;  // identical images (MSE 0), or nearly

// A frame's image as it came, and the update it answers.
struct FrameImage {
    std::uint64_t update_id = 0;
    std::string format;  // the header's "format": IMAGE_FORMAT_PNG, _JPEG or _H264
    std::string bytes;   // H.264: the session's stream from its last key frame to this frame
    int width = 0, height = 0;
};

// The last frame of an Annex B H.264 stream, decoded by ffmpeg's command-line tool (this tool
// links no decoder, so that it runs where FFmpeg is not installed).
surlens::Image DecodeLastH264Frame(const FrameImage& f) {
    if (f.width < 2 || f.height < 2) throw std::runtime_error("an H.264 frame without a size");
    const fs::path file = fs::temp_directory_path() /
                          ("surlens-loadgen-" + std::to_string(::getpid()) + "-" +
                           std::to_string(reinterpret_cast<std::uintptr_t>(&f)) + ".h264");
    {
        std::ofstream out(file, std::ios::binary);
        out.write(f.bytes.data(), static_cast<std::streamsize>(f.bytes.size()));
    }
    const std::string cmd = "ffmpeg -v error -f h264 -i '" + file.string() +
                            "' -f rawvideo -pix_fmt rgb24 - 2>/dev/null";
    FILE* p = popen(cmd.c_str(), "r");
    std::string rgb;
    if (p) {
        char buf[1 << 16];
        std::size_t n = 0;
        while ((n = fread(buf, 1, sizeof buf, p)) > 0) rgb.append(buf, n);
    }
    const int status = p ? pclose(p) : -1;
    fs::remove(file);
    const std::size_t size = static_cast<std::size_t>(f.width) * static_cast<std::size_t>(f.height);
    if (status != 0 || rgb.size() < size * 3 || rgb.size() % (size * 3) != 0) {
        throw std::runtime_error("ffmpeg could not decode the H.264 stream (is it installed?)");
    }
    surlens::Image img(f.width, f.height);
    const std::size_t at = rgb.size() - size * 3;  // the last frame
    for (std::size_t i = 0; i < size; ++i) {
        for (std::size_t c = 0; c < 3; ++c) {
            img.rgba[i * 4 + c] = static_cast<std::uint8_t>(rgb[at + i * 3 + c]);
        }
        img.rgba[i * 4 + 3] = 255;
    }
    return img;
}

// PSNR over R, G, B (8 bits, capped at kPsnrCapDb) and the 99th percentile (nearest rank) of each
// pixel's max(|dR|, |dG|, |dB|) (surlens::PercentileError). Not CompareImages: its SSIM would
// cost about a second per 1080p frame for every session.
struct StillError {
    double psnr_db = 0;
    int p99_error = 0;
};

// PNG or JPEG as the header says; by the signature where it says neither.
surlens::Image DecodeFrameImage(const FrameImage& f) {
    if (f.format.find("H264") != std::string::npos) return DecodeLastH264Frame(f);
    const auto* p = reinterpret_cast<const std::uint8_t*>(f.bytes.data());
    const bool says_png = f.format.find("PNG") != std::string::npos;
    const bool says_jpeg = f.format.find("JPEG") != std::string::npos;
    const bool png =
        says_png || (!says_jpeg && std::string_view(f.bytes).substr(0, 4) == "\x89PNG");
    return png ? surlens::DecodePng(p, f.bytes.size()) : surlens::DecodeJpeg(p, f.bytes.size());
}

// Both images of the same size (alpha ignored).
StillError CompareRgb(const surlens::Image& a, const surlens::Image& b) {
    double squares = 0;
    const std::size_t n = a.PixelCount();
    for (std::size_t i = 0; i < n * 4; ++i) {
        if (i % 4 == 3) continue;  // alpha
        const int d = static_cast<int>(a.rgba[i]) - static_cast<int>(b.rgba[i]);
        squares += static_cast<double>(d * d);
    }
    StillError e;
    const double mse = squares / (3.0 * static_cast<double>(n));
    e.psnr_db = mse > 0 ? std::min(kPsnrCapDb, 10 * std::log10(255.0 * 255.0 / mse)) : kPsnrCapDb;
    e.p99_error = static_cast<int>(surlens::PercentileError(a, b, 0.99));
    return e;
}

// The interactive frame brought to the still's size with the renderer's bilinear resize (as a
// viewer scales it to its pane), then compared. Throws for an image that does not decode.
StillError InteractiveVsStill(const FrameImage& interactive, const FrameImage& still) {
    const surlens::Image s = DecodeFrameImage(still);
    surlens::Image i = DecodeFrameImage(interactive);
    if (i.width != s.width || i.height != s.height)
        i = surlens::ResizeBilinear(i, s.width, s.height);
    return CompareRgb(i, s);
}

// The worst of the sessions': the lowest PSNR and the highest p99 error (maybe of two sessions).
void KeepWorst(std::optional<StillError>& worst, const std::optional<StillError>& e) {
    if (!e) return;
    if (!worst) {
        worst = e;
        return;
    }
    worst->psnr_db = std::min(worst->psnr_db, e->psnr_db);
    worst->p99_error = std::max(worst->p99_error, e->p99_error);
}

// ---------------------------------------------------------------------------------------------
// Sessions

class Runner;

// One reconnect of a session: when its connection dropped and why, and how long it took to be
// back (drop to the WebSocket open again, and to the first frame on the new connection).
struct Reconnect {
    double drop_ms = 0;  // since the drag began
    std::string why, last_error;
    int attempts = 0;
    std::optional<double> open_ms, first_frame_ms;
    std::string cookies;  // those it held once connected again (a proxy's affinity cookie)
};

// One connection's stream and the buffers its operations in flight use. A reconnect makes a new
// one and keeps the old until the session ends: its cancelled operations still refer to it.
struct Link {
    Link(net::io_context& io, double bytes_per_s) : ws(io, bytes_per_s) {}
    websocket::stream<ThrottledSocket> ws;
    websocket::response_type handshake_response;
    beast::flat_buffer buffer;
    std::string writing_msg;
};

class Session : public std::enable_shared_from_this<Session> {
  public:
    enum class State {
        kConnecting,
        kAuth,
        kReady,
        kVolume,
        kRejoin,  // reconnected: asking the daemon for the session's volume
        kDriving,
        kPausing,
        kDone,
        kFailed
    };

    Session(Runner& run, int index);
    void Start(const tcp::resolver::results_type& endpoints);
    void ChooseVolume();  // session 0: loadVolume or listVolumes
    void Drive(Clock::time_point t0, const std::string& volume_id, const Geometry& g);
    void Fail(const std::string& why, bool stalled = false);
    void Abort(const std::string& why);  // the run is over: stop without blaming this session
    void MeasureInteractiveVsStill();    // once the run is over (decoding is not for the loop)

    int index;
    State state = State::kConnecting;
    std::string error;
    bool stalled = false;
    std::string backend, version;
    // Measurements.
    std::vector<double> latencies;
    Split split;  // interactive frames during the drag
    std::uint64_t frames = 0, bytes = 0, out_of_order = 0, updates_sent = 0;
    std::uint64_t drag_frames = 0, drag_bytes = 0;
    std::uint64_t h264_frames = 0, key_frames = 0;  // --format h264
    double drag_s = 0;
    std::optional<double> still_ms, preview_ms;
    std::string cookies;  // the cookies the first connection's handshake set ("NAME=VALUE; ...")
    std::vector<Reconnect> reconnects;
    // The last interactive frame of the pause's camera against the still that ended the pause.
    std::optional<StillError> interactive_vs_still;

  private:
    void Connect();
    void OnConnect(int conn, beast::error_code ec);
    void OnHandshake(int conn, beast::error_code ec);
    void DoRead();
    void OnRead(int conn, beast::error_code ec, std::size_t n);
    void HandleText(const std::string& text);
    void HandleFrame(const std::string& data);
    void KeepImage(const FrameRow& row, const std::string& format, std::string_view image,
                   int width, int height);
    void SendText(std::string text);
    void SendUpdate(bool same_camera = false);
    void DoWrite();
    void OnWrite(int conn, beast::error_code ec, std::size_t n);
    void Tick();
    void Watch();
    void EndDrag();
    void MaybeFinish();
    void Close();
    // Reconnecting (--reconnect).
    void Broken(const std::string& why, bool is_stall = false);  // the connection failed
    void Drop(const std::string& why);
    void Reopen();
    void RetryLater(const std::string& why);
    void Rejoin();
    void Resume();
    void KeepCookies();
    std::string CookieHeader() const;

    Runner& run_;
    std::unique_ptr<Link> link_;
    std::vector<std::unique_ptr<Link>> retired_;  // links given up, kept for their handlers
    int conn_ = 0;                                // which link handlers belong to
    net::steady_timer tick_, watch_, retry_;
    std::vector<std::string> control_;  // text messages waiting to be written
    bool writing_ = false, want_update_ = false, close_after_write_ = false;
    std::string last_error_;  // the daemon's last error message ("CODE: message")

    // The drag.
    std::string volume_id_;
    Geometry geometry_;
    Clock::time_point t0_, drag_end_, pause_end_, last_frame_;
    double azimuth0_ = 0, last_t_ = 0;  // last_t_: the time of the last update's camera
    std::uint64_t next_id_ = 1, last_id_ = 0, max_received_ = 0;
    Clock::rep tick_n_ = 0;
    std::vector<Clock::time_point> sent_;                 // by update id - 1
    std::map<std::uint64_t, Clock::time_point> pending_;  // unanswered updates
    // The first still (not interactive, not preview) and preview frame of the newest update id.
    std::uint64_t newest_seen_ = 0;
    std::optional<Clock::time_point> newest_still_at_, newest_preview_at_;
    // The image of the interactive (not preview) frame last received for the newest update sent,
    // and of the first still of the newest update id; once the still sets still_ms, both are kept
    // (pause_images_) for interactive_vs_still.
    FrameImage newest_interactive_, newest_still_image_;
    std::pair<FrameImage, FrameImage> pause_images_;  // interactive, still
    // --format h264: the stream since its last key frame, and where in it the newest interactive
    // frame kept ends (copied out only when the pause's images are kept).
    std::string h264_stream_;
    std::size_t newest_interactive_end_ = 0;

    // Reconnecting: the endpoints, the cookie jar, and where the session was when it dropped.
    tcp::resolver::results_type endpoints_;
    std::map<std::string, std::string> jar_;
    bool reconnecting_ = false;    // from a drop until the session has its volume again
    bool awaiting_frame_ = false;  // from then until its first frame
    bool resend_last_ = false;     // the pause's camera is to be sent again
    bool load_sent_ = false;       // --volume was loaded again on this connection
    State dropped_in_ = State::kDriving;
    Clock::time_point drop_at_;
};

class Runner {
  public:
    explicit Runner(Options o) : opt(std::move(o)), deadline_(io), stop_(io) {}
    int Run();

    Options opt;
    net::io_context io;
    std::vector<std::shared_ptr<Session>> sessions;
    std::ofstream csv;
    std::uint64_t rows = 0;
    void WriteRow(const FrameRow& f);
    std::vector<std::string> errors;
    std::string volume_id, volume_name;
    Clock::time_point t0;
    bool driving = false;
    bool deadline_passed = false;

    void OnReady();
    void OnVolume(const json::object& info);
    void OnSessionEnded();
    // Stops the loop once every session ended and its close handshake is done (Beast's own
    // timers would otherwise keep it alive after an abrupt close), 2 s later at the most.
    void MaybeStop();
    int closing = 0;
    void SetupFailed(const std::string& why);

  private:
    void WriteOutputs();
    net::steady_timer deadline_, stop_;
    bool stop_armed_ = false;
    int ready_ = 0;
    bool setup_failed_ = false;
};

Session::Session(Runner& run, int i)
    : index(i),
      run_(run),
      link_(std::make_unique<Link>(
          run.io, run.opt.bandwidth_mbit > 0 ? run.opt.bandwidth_mbit * 1e6 / 8 : 0.0)),
      tick_(run.io),
      watch_(run.io),
      retry_(run.io) {}

void Session::Start(const tcp::resolver::results_type& endpoints) {
    if (state != State::kConnecting) return;  // the run stopped already
    endpoints_ = endpoints;
    Connect();
}

void Session::Connect() {
    auto& sock = link_->ws.next_layer().next_layer();
    beast::error_code ec;
    const auto ep = endpoints_.begin()->endpoint();
    sock.open(ep.protocol(), ec);
    if (!ec && link_->ws.next_layer().limited()) {
        // A small receive buffer, so that the cap is felt at once (not after the kernel's
        // megabytes).
        const auto bps = run_.opt.bandwidth_mbit * 1e6 / 8;
        const int size = static_cast<int>(std::clamp(bps / 20, 16384.0, 1048576.0));
        sock.set_option(net::socket_base::receive_buffer_size(size), ec);
        ec = {};
    }
    if (ec) return Broken("cannot open a socket: " + ec.message());
    sock.async_connect(ep,
                       beast::bind_front_handler(&Session::OnConnect, shared_from_this(), conn_));
}

void Session::OnConnect(int conn, beast::error_code ec) {
    if (conn != conn_) return;  // a connection this session gave up
    if (ec) {
        return Broken("cannot connect to " + run_.opt.host + ":" + run_.opt.port + ": " +
                      ec.message() + " (is the daemon running?)");
    }
    auto& ws = link_->ws;
    beast::error_code ignored;
    ws.next_layer().next_layer().set_option(tcp::no_delay(true), ignored);
    websocket::stream_base::timeout t{};
    t.handshake_timeout = std::chrono::seconds(10);
    // A backstop read timeout; Watch() is the stall check proper.
    t.idle_timeout = std::chrono::milliseconds(std::max(30000, 2 * run_.opt.stall_ms));
    t.keep_alive_pings = false;
    ws.set_option(t);
    // No Origin: not a browser. The cookies a proxy set on an earlier connection go back, as a
    // browser's would: its affinity cookie names the daemon the session was on.
    ws.set_option(
        websocket::stream_base::decorator([cookie = CookieHeader()](websocket::request_type& req) {
            req.set(http::field::user_agent, "surlens-loadgen");
            if (!cookie.empty()) req.set(http::field::cookie, cookie);
        }));
    ws.read_message_max(kMaxFrameMessage);
    std::string host = run_.opt.host;
    if (host.find(':') != std::string::npos) host = "[" + host + "]";
    ws.async_handshake(link_->handshake_response, host + ":" + run_.opt.port, run_.opt.target,
                       beast::bind_front_handler(&Session::OnHandshake, shared_from_this(), conn_));
}

void Session::OnHandshake(int conn, beast::error_code ec) {
    if (conn != conn_) return;
    const auto& res = link_->handshake_response;
    if (ec) {
        std::string why = "the WebSocket handshake failed: " + ec.message();
        if (res.result_int() != 0 && res.result() != http::status::switching_protocols) {
            why = "the daemon refused the WebSocket: HTTP " + std::to_string(res.result_int()) +
                  " " + Trim(res.body());
        }
        return Broken(why);
    }
    KeepCookies();
    if (reconnecting_) {
        reconnects.back().open_ms = Ms(Clock::now() - drop_at_).count();
        reconnects.back().cookies = CookieHeader();
    } else if (conn_ == 0) {
        cookies = CookieHeader();
    }
    state = State::kAuth;
    if (!run_.opt.token.empty()) {
        json::object hello{{"hello", json::object{{"token", run_.opt.token}}}};
        SendText(json::serialize(hello));
    }
    DoRead();
}

// Set-Cookie of the handshake's response: the name and value of each (attributes dropped), kept
// for the next connection.
void Session::KeepCookies() {
    const auto range = link_->handshake_response.equal_range(http::field::set_cookie);
    for (auto it = range.first; it != range.second; ++it) {
        std::string c(it->value());
        c = Trim(c.substr(0, c.find(';')));
        const auto eq = c.find('=');
        if (eq == std::string::npos || eq == 0) continue;
        jar_[c.substr(0, eq)] = c.substr(eq + 1);
    }
}

std::string Session::CookieHeader() const {
    std::string h;
    for (const auto& [name, value] : jar_) h += (h.empty() ? "" : "; ") + name + "=" + value;
    return h;
}

void Session::DoRead() {
    link_->ws.async_read(link_->buffer,
                         beast::bind_front_handler(&Session::OnRead, shared_from_this(), conn_));
}

void Session::OnRead(int conn, beast::error_code ec, std::size_t) {
    if (conn != conn_) return;
    if (state == State::kDone || state == State::kFailed) return;
    if (ec) {
        std::string why;
        if (ec == websocket::error::closed) {
            const auto& r = link_->ws.reason();
            why = "the daemon closed the session (" + std::to_string(r.code) +
                  (r.reason.empty() ? "" : " " + std::string(r.reason.data(), r.reason.size())) +
                  ")";
        } else if (ec == beast::error::timeout) {
            why = "no data from the daemon for " +
                  std::to_string(std::max(30000, 2 * run_.opt.stall_ms)) + " ms (read timeout)";
        } else {
            why = "the connection failed: " + ec.message();
        }
        if (!last_error_.empty()) why += " after: " + last_error_;
        return Broken(why, ec == beast::error::timeout);
    }
    auto& buffer = link_->buffer;
    const bool text = link_->ws.got_text();
    std::string data = beast::buffers_to_string(buffer.data());
    buffer.consume(buffer.size());
    if (text) {
        HandleText(data);
    } else {
        HandleFrame(data);
    }
    if (state != State::kDone && state != State::kFailed && conn == conn_) DoRead();
}

void Session::HandleText(const std::string& text) {
    boost::system::error_code jec;
    const json::value v = json::parse(text, jec);
    if (jec || !v.is_object()) return Fail("the daemon sent a text message that is not JSON");
    const json::object& m = v.as_object();
    if (const auto* h = m.if_contains("hello"); h && h->is_object()) {
        const auto& ho = h->as_object();
        backend = JsonStr(ho.if_contains("backend"));
        version = JsonStr(ho.if_contains("version"));
        const auto* auth = ho.if_contains("authenticated");
        const auto* req = ho.if_contains("tokenRequired");
        const bool authed = auth && auth->is_bool() && auth->as_bool();
        const bool required = req && req->is_bool() && req->as_bool();
        if (authed && state == State::kAuth) {
            if (reconnecting_) return Rejoin();
            state = State::kReady;
            run_.OnReady();
        } else if (!authed && required && run_.opt.token.empty()) {
            Fail("the daemon requires a token: give --token-file FILE");
        }
        return;
    }
    if (const auto* e = m.if_contains("error"); e && e->is_object()) {
        const auto& eo = e->as_object();
        last_error_ = JsonStr(eo.if_contains("code")) + ": " + JsonStr(eo.if_contains("message"));
        if (state == State::kAuth || state == State::kReady) {
            return Fail("the daemon refused the session: " + last_error_);
        }
        if (state == State::kVolume) {
            return run_.SetupFailed("the volume could not be had: " + last_error_);
        }
        if (state == State::kRejoin) {  // the daemon reconnected to lacks the volume
            if (!run_.opt.volume.empty() && !load_sent_) {
                load_sent_ = true;
                json::object load{{"loadVolume", json::object{{"path", run_.opt.volume}}}};
                return SendText(json::serialize(load));
            }
            return Fail("reconnected, but that daemon lacks the session's volume: " + last_error_);
        }
        return Fail("the daemon answered an update with an error: " + last_error_);
    }
    if (state == State::kRejoin) {
        if (const auto* vol = m.if_contains("volume"); vol && vol->is_object()) {
            // Loaded again from the same file, the volume has the same id (its content's hash).
            const std::string id = JsonStr(vol->as_object().if_contains("id"));
            if (!id.empty()) volume_id_ = id;
            return Resume();
        }
        return;
    }
    if (state != State::kVolume) return;
    // An empty list comes as "{}": proto3 JSON leaves out the oneof's empty ListVolumesResponse.
    const bool empty_list = m.empty() && run_.opt.volume.empty();
    if (const auto* vs = m.if_contains("volumes"); (vs && vs->is_object()) || empty_list) {
        const auto* list = vs ? vs->as_object().if_contains("volumes") : nullptr;
        if (!list || !list->is_array() || list->as_array().empty() ||
            !list->as_array()[0].is_object()) {
            return run_.SetupFailed(
                "the daemon holds no volumes (listVolumes is empty): give --volume PATH, a file "
                "under its data root");
        }
        return run_.OnVolume(list->as_array()[0].as_object());
    }
    if (const auto* vol = m.if_contains("volume"); vol && vol->is_object()) {
        return run_.OnVolume(vol->as_object());
    }
}

void Session::HandleFrame(const std::string& data) {
    const auto now = Clock::now();
    if (data.size() < 8 || data.compare(0, 4, "SLF1") != 0) {
        return Fail("the daemon sent a binary message that is not an SLF1 frame");
    }
    std::uint32_t h = 0;
    for (int b = 0; b < 4; ++b) {
        h |= static_cast<std::uint32_t>(static_cast<unsigned char>(data[4 + b])) << (8 * b);
    }
    if (h > data.size() - 8) return Fail("a frame's header length exceeds its message");
    boost::system::error_code jec;
    const json::value v = json::parse(std::string_view(data).substr(8, h), jec);
    if (jec || !v.is_object()) return Fail("a frame's header is not JSON");
    const json::object& f = v.as_object();
    const std::string pane = JsonStr(f.if_contains("pane"));
    if (!pane.empty() && pane != "3d") return;  // not ours: this tool sends no slices
    FrameRow row;
    row.session = index;
    row.update_id = JsonU64(f.if_contains("updateId"));
    row.sequence = JsonU64(f.if_contains("sequence"));
    row.bytes = data.size();
    if (const auto* st = f.if_contains("stats"); st && st->is_object()) {
        row.quality = JsonStr(st->as_object().if_contains("quality"));
        const auto* p = st->as_object().if_contains("preview");
        row.preview = p && p->is_bool() && p->as_bool();
        const json::object& so = st->as_object();
        row.render_ms = JsonNum(so.if_contains("renderMs"), NAN);
        row.encode_ms = JsonNum(so.if_contains("encodeMs"), NAN);
        row.server_ms = JsonNum(so.if_contains("totalMs"), NAN);
        row.jpeg_quality = static_cast<int>(JsonNum(so.if_contains("jpegQuality"), 0));
        row.render_width = static_cast<int>(JsonNum(so.if_contains("renderWidth"), 0));
        row.link_mbit = JsonNum(so.if_contains("linkMbit"), 0);
    }
    if (row.quality.empty()) row.quality = "QUALITY_STILL";  // proto3 JSON may leave it out
    row.arrival_ms = Ms(now - run_.t0).count();
    const std::uint64_t id = row.update_id;
    if (id >= 1 && id <= sent_.size()) row.latency_ms = Ms(now - sent_[id - 1]).count();
    last_frame_ = now;
    if (awaiting_frame_) {  // back after a reconnect
        awaiting_frame_ = false;
        Reconnect& r = reconnects.back();
        r.first_frame_ms = Ms(now - drop_at_).count();
        std::cerr << "surlens-loadgen: session " << index << ": back, first frame "
                  << std::lround(*r.first_frame_ms) << " ms after the drop (" << r.attempts
                  << (r.attempts == 1 ? " attempt" : " attempts")
                  << (r.cookies.empty() ? "" : ", " + r.cookies) << ")\n";
    }
    frames++;
    bytes += row.bytes;
    if (state == State::kDriving) {
        if (row.quality == "QUALITY_INTERACTIVE" && !row.preview) split.Add(row);
        drag_frames++;
        drag_bytes += row.bytes;
    }
    if (id < max_received_) out_of_order++;
    max_received_ = std::max(max_received_, id);
    // This update and every older one are answered or superseded (latest wins): connection.js.
    if (auto it = pending_.find(id); it != pending_.end()) {
        latencies.push_back(Ms(now - it->second).count());
        pending_.erase(pending_.begin(), std::next(it));
    }
    if (id > newest_seen_) {
        newest_seen_ = id;
        newest_still_at_.reset();
        newest_preview_at_.reset();
    }
    if (id == newest_seen_) {
        if (row.preview) {
            if (!newest_preview_at_) newest_preview_at_ = now;
        } else if (row.quality != "QUALITY_INTERACTIVE") {
            if (!newest_still_at_) newest_still_at_ = now;
        }
    }
    const std::string format = JsonStr(f.if_contains("format"));
    const std::string_view image = std::string_view(data).substr(8 + h);
    if (format == "IMAGE_FORMAT_H264") {
        // Every H.264 frame is part of the stream, whatever it answers.
        const auto* key = f.if_contains("keyFrame");
        if (key && key->is_bool() && key->as_bool()) {
            h264_stream_.clear();
            ++key_frames;
        }
        h264_stream_.append(image);
        ++h264_frames;
    }
    KeepImage(row, format, image, static_cast<int>(JsonNum(f.if_contains("width"), 0)),
              static_cast<int>(JsonNum(f.if_contains("height"), 0)));
    run_.WriteRow(row);
    if (state == State::kPausing) MaybeFinish();
}

// Only a frame of the newest update id can be the pause's: its interactive frame if it answers the
// newest update sent (the last one received wins), its first still as for newest_still_at_.
void Session::KeepImage(const FrameRow& row, const std::string& format, std::string_view image,
                        int width, int height) {
    if (row.update_id != newest_seen_ || row.update_id == 0 || row.preview) return;
    if (row.quality == "QUALITY_INTERACTIVE") {
        if (row.update_id + 1 == next_id_) {
            const bool h264 = format == "IMAGE_FORMAT_H264";
            newest_interactive_ = {row.update_id, format, h264 ? std::string() : std::string(image),
                                   width, height};
            newest_interactive_end_ = h264 ? h264_stream_.size() : 0;
        }
    } else if (newest_still_image_.update_id != row.update_id) {
        newest_still_image_ = {row.update_id, format, std::string(image)};
    }
}

void Session::SendText(std::string text) {
    control_.push_back(std::move(text));
    if (!writing_) DoWrite();
}

// The camera turns with the clock since the drag began; `same_camera` sends the last update's
// camera again under a new id (a session back after a reconnect, in its pause).
void Session::SendUpdate(bool same_camera) {
    want_update_ = false;
    const auto now = Clock::now();
    const double t = same_camera ? last_t_ : std::chrono::duration<double>(now - t0_).count();
    last_t_ = t;
    const double az = (azimuth0_ + run_.opt.turn_deg_per_s * t) * std::numbers::pi / 180;
    // A view about the superior axis (LPS z), the whole volume in a 30 degree field of view.
    const Geometry& g = geometry_;
    const double d = g.radius / std::sin(15 * std::numbers::pi / 180);
    const double px = g.cx + d * std::sin(az), py = g.cy - d * std::cos(az), pz = g.cz;
    const std::uint64_t id = next_id_++;
    json::object scene{
        {"volumeId", volume_id_},
        {"camera", json::object{{"position", json::object{{"x", px}, {"y", py}, {"z", pz}}},
                                {"focalPoint", json::object{{"x", g.cx}, {"y", g.cy}, {"z", g.cz}}},
                                {"viewUp", json::object{{"x", 0}, {"y", 0}, {"z", 1}}},
                                {"viewAngleDeg", 30}}},
        {"settings", run_.opt.h264 ? json::object{{"quality", "QUALITY_INTERACTIVE"},
                                                  {"format", "IMAGE_FORMAT_H264"}}
                                   : json::object{{"quality", "QUALITY_INTERACTIVE"}}},
        {"width", run_.opt.width},
        {"height", run_.opt.height}};
    json::object msg{{"update", json::object{{"updateId", std::to_string(id)}, {"scene", scene}}}};
    link_->writing_msg = json::serialize(msg);
    sent_.push_back(now);
    pending_[id] = now;
    updates_sent++;
    writing_ = true;
    link_->ws.text(true);
    link_->ws.async_write(net::buffer(link_->writing_msg),
                          beast::bind_front_handler(&Session::OnWrite, shared_from_this(), conn_));
    if (same_camera) {  // this update's still ends the pause now
        last_id_ = id;
        pause_end_ = now + std::chrono::milliseconds(run_.opt.pause_ms);
        tick_.expires_at(pause_end_);
        tick_.async_wait([self = shared_from_this()](beast::error_code ec) {
            if (!ec) self->MaybeFinish();
        });
    }
}

void Session::DoWrite() {
    if (state == State::kDone || state == State::kFailed) return;
    auto& ws = link_->ws;
    if (!control_.empty()) {
        link_->writing_msg = std::move(control_.front());
        control_.erase(control_.begin());
        writing_ = true;
        ws.text(true);
        ws.async_write(net::buffer(link_->writing_msg),
                       beast::bind_front_handler(&Session::OnWrite, shared_from_this(), conn_));
        return;
    }
    if (resend_last_ && state == State::kPausing) {
        resend_last_ = false;
        return SendUpdate(true);
    }
    if (want_update_ && state == State::kDriving) SendUpdate();
}

void Session::OnWrite(int conn, beast::error_code ec, std::size_t) {
    if (conn != conn_) return;  // a write on a connection given up
    writing_ = false;
    if (state == State::kDone && close_after_write_) return Close();
    if (state == State::kDone || state == State::kFailed) return;
    if (ec) return Broken("writing to the daemon failed: " + ec.message());
    DoWrite();
}

void Session::ChooseVolume() {
    state = State::kVolume;
    if (run_.opt.volume.empty()) {
        SendText(R"({"listVolumes": {}})");
    } else {
        json::object m{{"loadVolume", json::object{{"path", run_.opt.volume}}}};
        SendText(json::serialize(m));
    }
}

void Session::Drive(Clock::time_point t0, const std::string& volume_id, const Geometry& g) {
    if (state == State::kFailed) return;
    state = State::kDriving;
    volume_id_ = volume_id;
    geometry_ = g;
    t0_ = t0;
    last_frame_ = t0;
    drag_end_ = t0 + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(run_.opt.seconds));
    // Sessions look from different sides, so that no two render the same picture.
    azimuth0_ = 360.0 * index / run_.opt.sessions;
    tick_n_ = 0;
    Tick();
    Watch();
}

void Session::Tick() {
    if (state != State::kDriving) return;
    const auto now = Clock::now();
    if (now >= drag_end_) return EndDrag();
    if (writing_) {
        want_update_ = true;  // the socket is busy: send the newest scene when it is free
    } else {
        SendUpdate();
    }
    const auto period = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1 / run_.opt.rate));
    tick_n_++;
    auto next = t0_ + period * tick_n_;
    if (next < now) {  // this process fell behind: skip ticks rather than burst
        tick_n_ = (now - t0_) / period + 1;
        next = t0_ + period * tick_n_;
    }
    tick_.expires_at(std::min(next, drag_end_));
    tick_.async_wait([self = shared_from_this()](beast::error_code ec) {
        if (!ec) self->Tick();
    });
}

void Session::EndDrag() {
    want_update_ = false;
    last_id_ = next_id_ - 1;
    const auto last_send = last_id_ ? sent_[last_id_ - 1] : Clock::now();
    drag_s = std::chrono::duration<double>(last_send - t0_).count();
    pause_end_ = last_send + std::chrono::milliseconds(run_.opt.pause_ms);
    state = State::kPausing;
    tick_.expires_at(pause_end_);
    tick_.async_wait([self = shared_from_this()](beast::error_code ec) {
        if (!ec) self->MaybeFinish();
    });
    MaybeFinish();
}

void Session::MaybeFinish() {
    if (state != State::kPausing) return;
    if (last_id_ == 0) return Fail("no update was sent");
    const auto last_send = sent_[last_id_ - 1];
    if (newest_seen_ == last_id_) {
        if (newest_preview_at_ && !preview_ms)
            preview_ms = Ms(*newest_preview_at_ - last_send).count();
        if (newest_still_at_ && !still_ms) {
            still_ms = Ms(*newest_still_at_ - last_send).count();
            pause_images_ = {std::exchange(newest_interactive_, {}),
                             std::exchange(newest_still_image_, {})};
            FrameImage& moving = pause_images_.first;
            if (moving.format == "IMAGE_FORMAT_H264" &&
                newest_interactive_end_ <= h264_stream_.size()) {
                moving.bytes = h264_stream_.substr(0, newest_interactive_end_);
            }
        }
    }
    if (still_ms && Clock::now() >= pause_end_) {
        state = State::kDone;
        Close();
        run_.OnSessionEnded();
    }
}

// The stall check: updates (or the still) outstanding and no frame for --stall-ms; while
// reconnecting, the session must be back within --stall-ms of the drop.
void Session::Watch() {
    const auto now = Clock::now();
    if (reconnecting_) {
        if (now - drop_at_ > std::chrono::milliseconds(run_.opt.stall_ms)) {
            const Reconnect& r = reconnects.back();
            return Fail("could not reconnect within " + std::to_string(run_.opt.stall_ms) +
                        " ms (--stall-ms) of the drop (" + r.why + "), " +
                        std::to_string(r.attempts) + " attempts" +
                        (r.last_error.empty() ? "" : "; the last: " + r.last_error));
        }
    } else if (state != State::kDriving && state != State::kPausing) {
        return;
    } else {
        const bool outstanding = !pending_.empty() || (state == State::kPausing && !still_ms);
        if (outstanding) {
            auto since = last_frame_;
            if (!pending_.empty()) since = std::max(since, pending_.begin()->second);
            if (pending_.empty() && last_id_) since = std::max(since, sent_[last_id_ - 1]);
            if (now - since > std::chrono::milliseconds(run_.opt.stall_ms)) {
                std::string why =
                    "stalled: no frame for " + std::to_string(run_.opt.stall_ms) +
                    " ms (--stall-ms) while " +
                    (pending_.empty() ? std::string("the still frame")
                                      : std::to_string(pending_.size()) + " updates") +
                    " were outstanding";
                if (!last_error_.empty()) why += "; the daemon's last error: " + last_error_;
                return Fail(why, true);
            }
        }
    }
    watch_.expires_after(std::chrono::milliseconds(100));
    watch_.async_wait([self = shared_from_this()](beast::error_code ec) {
        if (!ec) self->Watch();
    });
}

void Session::Close() {
    tick_.cancel();
    watch_.cancel();
    retry_.cancel();
    if (writing_) {  // one write at a time: the close frame goes after the update in flight
        close_after_write_ = true;
        return;
    }
    close_after_write_ = false;
    if (link_->ws.is_open()) {
        run_.closing++;
        link_->ws.async_close(websocket::close_code::normal,
                              [self = shared_from_this()](beast::error_code) {
                                  beast::error_code ignored;
                                  self->link_->ws.next_layer().next_layer().close(ignored);
                                  self->run_.closing--;
                                  self->run_.MaybeStop();
                              });
    } else {
        beast::error_code ignored;
        link_->ws.next_layer().next_layer().close(ignored);
    }
}

void Session::Fail(const std::string& why, bool is_stall) {
    if (state == State::kDone || state == State::kFailed) return;
    const State was = state;
    state = State::kFailed;
    error = why;
    stalled = is_stall;
    tick_.cancel();
    watch_.cancel();
    retry_.cancel();
    beast::error_code ignored;
    link_->ws.next_layer().next_layer().close(ignored);
    run_.errors.push_back("session " + std::to_string(index) + ": " + why);
    const bool away = reconnecting_ || awaiting_frame_;  // dropped, and not back yet
    if ((was == State::kDriving || (away && dropped_in_ == State::kDriving)) && drag_s == 0 &&
        !sent_.empty()) {  // the drag ended here
        drag_s = std::chrono::duration<double>(sent_.back() - t0_).count();
    }
    if (was == State::kDriving || was == State::kPausing || away) {
        run_.OnSessionEnded();
    } else {
        run_.SetupFailed("session " + std::to_string(index) + ": " + why);
    }
}

void Session::Abort(const std::string& why) {
    if (state == State::kDone || state == State::kFailed) return;
    state = State::kFailed;
    error = why;
    tick_.cancel();
    watch_.cancel();
    retry_.cancel();
    beast::error_code ignored;
    link_->ws.next_layer().next_layer().close(ignored);
}

// Nothing is recorded unless both images answer the update whose still set still_ms: a still of
// another camera than the interactive frame kept would give a wrong number.
void Session::MeasureInteractiveVsStill() {
    const auto& [interactive, still] = pause_images_;
    if (!still_ms || last_id_ == 0 || interactive.update_id != last_id_ ||
        still.update_id != last_id_ || interactive.bytes.empty() || still.bytes.empty()) {
        return;
    }
    try {
        interactive_vs_still = InteractiveVsStill(interactive, still);
    } catch (const std::exception& e) {
        std::cerr << "surlens-loadgen: session " << index
                  << ": interactive_vs_still not measured: " << e.what() << "\n";
    }
    pause_images_ = {};
}

// ---------------------------------------------------------------------------------------------
// Reconnecting (--reconnect): a connection that breaks during the drag or the pause is a drop
// (connect again, up to --reconnect times); one that breaks while reconnecting is a failed attempt
// (again after a backoff, until --stall-ms after the drop); anything else fails the session.

void Session::Broken(const std::string& why, bool is_stall) {
    if (reconnecting_) return RetryLater(why);
    const bool running = state == State::kDriving || state == State::kPausing;
    if (running && !is_stall && static_cast<int>(reconnects.size()) < run_.opt.reconnect) {
        return Drop(why);
    }
    Fail(why, is_stall);
}

void Session::Drop(const std::string& why) {
    const auto now = Clock::now();
    tick_.cancel();
    want_update_ = false;
    resend_last_ = false;
    if (state == State::kPausing && still_ms) {  // it had its still: the session is over
        beast::error_code ignored;
        link_->ws.next_layer().next_layer().close(ignored);
        state = State::kDone;
        watch_.cancel();
        return run_.OnSessionEnded();
    }
    Reconnect r;
    r.drop_ms = Ms(now - t0_).count();
    r.why = why;
    reconnects.push_back(r);
    dropped_in_ = state;
    awaiting_frame_ = false;
    reconnecting_ = true;
    drop_at_ = now;
    pending_.clear();  // never to be answered: the next frame answers a new update
    std::cerr << "surlens-loadgen: session " << index << ": " << why << "; reconnecting ("
              << reconnects.size() << " of " << run_.opt.reconnect << ")\n";
    Reopen();  // Watch() goes on, and fails the session if it is not back in time
}

// A fresh link and a new connection through the same URL.
void Session::Reopen() {
    if (state == State::kDone || state == State::kFailed) return;
    beast::error_code ignored;
    link_->ws.next_layer().next_layer().close(ignored);
    retired_.push_back(std::move(link_));
    link_ = std::make_unique<Link>(
        run_.io, run_.opt.bandwidth_mbit > 0 ? run_.opt.bandwidth_mbit * 1e6 / 8 : 0.0);
    conn_++;
    writing_ = want_update_ = close_after_write_ = load_sent_ = false;
    control_.clear();
    last_error_.clear();
    reconnects.back().attempts++;
    state = State::kConnecting;
    Connect();
}

void Session::RetryLater(const std::string& why) {
    if (state == State::kDone || state == State::kFailed) return;
    beast::error_code ignored;
    link_->ws.next_layer().next_layer().close(ignored);
    conn_++;  // whatever the broken connection still has in flight is ignored
    state = State::kConnecting;
    Reconnect& r = reconnects.back();
    r.last_error = why;
    // 100 ms, doubling to 1.6 s: a proxy takes a moment to send new connections elsewhere.
    const int delay_ms = 100 << std::min(r.attempts - 1, 4);
    retry_.expires_after(std::chrono::milliseconds(delay_ms));
    retry_.async_wait([self = shared_from_this()](beast::error_code ec) {
        if (!ec) self->Reopen();
    });
}

// Connected and authenticated again: the daemon (maybe another one) must have the volume.
void Session::Rejoin() {
    state = State::kRejoin;
    json::object m{{"getVolume", json::object{{"id", volume_id_}}}};
    SendText(json::serialize(m));
}

// Back: the drag goes on where the clock says (a new update of the turning camera at once); if it
// ended meanwhile, the last camera goes again, and its still ends the pause.
void Session::Resume() {
    reconnecting_ = false;
    awaiting_frame_ = true;
    last_frame_ = Clock::now();  // the stall check counts from here
    if (dropped_in_ == State::kDriving && Clock::now() < drag_end_) {
        state = State::kDriving;
        return Tick();
    }
    if (dropped_in_ == State::kDriving) {
        drag_s = std::chrono::duration<double>(drag_end_ - t0_).count();
    }
    state = State::kPausing;
    preview_ms.reset();
    resend_last_ = true;
    if (!writing_) DoWrite();
}

void Runner::OnReady() {
    if (setup_failed_) return;
    if (++ready_ == static_cast<int>(sessions.size())) sessions[0]->ChooseVolume();
}

void Runner::OnVolume(const json::object& info) {
    if (driving || setup_failed_) return;
    volume_id = JsonStr(info.if_contains("id"));
    volume_name = JsonStr(info.if_contains("name"));
    if (volume_id.empty()) return SetupFailed("the daemon's volume has no id");
    // The centre and half diagonal of the volume's box, from its grid (LPS mm).
    double dims[3] = {1, 1, 1}, sp[3] = {1, 1, 1}, org[3] = {0, 0, 0};
    double axes[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    if (const auto* d = info.if_contains("dims"); d && d->is_array()) {
        for (std::size_t i = 0; i < 3 && i < d->as_array().size(); ++i) {
            dims[i] = std::max(1.0, JsonNum(&d->as_array()[i], 1));
        }
    }
    auto vec = [](const json::value* v, double out[3]) {
        if (!v || !v->is_object()) return;
        const auto& o = v->as_object();
        out[0] = JsonNum(o.if_contains("x"), out[0]);
        out[1] = JsonNum(o.if_contains("y"), out[1]);
        out[2] = JsonNum(o.if_contains("z"), out[2]);
    };
    vec(info.if_contains("spacing"), sp);
    vec(info.if_contains("origin"), org);
    if (const auto* a = info.if_contains("axes"); a && a->is_array() && a->as_array().size() == 3) {
        for (std::size_t i = 0; i < 3; ++i) {
            double x[3] = {0, 0, 0};
            vec(&a->as_array()[i], x);
            axes[i][0] = x[0];
            axes[i][1] = x[1];
            axes[i][2] = x[2];
        }
    }
    Geometry g;
    double c[3] = {org[0], org[1], org[2]};
    double diag2 = 0;
    for (int i = 0; i < 3; ++i) {
        const double len = (dims[i] - 1) * sp[i];
        for (int k = 0; k < 3; ++k) c[k] += axes[i][k] * len / 2;
        diag2 += (dims[i] * sp[i]) * (dims[i] * sp[i]);
    }
    g.cx = c[0];
    g.cy = c[1];
    g.cz = c[2];
    g.radius = std::max(1.0, std::sqrt(diag2) / 2);
    driving = true;
    t0 = Clock::now();
    std::cerr << "surlens-loadgen: " << sessions.size() << " sessions on "
              << (volume_name.empty() ? volume_id : volume_name) << " (" << sessions[0]->backend
              << "), dragging for " << opt.seconds << " s\n";
    for (auto& s : sessions) s->Drive(t0, volume_id, g);
}

void Runner::OnSessionEnded() {
    for (const auto& s : sessions) {
        if (s->state != Session::State::kDone && s->state != Session::State::kFailed) return;
    }
    deadline_.cancel();
    MaybeStop();
}

void Runner::MaybeStop() {
    for (const auto& s : sessions) {
        if (s->state != Session::State::kDone && s->state != Session::State::kFailed) return;
    }
    if (closing == 0) return io.stop();
    if (stop_armed_) return;
    stop_armed_ = true;
    stop_.expires_after(std::chrono::seconds(2));
    stop_.async_wait([this](beast::error_code ec) {
        if (!ec) io.stop();
    });
}

void Runner::SetupFailed(const std::string& why) {
    if (setup_failed_) return;
    setup_failed_ = true;
    if (errors.empty() || errors.back().find(why) == std::string::npos) errors.push_back(why);
    for (auto& s : sessions) s->Abort("the run stopped: " + why);
    deadline_.cancel();
    MaybeStop();
}

// ---------------------------------------------------------------------------------------------
// Outputs

std::string Pretty(const json::value& v, int indent = 0) {
    const std::string pad(static_cast<std::size_t>(indent) + 2, ' ');
    const std::string end_pad(static_cast<std::size_t>(indent), ' ');
    if (v.is_object()) {
        if (v.as_object().empty()) return "{}";
        std::string o = "{\n";
        bool first = true;
        for (const auto& kv : v.as_object()) {
            if (!first) o += ",\n";
            first = false;
            o += pad + json::serialize(json::value(kv.key())) + ": " +
                 Pretty(kv.value(), indent + 2);
        }
        return o + "\n" + end_pad + "}";
    }
    if (v.is_array()) {
        const auto& a = v.as_array();
        if (a.empty()) return "[]";
        bool scalars = true;
        for (const auto& x : a) scalars = scalars && !x.is_object() && !x.is_array();
        if (scalars) return json::serialize(v);
        std::string o = "[\n";
        for (std::size_t i = 0; i < a.size(); ++i) {
            o += pad + Pretty(a[i], indent + 2) + (i + 1 < a.size() ? ",\n" : "\n");
        }
        return o + end_pad + "]";
    }
    if (v.is_double()) {  // the shortest decimal that reads back ("1708.35", not "1.70835E3")
        const double x = v.as_double();
        if (!std::isfinite(x)) return "null";
        char b[64];
        const auto r = std::to_chars(b, b + sizeof b, x);
        return std::string(b, r.ptr);
    }
    return json::serialize(v);
}

json::value Round(double x, double unit = 0.01) {
    if (!std::isfinite(x)) return nullptr;
    const double scale = std::round(1 / unit);  // x * 100 / 100 prints as the decimal
    return std::round(x * scale) / scale;
}

json::value Opt(const std::optional<double>& x) { return x ? Round(*x) : json::value(nullptr); }

// {"psnr_db": x, "p99_error": y}, or null where not measured.
json::value StillErrorJson(const std::optional<StillError>& e) {
    if (!e) return nullptr;
    return json::object{{"psnr_db", Round(e->psnr_db)}, {"p99_error", e->p99_error}};
}

std::optional<double> Median(const std::vector<double>& v) {
    if (v.empty()) return std::nullopt;
    return Percentile(v, 0.5);
}

// For the console's summary line.
std::string StillErrorNote(const std::optional<StillError>& e) {
    if (!e) return "interactive vs still not measured";
    return "interactive vs still " + Pretty(Round(e->psnr_db)) + " dB PSNR (worst session), p99 " +
           "error " + std::to_string(e->p99_error);
}

json::object LatencyJson(const std::vector<double>& l) {
    return {{"count", l.size()},
            {"p50", Round(Percentile(l, 0.50))},
            {"p95", Round(Percentile(l, 0.95))},
            {"p99", Round(Percentile(l, 0.99))},
            {"max", Round(l.empty() ? NAN : *std::max_element(l.begin(), l.end()))}};
}

std::string CsvNum(double x) {
    if (!std::isfinite(x)) return "";
    char b[32];
    std::snprintf(b, sizeof b, "%.3f", x);
    return b;
}

// The latency distribution: a CDF per session and of all sessions, log time axis.
std::string LatencySvg(const Runner& r, const json::object& total) {
    namespace svg = surlens::bench::svg;
    const double W = 760, H = 480, L = 70, R = W - 20, T = 90, B = H - 50;
    std::vector<double> all;
    for (const auto& s : r.sessions)
        all.insert(all.end(), s->latencies.begin(), s->latencies.end());
    std::string o;
    o += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    std::ostringstream title, note;
    title << "surlens-loadgen: update-to-frame latency, " << r.sessions.size() << " sessions";
    note << r.opt.width << "x" << r.opt.height << ", " << r.opt.rate
         << " updates/s per session for " << r.opt.seconds << " s";
    if (r.opt.bandwidth_mbit > 0) note << ", " << r.opt.bandwidth_mbit << " Mbit/s per session";
    if (!r.sessions.empty() && !r.sessions[0]->backend.empty()) {
        note << ", backend " << r.sessions[0]->backend;
    }
    std::ostringstream stats;
    const auto& lat = total.at("latency_ms").as_object();
    auto num = [](const json::value& v) {
        return v.is_null() ? std::string("-") : svg::Num(v.to_number<double>());
    };
    stats << "all sessions: p50 " << num(lat.at("p50")) << " ms, p95 " << num(lat.at("p95"))
          << " ms, p99 " << num(lat.at("p99")) << " ms, max " << num(lat.at("max")) << " ms; "
          << num(total.at("fps")) << " frames/s in total";
    o += "<text x=\"10\" y=\"24\" font-size=\"17\" font-weight=\"bold\">" + svg::Esc(title.str()) +
         "</text>\n";
    o += "<text x=\"10\" y=\"44\" font-size=\"12\" fill=\"#333\">" + svg::Esc(note.str()) +
         "</text>\n";
    o += "<text x=\"10\" y=\"62\" font-size=\"12\" fill=\"#333\">" + svg::Esc(stats.str()) +
         "</text>\n";
    o += "<rect x=\"" + svg::Num(L) + "\" y=\"" + svg::Num(T) + "\" width=\"" + svg::Num(R - L) +
         "\" height=\"" + svg::Num(B - T) + "\" fill=\"#fafafa\" stroke=\"#888\"/>\n";
    if (!all.empty()) {
        double lo = *std::min_element(all.begin(), all.end());
        double hi = *std::max_element(all.begin(), all.end());
        lo = std::max(0.1, lo / 1.2);
        hi = std::max(hi * 1.2, lo * 3);
        auto X = [&](double v) {
            v = std::clamp(v, lo, hi);
            return L + (std::log(v) - std::log(lo)) / (std::log(hi) - std::log(lo)) * (R - L);
        };
        auto Y = [&](double f) { return B - f * (B - T); };
        for (double t : svg::LogTicks(lo, hi)) {
            o += "<line x1=\"" + svg::Num(X(t)) + "\" y1=\"" + svg::Num(T) + "\" x2=\"" +
                 svg::Num(X(t)) + "\" y2=\"" + svg::Num(B) + "\" stroke=\"#e2e2e2\"/>";
            o += "<text x=\"" + svg::Num(X(t)) + "\" y=\"" + svg::Num(B + 14) +
                 "\" font-size=\"10\" text-anchor=\"middle\">" + svg::TickText(t) + "</text>\n";
        }
        for (int p = 0; p <= 100; p += 25) {
            const double y = Y(p / 100.0);
            o += "<line x1=\"" + svg::Num(L) + "\" y1=\"" + svg::Num(y) + "\" x2=\"" + svg::Num(R) +
                 "\" y2=\"" + svg::Num(y) + "\" stroke=\"#e2e2e2\"/>";
            o += "<text x=\"" + svg::Num(L - 5) + "\" y=\"" + svg::Num(y + 3.5) +
                 "\" font-size=\"10\" text-anchor=\"end\">" + std::to_string(p) + "%</text>\n";
        }
        const char* palette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                 "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
        auto curve = [&](std::vector<double> v, const std::string& colour, double width) {
            if (v.empty()) return;
            std::sort(v.begin(), v.end());
            std::string pts;
            const std::size_t step = std::max<std::size_t>(1, v.size() / 400);
            for (std::size_t i = 0; i < v.size(); i += step) {
                const double f = static_cast<double>(i + 1) / static_cast<double>(v.size());
                pts += svg::Num(X(v[i])) + "," + svg::Num(Y(f)) + " ";
            }
            pts += svg::Num(X(v.back())) + "," + svg::Num(Y(1)) + " ";
            o += "<polyline points=\"" + pts + "\" fill=\"none\" stroke=\"" + colour +
                 "\" stroke-width=\"" + svg::Num(width) + "\" stroke-opacity=\"0.85\"/>\n";
        };
        // Up to 10 sessions get their own curve; more would be a blur.
        const std::size_t shown = std::min<std::size_t>(r.sessions.size(), 10);
        for (std::size_t i = 0; i < shown && r.sessions.size() > 1; ++i) {
            curve(r.sessions[i]->latencies, palette[i], 1.4);
        }
        curve(all, "#000000", 2.4);
        double lx = L;
        const double ly = 80;
        auto legend = [&](const std::string& name, const std::string& colour) {
            o += "<line x1=\"" + svg::Num(lx) + "\" y1=\"" + svg::Num(ly) + "\" x2=\"" +
                 svg::Num(lx + 16) + "\" y2=\"" + svg::Num(ly) + "\" stroke=\"" + colour +
                 "\" stroke-width=\"2.5\"/>";
            o += "<text x=\"" + svg::Num(lx + 20) + "\" y=\"" + svg::Num(ly + 4) +
                 "\" font-size=\"11\">" + svg::Esc(name) + "</text>\n";
            lx += 30 + 6.5 * static_cast<double>(name.size());
        };
        legend("all sessions", "#000000");
        for (std::size_t i = 0; i < shown && r.sessions.size() > 1; ++i) {
            legend("session " + std::to_string(i), palette[i]);
        }
    }
    o += "<text x=\"" + svg::Num((L + R) / 2) + "\" y=\"" + svg::Num(B + 32) +
         "\" font-size=\"11\" text-anchor=\"middle\">update-to-frame latency (ms, log "
         "scale)</text>\n";
    o +=
        "<text transform=\"translate(18," + svg::Num((T + B) / 2) +
        ") rotate(-90)\" font-size=\"11\" text-anchor=\"middle\">frames at or under (CDF)</text>\n";
    o += "</svg>\n";
    return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + svg::Num(W) + "\" height=\"" +
           svg::Num(H) + "\" viewBox=\"0 0 " + svg::Num(W) + " " + svg::Num(H) +
           "\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n" + o;
}

void Runner::WriteRow(const FrameRow& f) {
    rows++;
    csv << f.session << ',' << f.update_id << ',' << f.sequence << ',' << f.quality << ','
        << (f.preview ? 1 : 0) << ',' << f.bytes << ',' << CsvNum(f.latency_ms) << ','
        << CsvNum(f.arrival_ms) << ',' << CsvNum(f.render_ms) << ',' << CsvNum(f.encode_ms) << ','
        << CsvNum(f.server_ms) << ',' << f.jpeg_quality << ',' << f.render_width << ','
        << CsvNum(f.link_mbit) << '\n';
}

void Runner::WriteOutputs() {
    json::array per;
    json::array stalled;
    std::vector<double> all;
    std::uint64_t frames = 0, bytes = 0, ooo = 0, drag_frames = 0, drag_bytes = 0, sent = 0;
    double drag_s = 0;
    std::vector<double> stills, previews;
    std::vector<double> back_ms;  // drop to the first frame after it, every reconnect
    std::size_t reconnects = 0;
    Split split;
    std::optional<StillError> vs_still;  // the worst session's
    for (const auto& s : sessions) {
        all.insert(all.end(), s->latencies.begin(), s->latencies.end());
        KeepWorst(vs_still, s->interactive_vs_still);
        split.Merge(s->split);
        frames += s->frames;
        bytes += s->bytes;
        ooo += s->out_of_order;
        drag_frames += s->drag_frames;
        drag_bytes += s->drag_bytes;
        sent += s->updates_sent;
        drag_s = std::max(drag_s, s->drag_s);
        if (s->still_ms) stills.push_back(*s->still_ms);
        if (s->preview_ms) previews.push_back(*s->preview_ms);
        if (s->stalled) stalled.push_back(s->index);
        json::array recs;
        for (const auto& rc : s->reconnects) {
            reconnects++;
            if (rc.first_frame_ms) back_ms.push_back(*rc.first_frame_ms);
            recs.push_back(json::object{
                {"drop_ms", Round(rc.drop_ms)},
                {"why", rc.why},
                {"attempts", rc.attempts},
                {"last_error",
                 rc.last_error.empty() ? json::value(nullptr) : json::value(rc.last_error)},
                {"open_ms", Opt(rc.open_ms)},
                {"first_frame_ms", Opt(rc.first_frame_ms)},
                {"cookies", rc.cookies.empty() ? json::value(nullptr) : json::value(rc.cookies)}});
        }
        const double d = s->drag_s > 0 ? s->drag_s : NAN;
        json::object o{{"session", s->index},
                       {"frames", s->frames},
                       {"fps", Round(static_cast<double>(s->drag_frames) / d)},
                       {"bytes", s->bytes},
                       {"bytes_per_s", Round(static_cast<double>(s->drag_bytes) / d, 1)},
                       {"updates_sent", s->updates_sent},
                       {"update_rate", Round(static_cast<double>(s->updates_sent) / d, 0.1)},
                       {"out_of_order", s->out_of_order},
                       {"h264_frames", s->h264_frames},
                       {"key_frames", s->key_frames},
                       {"still_ms", Opt(s->still_ms)},
                       {"preview_ms", Opt(s->preview_ms)},
                       {"latency_ms", LatencyJson(s->latencies)},
                       {"stalled", s->stalled},
                       {"error", s->error.empty() ? json::value(nullptr) : json::value(s->error)}};
        // The cookies the first connection was set (a proxy's affinity cookie names the daemon
        // behind it), and the reconnects (--reconnect).
        o["cookies"] = s->cookies.empty() ? json::value(nullptr) : json::value(s->cookies);
        o["reconnects"] = std::move(recs);
        o["interactive_vs_still"] = StillErrorJson(s->interactive_vs_still);
        per.push_back(std::move(o));
    }
    const double d = drag_s > 0 ? drag_s : NAN;
    auto worst = [](const std::vector<double>& v) -> std::optional<double> {
        if (v.empty()) return std::nullopt;
        return *std::max_element(v.begin(), v.end());
    };
    json::object total{{"frames", frames},
                       {"fps", Round(static_cast<double>(drag_frames) / d)},
                       {"bytes", bytes},
                       {"bytes_per_s", Round(static_cast<double>(drag_bytes) / d, 1)},
                       {"updates_sent", sent},
                       {"out_of_order", ooo},
                       // The slowest session's: the still every user waited for at most.
                       {"still_ms", Opt(worst(stills))},
                       {"preview_ms", Opt(worst(previews))},
                       {"latency_ms", LatencyJson(all)},
                       // Medians over the drag's interactive frames: the daemon's render and
                       // encode, its queue (update applied to frame ready, less both), and the
                       // rest of the latency (sockets and event loops both ways).
                       {"split_ms", json::object{{"render_p50", Opt(Median(split.render))},
                                                 {"encode_p50", Opt(Median(split.encode))},
                                                 {"queue_p50", Opt(Median(split.queue))},
                                                 {"transit_p50", Opt(Median(split.transit))}}},
                       // Every reconnect of every session, and drop to first frame after it.
                       {"reconnects", reconnects},
                       {"reconnect_ms", LatencyJson(back_ms)},
                       // The last interactive frame against the pause's still: the lowest PSNR
                       // and the highest p99 error of the sessions' (null: none measured).
                       {"interactive_vs_still", StillErrorJson(vs_still)}};
    json::object config{
        {"url", opt.url},
        {"sessions", opt.sessions},
        {"seconds", opt.seconds},
        {"size", std::to_string(opt.width) + "x" + std::to_string(opt.height)},
        {"rate", opt.rate},
        {"turn_deg_per_s", opt.turn_deg_per_s},
        {"bandwidth_mbit", opt.bandwidth_mbit > 0 ? json::value(opt.bandwidth_mbit) : nullptr},
        {"format", opt.h264 ? "h264" : "jpeg"},
        {"volume", opt.volume.empty() ? json::value(nullptr) : json::value(opt.volume)},
        {"pause_ms", opt.pause_ms},
        {"stall_ms", opt.stall_ms},
        {"reconnect", opt.reconnect},
        {"allow_remote", opt.allow_remote},
        {"token_file",
         opt.token_file.empty() ? json::value(nullptr) : json::value(opt.token_file.string())}};
    json::array errs;
    for (const auto& e : errors) errs.push_back(json::value(e));
    json::object summary{
        {"sessions", sessions.size()},
        {"config", config},
        {"daemon", json::object{{"backend", sessions.empty() ? "" : sessions[0]->backend},
                                {"version", sessions.empty() ? "" : sessions[0]->version}}},
        {"volume", json::object{{"id", volume_id}, {"name", volume_name}}},
        {"drag_s", Round(drag_s, 0.001)},
        {"total", total},
        {"per_session", per},
        {"stalled", stalled},
        {"errors", errs},
        {"deadline_passed", deadline_passed},
        {"notes",
         "latency_ms: from an update's send to the first frame answering it or a newer update "
         "(connection.js); fps and bytes_per_s: frames arriving during the drag over its length; "
         "still_ms / preview_ms: from the last update's send to its first still (not "
         "QUALITY_INTERACTIVE, not preview) / preview frame; total still_ms and preview_ms: the "
         "slowest session's; interactive_vs_still: the last interactive (not preview) frame of the "
         "pause's camera, resized bilinearly to the still's size, against the lossless still of "
         "the same update id: psnr_db over R, G, B (8 bits, 99 when identical) and p99_error, the "
         "99th percentile of each pixel's max(|dR|, |dG|, |dB|); total: the lowest psnr_db and the "
         "highest p99_error of the sessions'; null where not measured"}};
    if (opt.reconnect > 0) {
        summary["notes_reconnect"] =
            "per_session reconnects: drop_ms since the drag began; open_ms and first_frame_ms from "
            "the drop to the WebSocket open again and to the first frame on it; cookies: what the "
            "session held on that connection (a proxy's affinity cookie names the daemon); total "
            "reconnect_ms: first_frame_ms of every reconnect";
    }
    std::ofstream(opt.out / "summary.json") << Pretty(summary) << "\n";

    csv.close();
    std::ofstream(opt.out / "latency.svg") << LatencySvg(*this, total);

    if (!driving) {
        std::cerr << "surlens-loadgen: wrote " << (opt.out / "summary.json").string() << "\n";
        return;
    }
    std::cerr << "surlens-loadgen: " << frames << " frames (" << Pretty(total.at("fps"))
              << " frames/s in total), latency p50 " << Pretty(total.at("latency_ms").at("p50"))
              << " ms, p99 " << Pretty(total.at("latency_ms").at("p99")) << " ms, still "
              << Pretty(total.at("still_ms")) << " ms, " << StillErrorNote(vs_still) << "; wrote "
              << (opt.out / "summary.json").string() << "\n";
    if (reconnects > 0) {
        std::cerr << "surlens-loadgen: " << reconnects << " reconnects, drop to first frame p50 "
                  << Pretty(total.at("reconnect_ms").at("p50")) << " ms, max "
                  << Pretty(total.at("reconnect_ms").at("max")) << " ms\n";
    }
}

int Runner::Run() {
    beast::error_code ec;
    tcp::resolver resolver(io);
    const auto endpoints = resolver.resolve(opt.host, opt.port, ec);
    if (ec || endpoints.empty()) {
        std::cerr << "surlens-loadgen: cannot resolve " << opt.host << ": " << ec.message() << "\n";
        return 1;
    }
    if (!opt.allow_remote) {
        for (const auto& e : endpoints) {
            if (!IsLoopback(e.endpoint().address())) {
                std::cerr << "surlens-loadgen: " << opt.host << " (" << e.endpoint().address()
                          << ") is not a loopback address; this is a load tool, so it talks to a "
                             "daemon on this machine only unless you give --allow-remote.\n";
                return 2;
            }
        }
    }
    std::error_code fec;
    fs::create_directories(opt.out, fec);
    csv.open(opt.out / "frames.csv");
    if (fec || !csv) {
        std::cerr << "surlens-loadgen: cannot write into " << opt.out.string() << "\n";
        return 1;
    }
    // Every frame as it arrives (the run may be long).
    csv << "session,update_id,sequence,quality,preview,bytes,latency_ms,arrival_ms,render_ms,"
           "encode_ms,server_ms,jpeg_quality,render_width,link_mbit\n";
    // The global deadline: whatever happens, the run stops by itself.
    const double budget_s = kSetupBudgetS + opt.seconds +
                            (opt.pause_ms + (2.0 + opt.reconnect) * opt.stall_ms) / 1000.0 + 5;
    deadline_.expires_after(
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(budget_s)));
    deadline_.async_wait([this, budget_s](beast::error_code dec) {
        if (dec) return;
        deadline_passed = true;
        std::ostringstream m;
        m << "the global deadline (" << budget_s << " s) passed before the run ended";
        errors.push_back(m.str());
        for (auto& s : sessions) s->Abort(m.str());
        io.stop();
    });
    for (int i = 0; i < opt.sessions; ++i) sessions.push_back(std::make_shared<Session>(*this, i));
    for (auto& s : sessions) s->Start(endpoints);
    io.run();
    for (auto& s : sessions) s->MeasureInteractiveVsStill();
    WriteOutputs();

    bool ok = errors.empty() && !deadline_passed;
    std::uint64_t ooo = 0;
    for (const auto& s : sessions) {
        ooo += s->out_of_order;
        if (s->state != Session::State::kDone) ok = false;
        if (s->frames == 0 && s->state == Session::State::kDone) {
            errors.push_back("session " + std::to_string(s->index) + ": no frames");
            ok = false;
        }
    }
    if (ooo > 0) {
        std::cerr << "surlens-loadgen: " << ooo
                  << " frames arrived out of order (an updateId lower than one already received)\n";
        ok = false;
    }
    for (const auto& e : errors) std::cerr << "surlens-loadgen: " << e << "\n";
    return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    try {
        o = ParseArgs(argc, argv);
    } catch (const UsageError& e) {
        std::cerr << "surlens-loadgen: " << e.message << "\n(see surlens-loadgen --help)\n";
        return 2;
    }
    try {
        Runner r(std::move(o));
        return r.Run();
    } catch (const std::exception& e) {
        std::cerr << "surlens-loadgen: " << e.what() << "\n";
        return 1;
    }
}
