#include "server/dicom_scp.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcdict.h"
#include "dcmtk/dcmdata/dcuid.h"
#include "dcmtk/dcmnet/assoc.h"
#include "dcmtk/dcmnet/dcmtrans.h"
#include "dcmtk/dcmnet/diutil.h"
#include "dcmtk/dcmnet/dul.h"
#include "dcmtk/dcmnet/scppool.h"
#include "dcmtk/dcmnet/scpthrd.h"
#include "dcmtk/oflog/oflog.h"
#include "renderer/error.h"

namespace surlens::server {

namespace fs = std::filesystem;
using SteadyClock = std::chrono::steady_clock;
using SeriesKey = std::pair<std::string, std::string>;  // study, series

namespace {

std::string TrimAe(const OFString& s) {
    std::string a = s.c_str();
    while (!a.empty() && a.back() == ' ') a.pop_back();
    std::size_t b = 0;
    while (b < a.size() && a[b] == ' ') ++b;
    return a.substr(b);
}

std::string NormalIp(std::string ip) {
    if (ip.rfind("::ffff:", 0) == 0 && ip.find('.') != std::string::npos) ip = ip.substr(7);
    return ip;
}

// Every address `host` resolves to, numeric.
std::vector<std::string> Resolve(const std::string& host) {
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    addrinfo* res = nullptr;
    std::vector<std::string> out;
    if (getaddrinfo(host.c_str(), nullptr, &hints, &res) != 0) return out;
    for (addrinfo* a = res; a; a = a->ai_next) {
        char buf[NI_MAXHOST];
        if (getnameinfo(a->ai_addr, a->ai_addrlen, buf, sizeof buf, nullptr, 0, NI_NUMERICHOST) ==
            0) {
            out.push_back(NormalIp(buf));
        }
    }
    freeaddrinfo(res);
    return out;
}

// A listening TCP socket on host:port; returns the fd and sets *bound to the port.
int ListenOn(const std::string& host, int port, int* bound) {
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    addrinfo* res = nullptr;
    const int rc = getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res);
    if (rc != 0) {
        throw std::runtime_error("--host: cannot resolve '" + host + "' for the DICOM port (" +
                                 gai_strerror(rc) + ").");
    }
    int fd = -1;
    std::string why;
    for (addrinfo* a = res; a && fd < 0; a = a->ai_next) {
        fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
        if (fd < 0) continue;
        const int one = 1;
        ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
        if (::bind(fd, a->ai_addr, a->ai_addrlen) != 0 || ::listen(fd, 64) != 0) {
            why = std::strerror(errno);
            ::close(fd);
            fd = -1;
        }
    }
    freeaddrinfo(res);
    if (fd < 0) {
        throw std::runtime_error("DICOM: cannot listen on " + host + ":" + std::to_string(port) +
                                 " (" + why + "); pick another port with --dicom-port.");
    }
    sockaddr_storage ss{};
    socklen_t len = sizeof ss;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&ss), &len);
    *bound = ss.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port)
                                      : ntohs(reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
    return fd;
}

// DcmTransportConnection::getSocket is protected; a using-declaration in a derived class names
// it publicly, and the member pointer then applies to any connection.
struct SocketOf : DcmTransportConnection {
    using DcmTransportConnection::getSocket;
};
int Socket(DcmTransportConnection* t) { return (t->*(&SocketOf::getSocket))(); }

struct Pending {
    SteadyClock::time_point last{};
    int open = 0;           // associations sending to it now
    bool complete = false;  // the last association that sent to it ended with a release
    bool dirty = false;     // instances stored since the last assembly
};

}  // namespace

struct DicomScp::Impl {
    DicomScpOptions o;
    DicomArchive& archive;
    Metrics& metrics;
    std::function<void(const VolumeEntry&)> on_volume;
    std::map<std::string, std::vector<std::string>> peer_ips;  // AE title -> allowed addresses

    int port = 0, listen_fd = -1;
    T_ASC_Network* net = nullptr;
    std::unique_ptr<DcmBaseSCPPool> pool;
    std::thread listener, assembler;
    std::atomic<bool> stop{false};
    bool started = false, stopped = false;

    mutable std::mutex mutex;  // pending, assembler_stop
    std::condition_variable cv;
    std::map<SeriesKey, Pending> pending;
    bool assembler_stop = false;

    Impl(DicomScpOptions opts, DicomArchive& a, Metrics& m,
         std::function<void(const VolumeEntry&)> cb)
        : o(std::move(opts)), archive(a), metrics(m), on_volume(std::move(cb)) {}

    void Log(const std::string& line) const {
        std::cerr << "surlens-server: dicom: " + line + "\n";
    }

    void SeriesOpened(const SeriesKey& k) {
        std::lock_guard<std::mutex> lock(mutex);
        ++pending[k].open;
    }
    void InstanceStored(const SeriesKey& k) {
        std::lock_guard<std::mutex> lock(mutex);
        Pending& p = pending[k];
        p.last = SteadyClock::now();
        p.dirty = true;
    }
    void AssociationEnded(const std::set<SeriesKey>& touched, const std::set<SeriesKey>& incomplete,
                          bool released) {
        std::lock_guard<std::mutex> lock(mutex);
        for (const auto& k : touched) {
            Pending& p = pending[k];
            if (p.open > 0) --p.open;
            p.complete = released && !incomplete.count(k);
            p.last = SteadyClock::now();
        }
        cv.notify_all();
    }

    void AssembleLoop() {
        const auto quiet = std::chrono::duration_cast<SteadyClock::duration>(
            std::chrono::duration<double>(o.quiet_s));
        std::unique_lock<std::mutex> lock(mutex);
        while (!assembler_stop) {
            cv.wait_for(lock, std::chrono::milliseconds(100));
            if (assembler_stop) break;
            const auto now = SteadyClock::now();
            for (auto it = pending.begin(); it != pending.end();) {
                Pending& p = it->second;
                if (p.open == 0 && !p.dirty && p.complete) {
                    it = pending.erase(it);  // assembled, nothing new since
                    continue;
                }
                if (p.open > 0 || !p.dirty || !p.complete || now - p.last < quiet) {
                    ++it;
                    continue;
                }
                p.dirty = false;
                const SeriesKey key = it->first;
                lock.unlock();
                Assemble(key);
                lock.lock();
                break;  // the map may have changed; look again on the next tick
            }
        }
    }

    void Assemble(const SeriesKey& key) {
        try {
            const auto t0 = SteadyClock::now();
            auto e = archive.AssembleSeries(key.first, key.second);
            metrics.DicomSeriesAssembled();
            const auto& h = e->header;
            std::ostringstream m;
            m << "series assembled into volume " << e->id << " " << h.dims[0] << "x" << h.dims[1]
              << "x" << h.dims[2] << " in "
              << std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count()
              << " ms";
            Log(m.str());
            if (on_volume) on_volume(*e);
        } catch (const std::exception& x) {
            metrics.DicomRefused("assembly");
            Log(std::string("a received series did not become a volume: ") + x.what());
        }
    }
};

namespace {

// One association: admission checks, C-ECHO (DcmSCP's), C-STORE into the archive.
class StoreScp : public DcmThreadSCP {
  public:
    explicit StoreScp(DicomScp::Impl& impl) : impl_(impl) {}

    OFCondition Serve(T_ASC_Association* assoc) {
        released_ = aborted_ = accepted_ = cut_ = false;
        touched_.clear();
        incomplete_.clear();
        instances_ = refused_ = 0;
        bytes_ = 0;
        calling_.clear();
        peer_.clear();
        fd_ = -1;
        if (assoc && assoc->DULassociation) {
            if (DcmTransportConnection* t = DUL_getTransportConnection(assoc->DULassociation)) {
                fd_ = Socket(t);
                const int one = 1;
                ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
            }
        }
        const auto t0 = SteadyClock::now();
        const OFCondition c = DcmThreadSCP::run(assoc);
        impl_.AssociationEnded(touched_, incomplete_, released_ && !cut_);
        if (accepted_) {
            std::ostringstream m;
            m << "association from " << calling_ << " (" << peer_ << ") "
              << (released_ && !cut_ ? "released" : "aborted") << " after "
              << std::chrono::duration<double>(SteadyClock::now() - t0).count()
              << " s: " << instances_ << " instances, " << bytes_ << " bytes stored, " << refused_
              << " refused" << (cut_ ? " (an instance over --dicom-max-instance-bytes)" : "");
            impl_.Log(m.str());
        }
        fd_ = -1;
        return c;
    }

  protected:
    OFBool checkCalledAETitleAccepted(const OFString& called) override {
        if (TrimAe(called) == impl_.o.ae_title) return OFTrue;
        Refused("called_ae", "association refused: called AE title is not " + impl_.o.ae_title);
        return OFFalse;
    }

    OFBool checkCallingAETitleAccepted(const OFString& calling_ae) override {
        calling_ = TrimAe(calling_ae);
        peer_ = NormalIp(getPeerIP().c_str());
        if (impl_.o.accept_any) return OFTrue;
        const auto it = impl_.peer_ips.find(calling_);
        if (it == impl_.peer_ips.end()) {
            Refused("calling_ae", "association from " + peer_ + " refused: calling AE title " +
                                      calling_ + " is not in the peers file");
            return OFFalse;
        }
        for (const auto& ip : it->second) {
            if (ip == peer_) return OFTrue;
        }
        Refused("host", "association refused: " + calling_ + " called from " + peer_ +
                            ", not from the host the peers file names");
        return OFFalse;
    }

    void notifyAssociationAcknowledge() override {
        accepted_ = true;
        impl_.metrics.DicomAssociation();
    }
    void notifyReleaseRequest() override { released_ = true; }
    void notifyAbortRequest() override { aborted_ = true; }
    void notifyAssociationRequest(const T_ASC_Parameters&, DcmSCPActionType&) override {}
    void notifyAssociationTermination() override {}
    void notifyDIMSEError(const OFCondition&) override {}

    void notifyRECEIVEProgress(const unsigned long byteCount) override {
        if (!cut_ && byteCount > impl_.o.max_instance_bytes && fd_ >= 0) {
            cut_ = true;
            ::shutdown(fd_, SHUT_RDWR);  // DIMSE has no answer before the data set ends
        }
    }

    OFCondition handleIncomingCommand(T_DIMSE_Message* msg,
                                      const DcmPresentationContextInfo& info) override {
        if (msg->CommandField != DIMSE_C_STORE_RQ) {
            return DcmThreadSCP::handleIncomingCommand(msg, info);
        }
        T_DIMSE_C_StoreRQ& rq = msg->msg.CStoreRQ;
        const fs::path tmp = impl_.archive.NewTempPath();
        const OFCondition c = receiveSTORERequest(rq, info.presentationContextID, tmp.c_str());
        if (c.bad() || cut_) {
            // A transfer error, or an instance over --dicom-max-instance-bytes (the connection
            // is shut: the sender sees the association end).
            std::error_code ec;
            fs::remove(tmp, ec);
            if (cut_) {
                ++refused_;
                impl_.metrics.DicomRefused("too_large");
                return DIMSE_RECEIVEFAILED;
            }
            return c;
        }
        DicomInstanceIds expect;
        expect.sop = rq.AffectedSOPInstanceUID;
        expect.sop_class = rq.AffectedSOPClassUID;
        const auto r = impl_.archive.StoreFile(tmp, expect);
        Uint16 status = STATUS_Success;
        const char* reason = nullptr;
        switch (r.status) {
            case DicomArchive::StoreStatus::kStored:
            case DicomArchive::StoreStatus::kDuplicate:
                break;
            case DicomArchive::StoreStatus::kInvalid:
                status = STATUS_STORE_Error_CannotUnderstand;
                reason = "invalid";
                break;
            case DicomArchive::StoreStatus::kMismatch:
                status = STATUS_STORE_Error_DataSetDoesNotMatchSOPClass;
                reason = "mismatch";
                break;
            case DicomArchive::StoreStatus::kQuota:
                status = STATUS_STORE_Refused_OutOfResources;
                reason = "quota";
                break;
            case DicomArchive::StoreStatus::kIoError:
                status = STATUS_STORE_Refused_OutOfResources;
                reason = "io";
                break;
        }
        std::unique_ptr<DcmDataset> detail;
        if (r.ok()) {
            const SeriesKey key{r.ids.study, r.ids.series};
            if (touched_.insert(key).second) impl_.SeriesOpened(key);
            impl_.InstanceStored(key);
            if (r.status == DicomArchive::StoreStatus::kStored) {
                ++instances_;
                bytes_ += r.bytes;
                impl_.metrics.DicomInstance(r.bytes);
            }
        } else {
            if (refused_++ < 10) impl_.Log("instance from " + calling_ + " refused: " + r.message);
            // A refused instance of a known series leaves that series incomplete.
            if (IsDicomUid(r.ids.study) && IsDicomUid(r.ids.series)) {
                const SeriesKey key{r.ids.study, r.ids.series};
                incomplete_.insert(key);
                if (touched_.insert(key).second) impl_.SeriesOpened(key);
            }
            impl_.metrics.DicomRefused(reason);
            detail = std::make_unique<DcmDataset>();
            // ErrorComment is LO: 64 characters at most.
            detail->putAndInsertString(DCM_ErrorComment, r.message.substr(0, 64).c_str());
        }
        return sendSTOREResponse(info.presentationContextID, rq.MessageID, rq.AffectedSOPClassUID,
                                 rq.AffectedSOPInstanceUID, status, detail.get());
    }

  private:
    void Refused(const char* metric, const std::string& line) {
        impl_.metrics.DicomRefused(metric);
        impl_.Log(line);
    }

    DicomScp::Impl& impl_;
    int fd_ = -1;
    bool released_ = false, aborted_ = false, accepted_ = false, cut_ = false;
    std::set<SeriesKey> touched_, incomplete_;  // series sent to; those with refused instances
    std::uint64_t instances_ = 0, refused_ = 0, bytes_ = 0;
    std::string calling_, peer_;
};

// DcmBaseSCPPool with its own listening loop: on the socket bound to --host (DCMTK's own
// listen() binds every interface) and stoppable within a second.
class Pool : public DcmBaseSCPPool {
  public:
    explicit Pool(DicomScp::Impl& impl) : impl_(impl) {}

    // Accepts on `listen_fd` and hands each connection to DCMTK as an "external" socket, the way
    // storescp's inetd mode does, but only once its whole A-ASSOCIATE-RQ PDU has arrived: DCMTK
    // reads the request on this thread, so a peer that connects and sends nothing (or half a
    // PDU) would otherwise hold up every other sender for the ACSE timeout. Connections wait
    // here, polled with SO_RCVLOWAT set to the bytes still missing, for at most the ACSE
    // timeout; at most kMaxWaiting at once (a new one pushes out the oldest). Stop is seen
    // within a fifth of a second.
    void Loop(T_ASC_Network* net, int listen_fd) {
        DcmSharedSCPConfig shared(getConfig());
        const auto acse = std::chrono::seconds(impl_.o.acse_timeout_s);
        std::vector<Waiting> waiting;
        std::vector<pollfd> polled;
        while (!impl_.stop) {
            polled.assign(1, pollfd{listen_fd, POLLIN, 0});
            for (const auto& w : waiting) polled.push_back(pollfd{w.fd, POLLIN | POLLRDHUP, 0});
            const int n = ::poll(polled.data(), polled.size(), 200);
            const auto now = SteadyClock::now();
            std::vector<Waiting> still;
            std::vector<int> ready;
            for (std::size_t i = 0; i < waiting.size(); ++i) {
                Waiting w = waiting[i];
                const short ev = n > 0 ? polled[i + 1].revents : 0;
                Peek k = ev ? PeekRequest(w.fd) : Peek::kWait;
                // Hung up or failed with the request still incomplete.
                if (k == Peek::kWait && (ev & (POLLRDHUP | POLLHUP | POLLERR))) k = Peek::kBad;
                if (k == Peek::kReady) {
                    ready.push_back(w.fd);
                } else if (k == Peek::kBad || now - w.since > acse) {
                    impl_.metrics.DicomRefused(k == Peek::kBad ? "protocol" : "timeout");
                    ::close(w.fd);
                } else {
                    still.push_back(w);
                }
            }
            waiting.swap(still);
            if (n > 0 && (polled[0].revents & POLLIN)) {
                const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC);
                if (fd >= 0) {
                    const int one = 1, header = kPduHeader;
                    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
                    ::setsockopt(fd, SOL_SOCKET, SO_RCVLOWAT, &header, sizeof header);
                    if (waiting.size() >= kMaxWaiting) {
                        impl_.metrics.DicomRefused("timeout");
                        ::close(waiting.front().fd);
                        waiting.erase(waiting.begin());
                    }
                    waiting.push_back(Waiting{fd, now});
                }
            }
            for (const int fd : ready) Receive(net, fd, shared);
        }
        for (const auto& w : waiting) ::close(w.fd);
    }

  private:
    static constexpr int kPduHeader = 6;  // PDU type, reserved, 32-bit big-endian length
    static constexpr std::uint32_t kMaxRequestPdu = 65536;  // an A-ASSOCIATE-RQ is a few KB
    static constexpr std::size_t kMaxWaiting = 64;
    struct Waiting {
        int fd;
        SteadyClock::time_point since;
    };
    enum class Peek { kWait, kReady, kBad };

    // Whether the whole A-ASSOCIATE-RQ PDU is in the socket's receive buffer; while not, sets
    // SO_RCVLOWAT to what it needs so that poll wakes up only when it has come.
    static Peek PeekRequest(int fd) {
        unsigned char h[kPduHeader];
        const ssize_t got = ::recv(fd, h, sizeof h, MSG_PEEK | MSG_DONTWAIT);
        if (got == 0) return Peek::kBad;  // closed before asking
        if (got < 0) return errno == EAGAIN || errno == EWOULDBLOCK ? Peek::kWait : Peek::kBad;
        if (h[0] != 0x01) return Peek::kReady;  // not a request: DCMTK answers it (or aborts)
        if (got < kPduHeader) return Peek::kWait;
        const std::uint32_t len = (std::uint32_t{h[2]} << 24) | (std::uint32_t{h[3]} << 16) |
                                  (std::uint32_t{h[4]} << 8) | std::uint32_t{h[5]};
        if (len > kMaxRequestPdu) return Peek::kBad;
        const int want = kPduHeader + static_cast<int>(len);
        int avail = 0;
        if (::ioctl(fd, FIONREAD, &avail) != 0) return Peek::kBad;
        if (avail >= want) {
            const int one = 1;
            ::setsockopt(fd, SOL_SOCKET, SO_RCVLOWAT, &one, sizeof one);
            return Peek::kReady;
        }
        ::setsockopt(fd, SOL_SOCKET, SO_RCVLOWAT, &want, sizeof want);
        return Peek::kWait;
    }

    // The association request is all there: DCMTK parses it at once, then a worker runs it.
    void Receive(T_ASC_Network* net, int fd, const DcmSharedSCPConfig& shared) {
        T_ASC_Association* assoc = nullptr;
        dcmExternalSocketHandle.set(fd);
        OFCondition c =
            ASC_receiveAssociation(net, &assoc, getConfig().getMaxReceivePDULength(), nullptr,
                                   nullptr, OFFalse, DUL_NOBLOCK, impl_.o.acse_timeout_s);
        dcmExternalSocketHandle.set(-1);
        if (!assoc) {
            ::close(fd);
            return;
        }
        if (c.bad()) {
            dropAndDestroyAssociation(assoc);
            return;
        }
        c = runAssociation(assoc, shared);
        if (c.bad()) {
            const bool busy = c == NET_EC_SCPBusy;
            impl_.metrics.DicomRefused(busy ? "busy" : "internal");
            impl_.Log(busy ? "association refused: --dicom-max-associations (" +
                                 std::to_string(impl_.o.max_associations) + ") already running"
                           : std::string("association refused: ") + c.text());
            rejectAssociation(assoc, busy ? ASC_REASON_SP_PRES_LOCALLIMITEXCEEDED
                                          : ASC_REASON_SP_PRES_TEMPORARYCONGESTION);
            dropAndDestroyAssociation(assoc);
        }
    }

  protected:
    class Worker : public DcmBaseSCPPool::DcmBaseSCPWorker, public StoreScp {
      public:
        Worker(Pool& pool, DicomScp::Impl& impl) : DcmBaseSCPWorker(pool), StoreScp(impl) {}
        OFCondition setSharedConfig(const DcmSharedSCPConfig& config) override {
            return StoreScp::setSharedConfig(config);
        }
        OFBool busy() override { return StoreScp::isConnected(); }

      protected:
        OFCondition workerListen(T_ASC_Association* const assoc) override { return Serve(assoc); }
    };

    DcmBaseSCPWorker* createSCPWorker() override { return new Worker(*this, impl_); }

  private:
    DicomScp::Impl& impl_;
};

}  // namespace

bool IsAeTitle(const std::string& ae) {
    if (ae.empty() || ae.size() > 16) return false;
    bool content = false;
    for (char c : ae) {
        if (c < 0x20 || c > 0x7e || c == '\\') return false;
        if (c != ' ') content = true;
    }
    return content;
}

std::vector<DicomPeer> ReadDicomPeers(const fs::path& file) {
    std::ifstream in(file);
    if (!in) throw std::runtime_error("--dicom-peers: cannot read " + file.string() + ".");
    std::vector<DicomPeer> peers;
    std::set<std::string> seen;
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
        const std::string where = "--dicom-peers: " + file.string() + " line " + std::to_string(n);
        std::istringstream words(line);
        DicomPeer p;
        std::string port, extra;
        if (!(words >> p.ae_title) || p.ae_title[0] == '#') continue;
        if (!(words >> p.host >> port) || (words >> extra && extra[0] != '#')) {
            throw std::runtime_error(where + ": expected 'AE_TITLE HOST PORT'.");
        }
        if (!IsAeTitle(p.ae_title)) {
            throw std::runtime_error(where + ": '" + p.ae_title +
                                     "' is not an AE title (1 to 16 characters, no backslash).");
        }
        try {
            std::size_t used = 0;
            p.port = std::stoi(port, &used);
            if (used != port.size() || p.port < 1 || p.port > 65535) throw std::out_of_range("");
        } catch (const std::exception&) {
            throw std::runtime_error(where + ": '" + port + "' is not a port (1..65535).");
        }
        if (!seen.insert(p.ae_title).second) {
            throw std::runtime_error(where + ": " + p.ae_title + " is listed twice.");
        }
        peers.push_back(p);
    }
    return peers;
}

DicomScp::DicomScp(DicomScpOptions options, DicomArchive& archive, Metrics& metrics,
                   std::function<void(const VolumeEntry&)> on_volume)
    : impl_(std::make_unique<Impl>(std::move(options), archive, metrics, std::move(on_volume))) {}

DicomScp::~DicomScp() { Stop(); }

int DicomScp::Port() const { return impl_->port; }

void DicomScp::Start() {
    Impl& im = *impl_;
    if (!IsAeTitle(im.o.ae_title)) {
        throw std::runtime_error("--ae-title: '" + im.o.ae_title +
                                 "' is not an AE title (1 to 16 characters, no backslash).");
    }
    if (!dcmDataDict.isDictionaryLoaded()) {
        throw std::runtime_error(
            "DICOM: DCMTK's data dictionary is not loaded (install the dcmtk package or set "
            "DCMDICTPATH).");
    }
    // DCMTK's own log lines would go to stderr unfiltered; ours say what happened.
    OFLog::getLogger("dcmtk").setLogLevel(OFLogger::OFF_LOG_LEVEL);
    for (const auto& p : im.o.peers) {
        auto ips = Resolve(p.host);
        if (ips.empty()) {
            std::cerr << "surlens-server: warning: --dicom-peers: " << p.ae_title << "'s host '"
                      << p.host << "' does not resolve; it cannot send until it does.\n";
        }
        im.peer_ips[p.ae_title] = std::move(ips);
    }

    auto pool = std::make_unique<Pool>(im);
    DcmSCPConfig& cfg = pool->getConfig();
    cfg.setAETitle(im.o.ae_title.c_str());
    cfg.setMaxReceivePDULength(im.o.max_pdu);
    cfg.setConnectionBlockingMode(DUL_NOBLOCK);
    cfg.setConnectionTimeout(1);
    cfg.setDIMSEBlockingMode(DIMSE_NONBLOCKING);
    cfg.setDIMSETimeout(static_cast<Uint32>(im.o.dimse_timeout_s));
    cfg.setACSETimeout(static_cast<Uint32>(im.o.acse_timeout_s));
    cfg.setHostLookupEnabled(OFFalse);
    cfg.setProgressNotificationMode(OFTrue);
    cfg.setRespondWithCalledAETitle(OFFalse);
    OFList<OFString> echo_ts;
    echo_ts.push_back(UID_LittleEndianExplicitTransferSyntax);
    echo_ts.push_back(UID_LittleEndianImplicitTransferSyntax);
    OFList<OFString> store_ts;
    for (const char* ts :
         {UID_LittleEndianExplicitTransferSyntax, UID_LittleEndianImplicitTransferSyntax,
          UID_DeflatedExplicitVRLittleEndianTransferSyntax, UID_BigEndianExplicitTransferSyntax,
          UID_JPEGProcess1TransferSyntax, UID_JPEGProcess2_4TransferSyntax,
          UID_JPEGProcess14TransferSyntax, UID_JPEGProcess14SV1TransferSyntax,
          UID_JPEGLSLosslessTransferSyntax, UID_JPEGLSLossyTransferSyntax,
          UID_RLELosslessTransferSyntax}) {
        store_ts.push_back(ts);
    }
    OFCondition c = cfg.addPresentationContext(UID_VerificationSOPClass, echo_ts);
    // The image storage classes (CT, MR, PET, enhanced multi-frame, secondary capture, ...): an
    // association profile holds at most 128 contexts, fewer than dcmAllStorageSOPClassUIDs.
    for (int i = 0; c.good() && i < numberOfDcmImageSOPClassUIDs; ++i) {
        c = cfg.addPresentationContext(dcmImageSOPClassUIDs[i], store_ts);
    }
    if (c.good()) c = cfg.setAndCheckAssociationProfile("DEFAULT");
    if (c.bad()) {
        throw std::runtime_error(std::string("DICOM: the association profile is invalid (") +
                                 c.text() + ").");
    }
    pool->setMaxThreads(static_cast<Uint16>(im.o.max_associations));

    const int fd = ListenOn(im.o.host, im.o.port, &im.port);
    // With an external socket set, DCMTK makes no listening socket of its own (it would bind
    // every interface): connections are accepted on `fd` and handed over one by one.
    dcmExternalSocketHandle.set(fd);
    c = ASC_initializeNetwork(NET_ACCEPTOR, im.port, im.o.acse_timeout_s, &im.net);
    dcmExternalSocketHandle.set(-1);
    if (c.bad()) {
        ::close(fd);
        throw std::runtime_error(std::string("DICOM: cannot start the network (") + c.text() +
                                 ").");
    }
    Pool* raw = pool.get();
    im.pool = std::move(pool);
    im.started = true;
    im.listen_fd = fd;
    im.listener = std::thread([raw, &im] { raw->Loop(im.net, im.listen_fd); });
    im.assembler = std::thread([&im] { im.AssembleLoop(); });
}

bool DicomScp::Stop(std::chrono::milliseconds wait) {
    Impl& im = *impl_;
    if (!im.started || im.stopped) return true;
    im.stopped = true;
    im.stop = true;
    if (im.listener.joinable()) im.listener.join();
    const auto deadline = SteadyClock::now() + wait;
    bool done = true;
    while (im.pool->numThreads(OFTrue) > 0) {
        if (SteadyClock::now() > deadline) {
            done = false;
            break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    {
        std::lock_guard<std::mutex> lock(im.mutex);
        im.assembler_stop = true;
        im.cv.notify_all();
    }
    if (im.assembler.joinable()) im.assembler.join();
    ::close(im.listen_fd);
    if (done) {
        ASC_dropNetwork(&im.net);
        im.pool.reset();
    } else {
        // Workers still hold the pool: leave it to the process exit.
        (void)im.pool.release();
    }
    return done;
}

std::size_t DicomScp::PendingSeries() const {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    return impl_->pending.size();
}

}  // namespace surlens::server
