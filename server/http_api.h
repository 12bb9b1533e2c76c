// The daemon's HTTP API under /api/v1 (docs/PROTOCOL.md): the route table, the mapping from an
// API status to an HTTP status, JSON error bodies, and the mesh route's request and response
// headers. HttpSession does the I/O; the mesh itself is mesh_job.h's pipeline, shared with gRPC.
#pragma once

#include <boost/beast/http/fields.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/status.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "server/errors.h"
#include "server/mesh_job.h"

namespace surlens::server {

namespace http = boost::beast::http;

// "/api/v1/volumes/{id}/mesh" -> id (as written; unknown ids are the store's business); nullopt
// for every other path.
std::optional<std::string> MeshRouteId(std::string_view path);

// INVALID_ARGUMENT 400, UNAUTHENTICATED 401, PERMISSION_DENIED 403, NOT_FOUND 404,
// RESOURCE_EXHAUSTED 507 (the request needs more than the daemon's limits allow; a busy daemon is
// answered 503 by the caller), UNAVAILABLE 503, DEADLINE_EXCEEDED 504, anything else 500.
http::status HttpStatusOf(grpc::StatusCode code);

// {"code":"INVALID_ARGUMENT","message":"..."}
std::string ErrorJson(const ApiStatus& s);

// The body of POST /api/v1/volumes/{id}/mesh: an ExtractMeshRequest in proto3 JSON (lowerCamelCase
// or proto field names, enums by name) whose isoValue is required and whose volumeId, if given,
// is the path's. Unknown fields are refused, so that a misspelt option never goes unnoticed.
// Throws ApiError INVALID_ARGUMENT naming the problem; the options are checked later
// (CheckMeshRequest).
pb::ExtractMeshRequest ParseMeshRequest(std::string_view body, const std::string& volume_id);

// model/stl, application/octet-stream (PLY), model/obj.
const char* MeshContentType(mesh::MeshFormat format);

// Content-Type, Content-Disposition (attachment; filename="..."), no-store and the statistics:
// X-SurLens-Triangles, -Vertices, -Area-Mm2, -Volume-Mm3, -Watertight (true/false), -Mesh-Ms.
// The caller sets Content-Length from the opened file.
void SetMeshHeaders(http::response_header<>& h, const MeshFile& file, const std::string& filename);

}  // namespace surlens::server
