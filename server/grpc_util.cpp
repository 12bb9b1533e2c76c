#include "server/grpc_util.h"

namespace surlens::server {

std::string_view AuthorizationOf(const grpc::CallbackServerContext* ctx) {
    const auto& md = ctx->client_metadata();
    auto it = md.find("authorization");
    if (it == md.end()) return {};
    return std::string_view(it->second.data(), it->second.size());
}

std::string PeerAddress(const grpc::CallbackServerContext* ctx) {
    std::string peer = ctx->peer();
    for (auto [from, to] : {std::pair{"%5B", "["}, std::pair{"%5D", "]"}}) {
        for (auto pos = peer.find(from); pos != std::string::npos; pos = peer.find(from)) {
            peer.replace(pos, 3, to);
        }
    }
    for (const char* scheme : {"ipv4:", "ipv6:"}) {
        if (peer.rfind(scheme, 0) != 0) continue;
        std::string rest = peer.substr(std::string(scheme).size());
        if (!rest.empty() && rest.front() == '[') {
            const auto close = rest.find(']');
            if (close != std::string::npos) return ClientAddressKey(rest.substr(1, close - 1));
        }
        const auto colon = rest.rfind(':');
        return ClientAddressKey(colon == std::string::npos ? rest : rest.substr(0, colon));
    }
    return peer;
}

ApiStatus AdmitCall(DaemonContext& core, const grpc::CallbackServerContext* ctx) {
    return core.Count(core.Admit(AuthorizationOf(ctx)));
}

const ApiStatus kJobQueueFull{grpc::StatusCode::RESOURCE_EXHAUSTED,
                              "the daemon's job queue is full (loads, uploads, searches); retry "
                              "shortly."};

void FinishWithCurrentException(DaemonContext& core, grpc::ServerUnaryReactor* reactor) {
    reactor->Finish(core.Count(StatusOf(std::current_exception())).ToGrpc());
}

}  // namespace surlens::server
