#include "server/shared_state.h"

#include <algorithm>
#include <boost/json.hpp>
#include <cctype>
#include <vector>

#if SURLENS_SERVER_WITH_CUDA
#include "cuda/cuda_renderer.h"
#endif

namespace surlens::server {

void SharedState::Join(WsSessionBase* s) {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions_[s] = s->weak_from_this();
}

void SharedState::Leave(WsSessionBase* s) {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions_.erase(s);
}

std::size_t SharedState::Sessions() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return sessions_.size();
}

void SharedState::CloseAll() {
    std::vector<std::shared_ptr<WsSessionBase>> live;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto& [p, w] : sessions_) {
            if (auto s = w.lock()) live.push_back(std::move(s));
        }
    }
    for (auto& s : live) s->CloseForShutdown();
}

namespace {
std::string Lower(std::string_view s) {
    std::string out(s);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
}
}  // namespace

bool SharedState::OriginAllowed(std::string_view origin, std::string_view host) const {
    if (origin.empty()) return true;
    const std::string o = Lower(origin);
    for (const auto& allowed : core_.config.allow_origins) {
        if (allowed == "*" || Lower(allowed) == o) return true;
    }
    // Same host: the Origin's authority equals the Host header.
    const auto scheme = o.find("://");
    if (scheme == std::string::npos) return false;
    const std::string authority = o.substr(scheme + 3);
    return !host.empty() && authority == Lower(host);
}

std::string SharedState::HealthJson() const {
    boost::json::object o;
    o["status"] = core_.draining ? "draining" : "ok";
    o["backend"] = core_.BackendName();
    o["volumes"] = core_.store.Count();
    o["sessions"] = core_.metrics.Sessions();
    o["version"] = SURLENS_VERSION;
    return boost::json::serialize(o);
}

std::string SharedState::MetricsText() const {
    Metrics::Gauges g;
    g.volumes = core_.store.Count();
    g.cached_volume_bytes = core_.store.CachedBytes();
    g.render_queue = core_.render_pool.Pending();
    g.mesh_queue = static_cast<std::size_t>(core_.MeshJobs());
    g.backend = core_.BackendName();
    g.gpu_memory_bytes = 0;  // the CPU backend holds no device memory
#if SURLENS_SERVER_WITH_CUDA
    if (auto* gpu = dynamic_cast<cuda::CudaRendererApi*>(core_.renderer.get())) {
        g.gpu_memory_bytes = gpu->MemoryStats().used;
    }
#endif
    return core_.metrics.Render(g);
}

}  // namespace surlens::server
