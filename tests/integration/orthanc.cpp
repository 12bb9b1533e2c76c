#include "tests/integration/orthanc.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "renderer/io/base64.h"
#include "tests/integration/harness.h"
#include "tests/prerequisites.h"

namespace surlens::itest {

using namespace std::chrono_literals;

namespace {

constexpr const char* kOrthancBin = "/usr/sbin/Orthanc";
constexpr const char* kDicomWebPlugin = "/usr/share/orthanc/plugins/libOrthancDicomWeb.so";
constexpr const char* kNetnsVariable = "SURLENS_ITEST_NETNS";

std::string Quote(const std::string& s) { return "'" + s + "'"; }

}  // namespace

bool InsidePrivateNetwork(const std::string& scratch) {
    if (std::getenv(kNetnsVariable)) return true;
    const auto have = test::Have({test::kUnshare, test::kIproute, test::kOrthanc});
    if (!have) {
        ADD_FAILURE() << have.message();
        return false;
    }
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    const std::string filter = std::string(info->test_suite_name()) + "." + info->name();
    const fs::path out = Scratch(scratch + "_outer") / "inner.txt";
    const std::string self = fs::read_symlink("/proc/self/exe").string();
    const std::string cmd = std::string(kNetnsVariable) +
                            "=1 /usr/bin/unshare -n /bin/sh -c "
                            "'/usr/sbin/ip link set lo up && exec \"$0\" "
                            "--gtest_also_run_disabled_tests --gtest_filter=\"$1\"' " +
                            Quote(self) + " " + Quote(filter) + " >" + Quote(out.string()) +
                            " 2>&1";
    const int rc = std::system(cmd.c_str());
    const std::string log = ReadFile(out);
    std::cout << log;
    EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0)
        << "the test failed inside the network namespace (unshare -n needs root or user "
           "namespaces):\n"
        << log;
    if (log.find("[  PASSED  ] 1 test") == std::string::npos) {
        ADD_FAILURE() << "the inner run did not pass exactly one test:\n" << log;
    }
    return false;
}

Orthanc::Orthanc(const fs::path& dir, OrthancOptions options)
    : dir_(dir), options_(std::move(options)) {
    fs::create_directories(dir_ / "db");
    // JSON by hand: the harness is linked into tests that carry Boost.JSON's one compiled copy.
    auto q = [](const std::string& v) { return "\"" + v + "\""; };
    const std::string db = q((dir_ / "db").string());
    std::ostringstream c;
    c << "{\"Name\": \"SurLensTest\", \"StorageDirectory\": " << db
      << ", \"IndexDirectory\": " << db << ", \"Plugins\": ["
      << (options_.dicomweb ? q(kDicomWebPlugin) : "") << "], \"HttpPort\": " << options_.http_port
      << ", \"RemoteAccessAllowed\": false, \"AuthenticationEnabled\": true, "
      << "\"RegisteredUsers\": {" << q(options_.user) << ": " << q(options_.password) << "}, "
      << "\"DicomAet\": " << q(options_.aet) << ", \"DicomPort\": " << options_.dicom_port
      << ", \"DicomCheckCalledAet\": true, \"DicomModalities\": {\"surlens\": ["
      << q(options_.surlens_aet) << ", \"127.0.0.1\", " << options_.surlens_port << "]}, "
      << (options_.dicomweb ? "\"DicomWeb\": {\"Enable\": true, \"Root\": \"/dicom-web/\"}, " : "")
      << "\"SaveJobs\": false}\n";
    std::ofstream(dir_ / "orthanc.json") << c.str();
    Start();
}

Orthanc::~Orthanc() { Kill(); }

void Orthanc::Start() {
    pid_ = fork();
    if (pid_ == 0) {
        const std::string log = (dir_ / "orthanc.log").string();
        std::freopen(log.c_str(), "a", stdout);
        std::freopen(log.c_str(), "a", stderr);
        setenv("TCP_NODELAY", "1", 1);  // DCMTK's Nagle (docs/PACS.md)
        execl(kOrthancBin, kOrthancBin, (dir_ / "orthanc.json").c_str(), nullptr);
        _exit(127);
    }
    for (int i = 0; i < 300; ++i) {
        auto r = HttpRequest(options_.http_port, "/system", "GET", Auth());
        if (r && r->status == 200) return;
        std::this_thread::sleep_for(50ms);
    }
    ADD_FAILURE() << "Orthanc did not answer within 15 s:\n" << Log();
}

void Orthanc::Signal(int sig) {
    if (pid_ > 0) ::kill(pid_, sig);
}

void Orthanc::Kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
}

std::string Orthanc::Authorization() const {
    return "Basic " + io::Base64Encode(options_.user + ":" + options_.password);
}

std::string Orthanc::DicomWebUrl() const {
    return "http://127.0.0.1:" + std::to_string(options_.http_port) + "/dicom-web";
}

std::string Orthanc::Log() const { return ReadFile(dir_ / "orthanc.log"); }

std::vector<std::string> Orthanc::UploadFolder(const fs::path& folder, int* uploaded) {
    std::vector<std::string> studies;
    std::set<std::string> seen;
    int n = 0;
    for (const auto& e : fs::directory_iterator(folder)) {
        if (e.path().extension() != ".dcm") continue;
        auto h = Auth();
        h["Content-Type"] = "application/dicom";
        auto r = HttpPost(options_.http_port, "/instances", ReadFile(e.path()), h);
        EXPECT_TRUE(r && r->status == 200)
            << "upload of " << e.path() << " failed: " << (r ? r->body : "no answer");
        if (!r || r->status != 200) continue;
        ++n;
        std::smatch m;
        if (std::regex_search(r->body, m, std::regex("\"ParentStudy\"\\s*:\\s*\"([^\"]+)\""))) {
            if (seen.insert(m[1]).second) studies.push_back(m[1]);
        }
    }
    if (uploaded) *uploaded = n;
    return studies;
}

std::string Orthanc::Lookup(const std::string& uid) {
    auto r = HttpPost(options_.http_port, "/tools/lookup", uid, Auth());
    EXPECT_TRUE(r && r->status == 200) << (r ? r->body : "no answer");
    if (!r || r->status != 200) return {};
    // An array of one object: [{"ID": "...", "Path": ..., "Type": ...}].
    const std::regex id("\"ID\"\\s*:\\s*\"([^\"]+)\"");
    std::vector<std::string> found;
    for (std::sregex_iterator it(r->body.begin(), r->body.end(), id), end; it != end; ++it) {
        found.push_back((*it)[1]);
    }
    EXPECT_EQ(found.size(), 1u) << r->body;
    return found.size() == 1 ? found[0] : std::string();
}

bool Orthanc::PushToSurlens(const std::string& resource_id, std::string* answer) {
    auto r = HttpPost(options_.http_port, "/modalities/surlens/store",
                      "{\"Resources\": [\"" + resource_id + "\"], \"Synchronous\": true}", Auth());
    if (answer) *answer = r ? r->body : "no answer";
    return r && r->status == 200;
}

}  // namespace surlens::itest
