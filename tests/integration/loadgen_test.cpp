// surlens-loadgen against the real daemon (CPU backend): a short run of 4 dragging sessions whose
// summary, CSV and chart are checked, and the refusals it must report with a non-zero exit: a
// wrong token, the per-address session limit, a non-loopback URL without --allow-remote.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <boost/json.hpp>
#include <boost/json/src.hpp>  // header-only Boost.JSON, compiled once into this test
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "tests/integration/harness.h"

namespace surlens::itest {
namespace {

namespace json = boost::json;
using Clock = std::chrono::steady_clock;

constexpr const char* kCh2 = "mricron/ch2.nii.gz";

struct ToolResult {
    int status = -1;     // exit status; -1: killed at the timeout
    std::string output;  // stdout + stderr
};

// Runs surlens-loadgen with `args`, killing it after `timeout`.
ToolResult RunLoadgen(const std::vector<std::string>& args, const fs::path& log,
                      std::chrono::seconds timeout = 60s) {
#ifdef SURLENS_LOADGEN_BIN
    std::vector<std::string> all = {SURLENS_LOADGEN_BIN};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t pid = ::fork();
    if (pid == 0) {
        const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd >= 0) {
            ::dup2(fd, 1);
            ::dup2(fd, 2);
        }
        ::execv(argv[0], argv.data());
        ::_exit(127);
    }
    ToolResult r;
    const auto deadline = Clock::now() + timeout;
    int st = 0;
    while (::waitpid(pid, &st, WNOHANG) == 0) {
        if (Clock::now() > deadline) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, &st, 0);
            r.output = ReadFile(log);
            return r;
        }
        std::this_thread::sleep_for(20ms);
    }
    r.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    r.output = ReadFile(log);
    return r;
#else
    (void)args;
    (void)log;
    (void)timeout;
    return {};
#endif
}

DaemonOptions CpuDaemon(std::vector<std::string> args = {}, const std::string& token = "") {
    DaemonOptions o;
    o.args = {"--backend", "cpu"};
    o.args.insert(o.args.end(), args.begin(), args.end());
    o.token = token;
    return o;
}

std::string Url(const Daemon& d) {
    return "ws://127.0.0.1:" + std::to_string(d.http_port()) + "/ws";
}

// interactive_vs_still: a finite PSNR over 30 dB (99 at most: the cap for identical images) and a
// p99 error under 40 levels.
void ExpectCloseToStill(const json::value& v, const char* where) {
    ASSERT_TRUE(v.is_object()) << where << ": interactive_vs_still is " << json::serialize(v);
    const auto& o = v.as_object();
    ASSERT_TRUE(o.contains("psnr_db") && o.at("psnr_db").is_number()) << json::serialize(o);
    ASSERT_TRUE(o.contains("p99_error") && o.at("p99_error").is_number()) << json::serialize(o);
    const double psnr = o.at("psnr_db").to_number<double>();
    EXPECT_TRUE(std::isfinite(psnr)) << where << ": " << json::serialize(o);
    EXPECT_GT(psnr, 30) << where << ": " << json::serialize(o);
    EXPECT_LE(psnr, 99) << where << ": " << json::serialize(o);
    const int p99 = o.at("p99_error").to_number<int>();
    EXPECT_GE(p99, 0) << where << ": " << json::serialize(o);
    EXPECT_LT(p99, 40) << where << ": " << json::serialize(o);
}

#ifndef SURLENS_LOADGEN_BIN
#define SKIP_WITHOUT_LOADGEN() GTEST_SKIP() << "surlens-loadgen is not built (no Boost)"
#else
#define SKIP_WITHOUT_LOADGEN() (void)0
#endif

// 4 sessions dragging for 5 s at 192x192 on the CPU backend: every session gets frames in order,
// its still after the pause, and the outputs agree with each other. Each session's last interactive
// frame (half resolution, the interactive step, JPEG) against the lossless still of the same
// camera measures 34.8 to 37.7 dB here, p99 error 19 to 23; the drag's first frame instead (the
// camera 90 degrees away) measured 20.9 to 28.2 dB, p99 55 to 116, which the bounds refuse.
TEST(Loadgen, FourSessionsDragThenStill) {
    SKIP_WITHOUT_LOADGEN();
    ASSERT_TRUE(fs::exists(DataDir() / kCh2)) << "run scripts/setup.sh for the test data";
    Daemon d("loadgen_run", CpuDaemon());
    const fs::path out = Scratch("loadgen_run_out");
    const auto started = Clock::now();
    const ToolResult r =
        RunLoadgen({"--url", Url(d), "--sessions", "4", "--seconds", "5", "--size", "192x192",
                    "--volume", kCh2, "--pause-ms", "500", "--out", out.string()},
                   out / "loadgen.log");
    const double took = std::chrono::duration<double>(Clock::now() - started).count();
    ASSERT_EQ(r.status, 0) << r.output << "\n--- daemon:\n" << d.Log();
    EXPECT_LT(took, 30) << r.output;

    boost::system::error_code ec;
    const json::value v = json::parse(ReadFile(out / "summary.json"), ec);
    ASSERT_FALSE(ec) << "summary.json does not parse: " << ec.message();
    const auto& s = v.as_object();
    EXPECT_EQ(s.at("sessions").to_number<int>(), 4);
    EXPECT_TRUE(s.at("stalled").as_array().empty());
    EXPECT_TRUE(s.at("errors").as_array().empty());
    EXPECT_EQ(s.at("config").at("size").as_string(), "192x192");
    EXPECT_EQ(s.at("config").at("sessions").to_number<int>(), 4);
    const auto& per = s.at("per_session").as_array();
    ASSERT_EQ(per.size(), 4u);
    std::uint64_t frames = 0;
    for (const auto& p : per) {
        const auto& o = p.as_object();
        const auto n = o.at("frames").to_number<std::uint64_t>();
        EXPECT_GT(n, 0u) << json::serialize(o);
        EXPECT_EQ(o.at("out_of_order").to_number<int>(), 0) << json::serialize(o);
        EXPECT_FALSE(o.at("stalled").as_bool());
        ASSERT_TRUE(o.at("still_ms").is_number()) << json::serialize(o);
        EXPECT_GT(o.at("still_ms").to_number<double>(), 0);
        EXPECT_TRUE(o.contains("preview_ms"));
        EXPECT_GT(o.at("fps").to_number<double>(), 0);
        const auto& lat = o.at("latency_ms").as_object();
        for (const char* k : {"p50", "p95", "p99", "max"}) {
            ASSERT_TRUE(lat.at(k).is_number()) << k << ": " << json::serialize(o);
        }
        EXPECT_LE(lat.at("p50").to_number<double>(), lat.at("p95").to_number<double>());
        EXPECT_LE(lat.at("p99").to_number<double>(), lat.at("max").to_number<double>());
        ExpectCloseToStill(o.at("interactive_vs_still"), "session");
        frames += n;
    }
    const auto& total = s.at("total").as_object();
    EXPECT_EQ(total.at("frames").to_number<std::uint64_t>(), frames);
    EXPECT_EQ(total.at("out_of_order").to_number<int>(), 0);
    EXPECT_TRUE(total.at("still_ms").is_number());
    EXPECT_TRUE(total.at("latency_ms").at("p99").is_number());
    // Where the time went: the daemon's render and encode times ride on every frame.
    const auto& split = total.at("split_ms").as_object();
    for (const char* k : {"render_p50", "encode_p50", "queue_p50", "transit_p50"}) {
        ASSERT_TRUE(split.at(k).is_number()) << k << ": " << json::serialize(split);
        EXPECT_GE(split.at(k).to_number<double>(), 0) << k;
    }
    EXPECT_GT(split.at("render_p50").to_number<double>(), 0);
    // The worst session's: the lowest PSNR and the highest p99 error of the four.
    const json::value& vs = total.at("interactive_vs_still");
    ExpectCloseToStill(vs, "total");
    if (vs.is_object()) {
        double lowest = 1e9;
        for (const auto& p : per) {
            const auto& e = p.at("interactive_vs_still");
            if (e.is_object()) lowest = std::min(lowest, e.at("psnr_db").to_number<double>());
        }
        EXPECT_DOUBLE_EQ(vs.at("psnr_db").to_number<double>(), lowest);
        std::cout << "interactive vs still (worst session): " << json::serialize(vs) << "\n";
    }

    // frames.csv: a header and one row per frame, each naming one of the 4 sessions.
    std::ifstream csv(out / "frames.csv");
    std::string line;
    ASSERT_TRUE(std::getline(csv, line));
    EXPECT_EQ(line,
              "session,update_id,sequence,quality,preview,bytes,latency_ms,arrival_ms,render_ms,"
              "encode_ms,server_ms,jpeg_quality,render_width,link_mbit");
    std::uint64_t rows = 0, stills = 0;
    while (std::getline(csv, line)) {
        rows++;
        const int session = std::stoi(line.substr(0, line.find(',')));
        EXPECT_TRUE(session >= 0 && session < 4) << line;
        if (line.find("QUALITY_STILL") != std::string::npos) stills++;
    }
    EXPECT_EQ(rows, frames);
    EXPECT_GE(stills, 4u);

    const std::string svg = ReadFile(out / "latency.svg");
    EXPECT_EQ(svg.rfind("<svg", 0), 0u);
    EXPECT_NE(svg.find("polyline"), std::string::npos);
    EXPECT_NE(svg.find("</svg>"), std::string::npos);
}

// A wrong token: the daemon refuses the hello, and the tool says so and exits non-zero.
TEST(Loadgen, WrongTokenFailsClearly) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_token");
    std::ofstream(dir / "daemon.token") << "the-daemons-own-token\n";
    std::ofstream(dir / "wrong.token") << "not-the-token\n";
    Daemon d("loadgen_token_daemon",
             CpuDaemon({"--token-file", (dir / "daemon.token").string()}, "the-daemons-own-token"));
    const ToolResult wrong =
        RunLoadgen({"--url", Url(d), "--sessions", "2", "--seconds", "1", "--token-file",
                    (dir / "wrong.token").string(), "--out", (dir / "out").string()},
                   dir / "wrong.log", 30s);
    EXPECT_EQ(wrong.status, 1) << wrong.output;
    EXPECT_NE(wrong.output.find("UNAUTHENTICATED"), std::string::npos) << wrong.output;
    EXPECT_NE(wrong.output.find("token"), std::string::npos) << wrong.output;

    // No token at all: told to give one.
    const ToolResult none = RunLoadgen(
        {"--url", Url(d), "--sessions", "1", "--seconds", "1", "--out", (dir / "out2").string()},
        dir / "none.log", 30s);
    EXPECT_EQ(none.status, 1) << none.output;
    EXPECT_NE(none.output.find("--token-file"), std::string::npos) << none.output;
}

// More sessions than the daemon allows one address: refused, non-zero, the limit named.
TEST(Loadgen, SessionLimitFailsClearly) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_limit");
    Daemon d("loadgen_limit_daemon", CpuDaemon({"--max-sessions-per-address", "2"}));
    const ToolResult r = RunLoadgen({"--url", Url(d), "--sessions", "3", "--seconds", "1",
                                     "--volume", kCh2, "--out", (dir / "out").string()},
                                    dir / "limit.log", 30s);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find("RESOURCE_EXHAUSTED"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("max-sessions-per-address"), std::string::npos) << r.output;
}

// --bandwidth-mbit: the session never reads faster than its cap (plus the bucket's first 16 KiB).
TEST(Loadgen, BandwidthCapHolds) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_bandwidth");
    Daemon d("loadgen_bandwidth_daemon", CpuDaemon());
    const ToolResult r = RunLoadgen(
        {"--url", Url(d), "--sessions", "1", "--seconds", "2", "--size", "192x192", "--volume",
         kCh2, "--bandwidth-mbit", "0.8", "--pause-ms", "0", "--out", (dir / "out").string()},
        dir / "bandwidth.log", 40s);
    ASSERT_EQ(r.status, 0) << r.output;
    boost::system::error_code ec;
    const json::value v = json::parse(ReadFile(dir / "out" / "summary.json"), ec);
    ASSERT_FALSE(ec) << r.output;
    const auto& total = v.at("total");
    EXPECT_GT(total.at("frames").to_number<int>(), 0);
    EXPECT_EQ(v.at("config").at("bandwidth_mbit").to_number<double>(), 0.8);
    const double cap = 0.8e6 / 8;  // bytes/s
    const double drag_s = v.at("drag_s").to_number<double>();
    EXPECT_LE(total.at("bytes_per_s").to_number<double>(), cap + 16384 / drag_s + 2048)
        << json::serialize(total);
}

// --format h264: every moving frame of each session is H.264 (one key frame, nothing out of
// order), and the last one, decoded from the session's stream, is measured against the still.
TEST(Loadgen, H264SessionsMeasureTheirStreamAgainstTheStill) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_h264");
    Daemon d("loadgen_h264_daemon", CpuDaemon());
    const ToolResult r =
        RunLoadgen({"--url", Url(d), "--sessions", "2", "--seconds", "3", "--size", "256x192",
                    "--volume", kCh2, "--format", "h264", "--out", (dir / "out").string()},
                   dir / "h264.log", 60s);
    ASSERT_EQ(r.status, 0) << r.output;
    boost::system::error_code ec;
    const json::value v = json::parse(ReadFile(dir / "out" / "summary.json"), ec);
    ASSERT_FALSE(ec) << r.output;
    EXPECT_EQ(v.at("config").at("format").as_string(), "h264");
    for (const auto& s : v.at("per_session").as_array()) {
        EXPECT_GE(s.at("h264_frames").to_number<int>(), 3) << json::serialize(s);
        EXPECT_EQ(s.at("key_frames").to_number<int>(), 1) << json::serialize(s);
        EXPECT_EQ(s.at("out_of_order").to_number<int>(), 0);
        const auto& e = s.at("interactive_vs_still");
        ASSERT_TRUE(e.is_object()) << "measured from the decoded stream: " << r.output;
        EXPECT_GT(e.at("psnr_db").to_number<double>(), 30) << json::serialize(e);
    }
}

// H.264 frames on a slow link step down the same ladder: smaller renders (never below its last
// rung, a quarter of the viewport), in even sizes, every frame still one stream.
TEST(Loadgen, H264FramesFitASlowLink) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_h264_slow");
    Daemon d("loadgen_h264_slow_daemon", CpuDaemon());
    const ToolResult r =
        RunLoadgen({"--url", Url(d), "--sessions", "1", "--seconds", "5", "--size", "384x384",
                    "--volume", kCh2, "--format", "h264", "--bandwidth-mbit", "0.1", "--stall-ms",
                    "30000", "--out", (dir / "out").string()},
                   dir / "run.log", 90s);
    ASSERT_EQ(r.status, 0) << r.output;
    std::ifstream csv(dir / "out" / "frames.csv");
    std::string line;
    std::getline(csv, line);  // header
    int moving = 0, smaller = 0, odd = 0, below = 0;
    while (std::getline(csv, line)) {
        std::vector<std::string> f;
        std::stringstream ss(line);
        for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
        ASSERT_GE(f.size(), 14u) << line;
        if (f[3] != "QUALITY_INTERACTIVE" || f[4] != "0") continue;
        const int width = std::stoi(f[12]);
        ++moving;
        if (width < 192) ++smaller;  // below the interactive level's half
        if (width % 2) ++odd;
        if (width < 96) ++below;  // the ladder's last rung: 0.25 x 384
    }
    EXPECT_GT(moving, 3) << r.output;
    EXPECT_GT(smaller, 0) << "the ladder stepped down";
    EXPECT_EQ(odd, 0);
    EXPECT_EQ(below, 0) << "no frame smaller than the ladder allows";
}

// Frames sized to the link (--link-target-fps): at 0.5 Mbit/s the daemon lowers the interactive
// frames' JPEG quality and then their render size, measures the link, and so delivers more
// frames per second than the same link gets with the adaptation off; the still is never reduced.
TEST(Loadgen, FramesFitASlowLink) {
    SKIP_WITHOUT_LOADGEN();
    struct Run {
        double fps = 0;
        int interactive = 0, reduced = 0, smaller = 0, measured = 0, stills = 0, lossy_stills = 0;
    };
    auto drive = [](const std::string& name, std::vector<std::string> daemon_args) {
        const fs::path dir = Scratch("loadgen_" + name);
        Daemon d("loadgen_" + name + "_daemon", CpuDaemon(std::move(daemon_args)));
        const ToolResult r = RunLoadgen(
            {"--url", Url(d), "--sessions", "1", "--seconds", "5", "--size", "384x384", "--volume",
             kCh2, "--bandwidth-mbit", "0.5", "--out", (dir / "out").string()},
            dir / "run.log", 60s);
        EXPECT_EQ(r.status, 0) << r.output;
        Run out;
        boost::system::error_code ec;
        const json::value v = json::parse(ReadFile(dir / "out" / "summary.json"), ec);
        if (ec) {
            ADD_FAILURE() << r.output;
            return out;
        }
        out.fps = v.at("total").at("fps").to_number<double>();
        std::ifstream csv(dir / "out" / "frames.csv");
        std::string line;
        std::getline(csv, line);  // header
        while (std::getline(csv, line)) {
            std::vector<std::string> f;
            std::stringstream ss(line);
            for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
            if (f.size() < 14) {
                ADD_FAILURE() << line;
                continue;
            }
            const int q = std::stoi(f[11]), width = std::stoi(f[12]);
            const double link = std::stod(f[13]);
            if (f[3] == "QUALITY_INTERACTIVE" && f[4] == "0") {
                out.interactive++;
                if (q < 85) out.reduced++;
                if (width > 0 && width < 192) out.smaller++;  // interactive renders at 0.5
                if (link > 0 && link < 2) out.measured++;
            } else if (f[3] == "QUALITY_STILL") {
                out.stills++;
                if (q != 0) out.lossy_stills++;  // stills are PNG: no JPEG quality
            }
        }
        return out;
    };
    const Run fitted = drive("link_fit", {});
    const Run fixed = drive("link_fixed", {"--link-target-fps", "0"});
    std::cout << "fitted: " << fitted.fps << " frames/s, " << fitted.reduced << " of "
              << fitted.interactive << " reduced, " << fitted.smaller
              << " smaller; fixed: " << fixed.fps << " frames/s\n";
    EXPECT_GT(fitted.reduced, fitted.interactive / 2);
    EXPECT_GT(fitted.smaller, 0);
    EXPECT_GT(fitted.measured, 0);
    EXPECT_EQ(fixed.reduced, 0);
    EXPECT_EQ(fixed.measured, 0);
    EXPECT_GE(fitted.stills, 1);
    EXPECT_EQ(fitted.lossy_stills, 0);
    EXPECT_GT(fitted.fps, 1.3 * fixed.fps);
}

// Without --volume it takes the first of listVolumes; a daemon that holds none is a clear failure.
TEST(Loadgen, NoVolumeFailsClearly) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_novolume");
    Daemon d("loadgen_novolume_daemon", CpuDaemon());
    const ToolResult r = RunLoadgen(
        {"--url", Url(d), "--sessions", "1", "--seconds", "1", "--out", (dir / "out").string()},
        dir / "novolume.log", 30s);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find("no volumes"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("--volume"), std::string::npos) << r.output;
}

// A daemon that stops answering mid-drag (SIGSTOP): the session is reported stalled, and the tool
// exits non-zero after --stall-ms instead of waiting for ever.
TEST(Loadgen, StalledSessionFails) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_stall");
    Daemon d("loadgen_stall_daemon", CpuDaemon());
    std::thread freeze([pid = d.pid()] {
        std::this_thread::sleep_for(1500ms);
        ::kill(pid, SIGSTOP);
    });
    const ToolResult r =
        RunLoadgen({"--url", Url(d), "--sessions", "1", "--seconds", "4", "--size", "64x64",
                    "--volume", kCh2, "--stall-ms", "800", "--out", (dir / "out").string()},
                   dir / "stall.log", 30s);
    freeze.join();
    ::kill(d.pid(), SIGCONT);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find("stalled"), std::string::npos) << r.output;
    boost::system::error_code ec;
    const json::value v = json::parse(ReadFile(dir / "out" / "summary.json"), ec);
    ASSERT_FALSE(ec) << r.output;
    ASSERT_EQ(v.at("stalled").as_array().size(), 1u) << json::serialize(v);
    EXPECT_TRUE(v.at("per_session").at(0).at("stalled").as_bool());
}

// A load tool talks to loopback only unless told otherwise; absurd runs are refused up front.
TEST(Loadgen, RefusesRemoteAndAbsurdRuns) {
    SKIP_WITHOUT_LOADGEN();
    const fs::path dir = Scratch("loadgen_refuse");
    const std::string out = (dir / "out").string();
    const ToolResult remote = RunLoadgen(
        {"--url", "ws://192.0.2.1:8080/ws", "--sessions", "1", "--seconds", "1", "--out", out},
        dir / "remote.log", 10s);
    EXPECT_EQ(remote.status, 2) << remote.output;
    EXPECT_NE(remote.output.find("--allow-remote"), std::string::npos) << remote.output;
    EXPECT_NE(remote.output.find("loopback"), std::string::npos) << remote.output;

    const ToolResult many = RunLoadgen(
        {"--url", "ws://127.0.0.1:9/ws", "--sessions", "1000", "--seconds", "1", "--out", out},
        dir / "many.log", 10s);
    EXPECT_EQ(many.status, 2) << many.output;
    EXPECT_NE(many.output.find("--sessions"), std::string::npos) << many.output;

    const ToolResult longer = RunLoadgen(
        {"--url", "ws://127.0.0.1:9/ws", "--sessions", "1", "--seconds", "3600", "--out", out},
        dir / "long.log", 10s);
    EXPECT_EQ(longer.status, 2) << longer.output;
    EXPECT_NE(longer.output.find("--seconds"), std::string::npos) << longer.output;

    const ToolResult help = RunLoadgen({"--help"}, dir / "help.log", 10s);
    EXPECT_EQ(help.status, 0);
    EXPECT_NE(help.output.find("load tool"), std::string::npos) << help.output;
}

}  // namespace
}  // namespace surlens::itest
