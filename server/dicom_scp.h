// SurLens as a DICOM storage node: a C-ECHO and C-STORE SCP (DCMTK's DcmThreadSCP workers under a
// DcmBaseSCPPool, one thread per association, at most --dicom-max-associations at once).
//
// - Listens on the daemon's --host only (DCMTK itself would bind every interface: the listening
//   socket is made here and handed to DCMTK), TCP_NODELAY on every association (DCMTK leaves
//   Nagle's algorithm on, which costs ~40 ms per instance).
// - Association admission: the called AE title must be ours; the calling AE title must be in the
//   peers file (and the connection come from that peer's host) unless --dicom-accept-any.
//   Refused with the standard A-ASSOCIATE-RJ reasons; too many associations: "local limit
//   exceeded".
// - Each C-STORE data set is received straight into a file in <state>/tmp, checked and renamed
//   into the archive (DicomArchive). Answers: 0000 stored (also for a duplicate), A700 out of
//   resources (quota, disk), A900 the data set does not match the request, C000 cannot understand
//   (not DICOM, UIDs missing or malformed, pixel data too short), always with an ErrorComment. An
//   instance larger than --dicom-max-instance-bytes is cut off mid-transfer (the association is
//   closed: DIMSE has no answer before the data set ends).
// - A series becomes a volume once every association that sent to it has ended with a release
//   and no instance arrived for --dicom-quiet-s; an instance arriving later assembles it again (a
//   new volume id, since the content changed). A series whose last association was aborted, or
//   had one of its instances refused, stays in the archive unassembled until a sender completes
//   it (an association that sends to it again and ends with a release, nothing refused).
// Logs carry AE titles, addresses, counts and volume ids; never patient data or UIDs.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "server/dicom_archive.h"
#include "server/metrics.h"

namespace surlens::server {

// One line of the peers file: "AE_TITLE HOST PORT".
struct DicomPeer {
    std::string ae_title;
    std::string host;
    int port = 0;
};

// Reads a peers file: one peer per line, "AE_TITLE HOST PORT" separated by spaces or tabs;
// blank lines and lines starting with '#' are ignored. AE titles: 1 to 16 characters, no spaces
// or backslashes; listed once each. Throws std::runtime_error naming the file and line.
std::vector<DicomPeer> ReadDicomPeers(const std::filesystem::path& file);

// True for a valid AE title (1..16 printable ASCII characters, no backslash, not all spaces).
bool IsAeTitle(const std::string& ae);

struct DicomScpOptions {
    std::string host = "127.0.0.1";
    int port = 0;  // 0: a free port
    std::string ae_title = "SURLENS";
    std::vector<DicomPeer> peers;
    bool accept_any = false;
    double quiet_s = 3;
    int max_associations = 8;
    std::uint64_t max_instance_bytes = 1ull << 30;
    std::uint32_t max_pdu = 131072;
    int dimse_timeout_s = 60;  // an association idle this long is closed
    int acse_timeout_s = 10;   // for the association request and release
};

class DicomScp {
  public:
    // `on_volume` (optional) runs after a series was assembled (on the assembler thread).
    DicomScp(DicomScpOptions options, DicomArchive& archive, Metrics& metrics,
             std::function<void(const VolumeEntry&)> on_volume = {});
    ~DicomScp();  // Stop()
    DicomScp(const DicomScp&) = delete;
    DicomScp& operator=(const DicomScp&) = delete;

    // Binds and starts listening; throws std::runtime_error with a sentence for the operator.
    void Start();
    int Port() const;
    // Stops accepting, waits at most `wait` for running associations and the assembly in
    // progress. False when associations were still running at the deadline.
    bool Stop(std::chrono::milliseconds wait = std::chrono::seconds(5));

    // Series received and not (yet) assembled: waiting for the quiet period, or incomplete.
    std::size_t PendingSeries() const;

    struct Impl;

  private:
    std::unique_ptr<Impl> impl_;
};

}  // namespace surlens::server
