#include "server/errors.h"

#include <algorithm>
#include <iostream>
#include <new>

namespace surlens::server {

namespace {

// The length of the valid UTF-8 character at s[i] (1..4), or 0 when it is not one.
std::size_t Utf8Length(std::string_view s, std::size_t i) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    if (c < 0x80) return 1;
    if (c >= 0xc2 && c <= 0xdf)
        n = 2;
    else if (c >= 0xe0 && c <= 0xef)
        n = 3;
    else if (c >= 0xf0 && c <= 0xf4)
        n = 4;
    else
        return 0;
    if (i + n > s.size()) return 0;
    for (std::size_t k = 1; k < n; ++k) {
        if ((static_cast<unsigned char>(s[i + k]) & 0xc0) != 0x80) return 0;
    }
    return n;
}

}  // namespace

std::string Excerpt(std::string_view value, std::size_t max_bytes) {
    std::string out;
    out.reserve(std::min(value.size(), max_bytes) + 3);
    for (std::size_t i = 0; i < value.size();) {
        const std::size_t n = Utf8Length(value, i);
        const auto c = static_cast<unsigned char>(value[i]);
        const bool control = n == 1 && (c < 0x20 || c == 0x7f);
        const std::size_t shown = (n == 0 || control) ? 1 : n;
        if (out.size() + shown > max_bytes) {
            out += "...";
            return out;
        }
        if (n == 0 || control) {
            out += '?';
            i += 1;
        } else {
            out.append(value.substr(i, n));
            i += n;
        }
    }
    return out;
}

std::string BoundedMessage(std::string_view message) {
    if (message.size() <= kMaxErrorMessageBytes) return std::string(message);
    return Excerpt(message, kMaxErrorMessageBytes - 3);
}

grpc::StatusCode ToGrpcCode(ErrorCode code) {
    switch (code) {
        case ErrorCode::kInvalidArgument:
            return grpc::StatusCode::INVALID_ARGUMENT;
        case ErrorCode::kNotFound:
            return grpc::StatusCode::NOT_FOUND;
        case ErrorCode::kResourceExhausted:
            return grpc::StatusCode::RESOURCE_EXHAUSTED;
        case ErrorCode::kUnavailable:
            return grpc::StatusCode::UNAVAILABLE;
        case ErrorCode::kInternal:
            return grpc::StatusCode::INTERNAL;
    }
    return grpc::StatusCode::INTERNAL;
}

const char* StatusCodeName(grpc::StatusCode code) {
    switch (code) {
        case grpc::StatusCode::OK:
            return "OK";
        case grpc::StatusCode::CANCELLED:
            return "CANCELLED";
        case grpc::StatusCode::UNKNOWN:
            return "UNKNOWN";
        case grpc::StatusCode::INVALID_ARGUMENT:
            return "INVALID_ARGUMENT";
        case grpc::StatusCode::DEADLINE_EXCEEDED:
            return "DEADLINE_EXCEEDED";
        case grpc::StatusCode::NOT_FOUND:
            return "NOT_FOUND";
        case grpc::StatusCode::ALREADY_EXISTS:
            return "ALREADY_EXISTS";
        case grpc::StatusCode::PERMISSION_DENIED:
            return "PERMISSION_DENIED";
        case grpc::StatusCode::UNAUTHENTICATED:
            return "UNAUTHENTICATED";
        case grpc::StatusCode::RESOURCE_EXHAUSTED:
            return "RESOURCE_EXHAUSTED";
        case grpc::StatusCode::FAILED_PRECONDITION:
            return "FAILED_PRECONDITION";
        case grpc::StatusCode::ABORTED:
            return "ABORTED";
        case grpc::StatusCode::OUT_OF_RANGE:
            return "OUT_OF_RANGE";
        case grpc::StatusCode::UNIMPLEMENTED:
            return "UNIMPLEMENTED";
        case grpc::StatusCode::INTERNAL:
            return "INTERNAL";
        case grpc::StatusCode::UNAVAILABLE:
            return "UNAVAILABLE";
        case grpc::StatusCode::DATA_LOSS:
            return "DATA_LOSS";
        default:
            return "UNKNOWN";
    }
}

ApiStatus StatusOf(std::exception_ptr e) {
    try {
        std::rethrow_exception(e);
    } catch (const ApiError& x) {
        return {x.code(), BoundedMessage(x.what())};
    } catch (const Error& x) {
        return {ToGrpcCode(x.code()), BoundedMessage(x.what())};
    } catch (const std::bad_alloc&) {
        return {grpc::StatusCode::RESOURCE_EXHAUSTED,
                "the daemon ran out of memory for this request; try a smaller volume or frame."};
    } catch (const std::exception& x) {
        // Unexpected: the details go to the log, the client gets a sentence without internals.
        std::cerr << "surlens-server: internal error: " << x.what() << "\n";
        return {grpc::StatusCode::INTERNAL,
                "the daemon failed unexpectedly on this request; its log has the details."};
    } catch (...) {
        std::cerr << "surlens-server: internal error of unknown type\n";
        return {grpc::StatusCode::INTERNAL,
                "the daemon failed unexpectedly on this request; its log has the details."};
    }
}

}  // namespace surlens::server
