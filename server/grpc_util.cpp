#include "server/grpc_util.h"

namespace surlens::server {

std::string_view AuthorizationOf(const grpc::CallbackServerContext* ctx) {
    const auto& md = ctx->client_metadata();
    auto it = md.find("authorization");
    if (it == md.end()) return {};
    return std::string_view(it->second.data(), it->second.size());
}

ApiStatus AdmitCall(Core& core, const grpc::CallbackServerContext* ctx) {
    return core.Count(core.Admit(AuthorizationOf(ctx)));
}

void FinishWithCurrentException(Core& core, grpc::ServerUnaryReactor* reactor) {
    reactor->Finish(core.Count(StatusOf(std::current_exception())).ToGrpc());
}

}  // namespace surlens::server
