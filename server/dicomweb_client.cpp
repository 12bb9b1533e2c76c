#include "server/dicomweb_client.h"

#include <openssl/ssl.h>

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/json.hpp>
#include <cctype>
#include <fstream>
#include <random>
#include <sstream>

#include "renderer/error.h"
#include "renderer/io/base64.h"
#include "server/errors.h"
#include "server/multipart.h"

namespace surlens::server {

namespace fs = std::filesystem;
namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace json = boost::json;
using tcp = net::ip::tcp;

namespace {

std::string Trim(const std::string& s) {
    std::size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return s.substr(a, b - a);
}

double MsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A QIDO attribute's first value as text ("" when absent); PN gives its Alphabetic group.
std::string Attr(const json::object& o, const char* tag) {
    const json::value* v = o.if_contains(tag);
    if (!v || !v->is_object()) return {};
    const json::value* values = v->get_object().if_contains("Value");
    if (!values || !values->is_array() || values->get_array().empty()) return {};
    const json::value& first = values->get_array()[0];
    std::string s;
    if (first.is_string()) {
        s = std::string(first.get_string());
    } else if (first.is_int64()) {
        s = std::to_string(first.get_int64());
    } else if (first.is_uint64()) {
        s = std::to_string(first.get_uint64());
    } else if (first.is_double()) {
        s = std::to_string(static_cast<std::int64_t>(first.get_double()));
    } else if (first.is_object()) {
        const json::value* a = first.get_object().if_contains("Alphabetic");
        if (a && a->is_string()) s = std::string(a->get_string());
    }
    if (s.size() > 324) s.resize(324);
    return s;
}

std::vector<std::string> Attrs(const json::object& o, const char* tag) {
    std::vector<std::string> out;
    const json::value* v = o.if_contains(tag);
    if (!v || !v->is_object()) return out;
    const json::value* values = v->get_object().if_contains("Value");
    if (!values || !values->is_array()) return out;
    for (const auto& x : values->get_array()) {
        if (x.is_string() && out.size() < 64)
            out.emplace_back(std::string(x.get_string()).substr(0, 16));
    }
    return out;
}

std::int64_t IntAttr(const json::object& o, const char* tag) {
    const std::string s = Attr(o, tag);
    std::int64_t v = 0;
    for (char c : s) {
        if (c < '0' || c > '9' || v > (INT64_MAX - 9) / 10) return v;
        v = v * 10 + (c - '0');
    }
    return v;
}

json::array ParseQido(const std::string& body, const std::string& what) {
    if (Trim(body).empty()) return {};  // some servers answer 204 or an empty body for no match
    json::error_code ec;
    json::value v = json::parse(body, ec);
    if (ec || !v.is_array()) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": the PACS's answer is not a DICOM JSON array (application/dicom+json).");
    }
    return std::move(v.get_array());
}

// A date range "YYYYMMDD-YYYYMMDD" with open ends; validates the digits.
std::string DateRange(const std::string& from, const std::string& to) {
    for (const std::string* d : {&from, &to}) {
        if (d->empty()) continue;
        if (d->size() != 8 ||
            !std::all_of(d->begin(), d->end(), [](char c) { return c >= '0' && c <= '9'; })) {
            Fail(ErrorCode::kInvalidArgument, "study_date_from/study_date_to: use YYYYMMDD.");
        }
    }
    if (from.empty() && to.empty()) return {};
    if (from == to) return from;
    return from + "-" + to;
}

void CheckQueryText(const std::string& value, const char* field) {
    if (value.size() > 64) {
        Fail(ErrorCode::kInvalidArgument, std::string(field) + ": at most 64 characters.");
    }
    for (char c : value) {
        if (static_cast<unsigned char>(c) < 0x20 || c == '\\') {
            Fail(ErrorCode::kInvalidArgument,
                 std::string(field) + ": control characters and '\\' are not allowed.");
        }
    }
}

}  // namespace

std::string ReadPacsCredentials(const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) throw std::runtime_error("--pacs-credentials: cannot read " + file.string() + ".");
    std::string line, found;
    std::size_t read = 0;
    while (std::getline(in, line)) {
        read += line.size() + 1;
        if (read > 16384) {
            throw std::runtime_error("--pacs-credentials: " + file.string() +
                                     " is longer than 16 KiB.");
        }
        line = Trim(line);
        if (line.empty() || line[0] == '#') continue;
        if (!found.empty()) {
            throw std::runtime_error("--pacs-credentials: " + file.string() +
                                     " holds more than one line; give one 'basic USER:PASSWORD' "
                                     "or 'bearer TOKEN' line.");
        }
        found = line;
    }
    const std::size_t sp = found.find_first_of(" \t");
    std::string scheme = found.substr(0, sp);
    for (char& c : scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    const std::string value = sp == std::string::npos ? std::string() : Trim(found.substr(sp));
    for (char c : value) {
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
            throw std::runtime_error(
                "--pacs-credentials: the credentials hold control characters.");
        }
    }
    if (scheme == "basic" && value.find(':') != std::string::npos && value.front() != ':') {
        return "Basic " + io::Base64Encode(value);
    }
    if (scheme == "bearer" && !value.empty() && value.find_first_of(" \t") == std::string::npos) {
        return "Bearer " + value;
    }
    throw std::runtime_error("--pacs-credentials: " + file.string() +
                             " must hold one line 'basic USER:PASSWORD' or 'bearer TOKEN'.");
}

std::string QueryEscape(const std::string& value) {
    static const char* hex = "0123456789ABCDEF";
    std::string out;
    for (char ch : value) {
        const unsigned char c = static_cast<unsigned char>(ch);
        // Characters a query may hold as they are go as they are: Orthanc 1.10 does not decode
        // percent-escapes in QIDO values (Doe%5EJane matches nothing), so '^' must go bare.
        if (std::isalnum(c) ||
            std::string_view("-._~*^,:@/?!$'()").find(ch) != std::string_view::npos) {
            out += ch;
        } else {
            out += '%';
            out += hex[c >> 4];
            out += hex[c & 15];
        }
    }
    return out;
}

DicomWebClient::DicomWebClient(const std::string& base_url, std::string authorization,
                               std::chrono::milliseconds timeout)
    : authorization_(std::move(authorization)), timeout_(timeout) {
    std::string rest;
    if (base_url.rfind("http://", 0) == 0) {
        rest = base_url.substr(7);
    } else if (base_url.rfind("https://", 0) == 0) {
        tls_ = true;
        rest = base_url.substr(8);
    } else {
        throw std::runtime_error("--pacs-dicomweb: '" + base_url +
                                 "' is not an http:// or https:// URL.");
    }
    const std::size_t slash = rest.find('/');
    std::string authority = rest.substr(0, slash);
    prefix_ = slash == std::string::npos ? std::string() : rest.substr(slash);
    while (!prefix_.empty() && prefix_.back() == '/') prefix_.pop_back();
    if (authority.find('@') != std::string::npos) {
        throw std::runtime_error(
            "--pacs-dicomweb: put credentials in --pacs-credentials, not in "
            "the URL.");
    }
    if (prefix_.find_first_of("?# ") != std::string::npos) {
        throw std::runtime_error("--pacs-dicomweb: the URL must not hold a query or fragment.");
    }
    std::size_t colon = authority.rfind(':');
    if (!authority.empty() && authority.front() == '[') {  // [v6]:port
        const std::size_t close = authority.find(']');
        if (close == std::string::npos) throw std::runtime_error("--pacs-dicomweb: bad host.");
        host_ = authority.substr(1, close - 1);
        colon = authority.find(':', close);
    } else {
        host_ = authority.substr(0, colon);
    }
    port_ = colon == std::string::npos ? (tls_ ? "443" : "80") : authority.substr(colon + 1);
    if (host_.empty() || port_.empty() ||
        !std::all_of(port_.begin(), port_.end(), [](char c) { return c >= '0' && c <= '9'; }) ||
        port_.size() > 5 || std::stoi(port_) < 1 || std::stoi(port_) > 65535) {
        throw std::runtime_error("--pacs-dicomweb: '" + base_url +
                                 "' needs a host and a port in 1..65535.");
    }
    display_ = std::string(tls_ ? "https://" : "http://") + authority + prefix_;
}

// One HTTP request/response over a fresh connection, run to completion on a private io_context so
// that every operation has a deadline.
struct HttpExchange {
    const DicomWebClient& c;
    net::io_context ioc;
    net::ssl::context ssl{net::ssl::context::tls_client};
    beast::tcp_stream tcp{ioc};
    std::unique_ptr<beast::ssl_stream<beast::tcp_stream>> tls;
    beast::flat_buffer buffer;
    http::response_parser<http::buffer_body> parser;

    explicit HttpExchange(const DicomWebClient& client) : c(client) {
        parser.body_limit(boost::none);
        parser.header_limit(64 * 1024);
    }

    [[noreturn]] void Lost(const std::string& what, const beast::error_code& ec) const {
        Fail(ErrorCode::kUnavailable, "the PACS at " + c.display_ + " " + what + " (" +
                                          ec.message() +
                                          "); check that it is running and "
                                          "reachable, then retry.");
    }

    beast::tcp_stream& Lowest() { return tls ? beast::get_lowest_layer(*tls) : tcp; }

    template <class Start>
    beast::error_code Run(Start&& start) {
        beast::error_code result;
        bool done = false;
        Lowest().expires_after(c.timeout_);
        start([&](beast::error_code ec, std::size_t = 0) {
            result = ec;
            done = true;
        });
        ioc.restart();
        ioc.run();
        if (!done) result = net::error::operation_aborted;
        return result;
    }

    void Open(const std::string& target, const std::string& accept) {
        tcp::resolver resolver(ioc);
        beast::error_code ec;
        const auto results = resolver.resolve(c.host_, c.port_, ec);
        if (ec) Lost("cannot be resolved", ec);
        ec = Run([&](auto h) {
            tcp.async_connect(results,
                              [h](beast::error_code e, const tcp::endpoint&) mutable { h(e); });
        });
        if (ec) Lost("does not accept connections", ec);
        tcp.socket().set_option(tcp::no_delay(true), ec);
        http::request<http::empty_body> req{http::verb::get, c.prefix_ + target, 11};
        const bool v6 = c.host_.find(':') != std::string::npos;
        req.set(http::field::host, (v6 ? "[" + c.host_ + "]" : c.host_) + ":" + c.port_);
        req.set(http::field::user_agent, "surlens-server");
        req.set(http::field::accept, accept);
        if (!c.authorization_.empty()) req.set(http::field::authorization, c.authorization_);
        if (c.tls_) {
            ssl.set_default_verify_paths();
            ssl.set_verify_mode(net::ssl::verify_peer);
            tls = std::make_unique<beast::ssl_stream<beast::tcp_stream>>(std::move(tcp), ssl);
            if (!SSL_set_tlsext_host_name(tls->native_handle(), c.host_.c_str())) {
                Fail(ErrorCode::kInvalidArgument, "--pacs-dicomweb: bad TLS host name.");
            }
            tls->set_verify_callback(net::ssl::host_name_verification(c.host_));
            ec = Run([&](auto h) { tls->async_handshake(net::ssl::stream_base::client, h); });
            if (ec) Lost("failed the TLS handshake (is its certificate trusted?)", ec);
            ec = Run([&](auto h) { http::async_write(*tls, req, h); });
        } else {
            ec = Run([&](auto h) { http::async_write(tcp, req, h); });
        }
        if (ec) Lost("closed the connection", ec);
        ec = Run([&](auto h) {
            if (tls) {
                http::async_read_header(*tls, buffer, parser, h);
            } else {
                http::async_read_header(tcp, buffer, parser, h);
            }
        });
        if (ec) Lost("sent no answer", ec);
        // Beast reads a body into `buffer` in pieces of its free capacity, at least 512 bytes
        // and at most 64 KiB: what the header left (a few hundred bytes) made a 100 MiB series
        // 200 000 reads. Room for the largest piece makes it about 1 600.
        buffer.reserve(64 << 10);
    }

    // Reads up to `n` body bytes into `out`; returns how many (0 at the end of the body).
    std::size_t ReadSome(char* out, std::size_t n) {
        if (parser.is_done()) return 0;
        parser.get().body().data = out;
        parser.get().body().size = n;
        beast::error_code ec = Run([&](auto h) {
            if (tls) {
                http::async_read_some(*tls, buffer, parser, h);
            } else {
                http::async_read_some(tcp, buffer, parser, h);
            }
        });
        if (ec == http::error::need_buffer) ec = {};
        if (ec == net::ssl::error::stream_truncated) {  // TLS without close_notify: an EOF
            ec = {};
            parser.put_eof(ec);
        }
        if (ec) Lost("broke the connection during the transfer", ec);
        return n - parser.get().body().size;
    }

    unsigned Status() const { return parser.get().result_int(); }
    std::string Header(http::field f) const { return std::string(parser.get()[f]); }

    // Refusals with their reason (a short excerpt of the body, printable characters only).
    [[noreturn]] void Refused(const std::string& what) {
        std::string body;
        char buf[4096];
        try {
            for (std::size_t n; body.size() < 4096 && (n = ReadSome(buf, sizeof buf)) > 0;) {
                body.append(buf, n);
            }
        } catch (...) {
        }
        std::string excerpt;
        for (char ch : body.substr(0, 160)) {
            excerpt += std::isprint(static_cast<unsigned char>(ch)) ? ch : ' ';
        }
        excerpt = Trim(excerpt);
        const unsigned s = Status();
        const std::string tail = excerpt.empty() ? "" : " (" + excerpt + ")";
        if (s == 401 || s == 403) {
            Refuse(grpc::StatusCode::PERMISSION_DENIED,
                   "the PACS at " + c.display_ + " refused the credentials (HTTP " +
                       std::to_string(s) + "); check the file given to --pacs-credentials.");
        }
        if (s == 404) Fail(ErrorCode::kNotFound, what + ": the PACS has no such study or series.");
        Fail(s >= 500 ? ErrorCode::kUnavailable : ErrorCode::kInvalidArgument,
             what + ": the PACS answered HTTP " + std::to_string(s) + tail + ".");
    }
};

std::string DicomWebClient::Get(const std::string& suffix, const std::string& accept,
                                std::size_t max_bytes) const {
    HttpExchange x(*this);
    x.Open(suffix, accept);
    if (x.Status() == 204) return {};
    if (x.Status() != 200) x.Refused("search");
    std::string body;
    char buf[65536];
    for (std::size_t n; (n = x.ReadSome(buf, sizeof buf)) > 0;) {
        body.append(buf, n);
        if (body.size() > max_bytes) {
            Fail(ErrorCode::kResourceExhausted, "the PACS's answer is larger than " +
                                                    std::to_string(max_bytes >> 20) +
                                                    " MiB; narrow the search.");
        }
    }
    return body;
}

std::vector<pb::StudyRecord> DicomWebClient::SearchStudies(
    const pb::SearchStudiesRequest& req) const {
    CheckQueryText(req.patient_name(), "patient_name");
    CheckQueryText(req.patient_id(), "patient_id");
    CheckQueryText(req.accession_number(), "accession_number");
    CheckQueryText(req.modality(), "modality");
    const int limit = req.limit() <= 0 ? 100 : std::min(req.limit(), 1000);
    std::string q = "/studies?limit=" + std::to_string(limit) +
                    "&includefield=00081030&includefield=00100030&includefield=00100040"
                    "&includefield=00080061&includefield=00201206&includefield=00201208";
    if (!req.patient_name().empty()) q += "&PatientName=" + QueryEscape(req.patient_name());
    if (!req.patient_id().empty()) q += "&PatientID=" + QueryEscape(req.patient_id());
    if (!req.accession_number().empty())
        q += "&AccessionNumber=" + QueryEscape(req.accession_number());
    const std::string dates = DateRange(req.study_date_from(), req.study_date_to());
    if (!dates.empty()) q += "&StudyDate=" + QueryEscape(dates);
    if (!req.modality().empty()) q += "&ModalitiesInStudy=" + QueryEscape(req.modality());
    std::vector<pb::StudyRecord> out;
    for (const auto& v : ParseQido(Get(q, "application/dicom+json"), "study search")) {
        if (!v.is_object()) continue;
        const json::object& o = v.get_object();
        pb::StudyRecord r;
        r.set_study_instance_uid(Attr(o, "0020000D"));
        if (!IsDicomUid(r.study_instance_uid())) continue;
        r.set_patient_name(Attr(o, "00100010"));
        r.set_patient_id(Attr(o, "00100020"));
        r.set_patient_birth_date(Attr(o, "00100030"));
        r.set_patient_sex(Attr(o, "00100040"));
        r.set_study_date(Attr(o, "00080020"));
        r.set_study_description(Attr(o, "00081030"));
        r.set_accession_number(Attr(o, "00080050"));
        for (auto& m : Attrs(o, "00080061")) r.add_modalities(m);
        r.set_series(IntAttr(o, "00201206"));
        r.set_instances(IntAttr(o, "00201208"));
        r.set_on_pacs(true);
        out.push_back(std::move(r));
        if (out.size() >= static_cast<std::size_t>(limit)) break;
    }
    return out;
}

std::vector<pb::SeriesRecord> DicomWebClient::SearchSeries(const std::string& study_uid,
                                                           const std::string& series_uid) const {
    if (!IsDicomUid(study_uid)) {
        Fail(ErrorCode::kInvalidArgument,
             "study_instance_uid: not a DICOM UID (digits and dots, at most 64 characters).");
    }
    std::string q = "/studies/" + study_uid +
                    "/series?includefield=0008103E&includefield=00200011&includefield=00201209";
    if (!series_uid.empty()) {
        if (!IsDicomUid(series_uid)) {
            Fail(ErrorCode::kInvalidArgument, "series_uid: not a DICOM UID.");
        }
        q += "&SeriesInstanceUID=" + series_uid;
    }
    std::vector<pb::SeriesRecord> out;
    for (const auto& v : ParseQido(Get(q, "application/dicom+json"), "series search")) {
        if (!v.is_object()) continue;
        const json::object& o = v.get_object();
        pb::SeriesRecord r;
        r.set_study_instance_uid(study_uid);
        r.set_series_instance_uid(Attr(o, "0020000E"));
        if (!IsDicomUid(r.series_instance_uid())) continue;
        r.set_modality(Attr(o, "00080060").substr(0, 16));
        r.set_series_description(Attr(o, "0008103E"));
        r.set_series_number(IntAttr(o, "00200011"));
        r.set_instances(IntAttr(o, "00201209"));
        r.set_on_pacs(true);
        out.push_back(std::move(r));
        if (out.size() >= 10000) break;
    }
    return out;
}

DicomWebClient::RetrieveStats DicomWebClient::RetrieveSeries(
    const std::string& study_uid, const std::string& series_uid, DicomArchive& archive,
    const RetrieveProgress& progress) const {
    archive.SeriesDir(study_uid, series_uid);  // validates both UIDs
    const auto t0 = std::chrono::steady_clock::now();
    RetrieveStats stats;
    HttpExchange x(*this);
    x.Open("/studies/" + study_uid + "/series/" + series_uid,
           "multipart/related; type=\"application/dicom\"");
    stats.first_byte_ms = MsSince(t0);
    if (x.Status() != 200) x.Refused("retrieve");
    const auto boundary = MultipartBoundary(x.Header(http::field::content_type));
    if (!boundary) {
        Fail(ErrorCode::kInvalidArgument,
             "retrieve: the PACS did not answer with multipart/related (Content-Type: " +
                 x.Header(http::field::content_type).substr(0, 100) + ").");
    }

    // Each part streams into a temporary file of the archive and is stored once complete.
    fs::path current;
    std::ofstream out;
    struct DropCurrent {  // the part being written when something fails
        fs::path& current;
        std::ofstream& out;
        ~DropCurrent() {
            if (current.empty()) return;
            if (out.is_open()) out.close();
            std::error_code ec;
            fs::remove(current, ec);
        }
    } drop{current, out};
    const DicomInstanceIds expect{study_uid, series_uid, {}, {}};
    std::uint64_t parts_done = 0;
    MultipartParser::Callbacks cb;
    cb.begin = [&](const MultipartParser::Part& p) {
        const auto ct = p.headers.find("content-type");
        if (ct != p.headers.end() && ct->second.rfind("application/dicom", 0) != 0) {
            Fail(ErrorCode::kInvalidArgument,
                 "retrieve: a part is " + ct->second.substr(0, 60) + ", not application/dicom.");
        }
        current = archive.NewTempPath();
        out.open(current, std::ios::binary | std::ios::trunc);
        if (!out) {
            Fail(ErrorCode::kUnavailable,
                 "the daemon cannot write to its state folder; tell its operator.");
        }
    };
    cb.data = [&](const char* d, std::size_t n) {
        out.write(d, static_cast<std::streamsize>(n));
        if (!out) Fail(ErrorCode::kResourceExhausted, "retrieve: writing failed (disk full?).");
    };
    cb.end = [&] {
        out.close();
        if (!out) Fail(ErrorCode::kResourceExhausted, "retrieve: writing failed (disk full?).");
        const fs::path done = current;
        current.clear();
        const auto r = archive.StoreFile(done, expect);  // removes `done` whatever the outcome
        if (!r.ok()) {
            const ErrorCode code = r.status == DicomArchive::StoreStatus::kQuota ||
                                           r.status == DicomArchive::StoreStatus::kIoError
                                       ? ErrorCode::kResourceExhausted
                                       : ErrorCode::kInvalidArgument;
            Fail(code, "retrieve: part " + std::to_string(parts_done + 1) +
                           " of the PACS's answer "
                           "was refused: " +
                           r.message);
        }
        ++parts_done;
        if (progress) progress(parts_done, stats.bytes);
    };
    MultipartParser parser(*boundary, std::move(cb));
    if (progress) progress(0, 0);
    std::vector<char> buf(1 << 20);
    try {
        for (std::size_t n; (n = x.ReadSome(buf.data(), buf.size())) > 0;) {
            stats.bytes += n;
            parser.Feed(buf.data(), n);
        }
        parser.Finish();
    } catch (const Error& e) {
        if (e.code() != ErrorCode::kUnavailable) throw;
        Fail(e.code(),
             std::string(e.what()) + " (" + std::to_string(parts_done) + " image(s) had arrived).");
    } catch (const ApiError&) {
        throw;
    } catch (const std::runtime_error& e) {
        // The multipart parser's sentences: a truncated or malformed body.
        Fail(ErrorCode::kUnavailable, "retrieve from " + display_ + " failed after " +
                                          std::to_string(parts_done) + " image(s): " + e.what() +
                                          "; retry when the PACS is available.");
    }
    stats.parts = parts_done;
    stats.total_ms = MsSince(t0);
    return stats;
}

}  // namespace surlens::server
