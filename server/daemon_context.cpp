#include "server/daemon_context.h"

#include <openssl/crypto.h>

#include <algorithm>
#include <boost/asio/ip/address.hpp>

#include "renderer/cores.h"
#include "server/x264.h"

namespace surlens::server {

namespace {

ReadLimits LimitsFor(const Config& c) {
    ReadLimits l;
    l.max_bytes = c.max_volume_bytes;
    return l;
}

std::unique_ptr<Renderer> MakeRenderer(Backend b, std::string* why) {
    return CreateRenderer(b, why);
}

std::string H264Problem(const Config& c) {
    if (!c.h264) return "turned off by --no-h264";
    std::string why;
    return X264Available(&why) ? std::string() : why;
}

}  // namespace

std::string ClientAddressKey(std::string_view ip) {
    boost::system::error_code ec;
    auto a = boost::asio::ip::make_address(std::string(ip), ec);
    if (ec) return std::string(ip);
    if (a.is_v6() && a.to_v6().is_v4_mapped()) {
        a = boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, a.to_v6());
    }
    return a.to_string();
}

int RenderWorkers(int configured, Backend backend, unsigned cores) {
    if (configured > 0) return configured;
    if (backend != Backend::kCuda) return 2;
    return static_cast<int>(std::clamp(cores, 2u, 8u));
}

DaemonContext::DaemonContext(Config c)
    : config(std::move(c)),
      limits{config.max_width, config.max_height},
      roots(config.data_roots, &root_problems),
      store(config.state_dir, config.cache_bytes, LimitsFor(config)),
      dicom_archive(config.state_dir, store, config.max_volume_bytes, config.dicom_quota_bytes),
      h264_problem(H264Problem(config)),
      renderer(MakeRenderer(config.backend, &backend_line)),
      render_workers(RenderWorkers(config.render_workers, renderer->Kind(),
                                   static_cast<unsigned>(UsableCoreCount()))),
      render_pool("render", render_workers, static_cast<std::size_t>(config.max_sessions) * 4 + 64,
                  std::max(1, render_workers - 1)),
      job_pool("job", config.job_workers, 256),
      mesh_pool("mesh", config.mesh_workers,
                static_cast<std::size_t>(config.mesh_workers + config.max_mesh_queue)) {}

bool DaemonContext::SubmitMesh(std::function<void(MeshSlot&)> job) {
    const int limit = config.mesh_workers + config.max_mesh_queue;
    int n = mesh_jobs_.load();
    for (;;) {
        if (n >= limit) return false;
        if (mesh_jobs_.compare_exchange_weak(n, n + 1)) break;
    }
    const bool queued = mesh_pool.Submit([this, job = std::move(job)] {
        MeshSlot slot(&mesh_jobs_);
        job(slot);
    });
    if (!queued) --mesh_jobs_;
    return queued;
}

bool DaemonContext::BareTokenOk(std::string_view token) const {
    if (config.token.empty()) return true;
    if (token.size() != config.token.size()) return false;
    return CRYPTO_memcmp(token.data(), config.token.data(), token.size()) == 0;
}

bool DaemonContext::TokenOk(std::string_view authorization) const {
    if (config.token.empty()) return true;
    constexpr std::string_view kBearer = "Bearer ";
    if (authorization.size() < kBearer.size()) return false;
    // The scheme is case-insensitive (RFC 7235).
    for (std::size_t i = 0; i < kBearer.size(); ++i) {
        const char a = static_cast<char>(authorization[i] | 0x20),
                   b = static_cast<char>(kBearer[i] | 0x20);
        if (a != b) return false;
    }
    std::string_view token = authorization.substr(kBearer.size());
    while (!token.empty() && token.front() == ' ') token.remove_prefix(1);
    while (!token.empty() && token.back() == ' ') token.remove_suffix(1);
    return BareTokenOk(token);
}

ApiStatus DaemonContext::Admit(std::string_view authorization) const {
    if (draining) {
        return {grpc::StatusCode::UNAVAILABLE,
                "the daemon is shutting down; retry once it has restarted."};
    }
    if (!TokenOk(authorization)) {
        return {grpc::StatusCode::UNAUTHENTICATED,
                authorization.empty()
                    ? "this daemon requires a token: send the metadata 'authorization: Bearer "
                      "<token>'."
                    : "the bearer token is not the daemon's; check the token you were given."};
    }
    return {};
}

ApiStatus DaemonContext::Count(ApiStatus s) {
    if (!s.ok()) metrics.Error(StatusCodeName(s.code));
    return s;
}

DaemonContext::SessionSlot& DaemonContext::SessionSlot::operator=(SessionSlot&& o) noexcept {
    if (this != &o) {
        Release();
        core_ = o.core_;
        address_ = std::move(o.address_);
        hello_wait_ = o.hello_wait_;
        o.core_ = nullptr;
    }
    return *this;
}

void DaemonContext::SessionSlot::Release() {
    if (!core_) return;
    {
        std::lock_guard<std::mutex> lock(core_->sessions_mutex_);
        if (!hello_wait_) core_->sessions_--;
        auto& by_address =
            hello_wait_ ? core_->hello_waits_by_address_ : core_->sessions_by_address_;
        auto it = by_address.find(address_);
        if (it != by_address.end() && --it->second <= 0) by_address.erase(it);
    }
    if (!hello_wait_) core_->metrics.SessionClosed();
    core_ = nullptr;
}

DaemonContext::SessionSlot DaemonContext::AcquireHelloWait(std::string_view address) {
    std::lock_guard<std::mutex> lock(sessions_mutex_);
    auto it = hello_waits_by_address_.find(address);
    const int mine = it == hello_waits_by_address_.end() ? 0 : it->second;
    if (mine >= config.max_sessions_per_address) {
        Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
               "your address already has " + std::to_string(mine) +
                   " connections waiting to send their hello with the token "
                   "(--max-sessions-per-address); send the hello, or retry in a few seconds.");
    }
    if (it == hello_waits_by_address_.end()) {
        hello_waits_by_address_.emplace(std::string(address), 1);
    } else {
        it->second++;
    }
    return SessionSlot(this, std::string(address), true);
}

DaemonContext::SessionSlot DaemonContext::AcquireSession(std::string_view address) {
    if (draining) {
        Refuse(grpc::StatusCode::UNAVAILABLE,
               "the daemon is shutting down; retry once it has restarted.");
    }
    {
        std::lock_guard<std::mutex> lock(sessions_mutex_);
        if (sessions_ >= config.max_sessions) {
            Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   "the daemon already serves " + std::to_string(config.max_sessions) +
                       " interactive sessions (--max-sessions); close one or retry later.");
        }
        auto it = sessions_by_address_.find(address);
        const int mine = it == sessions_by_address_.end() ? 0 : it->second;
        if (mine >= config.max_sessions_per_address) {
            Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   "your address already holds " + std::to_string(mine) +
                       " interactive sessions, this daemon's limit per client address "
                       "(--max-sessions-per-address); close one first.");
        }
        sessions_++;
        if (it == sessions_by_address_.end()) {
            sessions_by_address_.emplace(std::string(address), 1);
        } else {
            it->second++;
        }
    }
    metrics.SessionOpened();
    return SessionSlot(this, std::string(address));
}

}  // namespace surlens::server
