#include "server/shared_state.h"

#include <ifaddrs.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <boost/json.hpp>
#include <cctype>
#include <cstring>
#include <optional>
#include <vector>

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

void SharedState::NotifyAuthenticated(const std::string& json) {
    auto shared = std::make_shared<const std::string>(json);
    std::vector<std::shared_ptr<WsSessionBase>> live;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto& [p, w] : sessions_) {
            if (auto s = w.lock()) live.push_back(std::move(s));
        }
    }
    for (auto& s : live) s->NotifyIfAuthenticated(shared);
}

namespace {

std::string Lower(std::string_view s) {
    std::string out(s);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
}

// "scheme://host[:port]" -> "scheme://host:port" in lower case with the scheme's default port
// filled in; nullopt for anything else ("null", a path, user info, a bad port).
std::optional<std::string> NormaliseOrigin(std::string_view origin) {
    const std::string o = Lower(origin);
    const auto sep = o.find("://");
    if (sep == std::string::npos || sep == 0) return std::nullopt;
    const std::string scheme = o.substr(0, sep);
    std::string authority = o.substr(sep + 3);
    if (authority.empty() || authority.find_first_of("/?#@ \t") != std::string::npos) {
        return std::nullopt;
    }
    std::string host, port;
    if (authority.front() == '[') {
        const auto close = authority.find(']');
        if (close == std::string::npos) return std::nullopt;
        host = authority.substr(0, close + 1);
        const std::string rest = authority.substr(close + 1);
        if (!rest.empty()) {
            if (rest.front() != ':') return std::nullopt;
            port = rest.substr(1);
        }
    } else {
        const auto colon = authority.find(':');
        host = authority.substr(0, colon);
        if (colon != std::string::npos) port = authority.substr(colon + 1);
    }
    if (host.empty()) return std::nullopt;
    if (port.empty()) {
        if (scheme == "http" || scheme == "ws") port = "80";
        if (scheme == "https" || scheme == "wss") port = "443";
        if (port.empty()) return std::nullopt;
    }
    if (port.size() > 5 || !std::all_of(port.begin(), port.end(), [](char c) {
            return std::isdigit(static_cast<unsigned char>(c));
        })) {
        return std::nullopt;
    }
    return scheme + "://" + host + ":" + std::to_string(std::stoi(port));
}

std::string UrlHost(const boost::asio::ip::address& a) {
    const std::string text = a.to_string();
    if (!a.is_v6()) return text;
    std::string out(1, '[');
    out.append(text);
    out.push_back(']');
    return out;
}

}  // namespace

void SharedState::SetOwnOrigins(const std::string& listen_host, int http_port) {
    namespace ip = boost::asio::ip;
    const std::string scheme = tls_ ? "https" : "http";
    std::vector<std::string> hosts;
    auto add = [&hosts](const std::string& h) {
        const std::string l = Lower(h);
        if (!l.empty() && std::find(hosts.begin(), hosts.end(), l) == hosts.end()) {
            hosts.push_back(l);
        }
    };
    boost::system::error_code ec;
    const ip::address listen = ip::make_address(listen_host, ec);
    const bool is_address = !ec;
    const bool wildcard = is_address && listen.is_unspecified();
    const bool loopback = (is_address && listen.is_loopback()) || Lower(listen_host) == "localhost";
    if (is_address) {
        if (!wildcard) add(UrlHost(listen));
    } else {
        add(listen_host);  // a name given with --host
    }
    if (loopback || wildcard) {
        add("localhost");
        add("127.0.0.1");
        add("[::1]");
    }
    if (wildcard) {
        ifaddrs* list = nullptr;
        if (getifaddrs(&list) == 0) {
            for (ifaddrs* i = list; i; i = i->ifa_next) {
                if (!i->ifa_addr) continue;
                if (i->ifa_addr->sa_family == AF_INET) {
                    const auto* in = reinterpret_cast<const sockaddr_in*>(i->ifa_addr);
                    ip::address_v4::bytes_type b;
                    std::memcpy(b.data(), &in->sin_addr, 4);
                    add(UrlHost(ip::address_v4(b)));
                } else if (i->ifa_addr->sa_family == AF_INET6 && listen.is_v6()) {
                    const auto* in6 = reinterpret_cast<const sockaddr_in6*>(i->ifa_addr);
                    ip::address_v6::bytes_type b;
                    std::memcpy(b.data(), &in6->sin6_addr, 16);
                    const ip::address_v6 a(b, in6->sin6_scope_id);
                    if (!a.is_link_local()) add(UrlHost(a));
                }
            }
            freeifaddrs(list);
        }
        char name[256] = {};
        if (gethostname(name, sizeof name - 1) == 0 && name[0]) add(name);
    }
    own_origins_.clear();
    for (const auto& h : hosts) {
        if (auto n = NormaliseOrigin(scheme + "://" + h + ":" + std::to_string(http_port))) {
            own_origins_.push_back(*n);
        }
    }
    allowed_origins_.clear();
    any_origin_ = false;
    for (const auto& a : core_.config.allow_origins) {
        if (a == "*") any_origin_ = true;
        allowed_origins_.push_back(NormaliseOrigin(a).value_or(Lower(a)));
    }
}

bool SharedState::OriginAllowed(std::string_view origin) const {
    if (origin.empty()) return true;
    if (any_origin_) return true;
    const auto n = NormaliseOrigin(origin);
    if (!n) return false;
    for (const auto& o : own_origins_) {
        if (o == *n) return true;
    }
    for (const auto& o : allowed_origins_) {
        if (o == *n) return true;
    }
    return false;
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
    g.gpu_memory_bytes = core_.renderer->DeviceMemoryUsed();
    return core_.metrics.Render(g);
}

}  // namespace surlens::server
