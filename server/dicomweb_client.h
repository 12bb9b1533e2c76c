// A DICOMweb client on Boost.Beast (plain HTTP or HTTPS through Asio SSL + OpenSSL): QIDO-RS search
// of studies and of a study's series (application/dicom+json), WADO-RS retrieve of a series
// (multipart/related; type="application/dicom") streamed part by part into the DICOM archive.
//
// Blocking calls (run them on a worker); one connection per request, with a deadline on every
// network operation. Errors are surlens::Error with a sentence for the user: kUnavailable when the
// PACS cannot be reached or the connection breaks, kPermissionDenied when it refuses the
// credentials, kNotFound for an unknown study or series, kInvalidArgument for a malformed answer.
// No patient field or UID is ever logged.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "server/dicom_archive.h"
#include "surlens/v1/surlens.pb.h"

namespace surlens::server {

namespace pb = ::surlens::v1;

// The Authorization header value from a credentials file (docs/PACS.md): one line, either
//     basic USER:PASSWORD      (HTTP basic; the password may contain ':')
//     bearer TOKEN             (OAuth bearer token)
// '#' lines and blank lines are ignored. Throws std::runtime_error with a sentence when malformed.
std::string ReadPacsCredentials(const std::filesystem::path& file);

class DicomWebClient {
  public:
    // `base_url`: http(s)://host[:port][/prefix], e.g. http://127.0.0.1:8042/dicom-web. Throws
    // std::runtime_error when it is not such a URL. `authorization`: empty or a header value.
    DicomWebClient(const std::string& base_url, std::string authorization,
                   std::chrono::milliseconds timeout = std::chrono::seconds(60));

    // QIDO-RS /studies with the request's fields as matching keys (limit: 1..1000).
    std::vector<pb::StudyRecord> SearchStudies(const pb::SearchStudiesRequest& req) const;
    // QIDO-RS /studies/{uid}/series; with `series_uid`, that series only.
    std::vector<pb::SeriesRecord> SearchSeries(const std::string& study_uid,
                                               const std::string& series_uid = {}) const;

    struct RetrieveStats {
        std::uint64_t parts = 0, bytes = 0;
        double first_byte_ms = 0;  // request sent to response headers
        double total_ms = 0;
    };
    // (parts done, bytes of the body so far)
    using RetrieveProgress = std::function<void(std::uint64_t parts, std::uint64_t bytes)>;
    // WADO-RS /studies/{study}/series/{series}: each part is streamed to a temporary file of
    // `archive` and stored (checked, renamed into place) as soon as it is complete, so the body is
    // never held in memory. On an error (connection lost, a part that is not of this series, a
    // truncated body) the part being written is removed and Error thrown; the parts completed
    // before stay archived (each is a whole instance).
    RetrieveStats RetrieveSeries(const std::string& study_uid, const std::string& series_uid,
                                 DicomArchive& archive, const RetrieveProgress& progress) const;

    // GET base+suffix with an Accept header; the whole body (at most max_bytes). For QIDO and
    // tests.
    std::string Get(const std::string& suffix, const std::string& accept,
                    std::size_t max_bytes = 64u << 20) const;

    const std::string& display() const { return display_; }  // scheme://host:port, for messages

  private:
    bool tls_ = false;
    std::string host_, port_, prefix_, display_, authorization_;
    std::chrono::milliseconds timeout_;

    friend struct HttpExchange;
};

// Percent-encodes a query value: everything but the characters a URL query may hold bare
// (RFC 3986 unreserved and "*^,:@/?!$'()"), so that '&', '=', '+', '#', '%', spaces and bytes
// outside ASCII cannot change the query.
std::string QueryEscape(const std::string& value);

}  // namespace surlens::server
