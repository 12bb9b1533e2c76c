// The DICOM storage node (--dicom-port) against real senders: DCMTK's storescu and echoscu, and a
// real Orthanc pushing a study. Series are written at run time from Colin27 by
// tests/fixtures/make_dicom_series.py (pydicom + numpy, correct geometry) and transcoded with
// DCMTK's tools; pydicom's own test files cover the odd encodings.
//
// "The same volume" below means the same volume id: the id is the SHA-256 of the geometry, the
// scalar type, the rescale and every voxel byte (server/volume_store.h), so equal ids are equal
// geometry and voxels; dims, spacing and origin are compared as well to say what differs.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <regex>
#include <set>
#include <thread>

#include "renderer/image.h"
#include "renderer/io/reader.h"
#include "tests/integration/harness.h"
#include "tests/integration/orthanc.h"
#include "tests/prerequisites.h"

extern char** environ;

namespace surlens::itest {
namespace {

std::string TestName() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return std::string(info->test_suite_name()) + "." + info->name();
}

struct Ran {
    int rc = -1;
    std::string out;
};

// Runs a shell command, stdout and stderr together.
Ran Shell(const std::string& cmd) {
    Ran r;
    FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
    if (!p) return r;
    std::array<char, 4096> buf{};
    std::size_t n = 0;
    while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    const int st = ::pclose(p);
    r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return r;
}

using test::Have;
using test::kDcmtkConvert;
using test::kDcmtkNetwork;
using test::kDcmtkTools;
using test::kNumpy;
using test::kOrthanc;
using test::kPydicom;
using test::kPython;

const fs::path kFixtures = fs::path(SURLENS_SOURCE_DIR) / "tests" / "fixtures";

// Writes the fixture cases into <dir>/<case>/ (fails the test when the script fails).
void MakeSeries(const fs::path& dir, const std::string& cases) {
    const Ran r = Shell("/usr/bin/python3 '" + (kFixtures / "make_dicom_series.py").string() +
                        "' '" + DataDir().string() + "' '" + dir.string() + "' " + cases);
    ASSERT_EQ(r.rc, 0) << r.out;
}

int DicomPort(const Daemon& d) {
    const std::string text = ReadFile(d.scratch() / "ports.json");
    std::smatch m;
    if (!std::regex_search(text, m, std::regex("\"dicom\":([0-9]+)"))) return -1;
    return std::stoi(m[1]);
}

// storescu of a folder (or file) to the daemon; TCP_NODELAY=1 on the sender too unless `nagle`.
Ran StoreScu(int port, const fs::path& what, const std::string& flags = "",
             const std::string& calling = "STORESCU", const std::string& called = "SURLENS",
             bool nagle = false) {
    return Shell(std::string(nagle ? "" : "TCP_NODELAY=1 ") + "storescu -aet '" + calling +
                 "' -aec '" + called + "' " + flags + " +sd +r 127.0.0.1 " + std::to_string(port) +
                 " '" + what.string() + "'");
}

std::size_t Count(const std::string& text, const std::string& what) {
    std::size_t n = 0;
    for (auto p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
    return n;
}

std::vector<pb::VolumeInfo> List(const Daemon& d) {
    auto stub = d.Volumes();
    pb::ListVolumesResponse r;
    auto ctx = Ctx();
    const auto s = stub->ListVolumes(ctx.get(), {}, &r);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return {r.volumes().begin(), r.volumes().end()};
}

std::set<std::string> Ids(const Daemon& d) {
    std::set<std::string> ids;
    for (const auto& v : List(d)) ids.insert(v.id());
    return ids;
}

// The first volume listed that is not in `before`, waiting at most `wait`.
std::optional<pb::VolumeInfo> WaitForNewVolume(const Daemon& d, const std::set<std::string>& before,
                                               std::chrono::milliseconds wait = 20s) {
    const auto deadline = std::chrono::steady_clock::now() + wait;
    while (std::chrono::steady_clock::now() < deadline) {
        for (const auto& v : List(d)) {
            if (!before.count(v.id())) return v;
        }
        std::this_thread::sleep_for(50ms);
    }
    return std::nullopt;
}

void ExpectSameVolume(const pb::VolumeInfo& received, const pb::VolumeInfo& from_disk) {
    EXPECT_EQ(received.id(), from_disk.id());
    ASSERT_EQ(received.dims_size(), 3);
    ASSERT_EQ(from_disk.dims_size(), 3);
    for (int a = 0; a < 3; ++a) EXPECT_EQ(received.dims(a), from_disk.dims(a)) << "axis " << a;
    EXPECT_DOUBLE_EQ(received.spacing().x(), from_disk.spacing().x());
    EXPECT_DOUBLE_EQ(received.spacing().y(), from_disk.spacing().y());
    EXPECT_DOUBLE_EQ(received.spacing().z(), from_disk.spacing().z());
    EXPECT_DOUBLE_EQ(received.origin().x(), from_disk.origin().x());
    EXPECT_DOUBLE_EQ(received.origin().y(), from_disk.origin().y());
    EXPECT_DOUBLE_EQ(received.origin().z(), from_disk.origin().z());
    EXPECT_EQ(received.scalar_type(), from_disk.scalar_type());
}

std::vector<fs::path> ArchivedFiles(const fs::path& state) {
    std::vector<fs::path> files;
    std::error_code ec;
    for (fs::recursive_directory_iterator it(state / "dicom", ec), end; !ec && it != end;
         it.increment(ec)) {
        if (it->is_regular_file() && it->path().extension() == ".dcm") files.push_back(it->path());
    }
    return files;
}

std::string Metrics(const Daemon& d) {
    auto r = HttpRequest(d.http_port(), "/metrics");
    return r ? r->body : std::string();
}

// What no log line may hold: the fixture's patient name and ID.
void ExpectNoPatientData(const std::string& log) {
    EXPECT_EQ(log.find("Doe^Jane"), std::string::npos) << log;
    EXPECT_EQ(log.find("SURLENS-TEST-0001"), std::string::npos) << log;
}

DaemonOptions Receiver(const fs::path& series_root, std::vector<std::string> extra = {}) {
    DaemonOptions o;
    o.add_data_root = false;
    o.args = {"--data-root", series_root.string(), "--dicom-port", "0", "--dicom-quiet-s", "0.3"};
    o.args.insert(o.args.end(), extra.begin(), extra.end());
    return o;
}

// ---------------------------------------------------------------------------------------------
// 1. storescu -> SurLens: the volume appears, equal to loading the folder from disk.

TEST(DicomScp, StorescuSeriesBecomesTheVolumeOfTheFolder) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial ct");
    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any"}));
    const int port = DicomPort(d);
    ASSERT_GT(port, 0) << ReadFile(d.scratch() / "ports.json");

    const Ran echo = Shell("echoscu -aec SURLENS 127.0.0.1 " + std::to_string(port));
    EXPECT_EQ(echo.rc, 0) << echo.out;

    auto stub = d.Volumes();
    for (const std::string c : {"axial", "ct"}) {
        const auto before = Ids(d);
        const auto t0 = std::chrono::steady_clock::now();
        const Ran sent = StoreScu(port, series / c);
        const double send_s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ASSERT_EQ(sent.rc, 0) << sent.out;
        // TCP_NODELAY on both sides: 40 instances in well under a second (with Nagle's
        // algorithm on either side each instance waits ~40 ms for a delayed ACK: 1.6 s or more).
        std::cout << c << ": 40 instances sent in " << send_s << " s\n";
        EXPECT_LT(send_s, 1.2) << "as slow as Nagle's algorithm makes DCMTK";
        const auto received = WaitForNewVolume(d, before);
        ASSERT_TRUE(received) << d.Log();
        EXPECT_EQ(received->dims(2), 40);
        const pb::VolumeInfo disk = LoadOrDie(*stub, c);
        ExpectSameVolume(*received, disk);
    }
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 80u);
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_instances_received_total").value_or(-1), 80) << m;
    EXPECT_GE(MetricValue(m, "surlens_dicom_associations_total").value_or(-1), 3) << m;
    EXPECT_EQ(MetricValue(m, "surlens_dicom_series_assembled_total").value_or(-1), 2) << m;
    EXPECT_GT(MetricValue(m, "surlens_dicom_received_bytes_total").value_or(-1), 1.5e6) << m;

    // Sending the series again changes nothing: duplicates are idempotent.
    const auto before = Ids(d);
    const Ran again = StoreScu(port, series / "axial");
    EXPECT_EQ(again.rc, 0) << again.out;
    std::this_thread::sleep_for(800ms);
    EXPECT_EQ(Ids(d), before);
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 80u);
    ExpectNoPatientData(d.Log());
}

// The usual transfer syntaxes: each lossless encoding of the same series gives the same volume
// (one daemon each, since a second copy of an SOP instance is dropped as a duplicate).
TEST(DicomScp, CompressedTransferSyntaxesGiveTheSameVolume) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kDcmtkConvert, kDcmtkTools, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "ct");
    struct Variant {
        const char* name;
        const char* tool;  // %s in, %s out
        const char* propose;
        const char* xfer;  // the transfer syntax UID the received files must keep
    };
    const Variant variants[] = {
        {"rle", "dcmcrle '%s' '%s'", "-xr", "1.2.840.10008.1.2.5"},
        {"jpeg_ls", "dcmcjpls '%s' '%s'", "-xt", "1.2.840.10008.1.2.4.80"},
        {"jpeg_lossless", "dcmcjpeg '%s' '%s'", "-xs", "1.2.840.10008.1.2.4.70"},
        {"deflate", "dcmconv +td '%s' '%s'", "-xd", "1.2.840.10008.1.2.1.99"},
        {"implicit", "dcmconv +ti '%s' '%s'", "-xi", "1.2.840.10008.1.2"},
    };
    pb::VolumeInfo disk;
    {
        Daemon ref(TestName() + "-ref", Receiver(series));
        auto stub = ref.Volumes();
        disk = LoadOrDie(*stub, "ct");
    }
    for (const auto& v : variants) {
        SCOPED_TRACE(v.name);
        const fs::path dir = series / v.name;
        fs::create_directories(dir);
        for (const auto& e : fs::directory_iterator(series / "ct")) {
            char cmd[4096];
            std::snprintf(cmd, sizeof cmd, v.tool, e.path().c_str(),
                          (dir / e.path().filename()).c_str());
            const Ran r = Shell(cmd);
            ASSERT_EQ(r.rc, 0) << cmd << "\n" << r.out;
        }
        Daemon d(TestName() + "-" + v.name, Receiver(series, {"--dicom-accept-any"}));
        const Ran sent = StoreScu(DicomPort(d), dir, v.propose);
        ASSERT_EQ(sent.rc, 0) << sent.out;
        const auto received = WaitForNewVolume(d, {});
        ASSERT_TRUE(received) << d.Log();
        ExpectSameVolume(*received, disk);
        const auto files = ArchivedFiles(d.state_dir());
        ASSERT_EQ(files.size(), 40u);
        // Stored as received: the sender's transfer syntax is kept.
        const Ran dump = Shell("dcmdump -M -Un +P 0002,0010 '" + files[0].string() + "'");
        EXPECT_NE(dump.out.find(std::string("[") + v.xfer + "]"), std::string::npos) << dump.out;
    }
}

// pydicom's test files, one series each: the received volume equals the file loaded from disk.
TEST(DicomScp, PydicomTestFilesBecomeTheirVolumes) {
    ASSERT_TRUE(Have({kDcmtkNetwork}));
    const fs::path root = Scratch(TestName() + "-files");
    // Explicit LE CT, big endian MR, RLE MR, JPEG extended (12-bit), deflated.
    const std::vector<std::pair<std::string, std::string>> files = {
        {"CT_small.dcm", ""},
        {"MR_small_bigendian.dcm", "-xb"},
        {"SC_rgb_rle_16bit.dcm", "-xr"},
        {"JPGExtended.dcm", "-xx"},
        {"image_dfl.dcm", "-xd"},
    };
    for (const auto& [name, flags] : files) {
        ASSERT_TRUE(fs::exists(DataDir() / "pydicom" / name))
            << "data/pydicom is incomplete: run scripts/setup.sh";
        fs::create_directories(root / name);
        fs::copy_file(DataDir() / "pydicom" / name, root / name / name);
    }
    Daemon d(TestName(), Receiver(root, {"--dicom-accept-any"}));
    auto stub = d.Volumes();
    int compared = 0;
    for (const auto& [name, flags] : files) {
        SCOPED_TRACE(name);
        // Which of them the file reader loads (colour and some encodings it refuses): those must
        // arrive as the same volume; the others must be stored all the same.
        pb::LoadVolumeRequest req;
        req.set_path(name);
        pb::VolumeInfo disk;
        auto ctx = Ctx();
        const bool loads = stub->LoadVolume(ctx.get(), req, &disk).ok();
        const auto before = Ids(d);
        const std::size_t stored_before = ArchivedFiles(d.state_dir()).size();
        const Ran sent = StoreScu(DicomPort(d), root / name, flags + " -R");
        ASSERT_EQ(sent.rc, 0) << sent.out;
        EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), stored_before + 1);
        if (!loads) continue;
        // The disk load came first, so the received series assembles into that same id.
        std::this_thread::sleep_for(700ms);
        const auto after = Ids(d);
        EXPECT_EQ(after, before) << "the received instance gave a volume other than the file's";
        EXPECT_TRUE(after.count(disk.id()));
        ++compared;
    }
    EXPECT_GE(compared, 3);
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_series_assembled_total").value_or(-1), compared) << m;
}

// ---------------------------------------------------------------------------------------------
// Faults.

TEST(DicomScp, UnknownCallingAeCalledAeAndHostAreRefused) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "ct");
    {
        std::ofstream peers(series / "peers.txt");
        peers << "# AE_TITLE HOST PORT\n"
                 "STORESCU 127.0.0.1 11112\n"
                 "ELSEWHERE 192.0.2.1 104   # reachable only from another host\n";
    }
    Daemon d(TestName(), Receiver(series, {"--dicom-peers", (series / "peers.txt").string()}));
    const int port = DicomPort(d);
    const Ran intruder = StoreScu(port, series / "ct", "", "INTRUDER");
    EXPECT_NE(intruder.rc, 0) << intruder.out;
    EXPECT_NE(intruder.out.find("Calling AE Title Not Recognized"), std::string::npos)
        << intruder.out;
    const Ran wrong_called = StoreScu(port, series / "ct", "", "STORESCU", "NOTSURLENS");
    EXPECT_NE(wrong_called.rc, 0) << wrong_called.out;
    EXPECT_NE(wrong_called.out.find("Called AE Title Not Recognized"), std::string::npos)
        << wrong_called.out;
    const Ran wrong_host = StoreScu(port, series / "ct", "", "ELSEWHERE");
    EXPECT_NE(wrong_host.rc, 0) << wrong_host.out;
    EXPECT_TRUE(ArchivedFiles(d.state_dir()).empty());
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"calling_ae\"}").value_or(0), 1)
        << m;
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"called_ae\"}").value_or(0), 1);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"host\"}").value_or(0), 1);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_associations_total").value_or(-1), 0);

    // The listed peer gets in.
    const Ran ok = StoreScu(port, series / "ct");
    EXPECT_EQ(ok.rc, 0) << ok.out;
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 40u);
    EXPECT_TRUE(WaitForNewVolume(d, {}));
    EXPECT_EQ(d.Log().find("Doe^Jane"), std::string::npos);
}

TEST(DicomScp, BadPeersFileOrAeTitleStopsTheStart) {
    const fs::path dir = Scratch(TestName() + "-files");
    { std::ofstream(dir / "peers.txt") << "ORTHANC 127.0.0.1\n"; }
    DaemonOptions o;
    o.expect_start = false;
    o.args = {"--dicom-port", "0", "--dicom-peers", (dir / "peers.txt").string()};
    Daemon d(TestName(), o);
    EXPECT_EQ(d.WaitExit(10s), 1);
    EXPECT_NE(d.Log().find("line 1: expected 'AE_TITLE HOST PORT'"), std::string::npos) << d.Log();
    DaemonOptions o2;
    o2.expect_start = false;
    o2.args = {"--dicom-port", "0", "--ae-title", "A\\B"};
    Daemon d2(TestName() + "-ae", o2);
    EXPECT_EQ(d2.WaitExit(10s), 2);
    EXPECT_NE(d2.Log().find("--ae-title"), std::string::npos) << d2.Log();
}

TEST(DicomScp, MalformedInstancesAreRefusedAndTheRestKept) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    const fs::path mixed = series / "mixed";
    fs::create_directories(mixed);
    for (const auto& e : fs::directory_iterator(series / "axial")) {
        fs::copy_file(e.path(), mixed / e.path().filename());
    }
    const Ran bad =
        Shell("/usr/bin/python3 '" + (kFixtures / "make_scp_faults.py").string() + "' '" +
              (series / "axial" / "slice_000.dcm").string() + "' '" + mixed.string() + "'");
    ASSERT_EQ(bad.rc, 0) << bad.out;

    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any"}));
    const auto t0 = std::chrono::steady_clock::now();
    const Ran sent = StoreScu(DicomPort(d), mixed, "-v -nh");
    // storescu reports each refusal with its status (C000) and carries on.
    EXPECT_EQ(Count(sent.out, "Received Store Response (Error: CannotUnderstand)"), 3u) << sent.out;
    EXPECT_EQ(Count(sent.out, "Received Store Response (Success)"), 40u) << sent.out;
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5);

    // The 40 good slices are stored, nothing else, and nothing outside the archive.
    const auto files = ArchivedFiles(d.state_dir());
    EXPECT_EQ(files.size(), 40u);
    for (const auto& f : files) {
        EXPECT_EQ(fs::relative(f, d.state_dir() / "dicom").begin()->string().rfind("2.25.", 0), 0u)
            << f;
    }
    EXPECT_FALSE(fs::exists(d.state_dir() / "escape"));
    EXPECT_FALSE(fs::exists(d.state_dir().parent_path() / "escape"));
    // One of the refused instances belongs to the series: it is not taken for complete.
    std::this_thread::sleep_for(1200ms);
    EXPECT_TRUE(List(d).empty()) << d.Log();
    // The sender sends the good slices again (duplicates) and nothing is refused: complete.
    const Ran again = StoreScu(DicomPort(d), series / "axial");
    EXPECT_EQ(again.rc, 0) << again.out;
    const auto received = WaitForNewVolume(d, {});
    ASSERT_TRUE(received) << d.Log();
    auto stub = d.Volumes();
    ExpectSameVolume(*received, LoadOrDie(*stub, "axial"));
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"invalid\"}").value_or(0), 3)
        << m;
    EXPECT_NE(d.Log().find("refused: the pixel data holds"), std::string::npos) << d.Log();
    ExpectNoPatientData(d.Log());
    EXPECT_EQ(d.Log().find("escape"), std::string::npos) << d.Log();
}

TEST(DicomScp, AbortedAssociationLeavesTheSeriesUnlistedUntilCompleted) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    const fs::path half = series / "half";
    fs::create_directories(half);
    int n = 0;
    for (const auto& e : fs::directory_iterator(series / "axial")) {
        if (n++ % 2 == 0) fs::copy_file(e.path(), half / e.path().filename());
    }
    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any"}));
    const Ran sent = StoreScu(DicomPort(d), half, "--abort");
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 20u) << sent.out;
    // Well past the quiet period: an aborted sender's series is not a volume.
    std::this_thread::sleep_for(1500ms);
    EXPECT_TRUE(List(d).empty()) << d.Log();
    EXPECT_NE(d.Log().find("aborted"), std::string::npos) << d.Log();

    // The sender tries again, whole: the series is assembled from both associations.
    const Ran again = StoreScu(DicomPort(d), series / "axial");
    EXPECT_EQ(again.rc, 0) << again.out;
    const auto received = WaitForNewVolume(d, {});
    ASSERT_TRUE(received) << d.Log();
    auto stub = d.Volumes();
    ExpectSameVolume(*received, LoadOrDie(*stub, "axial"));
}

TEST(DicomScp, LateInstancesAssembleTheSeriesAgain) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    const fs::path first = series / "first", rest = series / "rest";
    fs::create_directories(first);
    fs::create_directories(rest);
    std::vector<fs::path> slices;
    for (const auto& e : fs::directory_iterator(series / "axial")) slices.push_back(e.path());
    std::sort(slices.begin(), slices.end());
    for (std::size_t i = 0; i < slices.size(); ++i) {
        fs::copy_file(slices[i], (i < 30 ? first : rest) / slices[i].filename());
    }
    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any"}));
    ASSERT_EQ(StoreScu(DicomPort(d), first).rc, 0);
    const auto partial = WaitForNewVolume(d, {});
    ASSERT_TRUE(partial) << d.Log();
    EXPECT_EQ(partial->dims(2), 30);
    ASSERT_EQ(StoreScu(DicomPort(d), rest).rc, 0);
    const auto whole = WaitForNewVolume(d, {partial->id()});
    ASSERT_TRUE(whole) << d.Log();
    EXPECT_NE(whole->id(), partial->id());
    auto stub = d.Volumes();
    ExpectSameVolume(*whole, LoadOrDie(*stub, "axial"));
}

TEST(DicomScp, QuotaAnswersA700AndKeepsWhatWasStored) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    const fs::path state = Scratch(TestName() + "-state");
    std::size_t stored = 0;
    {
        DaemonOptions o = Receiver(series, {"--dicom-accept-any", "--dicom-quota-bytes", "400K"});
        o.state_dir = state;
        Daemon d(TestName(), o);
        const Ran sent = StoreScu(DicomPort(d), series / "axial", "-v -nh");
        stored = ArchivedFiles(state).size();
        EXPECT_EQ(Count(sent.out, "Received Store Response (Refused: OutOfResources)"), 40 - stored)
            << sent.out;
        EXPECT_GT(stored, 5u);
        EXPECT_LT(stored, 40u);
        // Each stored instance is whole: it loads on its own.
        for (const auto& f : ArchivedFiles(state)) {
            io::ReadOptions ro;
            EXPECT_NO_THROW(io::ReadDicomSeries(f, ro)) << f;
        }
        const std::string m = Metrics(d);
        EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"quota\"}").value_or(0),
                  static_cast<double>(40 - stored))
            << m;
        // A series with refused instances is not a volume.
        std::this_thread::sleep_for(1000ms);
        EXPECT_TRUE(List(d).empty()) << d.Log();
        EXPECT_EQ(d.Terminate(), 0);
    }
    // A larger quota: what was stored is still there, the rest arrives, the series is whole.
    DaemonOptions o = Receiver(series, {"--dicom-accept-any", "--dicom-quota-bytes", "100M"});
    o.state_dir = state;
    Daemon d(TestName() + "-2", o);
    EXPECT_EQ(ArchivedFiles(state).size(), stored);
    const Ran sent = StoreScu(DicomPort(d), series / "axial");
    EXPECT_EQ(sent.rc, 0) << sent.out;
    EXPECT_EQ(ArchivedFiles(state).size(), 40u);
    const auto received = WaitForNewVolume(d, {});
    ASSERT_TRUE(received) << d.Log();
    auto stub = d.Volumes();
    ExpectSameVolume(*received, LoadOrDie(*stub, "axial"));
}

TEST(DicomScp, OversizedInstanceEndsTheAssociationAndIsNotStored) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");  // ~22 KB per instance
    Daemon d(TestName(),
             Receiver(series, {"--dicom-accept-any", "--dicom-max-instance-bytes", "16K"}));
    const Ran sent = StoreScu(DicomPort(d), series / "axial");
    EXPECT_NE(sent.rc, 0) << sent.out;
    EXPECT_TRUE(ArchivedFiles(d.state_dir()).empty());
    std::this_thread::sleep_for(200ms);
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"too_large\"}").value_or(0), 1)
        << m;
    EXPECT_TRUE(fs::is_empty(d.state_dir() / "tmp"));
    // The daemon still serves.
    const Ran echo = Shell("echoscu -aec SURLENS 127.0.0.1 " + std::to_string(DicomPort(d)));
    EXPECT_EQ(echo.rc, 0) << echo.out;
}

// A raw TCP connection to the DICOM port (-1 on failure).
int Connect(int port) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    if (fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) return fd;
    if (fd >= 0) ::close(fd);
    return -1;
}

// Peers that connect and then send nothing, or half an association request, must not hold up
// the others: DCMTK reads the request on the accepting thread, with a 10 s ACSE timeout each.
TEST(DicomScp, SilentConnectionsDoNotHoldUpOtherSenders) {
    ASSERT_TRUE(Have({kDcmtkNetwork}));
    Daemon d(TestName(), Receiver(Scratch(TestName() + "-root"), {"--dicom-accept-any"}));
    const int port = DicomPort(d);
    std::vector<int> silent;
    for (int i = 0; i < 4; ++i) {
        const int fd = Connect(port);
        ASSERT_GE(fd, 0);
        silent.push_back(fd);
    }
    // An A-ASSOCIATE-RQ header announcing 200 bytes, then nothing more.
    const unsigned char half[] = {0x01, 0x00, 0x00, 0x00, 0x00, 0xc8, 0x00, 0x01};
    ASSERT_EQ(::send(silent[0], half, sizeof half, 0), static_cast<ssize_t>(sizeof half));
    // A connection that hangs up halfway.
    const int gone = Connect(port);
    ASSERT_GE(gone, 0);
    ASSERT_EQ(::send(gone, half, 3, 0), 3);
    ::close(gone);
    std::this_thread::sleep_for(100ms);
    for (int i = 0; i < 3; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const Ran echo = Shell("TCP_NODELAY=1 echoscu -to 5 -ta 5 -aec SURLENS 127.0.0.1 " +
                               std::to_string(port));
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        EXPECT_EQ(echo.rc, 0) << echo.out;
        EXPECT_LT(s, 1.0) << "the echo waited behind the silent connections";
    }
    for (const int fd : silent) ::close(fd);
    // The daemon still serves after they are gone.
    EXPECT_EQ(Shell("echoscu -aec SURLENS 127.0.0.1 " + std::to_string(port)).rc, 0);
    ExpectNoPatientData(d.Log());
}

// --dicom-max-associations: one more is rejected "local limit exceeded" while the others run,
// and served once they are done.
TEST(DicomScp, AssociationLimitRejectsTheOneTooMany) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any", "--dicom-max-associations", "1"}));
    const int port = DicomPort(d);
    // Nagle's algorithm left on on the sender: ~40 ms per instance, so the association lasts
    // more than a second.
    const fs::path log = Scratch(TestName() + "-sender") / "storescu.log";
    const std::string cmd = "(storescu -aec SURLENS +sd +r 127.0.0.1 " + std::to_string(port) +
                            " '" + (series / "axial").string() + "' >'" + log.string() +
                            "' 2>&1; echo $? >'" + log.string() + ".rc') &";
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (ArchivedFiles(d.state_dir()).empty() && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(5ms);
    }
    ASSERT_FALSE(ArchivedFiles(d.state_dir()).empty()) << d.Log();
    const Ran busy = Shell("echoscu -aec SURLENS 127.0.0.1 " + std::to_string(port));
    const bool still_sending = ArchivedFiles(d.state_dir()).size() < 40;
    ASSERT_TRUE(still_sending) << "the sender finished before the second association: "
                                  "nothing was tested";
    EXPECT_NE(busy.rc, 0) << busy.out;
    EXPECT_NE(busy.out.find("Local Limit Exceeded"), std::string::npos) << busy.out;
    while (!fs::exists(log.string() + ".rc") && std::chrono::steady_clock::now() < deadline + 20s) {
        std::this_thread::sleep_for(20ms);
    }
    EXPECT_EQ(ReadFile(log.string() + ".rc"), "0\n") << ReadFile(log);
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 40u);
    const std::string m = Metrics(d);
    EXPECT_EQ(MetricValue(m, "surlens_dicom_refusals_total{reason=\"busy\"}").value_or(0), 1) << m;
    EXPECT_NE(d.Log().find("--dicom-max-associations (1) already running"), std::string::npos)
        << d.Log();
    // The limit counts running associations: now there is room again.
    std::this_thread::sleep_for(200ms);
    const Ran echo = Shell("echoscu -aec SURLENS 127.0.0.1 " + std::to_string(port));
    EXPECT_EQ(echo.rc, 0) << echo.out;
    EXPECT_TRUE(WaitForNewVolume(d, {})) << d.Log();
}

TEST(DicomScp, KillDuringReceiveLeavesNothingHalfWritten) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    const fs::path state = Scratch(TestName() + "-state");
    {
        DaemonOptions o = Receiver(series, {"--dicom-accept-any"});
        o.state_dir = state;
        Daemon d(TestName(), o);
        // Nagle's algorithm left on on the sender: ~40 ms per instance, a window to kill in.
        const std::string cmd = "storescu -aec SURLENS +sd +r 127.0.0.1 " +
                                std::to_string(DicomPort(d)) + " '" + (series / "axial").string() +
                                "' >/dev/null 2>&1 &";
        ASSERT_EQ(std::system(cmd.c_str()), 0);
        const auto deadline = std::chrono::steady_clock::now() + 10s;
        while (ArchivedFiles(state).size() < 5 && std::chrono::steady_clock::now() < deadline) {
            std::this_thread::sleep_for(5ms);
        }
        d.Kill();
    }
    const auto files = ArchivedFiles(state);
    EXPECT_GE(files.size(), 5u);
    EXPECT_LT(files.size(), 40u) << "the sender finished before the kill: nothing was tested";
    // Every instance in the archive is whole; nothing else sits in the series folders.
    for (const auto& f : files) {
        io::ReadOptions ro;
        EXPECT_NO_THROW(io::ReadDicomSeries(f, ro)) << f;
    }
    for (fs::recursive_directory_iterator it(state / "dicom"), end; it != end; ++it) {
        if (!it->is_regular_file()) continue;
        EXPECT_TRUE(it->path().extension() == ".dcm" || it->path().filename() == ".assembled")
            << it->path();
    }
    // A restart clears the temporary files; the sender's retry completes the series.
    DaemonOptions o = Receiver(series, {"--dicom-accept-any"});
    o.state_dir = state;
    Daemon d(TestName() + "-2", o);
    EXPECT_TRUE(fs::is_empty(state / "tmp"));
    EXPECT_TRUE(List(d).empty());
    ASSERT_EQ(StoreScu(DicomPort(d), series / "axial").rc, 0);
    const auto received = WaitForNewVolume(d, {});
    ASSERT_TRUE(received) << d.Log();
    auto stub = d.Volumes();
    ExpectSameVolume(*received, LoadOrDie(*stub, "axial"));
}

// ---------------------------------------------------------------------------------------------
// 2. A real Orthanc pushes the study (tests/integration/orthanc.h: inside a private network).

TEST(DicomScpOrthanc, OrthancPushesTheStudy) {
    ASSERT_TRUE(Have({kOrthanc, kPython, kNumpy, kPydicom}));
    if (!InsidePrivateNetwork(TestName())) return;
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    OrthancOptions oo;
    oo.dicomweb = false;
    {
        std::ofstream peers(series / "peers.txt");
        peers << oo.aet << " 127.0.0.1 " << oo.dicom_port << "\n";
    }
    DaemonOptions o = Receiver(series, {"--dicom-peers", (series / "peers.txt").string()});
    o.args[3] = std::to_string(oo.surlens_port);  // --dicom-port
    Daemon d(TestName(), o);
    ASSERT_EQ(DicomPort(d), oo.surlens_port);
    Orthanc orthanc(Scratch(TestName() + "-orthanc"), oo);

    int uploaded = 0;
    const std::vector<std::string> studies = orthanc.UploadFolder(series / "axial", &uploaded);
    ASSERT_EQ(uploaded, 40);
    ASSERT_EQ(studies.size(), 1u);
    const auto t0 = std::chrono::steady_clock::now();
    std::string answer;
    ASSERT_TRUE(orthanc.PushToSurlens(studies[0], &answer)) << answer << orthanc.Log();
    const double push_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cout << "Orthanc pushed 40 instances in " << push_s << " s\n";
    EXPECT_EQ(ArchivedFiles(d.state_dir()).size(), 40u);
    const auto received = WaitForNewVolume(d, {});
    ASSERT_TRUE(received) << d.Log();
    auto stub = d.Volumes();
    ExpectSameVolume(*received, LoadOrDie(*stub, "axial"));
    EXPECT_NE(d.Log().find("association from ORTHANC (127.0.0.1) released"), std::string::npos)
        << d.Log();
    ExpectNoPatientData(d.Log());
    // C-ECHO from Orthanc (a listed peer) works too.
    const auto echo =
        HttpPost(orthanc.http_port(), "/modalities/surlens/echo", "{}", orthanc.Auth());
    ASSERT_TRUE(echo);
    EXPECT_EQ(echo->status, 200) << echo->body;
}

// ---------------------------------------------------------------------------------------------
// 3. The viewer's studies panel: live arrivals (ServerMessage.series_arrived) and thumbnails.

constexpr const char* kViewerToken = "studies-panel-token-1b7e";

// The next ServerMessage of `ws` that satisfies `want` within `wait` (others skipped, binary
// frames too); every text seen is appended to `seen` when given.
std::optional<pb::ServerMessage> NextMessage(
    WsClient& ws, const std::function<bool(const pb::ServerMessage&)>& want,
    std::chrono::milliseconds wait = 20s, std::string* seen = nullptr) {
    const auto deadline = std::chrono::steady_clock::now() + wait;
    while (std::chrono::steady_clock::now() < deadline) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
            deadline - std::chrono::steady_clock::now());
        auto m = ws.Read(std::max(left, std::chrono::milliseconds(1)));
        if (!m) return std::nullopt;
        if (m->binary) continue;
        if (seen) *seen += m->data + "\n";
        auto parsed = ParseServerMessage(m->data);
        if (parsed && want(*parsed)) return parsed;
    }
    return std::nullopt;
}

// A decoded thumbnail that shows something: not one flat grey.
void ExpectRealImage(const std::string& png, int size) {
    const Image img = DecodePng(reinterpret_cast<const std::uint8_t*>(png.data()), png.size());
    ASSERT_EQ(img.width, size);
    ASSERT_EQ(img.height, size);
    int lo = 255, hi = 0, lit = 0;
    for (std::size_t i = 0; i < img.rgba.size(); i += 4) {
        lo = std::min<int>(lo, img.rgba[i]);
        hi = std::max<int>(hi, img.rgba[i]);
        if (img.rgba[i] > 40) ++lit;
    }
    EXPECT_GT(hi - lo, 100) << "a flat thumbnail";
    EXPECT_GT(lit, size * size / 10) << "almost nothing drawn";
}

TEST(DicomScpViewer, ArrivalsReachAuthenticatedSessionsOnlyAndThumbnailsRender) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "axial");
    std::ofstream(series / "token") << kViewerToken << "\n";
    DaemonOptions o = Receiver(series, {"--dicom-accept-any", "--token-file",
                                        (series / "token").string(), "--hello-timeout-s", "60"});
    o.token = kViewerToken;
    Daemon d(TestName(), o);
    const int port = DicomPort(d);
    ASSERT_GT(port, 0);

    WsClient authed, stranger;
    ASSERT_TRUE(authed.Connect(d.http_port()));
    ASSERT_TRUE(stranger.Connect(d.http_port()));
    ASSERT_TRUE(NextMessage(stranger, [](const auto& m) { return m.has_hello(); }));
    ASSERT_TRUE(NextMessage(authed, [](const auto& m) { return m.has_hello(); }));
    authed.SendText(std::string(R"({"hello": {"token": ")") + kViewerToken + R"("}})");
    ASSERT_TRUE(NextMessage(
        authed, [](const auto& m) { return m.has_hello() && m.hello().authenticated(); }));

    const auto t0 = std::chrono::steady_clock::now();
    const Ran sent = StoreScu(port, series / "axial");
    ASSERT_EQ(sent.rc, 0) << sent.out;
    const auto arrived = NextMessage(
        authed, [](const auto& m) { return m.has_series_arrived(); }, 20s);
    ASSERT_TRUE(arrived) << d.Log();
    std::cout << "series_arrived "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
              << " s after the send began (quiet period 0.3 s)\n";
    const pb::VolumeInfo& v = arrived->series_arrived().volume();
    EXPECT_EQ(v.dims(2), 40);
    EXPECT_FALSE(v.has_histogram());
    const pb::DicomIdentity& id = v.dicom();
    ASSERT_FALSE(id.study_instance_uid().empty());
    ASSERT_FALSE(id.series_instance_uid().empty());
    EXPECT_EQ(id.patient_name(), "Doe^Jane");  // a token: every session that hears is authenticated
    EXPECT_EQ(id.instances(), 40);

    // The session that never said hello hears nothing of it (nor of anything else).
    std::string stranger_saw;
    EXPECT_FALSE(NextMessage(
        stranger, [](const auto& m) { return m.has_series_arrived(); }, 1500ms, &stranger_saw));
    EXPECT_EQ(stranger_saw.find("Doe^Jane"), std::string::npos) << stranger_saw;
    EXPECT_EQ(stranger_saw.find(id.series_instance_uid()), std::string::npos) << stranger_saw;

    // Its thumbnail: a MIP of the received volume.
    pb::ClientMessage ask;
    ask.mutable_thumbnail()->set_study_instance_uid(id.study_instance_uid());
    ask.mutable_thumbnail()->set_series_instance_uid(id.series_instance_uid());
    ask.mutable_thumbnail()->set_size(64);
    ask.mutable_thumbnail()->set_request_id(41);
    const auto t1 = std::chrono::steady_clock::now();
    authed.SendText(ToJson(ask));
    const auto thumb =
        NextMessage(authed, [](const auto& m) { return m.has_thumbnail() || m.has_error(); });
    const double first_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
    ASSERT_TRUE(thumb && thumb->has_thumbnail()) << (thumb ? ToJson(*thumb) : "no answer");
    const pb::Thumbnail& t = thumb->thumbnail();
    EXPECT_EQ(t.request_id(), 41u);
    EXPECT_TRUE(t.available()) << t.reason();
    EXPECT_EQ(t.volume_id(), v.id());
    EXPECT_EQ(t.width(), 64);
    ExpectRealImage(t.png(), 64);

    // The same over gRPC, at the default size (128), and a second time from the cache.
    auto pacs = pb::PacsService::NewStub(d.Channel());
    pb::ThumbnailRequest req;
    req.set_study_instance_uid(id.study_instance_uid());
    req.set_series_instance_uid(id.series_instance_uid());
    pb::Thumbnail big;
    auto ctx = Ctx(30s, kViewerToken);
    const auto t2 = std::chrono::steady_clock::now();
    auto st = pacs->GetThumbnail(ctx.get(), req, &big);
    const double big_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t2).count();
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(big.width(), 128);
    ExpectRealImage(big.png(), 128);
    pb::Thumbnail again;
    ctx = Ctx(30s, kViewerToken);
    const auto t3 = std::chrono::steady_clock::now();
    ASSERT_TRUE(pacs->GetThumbnail(ctx.get(), req, &again).ok());
    const double cached_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t3).count();
    EXPECT_EQ(again.png(), big.png());
    std::cout << "thumbnail 64 px over WebSocket " << first_ms << " ms; 128 px over gRPC " << big_ms
              << " ms; cached " << cached_ms << " ms\n";

    // Without the token: refused.
    ctx = Ctx(30s);
    st = pacs->GetThumbnail(ctx.get(), req, &again);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED) << st.error_message();
    stranger.SendText(ToJson(ask));
    const auto refused =
        NextMessage(stranger, [](const auto& m) { return m.has_error() || m.has_thumbnail(); });
    ASSERT_TRUE(refused && refused->has_error());
    EXPECT_EQ(refused->error().code(), "UNAUTHENTICATED");

    // A series nobody has: NOT_FOUND with the request's id (no PACS is configured); a bad size or
    // UID: INVALID_ARGUMENT.
    ask.mutable_thumbnail()->set_series_instance_uid("1.2.3.4.5.6.7");
    ask.mutable_thumbnail()->set_request_id(42);
    authed.SendText(ToJson(ask));
    auto unknown =
        NextMessage(authed, [](const auto& m) { return m.has_error() || m.has_thumbnail(); });
    ASSERT_TRUE(unknown && unknown->has_error()) << (unknown ? ToJson(*unknown) : "no answer");
    EXPECT_EQ(unknown->error().code(), "NOT_FOUND");
    EXPECT_EQ(unknown->error().update_id(), 42u);
    EXPECT_NE(unknown->error().message().find("neither loaded"), std::string::npos);
    req.set_size(512);
    ctx = Ctx(30s, kViewerToken);
    st = pacs->GetThumbnail(ctx.get(), req, &again);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    req.set_size(0);
    req.set_series_instance_uid("../../etc");
    ctx = Ctx(30s, kViewerToken);
    st = pacs->GetThumbnail(ctx.get(), req, &again);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    ExpectNoPatientData(d.Log());
}

// Without a token the patient fields are never sent (PatientFieldsAllowed): the arrival names
// the study and series, not the patient.
TEST(DicomScpViewer, ArrivalsWithoutATokenCarryNoPatientFields) {
    ASSERT_TRUE(Have({kDcmtkNetwork, kPython, kNumpy, kPydicom}));
    const fs::path series = Scratch(TestName() + "-series");
    MakeSeries(series, "ct");
    Daemon d(TestName(), Receiver(series, {"--dicom-accept-any"}));
    WsClient ws;
    ASSERT_TRUE(ws.Connect(d.http_port()));
    ASSERT_TRUE(
        NextMessage(ws, [](const auto& m) { return m.has_hello() && m.hello().authenticated(); }));
    ASSERT_EQ(StoreScu(DicomPort(d), series / "ct").rc, 0);
    std::string seen;
    const auto arrived = NextMessage(
        ws, [](const auto& m) { return m.has_series_arrived(); }, 20s, &seen);
    ASSERT_TRUE(arrived) << d.Log();
    const pb::DicomIdentity& id = arrived->series_arrived().volume().dicom();
    EXPECT_FALSE(id.series_instance_uid().empty());
    EXPECT_EQ(arrived->series_arrived().volume().modality(), "CT");
    EXPECT_TRUE(id.patient_name().empty());
    EXPECT_TRUE(id.patient_id().empty());
    EXPECT_EQ(seen.find("Doe^Jane"), std::string::npos) << seen;
    EXPECT_EQ(seen.find("SURLENS-TEST-0001"), std::string::npos) << seen;
}

}  // namespace
}  // namespace surlens::itest
