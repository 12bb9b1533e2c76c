// surlens-server: parse flags and environment, start the daemon, serve until SIGTERM/SIGINT,
// drain, exit 0. Start-up failures (a port in use, a bad option) exit non-zero with one sentence.
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <thread>

#include "server/config.h"
#include "server/daemon.h"

namespace {

std::filesystem::path SelfPath(const char* argv0) {
    std::error_code ec;
    auto p = std::filesystem::canonical("/proc/self/exe", ec);
    if (!ec) return p;
    return std::filesystem::absolute(argv0, ec);
}

}  // namespace

int main(int argc, char** argv) {
    using namespace surlens::server;

    // Signals are taken by sigwait below; every thread started from here on inherits the mask.
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGTERM);
    sigaddset(&stop_signals, SIGINT);
    pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
    signal(SIGPIPE, SIG_IGN);

    Config config;
    const std::vector<std::string> args(argv + 1, argv + argc);
    const ParseResult parsed = ParseConfig(
        args, [](const char* name) { return std::getenv(name); },
        SelfPath(argc > 0 ? argv[0] : "surlens-server"), &config);
    if (!parsed.run) {
        if (parsed.exit_code == 0) {
            std::cout << parsed.message;
        } else {
            std::cerr << "surlens-server: " << parsed.message << "\n";
        }
        return parsed.exit_code;
    }

    Daemon daemon(config);
    try {
        daemon.Start(std::cout);
    } catch (const std::exception& e) {
        std::cerr << "surlens-server: cannot start: " << e.what() << "\n";
        return 1;
    }

    int sig = 0;
    sigwait(&stop_signals, &sig);
    std::cerr << "surlens-server: " << (sig == SIGINT ? "SIGINT" : "SIGTERM")
              << ": finishing running frames, then exiting\n";
    // A second signal while draining stops at once.
    std::thread([stop_signals]() mutable {
        int again = 0;
        sigwait(&stop_signals, &again);
        std::cerr << "surlens-server: second signal: exiting without draining\n";
        _exit(1);
    }).detach();
    // A drain that hangs (it should not) must not keep the process alive forever.
    const auto limit = std::chrono::duration<double>(config.drain_timeout_s + 15);
    std::thread([limit] {
        std::this_thread::sleep_for(limit);
        std::cerr << "surlens-server: shutdown hung; exiting\n";
        _exit(1);
    }).detach();
    if (!daemon.Drain(std::cerr)) {
        std::cerr.flush();
        std::cout.flush();
        _exit(0);  // the requested stop, with the unfinished frames abandoned
    }
    return 0;
}
