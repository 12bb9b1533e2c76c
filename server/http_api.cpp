#include "server/http_api.h"

#include <google/protobuf/util/json_util.h>

#include <boost/json.hpp>
#include <charconv>

namespace surlens::server {

namespace json = boost::json;

namespace {

constexpr std::string_view kVolumesPrefix = "/api/v1/volumes/";
constexpr std::string_view kMeshSuffix = "/mesh";

// The shortest text that reads back as the same double.
std::string Num(double v) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

}  // namespace

std::optional<std::string> MeshRouteId(std::string_view path) {
    if (path.size() <= kVolumesPrefix.size() + kMeshSuffix.size()) return std::nullopt;
    if (path.substr(0, kVolumesPrefix.size()) != kVolumesPrefix) return std::nullopt;
    if (path.substr(path.size() - kMeshSuffix.size()) != kMeshSuffix) return std::nullopt;
    const std::string_view id = path.substr(
        kVolumesPrefix.size(), path.size() - kVolumesPrefix.size() - kMeshSuffix.size());
    if (id.find('/') != std::string_view::npos) return std::nullopt;
    return std::string(id);
}

http::status HttpStatusOf(grpc::StatusCode code) {
    switch (code) {
        case grpc::StatusCode::OK:
            return http::status::ok;
        case grpc::StatusCode::INVALID_ARGUMENT:
        case grpc::StatusCode::OUT_OF_RANGE:
        case grpc::StatusCode::FAILED_PRECONDITION:
            return http::status::bad_request;
        case grpc::StatusCode::UNAUTHENTICATED:
            return http::status::unauthorized;
        case grpc::StatusCode::PERMISSION_DENIED:
            return http::status::forbidden;
        case grpc::StatusCode::NOT_FOUND:
            return http::status::not_found;
        case grpc::StatusCode::RESOURCE_EXHAUSTED:
            return http::status::insufficient_storage;
        case grpc::StatusCode::UNAVAILABLE:
            return http::status::service_unavailable;
        case grpc::StatusCode::DEADLINE_EXCEEDED:
            return http::status::gateway_timeout;
        default:
            return http::status::internal_server_error;
    }
}

std::string ErrorJson(const ApiStatus& s) {
    json::object o;
    o["code"] = StatusCodeName(s.code);
    o["message"] = BoundedMessage(s.message);
    return json::serialize(o);
}

pb::ExtractMeshRequest ParseMeshRequest(std::string_view body, const std::string& volume_id) {
    constexpr const char* kExample =
        " Send an ExtractMeshRequest in proto3 JSON, e.g. {\"isoValue\": 40, \"format\": "
        "\"MESH_FORMAT_STL\", \"smoothPasses\": 10}, with Content-Type: application/json.";
    boost::system::error_code ec;
    const json::value v = json::parse(body, ec);
    if (ec || !v.is_object()) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               std::string("body: not a JSON object.") + kExample);
    }
    const json::object& o = v.as_object();
    if (!o.contains("isoValue") && !o.contains("iso_value")) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "isoValue: required; give the threshold in real units (after rescale, HU for CT), "
               "inside the volume's data range.");
    }
    if (const json::value* f = o.if_contains("format"); f && f->is_string()) {
        pb::MeshFormat parsed;
        const std::string name(f->as_string());
        if (!pb::MeshFormat_Parse(name, &parsed)) {
            Refuse(grpc::StatusCode::INVALID_ARGUMENT,
                   "format: \"" + Excerpt(name, 40) +
                       "\" is not one of MESH_FORMAT_STL, MESH_FORMAT_PLY, MESH_FORMAT_OBJ.");
        }
    }
    pb::ExtractMeshRequest req;
    google::protobuf::util::JsonParseOptions opts;
    opts.ignore_unknown_fields = false;
    const auto st = google::protobuf::util::JsonStringToMessage(std::string(body), &req, opts);
    if (!st.ok()) {
        const std::string why = Excerpt(std::string(st.message()), 200);
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "body: not an ExtractMeshRequest (" + why + ")." + kExample);
    }
    if (!req.volume_id().empty() && req.volume_id() != volume_id) {
        Refuse(grpc::StatusCode::INVALID_ARGUMENT,
               "volumeId: differs from the volume in the path; leave it out of the body.");
    }
    req.set_volume_id(volume_id);
    return req;
}

const char* MeshContentType(mesh::MeshFormat format) {
    switch (format) {
        case mesh::MeshFormat::kPly:
            return "application/octet-stream";
        case mesh::MeshFormat::kObj:
            return "model/obj";
        case mesh::MeshFormat::kStl:
            break;
    }
    return "model/stl";
}

void SetMeshHeaders(http::response_header<>& h, const MeshFile& file, const std::string& filename) {
    h.set(http::field::server, "surlens-server");
    h.set(http::field::content_type, MeshContentType(file.format));
    h.set(http::field::content_disposition, "attachment; filename=\"" + filename + "\"");
    h.set(http::field::cache_control, "no-store");
    h.set("X-Content-Type-Options", "nosniff");
    h.set("X-SurLens-Triangles", std::to_string(file.stats.triangles));
    h.set("X-SurLens-Vertices", std::to_string(file.stats.vertices));
    h.set("X-SurLens-Area-Mm2", Num(file.stats.area_mm2));
    h.set("X-SurLens-Volume-Mm3", Num(file.stats.volume_mm3));
    h.set("X-SurLens-Watertight", file.stats.Watertight() ? "true" : "false");
    h.set("X-SurLens-Mesh-Ms", std::to_string(static_cast<long long>(file.ms)));
    if (file.decimate_floor > 0) {
        h.set("X-SurLens-Decimate-Floor", std::to_string(file.decimate_floor));
    }
}

}  // namespace surlens::server
