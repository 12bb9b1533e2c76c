// A real PACS for the integration tests: Debian's Orthanc 1.10 (and its DICOMweb plugin), started
// by a test with a temporary configuration on fixed loopback ports. Orthanc listens on every
// interface and has no bind option, so a test that starts it first runs itself again inside a
// private network namespace (`unshare -n`, only loopback up) where Orthanc, the daemon under test
// and the checks all run: see InsidePrivateNetwork.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace surlens::itest {

namespace fs = std::filesystem;

// Call first in a test that starts Orthanc. Outside the namespace it runs the current test again
// inside one (a private network with loopback up), reports that run's result as this test's, and
// returns false: the caller returns at once. Inside (the re-executed run) it returns true.
// `scratch`: a folder name for the inner run's output.
bool InsidePrivateNetwork(const std::string& scratch);

struct OrthancOptions {
    int http_port = 18042;  // free: the namespace is private
    int dicom_port = 14242;
    std::string aet = "ORTHANC";
    // The modality Orthanc knows as "surlens": C-MOVE destination and target of its pushes.
    std::string surlens_aet = "SURLENS";
    int surlens_port = 11112;
    bool dicomweb = true;  // load the DICOMweb plugin (root /dicom-web/)
    std::string user = "surlens";
    std::string password = "pa:ss w0rd";  // a ':' and a space, as HTTP basic allows
};

class Orthanc {
  public:
    // Writes the configuration under `dir` and starts Orthanc (a test failure when it does not
    // answer within 15 s).
    explicit Orthanc(const fs::path& dir, OrthancOptions options = {});
    ~Orthanc();  // SIGKILL
    Orthanc(const Orthanc&) = delete;
    Orthanc& operator=(const Orthanc&) = delete;

    void Start();  // again, after Kill (same storage)
    void Signal(int sig);
    void Kill();

    const OrthancOptions& options() const { return options_; }
    int http_port() const { return options_.http_port; }
    // The REST API's Authorization header ("Basic ...").
    std::string Authorization() const;
    std::map<std::string, std::string> Auth() const { return {{"Authorization", Authorization()}}; }
    // The DICOMweb root, http://127.0.0.1:PORT/dicom-web.
    std::string DicomWebUrl() const;
    std::string Log() const;

    // POST /instances of every .dcm file of `folder`; returns the Orthanc ids of their studies
    // (each once). Test failures on a refused upload.
    std::vector<std::string> UploadFolder(const fs::path& folder, int* uploaded = nullptr);
    // Orthanc's id of a study or series, by its DICOM UID ("" and a test failure when unknown).
    std::string Lookup(const std::string& uid);
    // C-STORE of an Orthanc resource (study or series id) to "surlens", synchronous. True on 200.
    bool PushToSurlens(const std::string& resource_id, std::string* answer = nullptr);

  private:
    fs::path dir_;
    OrthancOptions options_;
    pid_t pid_ = -1;
};

}  // namespace surlens::itest
