// Query/retrieve against a real PACS: Debian's Orthanc 1.10 with its DICOMweb plugin, started by
// each test with a temporary configuration. Orthanc listens on every interface and has no bind
// option, so each test re-executes itself inside a private network namespace (`unshare -n`, only
// loopback up) where Orthanc, the daemon under test and the checks all run.
//
// Series (tests/fixtures/make_pacs_series.py, pydicom + numpy): a 40-slice MR cut from Colin27 and
// a 512 x 512 x 200 int16 CT-like series, uploaded through Orthanc's REST API (POST /instances).
// The daemons have a token (patient fields go to authenticated clients only) and a DICOM storage
// node that Orthanc knows as "surlens" (C-MOVE destination, and Orthanc's pushes).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/json.hpp>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "renderer/image.h"
#include "server/dicomweb_client.h"
#include "server/multipart.h"
#include "tests/integration/harness.h"
#include "tests/integration/orthanc.h"
#include "tests/prerequisites.h"

namespace surlens::itest {
namespace {

namespace json = boost::json;

constexpr const char* kPython = "/usr/bin/python3";
constexpr const char* kToken = "pacs-test-token-5f0c2a9e";
// The harness's Orthanc (tests/integration/orthanc.h): its ports, user and modality "surlens".
const OrthancOptions kPacs;
const int kOrthancHttp = kPacs.http_port;
const int kOrthancDicom = kPacs.dicom_port;
const int kSurlensDicom = kPacs.surlens_port;  // the daemon's --dicom-port, as Orthanc knows it

std::string Quote(const std::string& s) { return "'" + s + "'"; }

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string("pacs_") + info->name();
}

void RequireTools() {
    ASSERT_TRUE(test::Have(
        {test::kOrthanc, test::kOrthancDicomWeb, test::kPython, test::kNumpy, test::kPydicom}));
}

// The test series, written once per build tree (the script's output is deterministic).
struct Series {
    fs::path folder;
    std::string study_uid, series_uid, patient_name, patient_id, birth_date, sex, study_date,
        accession, series_description;
    std::int64_t instances = 0;
};

Series MakeSeries(const std::string& name) {
    const fs::path dir = fs::path(SURLENS_BINARY_DIR) / "test-scratch" / "pacs-series";
    const fs::path meta = dir / (name + ".json");
    if (!fs::exists(meta)) {
        fs::create_directories(dir);
        const std::string cmd =
            std::string(kPython) + " " +
            Quote((fs::path(SURLENS_SOURCE_DIR) / "tests/fixtures/make_pacs_series.py").string()) +
            " " + Quote(DataDir().string()) + " " + Quote(dir.string()) + " " + name;
        EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    }
    Series s;
    s.folder = dir / name;
    const json::object o = json::parse(ReadFile(meta)).as_object();
    auto str = [&](const char* k) { return std::string(o.at(k).as_string()); };
    s.study_uid = str("study_uid");
    s.series_uid = str("series_uid");
    s.patient_name = str("patient_name");
    s.patient_id = str("patient_id");
    s.birth_date = str("birth_date");
    s.sex = str("sex");
    s.study_date = str("study_date");
    s.accession = str("accession");
    s.series_description = str("series_description");
    s.instances = o.at("instances").as_int64();
    return s;
}

// Every image of a test series into Orthanc (POST /instances).
void Upload(Orthanc& orthanc, const Series& s) {
    int n = 0;
    orthanc.UploadFolder(s.folder, &n);
    ASSERT_EQ(n, s.instances);
}

// Orthanc's C-STORE of one series to SurLens's storage node, waiting for the end.
void PushSeries(Orthanc& orthanc, const Series& s) {
    const std::string id = orthanc.Lookup(s.series_uid);
    ASSERT_FALSE(id.empty());
    std::string answer;
    ASSERT_TRUE(orthanc.PushToSurlens(id, &answer)) << answer;
}

fs::path WriteCredentials(const fs::path& dir, const std::string& line) {
    const fs::path p = dir / "pacs-credentials";
    std::ofstream(p) << "# the test's Orthanc user\n" << line << "\n";
    return p;
}

// The daemon's token (patient fields go to authenticated callers only).
std::vector<std::string> TokenArgs(const fs::path& dir) {
    std::ofstream(dir / "token") << kToken << "\n";
    return {"--token-file", (dir / "token").string()};
}

// The daemon's storage node on kSurlensDicom, with Orthanc as its one peer.
std::vector<std::string> NodeArgs(const fs::path& dir) {
    std::ofstream(dir / "peers") << "ORTHANC 127.0.0.1 " << kOrthancDicom << "\n";
    return {"--dicom-port",    std::to_string(kSurlensDicom),
            "--dicom-peers",   (dir / "peers").string(),
            "--dicom-quiet-s", "0.5"};
}

DaemonOptions PacsDaemon(const Orthanc& orthanc, const fs::path& dir,
                         const std::vector<std::string>& extra = {}, bool token = true) {
    DaemonOptions o;
    o.args = {"--pacs-dicomweb",
              orthanc.DicomWebUrl(),
              "--pacs-credentials",
              WriteCredentials(dir, "basic " + kPacs.user + ":" + kPacs.password).string(),
              "--data-root",
              dir.string()};
    if (token) {
        for (auto& a : TokenArgs(dir)) o.args.push_back(std::move(a));
        o.token = kToken;
    }
    o.args.insert(o.args.end(), extra.begin(), extra.end());
    return o;
}

// The same PACS over DIMSE: C-FIND, and C-MOVE to the daemon's own storage node.
DaemonOptions DimseDaemon(const fs::path& dir) {
    DaemonOptions o;
    o.args = {"--pacs-dimse", "ORTHANC@127.0.0.1:" + std::to_string(kOrthancDicom), "--data-root",
              dir.string()};
    for (auto& a : TokenArgs(dir)) o.args.push_back(std::move(a));
    for (auto& a : NodeArgs(dir)) o.args.push_back(std::move(a));
    o.token = kToken;
    return o;
}

pb::SearchStudiesResponse Search(pb::PacsService::Stub& stub, pb::SearchStudiesRequest req,
                                 grpc::Status* status = nullptr) {
    pb::SearchStudiesResponse resp;
    auto ctx = Ctx(30s, kToken);
    const grpc::Status s = stub.SearchStudies(ctx.get(), req, &resp);
    if (status) {
        *status = s;
    } else {
        EXPECT_TRUE(s.ok()) << s.error_message();
    }
    return resp;
}

pb::SearchStudiesRequest ByName(const std::string& name) {
    pb::SearchStudiesRequest r;
    r.set_patient_name(name);
    return r;
}

pb::SearchStudiesRequest ByDates(const std::string& from, const std::string& to) {
    pb::SearchStudiesRequest r;
    r.set_study_date_from(from);
    r.set_study_date_to(to);
    return r;
}

double MsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Caps the private network's loopback at `mbit` (tc's token bucket), as a hospital link between
// the PACS and SurLens, with an MTU of 1500 as on Ethernet (loopback's 64 KiB packets stall the
// bucket). Only inside the test's own network namespace.
bool CapLink(int mbit, const std::string& burst, const std::string& latency) {
    const std::string tc = "ip link set lo mtu 1500 && tc qdisc add dev lo root tbf rate " +
                           std::to_string(mbit) + "mbit burst " + burst + " latency " + latency;
    const int rc = std::system(tc.c_str());
    std::cout << "BENCH link capped: " << tc << (rc == 0 ? "" : " FAILED") << "\n";
    return rc == 0;
}

pb::LoadVolumeRequest ByUid(const Series& s) {
    pb::LoadVolumeRequest r;
    r.set_study_uid(s.study_uid);
    r.set_series_uid(s.series_uid);
    return r;
}

std::vector<fs::path> FilesUnder(const fs::path& dir, const std::string& ext) {
    std::vector<fs::path> out;
    std::error_code ec;
    for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        if (it->path().extension() == ext) out.push_back(it->path());
    }
    return out;
}

// ---------------------------------------------------------------------------------------------
// The multipart parser against Orthanc's real WADO-RS answer, and against crafted bodies.

std::vector<std::string> ParseParts(const std::string& boundary, const std::string& body,
                                    std::size_t piece, bool finish = true) {
    std::vector<std::string> parts;
    bool open = false;
    server::MultipartParser::Callbacks cb;
    cb.begin = [&](const server::MultipartParser::Part&) {
        EXPECT_FALSE(open);
        open = true;
        parts.emplace_back();
    };
    cb.data = [&](const char* d, std::size_t n) {
        EXPECT_TRUE(open);
        parts.back().append(d, n);
    };
    cb.end = [&] {
        EXPECT_TRUE(open);
        open = false;
    };
    server::MultipartParser p(boundary, cb);
    for (std::size_t at = 0; at < body.size(); at += piece) {
        p.Feed(body.data() + at, std::min(piece, body.size() - at));
    }
    if (finish) p.Finish();
    return parts;
}

TEST(PacsQuery, MultipartParserReadsOrthancsWadoAnswer) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);

    // The answer exactly as Orthanc sends it: Connection: close, no Content-Length, no chunking.
    const auto r = HttpRequest(
        kOrthancHttp, "/dicom-web/studies/" + mr.study_uid + "/series/" + mr.series_uid, "GET",
        {{"Authorization", orthanc.Authorization()},
         {"Accept", "multipart/related; type=\"application/dicom\""}});
    ASSERT_TRUE(r && r->status == 200);
    EXPECT_EQ(r->headers.count("content-length"), 0u);
    EXPECT_EQ(r->headers.count("transfer-encoding"), 0u);
    const auto boundary = server::MultipartBoundary(r->headers.at("content-type"));
    ASSERT_TRUE(boundary) << r->headers.at("content-type");

    // Every piece size gives the same 40 parts, each one whole DICOM file of the series.
    const auto whole = ParseParts(*boundary, r->body, r->body.size());
    ASSERT_EQ(static_cast<std::int64_t>(whole.size()), mr.instances);
    std::uint64_t total = 0;
    for (const auto& part : whole) {
        ASSERT_GT(part.size(), 132u);
        EXPECT_EQ(part.substr(128, 4), "DICM");
        EXPECT_NE(part.find(mr.series_uid), std::string::npos);
        total += part.size();
    }
    for (std::size_t piece : {1ul, 7ul, 75ul, 76ul, 4096ul, 65536ul}) {
        EXPECT_EQ(ParseParts(*boundary, r->body, piece), whole) << "piece " << piece;
    }
    // The parts' bytes are the body less the delimiters and part headers.
    EXPECT_LT(r->body.size() - total, 200 * whole.size());

    // Truncated anywhere (a lost connection): Finish() says so.
    for (std::size_t cut : {r->body.size() / 2, r->body.size() - 10, std::size_t{100}}) {
        EXPECT_THROW(ParseParts(*boundary, r->body.substr(0, cut), 4096), std::runtime_error)
            << "cut at " << cut;
    }
    // A Content-Length that lies.
    std::string lying = r->body;
    const auto cl = lying.find("Content-Length: ");
    ASSERT_NE(cl, std::string::npos);
    lying.replace(cl + 16, 1, lying[cl + 16] == '9' ? "1" : "9");
    EXPECT_THROW(ParseParts(*boundary, lying, 4096), std::runtime_error);

    // Crafted: parts without Content-Length, a delimiter look-alike inside a body, a preamble,
    // an epilogue, LWSP after the delimiter; the boundary parameter quoted.
    const std::string b = "xyz";
    const std::string crafted =
        "preamble\r\n--xyz  \r\nContent-Type: application/dicom\r\n\r\n"
        "one\r\n--xy not a delimiter\r\n--xyz\r\n\r\ntwo\r\n--xyz--\r\n"
        "epilogue --xyz\r\n";
    for (std::size_t piece : {1ul, 3ul, 1000ul}) {
        EXPECT_EQ(ParseParts(b, crafted, piece),
                  (std::vector<std::string>{"one\r\n--xy not a delimiter", "two"}));
    }
    EXPECT_EQ(server::MultipartBoundary("multipart/related; type=\"application/dicom\"; "
                                        "boundary=\"a b:c\""),
              std::optional<std::string>("a b:c"));
    EXPECT_FALSE(server::MultipartBoundary("application/dicom; boundary=x"));
    EXPECT_FALSE(server::MultipartBoundary("multipart/related; type=x"));
    EXPECT_FALSE(server::MultipartBoundary("multipart/related; boundary=" + std::string(71, 'a')));
    // Headers that never end are refused, not buffered.
    EXPECT_THROW(ParseParts(b, "--xyz\r\nX: " + std::string(20000, 'a'), 1000, false),
                 std::runtime_error);
}

// ---------------------------------------------------------------------------------------------
// QIDO-RS from the daemon.

TEST(PacsQuery, QidoFindsStudyByPatientNameAndDate) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);
    Daemon d(TestName(), PacsDaemon(orthanc, dir));
    auto pacs = pb::PacsService::NewStub(d.Channel());

    for (const std::string name : {"Doe^Jane", "doe*", "D?e^J*", "*jane"}) {
        const auto found = Search(*pacs, ByName(name));
        ASSERT_EQ(found.studies_size(), 1) << name;
        const pb::StudyRecord& s = found.studies(0);
        EXPECT_EQ(s.study_instance_uid(), mr.study_uid);
        EXPECT_EQ(s.patient_name(), mr.patient_name);
        EXPECT_EQ(s.patient_id(), mr.patient_id);
        EXPECT_EQ(s.patient_birth_date(), mr.birth_date);
        EXPECT_EQ(s.patient_sex(), mr.sex);
        EXPECT_EQ(s.study_date(), mr.study_date);
        EXPECT_EQ(s.study_description(), "BRAIN MR");
        EXPECT_EQ(s.accession_number(), mr.accession);
        EXPECT_EQ(s.instances(), mr.instances);
        EXPECT_EQ(s.series(), 1);
        EXPECT_TRUE(s.on_pacs());
        EXPECT_FALSE(s.local());
        ASSERT_EQ(s.modalities_size(), 1);
        EXPECT_EQ(s.modalities(0), "MR");
    }
    EXPECT_EQ(Search(*pacs, ByName("Nobody*")).studies_size(), 0);
    EXPECT_EQ(Search(*pacs, ByDates("20240101", "20241231")).studies_size(), 1);
    EXPECT_EQ(Search(*pacs, ByDates("20240611", "20240611")).studies_size(), 1);
    EXPECT_EQ(Search(*pacs, ByDates("20240101", "")).studies_size(), 1);
    EXPECT_EQ(Search(*pacs, ByDates("20200101", "20201231")).studies_size(), 0);
    EXPECT_EQ(Search(*pacs, ByDates("", "20240610")).studies_size(), 0);
    pb::SearchStudiesRequest by_id;
    by_id.set_patient_id(mr.patient_id);
    by_id.set_modality("MR");
    EXPECT_EQ(Search(*pacs, by_id).studies_size(), 1);
    by_id.set_modality("CT");
    EXPECT_EQ(Search(*pacs, by_id).studies_size(), 0);
    pb::SearchStudiesRequest by_acc;
    by_acc.set_accession_number(mr.accession);
    EXPECT_EQ(Search(*pacs, by_acc).studies_size(), 1);

    // Bad input: a clear INVALID_ARGUMENT, nothing sent to the PACS.
    grpc::Status st;
    Search(*pacs, ByDates("2024-01-01", ""), &st);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("YYYYMMDD"), std::string::npos);
    Search(*pacs, ByName("a\\b"), &st);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);

    // The study's series.
    pb::SearchSeriesRequest sreq;
    sreq.set_study_instance_uid(mr.study_uid);
    pb::SearchSeriesResponse series;
    auto ctx = Ctx(30s, kToken);
    ASSERT_TRUE(pacs->SearchSeries(ctx.get(), sreq, &series).ok());
    ASSERT_EQ(series.series_size(), 1);
    EXPECT_EQ(series.series(0).series_instance_uid(), mr.series_uid);
    EXPECT_EQ(series.series(0).modality(), "MR");
    EXPECT_EQ(series.series(0).series_description(), mr.series_description);
    EXPECT_EQ(series.series(0).series_number(), 1);
    EXPECT_EQ(series.series(0).instances(), mr.instances);
    EXPECT_EQ(series.series(0).local_instances(), 0);
    sreq.set_study_instance_uid("1.2.3/../../etc");
    ctx = Ctx(30s, kToken);
    EXPECT_EQ(pacs->SearchSeries(ctx.get(), sreq, &series).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);

    // The same search over the browser's WebSocket.
    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    ASSERT_TRUE(ws.Read());  // hello: a token is required
    ws.SendText(std::string(R"({"hello": {"token": ")") + kToken + R"("}})");
    ASSERT_TRUE(ws.Read());  // hello: authenticated
    ws.SendText(R"({"searchStudies": {"patientName": "doe*", "studyDateFrom": "20240101"}})");
    auto m = ws.Read(30s);
    ASSERT_TRUE(m && !m->binary);
    auto msg = ParseServerMessage(m->data);
    ASSERT_TRUE(msg && msg->has_study_results()) << m->data;
    ASSERT_EQ(msg->study_results().studies_size(), 1);
    EXPECT_EQ(msg->study_results().studies(0).patient_name(), mr.patient_name);
    ws.SendText(R"({"searchSeries": {"studyInstanceUid": ")" + mr.study_uid + R"("}})");
    m = ws.Read(30s);
    ASSERT_TRUE(m);
    msg = ParseServerMessage(m->data);
    ASSERT_TRUE(msg && msg->has_series_results()) << m->data;
    ASSERT_EQ(msg->series_results().series_size(), 1);
    EXPECT_EQ(msg->series_results().series(0).instances(), mr.instances);

    // Patient identifiers never reach the log.
    for (const std::string& secret : {mr.patient_name, mr.patient_id, mr.accession}) {
        EXPECT_EQ(d.Log().find(secret), std::string::npos) << secret;
    }
    auto metrics = HttpRequest(d.http_port(), "/metrics", "GET",
                               {{"Authorization", std::string("Bearer ") + kToken}});
    ASSERT_TRUE(metrics && metrics->status == 200);
    EXPECT_EQ(metrics->body.find(mr.patient_id), std::string::npos);

    // Wrong credentials: PERMISSION_DENIED naming the flag; the local archive still answers
    // (with a warning) when the caller did not insist on the PACS.
    DaemonOptions wrong = PacsDaemon(orthanc, dir);
    wrong.args[3] = WriteCredentials(dir, "basic surlens:wrong").string();
    Daemon bad(TestName() + "_badcreds", wrong);
    auto bad_pacs = pb::PacsService::NewStub(bad.Channel());
    pb::SearchStudiesRequest pacs_only = ByName("doe*");
    pacs_only.set_source(pb::SEARCH_SOURCE_PACS);
    Search(*bad_pacs, pacs_only, &st);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_NE(st.error_message().find("--pacs-credentials"), std::string::npos)
        << st.error_message();
    const auto fallback = Search(*bad_pacs, ByName("doe*"));
    EXPECT_EQ(fallback.studies_size(), 0);
    EXPECT_EQ(fallback.warnings_size(), 1);

    // A daemon without a token (its callers are not authenticated, even on loopback): no patient
    // fields, no search by them.
    DaemonOptions open = PacsDaemon(orthanc, dir, {}, false);
    Daemon anyone(TestName() + "_open", open);
    auto anon = pb::PacsService::NewStub(anyone.Channel());
    Search(*anon, ByName("doe*"), &st);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    const auto hidden = Search(*anon, ByDates("20240101", "20241231"));
    ASSERT_EQ(hidden.studies_size(), 1);
    EXPECT_EQ(hidden.studies(0).patient_name(), "");
    EXPECT_EQ(hidden.studies(0).patient_id(), "");
    EXPECT_EQ(hidden.studies(0).accession_number(), "");
    EXPECT_EQ(hidden.studies(0).study_date(), mr.study_date);
}

// ---------------------------------------------------------------------------------------------
// WADO-RS retrieve.

TEST(PacsQuery, WadoRetrieveEqualsFileLoad) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);
    fs::copy(mr.folder, dir / "mr");
    const fs::path state = dir / "state";
    DaemonOptions o = PacsDaemon(orthanc, dir, NodeArgs(dir));
    o.state_dir = state;
    pb::VolumeInfo retrieved;
    {
        Daemon d(TestName(), o);
        auto volumes = d.Volumes();
        auto ctx = Ctx(60s, kToken);
        std::unique_ptr<grpc::ClientReader<pb::LoadProgress>> reader(
            volumes->LoadVolumeWithProgress(ctx.get(), ByUid(mr)));
        pb::LoadProgress p;
        std::vector<std::string> stages;
        double last = 0;
        while (reader->Read(&p)) {
            if (stages.empty() || stages.back() != p.stage()) stages.push_back(p.stage());
            EXPECT_GE(p.fraction(), last);
            last = p.fraction();
            if (p.has_volume()) retrieved = p.volume();
        }
        const grpc::Status st = reader->Finish();
        ASSERT_TRUE(st.ok()) << st.error_message() << "\n" << d.Log();
        EXPECT_EQ(stages, (std::vector<std::string>{"querying", "retrieving", "reading", "done"}));

        // Every image archived under the shared layout; no temporary file left.
        const auto files = FilesUnder(state / "dicom" / mr.study_uid / mr.series_uid, ".dcm");
        EXPECT_EQ(static_cast<std::int64_t>(files.size()), mr.instances);
        EXPECT_TRUE(FilesUnder(state / "tmp", ".part").empty());

        // The same folder loaded from disk is the same volume: same content id (SHA-256 over
        // geometry and voxels), same geometry; one volume listed.
        const pb::VolumeInfo file = LoadOrDie(*volumes, "mr", kToken);
        EXPECT_EQ(file.id(), retrieved.id());
        EXPECT_EQ(file.dims_size(), 3);
        for (int a = 0; a < 3; ++a) EXPECT_EQ(file.dims(a), retrieved.dims(a));
        EXPECT_EQ(retrieved.dims(0), 96);
        EXPECT_EQ(retrieved.dims(1), 112);
        EXPECT_EQ(retrieved.dims(2), 40);
        EXPECT_DOUBLE_EQ(retrieved.spacing().z(), 1.25);
        EXPECT_EQ(file.origin().DebugString(), retrieved.origin().DebugString());
        pb::ListVolumesResponse list;
        ctx = Ctx(30s, kToken);
        ASSERT_TRUE(volumes->ListVolumes(ctx.get(), {}, &list).ok());
        EXPECT_EQ(list.volumes_size(), 1);

        // The identity travels with the volume.
        const pb::DicomIdentity& id = retrieved.dicom();
        EXPECT_EQ(id.study_instance_uid(), mr.study_uid);
        EXPECT_EQ(id.series_instance_uid(), mr.series_uid);
        EXPECT_EQ(id.patient_name(), mr.patient_name);
        EXPECT_EQ(id.patient_id(), mr.patient_id);
        EXPECT_EQ(id.patient_birth_date(), mr.birth_date);
        EXPECT_EQ(id.patient_sex(), mr.sex);
        EXPECT_EQ(id.study_date(), mr.study_date);
        EXPECT_EQ(id.accession_number(), mr.accession);
        EXPECT_EQ(id.modality(), "MR");
        EXPECT_EQ(id.series_description(), mr.series_description);
        EXPECT_EQ(id.series_number(), 1);
        EXPECT_EQ(id.instances(), mr.instances);

        // Orthanc pushes the same series to the daemon's storage node: still one volume (the
        // archive drops the copies; the content address is the same).
        PushSeries(orthanc, mr);
        std::this_thread::sleep_for(2s);  // the storage node's quiet time (0.5 s), then assembly
        ctx = Ctx(30s, kToken);
        ASSERT_TRUE(volumes->ListVolumes(ctx.get(), {}, &list).ok());
        EXPECT_EQ(list.volumes_size(), 1);
        EXPECT_EQ(FilesUnder(state / "dicom", ".dcm").size(), files.size());

        // Asked again: from the archive, not the PACS (the log says which).
        ctx = Ctx(60s, kToken);
        pb::VolumeInfo again;
        ASSERT_TRUE(volumes->LoadVolume(ctx.get(), ByUid(mr), &again).ok());
        EXPECT_EQ(again.id(), retrieved.id());
        const std::string log = d.Log();
        EXPECT_NE(log.find("from the PACS: 40 images"), std::string::npos) << log;
        EXPECT_NE(log.find("from the archive: 0 images"), std::string::npos) << log;
        for (const std::string& secret : {mr.patient_name, mr.patient_id, mr.study_uid}) {
            EXPECT_EQ(log.find(secret), std::string::npos) << secret;
        }

        // Unknown series and bad UIDs: clear errors.
        pb::LoadVolumeRequest unknown = ByUid(mr);
        unknown.set_series_uid("1.2.3.4");
        ctx = Ctx(60s, kToken);
        grpc::Status st2 = volumes->LoadVolume(ctx.get(), unknown, &again);
        EXPECT_EQ(st2.error_code(), grpc::StatusCode::NOT_FOUND) << st2.error_message();
        unknown.set_series_uid("../../etc");
        ctx = Ctx(60s, kToken);
        st2 = volumes->LoadVolume(ctx.get(), unknown, &again);
        EXPECT_EQ(st2.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st2.error_message();
        ASSERT_TRUE(d.Terminate() == 0);
    }
    // meta.json keeps the identity across a restart, and the PACS is not needed for an archived
    // series.
    orthanc.Kill();
    o.args = TokenArgs(dir);
    Daemon d2(TestName() + "_restart", o);
    auto volumes = d2.Volumes();
    pb::GetVolumeRequest get;
    get.set_id(retrieved.id());
    pb::VolumeInfo info;
    auto ctx = Ctx(30s, kToken);
    ASSERT_TRUE(volumes->GetVolume(ctx.get(), get, &info).ok());
    EXPECT_EQ(info.dicom().DebugString(), retrieved.dicom().DebugString());
    ctx = Ctx(60s, kToken);
    pb::VolumeInfo local;
    const grpc::Status st3 = volumes->LoadVolume(ctx.get(), ByUid(mr), &local);
    ASSERT_TRUE(st3.ok()) << st3.error_message();
    EXPECT_EQ(local.id(), retrieved.id());
    // ... and the local archive answers a search without a PACS.
    auto pacs = pb::PacsService::NewStub(d2.Channel());
    const auto found = Search(*pacs, ByName("DOE*"));
    ASSERT_EQ(found.studies_size(), 1);
    EXPECT_TRUE(found.studies(0).local());
    EXPECT_FALSE(found.studies(0).on_pacs());
    EXPECT_EQ(found.studies(0).instances(), mr.instances);
}

// Orthanc stopped mid-retrieve: a clear error, no half volume listed, nothing half-written left;
// the retry after a restart works and equals the file load.
TEST(PacsQuery, OrthancStoppedMidRetrieve) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series ct = MakeSeries("ct");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, ct);
    Daemon d(TestName(), PacsDaemon(orthanc, dir));
    auto volumes = d.Volumes();

    auto ctx = Ctx(120s, kToken);
    std::unique_ptr<grpc::ClientReader<pb::LoadProgress>> reader(
        volumes->LoadVolumeWithProgress(ctx.get(), ByUid(ct)));
    pb::LoadProgress p;
    bool stopped = false;
    while (reader->Read(&p)) {
        // The first image has arrived: freeze Orthanc at once, then kill it.
        if (!stopped && p.stage() == "retrieving" && p.fraction() > 0.02) {
            orthanc.Signal(SIGSTOP);
            orthanc.Kill();
            stopped = true;
        }
    }
    const grpc::Status st = reader->Finish();
    ASSERT_TRUE(stopped) << "no retrieve progress came";
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << st.error_message();
    EXPECT_NE(st.error_message().find("retry"), std::string::npos) << st.error_message();
    EXPECT_NE(st.error_message().find("image(s)"), std::string::npos) << st.error_message();

    pb::ListVolumesResponse list;
    auto lctx = Ctx(30s, kToken);
    ASSERT_TRUE(volumes->ListVolumes(lctx.get(), {}, &list).ok());
    EXPECT_EQ(list.volumes_size(), 0) << "a half volume is listed";
    EXPECT_TRUE(FilesUnder(d.state_dir() / "tmp", ".part").empty());
    // The images that arrived whole are archived; the series is not complete and says so.
    const auto partial = FilesUnder(d.state_dir() / "dicom", ".dcm").size();
    EXPECT_LT(partial, static_cast<std::size_t>(ct.instances));
    auto pacs = pb::PacsService::NewStub(d.Channel());
    pb::SearchSeriesRequest sreq;
    sreq.set_study_instance_uid(ct.study_uid);
    sreq.set_source(pb::SEARCH_SOURCE_LOCAL);
    pb::SearchSeriesResponse local;
    lctx = Ctx(30s, kToken);
    ASSERT_TRUE(pacs->SearchSeries(lctx.get(), sreq, &local).ok());
    if (partial > 0) {
        ASSERT_EQ(local.series_size(), 1);
        EXPECT_EQ(local.series(0).local_instances(), static_cast<std::int64_t>(partial));
        EXPECT_EQ(local.series(0).volume_id(), "");
        EXPECT_FALSE(local.series(0).local()) << "a half series is called complete";
    }

    // While Orthanc is down: UNAVAILABLE again, naming the PACS.
    ctx = Ctx(60s, kToken);
    pb::VolumeInfo info;
    const grpc::Status down = volumes->LoadVolume(ctx.get(), ByUid(ct), &info);
    EXPECT_EQ(down.error_code(), grpc::StatusCode::UNAVAILABLE) << down.error_message();
    EXPECT_NE(down.error_message().find("127.0.0.1:" + std::to_string(kOrthancHttp)),
              std::string::npos)
        << down.error_message();

    // Orthanc back (same storage): the retry fetches the whole series.
    orthanc.Start();
    ctx = Ctx(120s, kToken);
    const grpc::Status again = volumes->LoadVolume(ctx.get(), ByUid(ct), &info);
    ASSERT_TRUE(again.ok()) << again.error_message() << "\n" << d.Log();
    EXPECT_EQ(info.dims(0), 512);
    EXPECT_EQ(info.dims(1), 512);
    EXPECT_EQ(info.dims(2), 200);
    EXPECT_EQ(info.scalar_type(), pb::SCALAR_TYPE_I16);
    EXPECT_EQ(FilesUnder(d.state_dir() / "dicom" / ct.study_uid / ct.series_uid, ".dcm").size(),
              static_cast<std::size_t>(ct.instances));
    fs::copy(ct.folder, dir / "ct");  // a link out of the data root would be refused
    const pb::VolumeInfo file = LoadOrDie(*volumes, "ct", kToken);
    EXPECT_EQ(file.id(), info.id());
    lctx = Ctx(30s, kToken);
    ASSERT_TRUE(volumes->ListVolumes(lctx.get(), {}, &list).ok());
    EXPECT_EQ(list.volumes_size(), 1);
}

// Over a slow link (tc's token bucket caps the namespace's loopback at 2 Mbit/s: the 40 MR images
// take about 4 s) a load that asks for previews gets 3-D frames of the images received so far
// while they arrive, each saying how many it shows; the volume then loads as without previews.
// A series already archived sends none; a bad preview size is refused before anything moves.
TEST(PacsQuery, PreviewsWhileASlowRetrieveArrives) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);
    Daemon d(TestName(), PacsDaemon(orthanc, dir));
    auto volumes = d.Volumes();

    pb::LoadVolumeRequest bad = ByUid(mr);
    bad.set_preview_width(2000);
    bad.set_preview_height(200);
    auto ctx = Ctx(30s, kToken);
    pb::VolumeInfo refused;
    const grpc::Status st_bad = volumes->LoadVolume(ctx.get(), bad, &refused);
    EXPECT_EQ(st_bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st_bad.error_message();
    EXPECT_NE(st_bad.error_message().find("preview_width"), std::string::npos);
    EXPECT_TRUE(FilesUnder(d.state_dir() / "dicom", ".dcm").empty()) << "refused, yet retrieved";

    ASSERT_TRUE(CapLink(2, "16kb", "400ms"));

    pb::LoadVolumeRequest req = ByUid(mr);
    req.set_preview_width(320);
    req.set_preview_height(240);
    ctx = Ctx(120s, kToken);
    const auto t0 = std::chrono::steady_clock::now();
    std::unique_ptr<grpc::ClientReader<pb::LoadProgress>> reader(
        volumes->LoadVolumeWithProgress(ctx.get(), req));
    pb::LoadProgress p;
    std::vector<pb::LoadProgress> previews;
    pb::VolumeInfo info;
    double last_fraction = 0, first_preview_ms = 0;
    while (reader->Read(&p)) {
        EXPECT_GE(p.fraction(), last_fraction);
        last_fraction = p.fraction();
        if (p.has_preview()) {
            if (previews.empty()) first_preview_ms = MsSince(t0);
            previews.push_back(p);
        }
        if (p.has_volume()) info = p.volume();
    }
    const grpc::Status st = reader->Finish();
    ASSERT_TRUE(st.ok()) << st.error_message() << "\n" << d.Log();
    const double load_ms = MsSince(t0);
    EXPECT_GT(load_ms, 2500) << "the link was not slow: the test proves nothing";
    EXPECT_EQ(info.dims(2), mr.instances);
    ASSERT_GE(previews.size(), 1u) << "no preview in a " << load_ms << " ms retrieve\n" << d.Log();
    std::int64_t last_received = 0;
    for (const auto& pv : previews) {
        EXPECT_EQ(pv.stage(), "retrieving");
        EXPECT_EQ(pv.images_expected(), mr.instances);
        EXPECT_GE(pv.images_received(), 3);
        EXPECT_LT(pv.images_received(), mr.instances) << "a preview of the complete series";
        EXPECT_GT(pv.images_received(), last_received);
        last_received = pv.images_received();
        EXPECT_FALSE(pv.has_volume());
        const pb::Frame& f = pv.preview();
        // Kept beside the test's other files, to be looked at.
        std::ofstream(dir / ("preview-" + std::to_string(pv.images_received()) + ".jpg"),
                      std::ios::binary)
            << f.image();
        EXPECT_EQ(f.format(), pb::IMAGE_FORMAT_JPEG);
        EXPECT_EQ(f.stats().quality(), pb::QUALITY_INTERACTIVE);
        const auto* bytes = reinterpret_cast<const std::uint8_t*>(f.image().data());
        const Image img = DecodeJpeg(bytes, f.image().size());
        ASSERT_EQ(img.width, 320);
        ASSERT_EQ(img.height, 240);
        // The head is in the picture: a good share of pixels well above the black background.
        std::size_t lit = 0;
        for (std::size_t i = 0; i < img.rgba.size(); i += 4) {
            if (img.rgba[i] + img.rgba[i + 1] + img.rgba[i + 2] > 60) ++lit;
        }
        EXPECT_GT(lit, img.rgba.size() / 4 / 20) << "a blank preview";
    }
    // The reader saw the study well before it was loaded.
    EXPECT_LT(first_preview_ms, load_ms - 500);
    std::cout << "previews: " << previews.size() << " in " << load_ms << " ms, at images";
    for (const auto& pv : previews) std::cout << " " << pv.images_received();
    std::cout << "\n";

    // Archived already: nothing to wait for, no preview.
    ctx = Ctx(60s, kToken);
    reader = volumes->LoadVolumeWithProgress(ctx.get(), req);
    int again = 0;
    while (reader->Read(&p)) again += p.has_preview() ? 1 : 0;
    ASSERT_TRUE(reader->Finish().ok());
    EXPECT_EQ(again, 0);
}

// ---------------------------------------------------------------------------------------------
// DIMSE: C-FIND at study and series level, C-MOVE to the daemon's own storage node.

TEST(PacsQuery, DimseFindAndMoveEqualFileLoad) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);
    fs::copy(mr.folder, dir / "mr");
    Daemon d(TestName(), DimseDaemon(dir));
    auto pacs = pb::PacsService::NewStub(d.Channel());

    pb::SearchStudiesRequest pacs_only = ByName("doe*");
    pacs_only.set_source(pb::SEARCH_SOURCE_PACS);
    const auto found = Search(*pacs, pacs_only);
    ASSERT_EQ(found.studies_size(), 1) << d.Log();
    const pb::StudyRecord& s = found.studies(0);
    EXPECT_EQ(s.study_instance_uid(), mr.study_uid);
    EXPECT_EQ(s.patient_name(), mr.patient_name);
    EXPECT_EQ(s.patient_id(), mr.patient_id);
    EXPECT_EQ(s.patient_birth_date(), mr.birth_date);
    EXPECT_EQ(s.patient_sex(), mr.sex);
    EXPECT_EQ(s.study_date(), mr.study_date);
    EXPECT_EQ(s.accession_number(), mr.accession);
    EXPECT_EQ(s.instances(), mr.instances);
    EXPECT_EQ(s.series(), 1);
    EXPECT_TRUE(s.on_pacs());
    EXPECT_EQ(Search(*pacs, ByName("Nobody*")).studies_size(), 0);
    EXPECT_EQ(Search(*pacs, ByDates("20240101", "20241231")).studies_size(), 1);
    EXPECT_EQ(Search(*pacs, ByDates("20240101", "")).studies_size(), 1);
    EXPECT_EQ(Search(*pacs, ByDates("20200101", "20201231")).studies_size(), 0);
    pb::SearchStudiesRequest by_id;
    by_id.set_patient_id(mr.patient_id);
    EXPECT_EQ(Search(*pacs, by_id).studies_size(), 1);

    pb::SearchSeriesRequest sreq;
    sreq.set_study_instance_uid(mr.study_uid);
    pb::SearchSeriesResponse series;
    auto ctx = Ctx(30s, kToken);
    ASSERT_TRUE(pacs->SearchSeries(ctx.get(), sreq, &series).ok());
    ASSERT_EQ(series.series_size(), 1);
    EXPECT_EQ(series.series(0).series_instance_uid(), mr.series_uid);
    EXPECT_EQ(series.series(0).modality(), "MR");
    EXPECT_EQ(series.series(0).series_description(), mr.series_description);
    EXPECT_EQ(series.series(0).series_number(), 1);
    EXPECT_EQ(series.series(0).instances(), mr.instances);
    EXPECT_EQ(series.series(0).local_instances(), 0);

    // C-MOVE: the images come in through the storage node; the volume is the file load's.
    auto volumes = d.Volumes();
    ctx = Ctx(120s, kToken);
    std::unique_ptr<grpc::ClientReader<pb::LoadProgress>> reader(
        volumes->LoadVolumeWithProgress(ctx.get(), ByUid(mr)));
    pb::LoadProgress p;
    std::vector<std::string> stages;
    pb::VolumeInfo moved;
    while (reader->Read(&p)) {
        if (stages.empty() || stages.back() != p.stage()) stages.push_back(p.stage());
        if (p.has_volume()) moved = p.volume();
    }
    const grpc::Status st = reader->Finish();
    ASSERT_TRUE(st.ok()) << st.error_message() << "\n" << d.Log();
    EXPECT_EQ(stages, (std::vector<std::string>{"querying", "retrieving", "reading", "done"}));
    EXPECT_EQ(FilesUnder(d.state_dir() / "dicom" / mr.study_uid / mr.series_uid, ".dcm").size(),
              static_cast<std::size_t>(mr.instances));
    const pb::VolumeInfo file = LoadOrDie(*volumes, "mr", kToken);
    EXPECT_EQ(file.id(), moved.id());
    EXPECT_EQ(moved.dims(2), 40);
    EXPECT_EQ(moved.dicom().series_instance_uid(), mr.series_uid);
    EXPECT_EQ(moved.dicom().patient_id(), mr.patient_id);
    std::this_thread::sleep_for(1500ms);  // the storage node assembles it too: the same volume
    pb::ListVolumesResponse list;
    ctx = Ctx(30s, kToken);
    ASSERT_TRUE(volumes->ListVolumes(ctx.get(), {}, &list).ok());
    EXPECT_EQ(list.volumes_size(), 1);
    const std::string log = d.Log();
    EXPECT_NE(log.find("from the PACS: 40 images"), std::string::npos) << log;
    for (const std::string& secret : {mr.patient_name, mr.patient_id, mr.accession}) {
        EXPECT_EQ(log.find(secret), std::string::npos) << secret;
    }
}

// ---------------------------------------------------------------------------------------------
// Figures for docs/BENCHMARKS.md (run by hand: --gtest_also_run_disabled_tests
// --gtest_filter=PacsQuery.DISABLED_BenchCtRetrieveToFirstFrame). QIDO search latency, and the
// 512 x 512 x 200 CT from the click (LoadVolumeWithProgress by UID) to the first rendered frame,
// split by the progress stages and the daemon's own log; Orthanc's raw QIDO answer as the baseline.

// Thumbnails (docs/PACS.md#thumbnails): nothing is retrieved for one. A series only on the PACS
// says "not retrieved yet"; one the PACS lacks too is NOT_FOUND; once loaded (retrieved) it
// renders, and keeps rendering with the PACS down, when an unknown series is the PACS's
// UNAVAILABLE.
TEST(PacsQuery, ThumbnailNeedsTheSeriesHereAndRetrievesNothing) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series mr = MakeSeries("mr");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, mr);
    Daemon d(TestName(), PacsDaemon(orthanc, dir));
    auto pacs = pb::PacsService::NewStub(d.Channel());
    auto ask = [&](const std::string& series, pb::Thumbnail* out) {
        pb::ThumbnailRequest req;
        req.set_study_instance_uid(mr.study_uid);
        req.set_series_instance_uid(series);
        req.set_size(64);
        auto ctx = Ctx(30s, kToken);
        return pacs->GetThumbnail(ctx.get(), req, out);
    };

    pb::Thumbnail t;
    grpc::Status st = ask(mr.series_uid, &t);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_FALSE(t.available());
    EXPECT_NE(t.reason().find("not retrieved yet"), std::string::npos) << t.reason();
    EXPECT_TRUE(t.png().empty());
    EXPECT_TRUE(FilesUnder(d.state_dir() / "dicom", ".dcm").empty()) << "a thumbnail retrieved";

    pb::Thumbnail none;
    st = ask("1.2.826.0.1.3680043.2.1143.999", &none);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND) << st.error_message();
    EXPECT_NE(st.error_message().find("nor on the PACS"), std::string::npos) << st.error_message();

    pb::VolumeInfo loaded;
    auto ctx = Ctx(60s, kToken);
    st = d.Volumes()->LoadVolume(ctx.get(), ByUid(mr), &loaded);
    ASSERT_TRUE(st.ok()) << st.error_message();
    st = ask(mr.series_uid, &t);
    ASSERT_TRUE(st.ok()) << st.error_message();
    ASSERT_TRUE(t.available()) << t.reason();
    EXPECT_EQ(t.volume_id(), loaded.id());
    const Image img =
        DecodePng(reinterpret_cast<const std::uint8_t*>(t.png().data()), t.png().size());
    ASSERT_EQ(img.width, 64);
    int lo = 255, hi = 0;
    for (std::size_t i = 0; i < img.rgba.size(); i += 4) {
        lo = std::min<int>(lo, img.rgba[i]);
        hi = std::max<int>(hi, img.rgba[i]);
    }
    EXPECT_GT(hi - lo, 100) << "a flat thumbnail";

    orthanc.Kill();
    st = ask(mr.series_uid, &t);
    EXPECT_TRUE(st.ok() && t.available()) << st.error_message();
    st = ask("1.2.826.0.1.3680043.2.1143.999", &none);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << st.error_message();
    const std::string log = d.Log();
    EXPECT_EQ(log.find(mr.patient_name), std::string::npos) << log;
    EXPECT_EQ(log.find(mr.series_uid), std::string::npos) << log;
}

double Median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

TEST(PacsQuery, DISABLED_BenchCtRetrieveToFirstFrame) {
    if (!InsidePrivateNetwork(TestName())) return;
    RequireTools();
    const fs::path dir = Scratch(TestName());
    const Series ct = MakeSeries("ct");
    Orthanc orthanc(dir / "orthanc");
    Upload(orthanc, ct);

    // Baseline: Orthanc's QIDO answer fetched by the harness's HTTP client.
    std::vector<double> raw_qido;
    for (int i = 0; i < 10; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        auto r = HttpRequest(
            kOrthancHttp, "/dicom-web/studies?PatientName=roe*", "GET",
            {{"Authorization", orthanc.Authorization()}, {"Accept", "application/dicom+json"}});
        raw_qido.push_back(MsSince(t0));
        ASSERT_TRUE(r && r->status == 200);
    }
    std::cout << "BENCH orthanc qido_ms(median of 10)=" << Median(raw_qido) << "\n";
    // Baseline: Orthanc's WADO-RS answer for the whole series, read into memory and discarded.
    for (int i = 0; i < 3; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        auto r = HttpRequest(
            kOrthancHttp, "/dicom-web/studies/" + ct.study_uid + "/series/" + ct.series_uid, "GET",
            {{"Authorization", orthanc.Authorization()},
             {"Accept", "multipart/related; type=\"application/dicom\""}});
        ASSERT_TRUE(r && r->status == 200);
        std::cout << "BENCH orthanc wado_series_ms=" << MsSince(t0) << " ("
                  << static_cast<double>(r->body.size()) / 1048576.0 << " MiB)\n";
    }

    // SURLENS_BENCH_LINK_MBIT=M: the loopback link of the private network capped to M Mbit/s
    // (tc's token bucket) from here on, as a hospital link between the PACS and SurLens; one run.
    const char* link = std::getenv("SURLENS_BENCH_LINK_MBIT");
    // Uncapped: two runs over DICOMweb (QIDO + WADO-RS), then one over DIMSE (C-FIND + C-MOVE to
    // the daemon's own storage node).
    const int runs = link && *link ? 1 : 3;
    if (runs == 1) {
        ASSERT_TRUE(CapLink(std::atoi(link), "64kb", "200ms"));
        // The baseline over the capped link: Orthanc's answer read by curl and discarded.
        const std::string curl =
            "curl -sS -o /dev/null -H 'Authorization: " + orthanc.Authorization() +
            "' -H 'Accept: multipart/related; type=\"application/dicom\"' http://127.0.0.1:" +
            std::to_string(kOrthancHttp) + "/dicom-web/studies/" + ct.study_uid + "/series/" +
            ct.series_uid;
        const auto t0 = std::chrono::steady_clock::now();
        ASSERT_EQ(std::system(curl.c_str()), 0) << curl;
        std::cout << "BENCH orthanc wado_series_ms(capped, curl)=" << MsSince(t0) << "\n";
    }
    for (int run = 0; run < runs; ++run) {
        const bool dimse = run == 2;
        DaemonOptions o = dimse ? DimseDaemon(dir) : PacsDaemon(orthanc, dir);
        o.state_dir = dir / ("state" + std::to_string(run));  // cold: nothing archived
        Daemon d(TestName() + std::to_string(run), o);
        auto pacs = pb::PacsService::NewStub(d.Channel());
        std::vector<double> qido;
        for (int i = 0; i < 10; ++i) {
            pb::SearchStudiesRequest req = ByName("roe*");
            req.set_source(pb::SEARCH_SOURCE_PACS);
            const auto t0 = std::chrono::steady_clock::now();
            ASSERT_EQ(Search(*pacs, req).studies_size(), 1);
            qido.push_back(MsSince(t0));
        }
        auto volumes = d.Volumes();
        auto render = d.Renders();
        const auto click = std::chrono::steady_clock::now();
        auto ctx = Ctx(120s, kToken);
        pb::LoadVolumeRequest req = ByUid(ct);
        req.set_preview_width(512);  // as the viewer asks: none come on an uncapped loopback
        req.set_preview_height(512);
        std::unique_ptr<grpc::ClientReader<pb::LoadProgress>> reader(
            volumes->LoadVolumeWithProgress(ctx.get(), req));
        pb::LoadProgress p;
        std::map<std::string, double> first_seen;  // stage -> ms since the click
        pb::VolumeInfo info;
        std::ostringstream previews;  // ms since the click : images received, render ms
        int preview_count = 0;
        while (reader->Read(&p)) {
            first_seen.emplace(p.stage(), MsSince(click));
            if (p.has_volume()) info = p.volume();
            if (p.has_preview()) {
                ++preview_count;
                previews << " " << static_cast<int>(MsSince(click)) << ":" << p.images_received()
                         << "(" << static_cast<int>(p.preview().stats().total_ms()) << ")";
            }
        }
        const grpc::Status finished = reader->Finish();
        ASSERT_TRUE(finished.ok()) << finished.error_message() << "\n" << d.Log();
        const double loaded = MsSince(click);
        pb::RenderRequest rr;
        *rr.mutable_scene() = SmallScene(info.id(), 512, 512, pb::QUALITY_INTERACTIVE);
        pb::Frame f;
        const auto t_render = std::chrono::steady_clock::now();
        auto rctx = Ctx(60s, kToken);
        ASSERT_TRUE(render->Render(rctx.get(), rr, &f).ok());
        const double render_ms = MsSince(t_render);
        const double first_frame = MsSince(click);
        std::smatch m;
        const std::string log = d.Log();
        ASSERT_TRUE(std::regex_search(log, m,
                                      std::regex("query ([0-9.]+) ms, retrieve ([0-9.]+) ms, read "
                                                 "([0-9.]+) ms, store ([0-9.]+) ms")))
            << log;
        std::cout << "BENCH run " << run << (dimse ? " DIMSE c-find" : " qido")
                  << "_ms(median of 10)=" << Median(qido) << " | click->first frame " << first_frame
                  << " ms: query " << m[1] << ", retrieve " << m[2] << ", parse " << m[3]
                  << ", assemble " << m[4] << " (daemon log); stages at "
                  << first_seen["retrieving"] << "/" << first_seen["reading"] << "/" << loaded
                  << " ms; render " << render_ms << " ms (render " << f.stats().render_ms()
                  << ", encode " << f.stats().encode_ms() << ", " << f.stats().backend() << ")\n";
        std::cout << "BENCH run " << run << " previews " << preview_count
                  << " (ms since the click:images received(ms to make))" << previews.str() << "\n";
        EXPECT_EQ(info.dims(2), 200);
    }
}

}  // namespace
}  // namespace surlens::itest
