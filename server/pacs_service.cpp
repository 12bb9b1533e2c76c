#include "server/pacs_service.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "server/grpc_util.h"
#include "server/pacs_archive.h"
#include "server/pacs_client.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

using Ms = std::chrono::duration<double, std::milli>;

double MsSince(Clock::time_point t0) { return Ms(Clock::now() - t0).count(); }

// DICOM wildcard matching ('*' any run, '?' one character), case-insensitive.
bool WildcardMatch(const std::string& pattern, const std::string& text) {
    std::size_t p = 0, t = 0, star = std::string::npos, mark = 0;
    auto eq = [](char a, char b) {
        return std::tolower(static_cast<unsigned char>(a)) ==
               std::tolower(static_cast<unsigned char>(b));
    };
    while (t < text.size()) {
        if (p < pattern.size() && (pattern[p] == '?' || eq(pattern[p], text[t]))) {
            ++p;
            ++t;
        } else if (p < pattern.size() && pattern[p] == '*') {
            star = p++;
            mark = t;
        } else if (star != std::string::npos) {
            p = star + 1;
            t = ++mark;
        } else {
            return false;
        }
    }
    while (p < pattern.size() && pattern[p] == '*') ++p;
    return p == pattern.size();
}

bool Matches(const std::string& pattern, const std::string& value) {
    return pattern.empty() || WildcardMatch(pattern, value);
}

void StripPatient(pb::StudyRecord* r) {
    r->clear_patient_name();
    r->clear_patient_id();
    r->clear_patient_birth_date();
    r->clear_patient_sex();
    r->clear_accession_number();
}

// One load by UID at a time per series: a second caller waits, then finds it archived.
std::shared_ptr<std::mutex> SeriesLock(const std::string& key) {
    static std::mutex m;
    static std::map<std::string, std::weak_ptr<std::mutex>> locks;
    std::lock_guard<std::mutex> lock(m);
    for (auto it = locks.begin(); it != locks.end();) {
        it = it->second.expired() ? locks.erase(it) : std::next(it);
    }
    auto& w = locks[key];
    auto s = w.lock();
    if (!s) {
        s = std::make_shared<std::mutex>();
        w = s;
    }
    return s;
}

void CheckSource(pb::SearchSource s) {
    if (!pb::SearchSource_IsValid(s)) {
        Fail(ErrorCode::kInvalidArgument, "source: unknown search source.");
    }
}

}  // namespace

bool PatientFieldsAllowed(const Config& config) {
    if (!config.token.empty()) return true;
    const std::string& h = config.host;
    return h == "localhost" || h == "::1" || h.rfind("127.", 0) == 0;
}

pb::SearchStudiesResponse SearchStudies(Core& core, const pb::SearchStudiesRequest& req) {
    CheckSource(req.source());
    const bool allowed = PatientFieldsAllowed(core.config);
    if (!allowed && (!req.patient_name().empty() || !req.patient_id().empty() ||
                     !req.accession_number().empty())) {
        Refuse(grpc::StatusCode::PERMISSION_DENIED,
               "searching by patient needs an authenticated client; the daemon's operator must "
               "give it a --token-file.");
    }
    const pb::SearchSource src =
        req.source() == pb::SEARCH_SOURCE_UNSPECIFIED ? pb::SEARCH_SOURCE_ALL : req.source();
    const int limit = req.limit() <= 0 ? 100 : std::min(req.limit(), 1000);
    pb::SearchStudiesResponse out;
    std::map<std::string, int> index;  // study UID -> position in out
    auto pacs = MakePacsClient(core.config);
    if (src != pb::SEARCH_SOURCE_LOCAL) {
        if (!pacs) {
            if (src == pb::SEARCH_SOURCE_PACS) {
                Refuse(grpc::StatusCode::FAILED_PRECONDITION,
                       "no PACS is configured; the daemon's operator sets --pacs-dicomweb or "
                       "--pacs-dimse.");
            }
        } else {
            try {
                for (auto& r : pacs->SearchStudies(req)) {
                    if (index.count(r.study_instance_uid())) continue;
                    index[r.study_instance_uid()] = out.studies_size();
                    *out.add_studies() = std::move(r);
                }
            } catch (const Error& e) {
                if (src == pb::SEARCH_SOURCE_PACS || e.code() == ErrorCode::kInvalidArgument) throw;
                out.add_warnings(std::string(e.what()) + " Only the local archive was searched.");
            } catch (const ApiError& e) {
                if (src == pb::SEARCH_SOURCE_PACS) throw;
                out.add_warnings(std::string(e.what()) + " Only the local archive was searched.");
            }
        }
    }
    if (src != pb::SEARCH_SOURCE_PACS) {
        const std::string dates_from = req.study_date_from(), dates_to = req.study_date_to();
        struct Local {
            DicomIdentity id;
            std::set<std::string> modalities;
            std::int64_t series = 0, instances = 0;
        };
        std::map<std::string, Local> studies;
        for (const auto& s : ScanArchive(core.config.state_dir)) {
            Local& l = studies[s.identity.study_uid];
            if (l.series == 0) l.id = s.identity;
            ++l.series;
            l.instances += s.files;
            if (!s.modality.empty()) l.modalities.insert(s.modality);
        }
        for (auto& [uid, l] : studies) {
            const DicomIdentity& id = l.id;
            if (!Matches(req.patient_name(), id.patient_name) ||
                !Matches(req.patient_id(), id.patient_id) ||
                !Matches(req.accession_number(), id.accession) ||
                (!dates_from.empty() && id.study_date < dates_from) ||
                (!dates_to.empty() && (id.study_date.empty() || id.study_date > dates_to)) ||
                (!req.modality().empty() && !l.modalities.count(req.modality()))) {
                continue;
            }
            const auto it = index.find(uid);
            if (it != index.end()) {
                out.mutable_studies(it->second)->set_local(true);
                continue;
            }
            if (out.studies_size() >= limit) continue;
            pb::StudyRecord* r = out.add_studies();
            r->set_study_instance_uid(uid);
            r->set_patient_name(id.patient_name);
            r->set_patient_id(id.patient_id);
            r->set_patient_birth_date(id.birth_date);
            r->set_patient_sex(id.sex);
            r->set_study_date(id.study_date);
            r->set_study_description(id.study_description);
            r->set_accession_number(id.accession);
            for (const auto& m : l.modalities) r->add_modalities(m);
            r->set_series(l.series);
            r->set_instances(l.instances);
            r->set_local(true);
            index[uid] = out.studies_size() - 1;
        }
    }
    if (!allowed) {
        for (auto& r : *out.mutable_studies()) StripPatient(&r);
    }
    return out;
}

pb::SearchSeriesResponse SearchSeries(Core& core, const pb::SearchSeriesRequest& req) {
    CheckSource(req.source());
    const std::string& study = req.study_instance_uid();
    if (!ValidDicomUid(study)) {
        Fail(ErrorCode::kInvalidArgument,
             "study_instance_uid: not a DICOM UID (digits and dots, at most 64 characters).");
    }
    const pb::SearchSource src =
        req.source() == pb::SEARCH_SOURCE_UNSPECIFIED ? pb::SEARCH_SOURCE_ALL : req.source();
    pb::SearchSeriesResponse out;
    std::map<std::string, int> index;
    auto pacs = MakePacsClient(core.config);
    if (src != pb::SEARCH_SOURCE_LOCAL) {
        if (!pacs) {
            if (src == pb::SEARCH_SOURCE_PACS) {
                Refuse(grpc::StatusCode::FAILED_PRECONDITION,
                       "no PACS is configured; the daemon's operator sets --pacs-dicomweb or "
                       "--pacs-dimse.");
            }
        } else {
            try {
                for (auto& r : pacs->SearchSeries(study)) {
                    if (index.count(r.series_instance_uid())) continue;
                    index[r.series_instance_uid()] = out.series_size();
                    *out.add_series() = std::move(r);
                }
            } catch (const Error& e) {
                if (src == pb::SEARCH_SOURCE_PACS || e.code() == ErrorCode::kInvalidArgument) throw;
                out.add_warnings(std::string(e.what()) + " Only the local archive was searched.");
            } catch (const ApiError& e) {
                if (src == pb::SEARCH_SOURCE_PACS) throw;
                out.add_warnings(std::string(e.what()) + " Only the local archive was searched.");
            }
        }
    }
    std::map<std::string, std::string> volumes;  // series UID -> volume id
    for (const auto& e : core.store.List()) {
        const DicomIdentity& id = e->header.identity;
        if (id.study_uid == study && !id.series_uid.empty()) volumes.emplace(id.series_uid, e->id);
    }
    for (const auto& s : ScanArchive(core.config.state_dir, study)) {
        const std::string& uid = s.identity.series_uid;
        pb::SeriesRecord* r;
        const auto it = index.find(uid);
        if (it != index.end()) {
            r = out.mutable_series(it->second);
        } else {
            if (src == pb::SEARCH_SOURCE_PACS) continue;
            r = out.add_series();
            r->set_study_instance_uid(study);
            r->set_series_instance_uid(uid);
            r->set_modality(s.modality);
            r->set_series_description(s.identity.series_description);
            r->set_series_number(s.identity.series_number);
            r->set_instances(s.files);
            index[uid] = out.series_size() - 1;
        }
        r->set_local_instances(s.files);
        r->set_local(!r->on_pacs() || s.files >= r->instances());
    }
    for (auto& r : *out.mutable_series()) {
        const auto v = volumes.find(r.series_instance_uid());
        if (v != volumes.end()) r.set_volume_id(v->second);
    }
    std::stable_sort(out.mutable_series()->begin(), out.mutable_series()->end(),
                     [](const pb::SeriesRecord& a, const pb::SeriesRecord& b) {
                         return a.series_number() < b.series_number();
                     });
    return out;
}

std::shared_ptr<const VolumeEntry> LoadRequested(Core& core, const pb::LoadVolumeRequest& req,
                                                 const ProgressFn& progress) {
    if (!req.path().empty() || req.study_uid().empty()) {
        return LoadFromDataRoot(core, req, progress);
    }
    const std::string& study = req.study_uid();
    const std::string& series = req.series_uid();
    if (series.empty()) {
        Fail(ErrorCode::kInvalidArgument,
             "series_uid: name the series to load with study_uid (search the study's series "
             "first).");
    }
    const fs::path dir = ArchiveSeriesDir(core.config.state_dir, study, series);  // validates
    if (req.frame() < 0) {
        Fail(ErrorCode::kInvalidArgument,
             "frame: must be 0 or more (got " + std::to_string(req.frame()) + ").");
    }
    const auto lock_holder = SeriesLock(study + "/" + series);
    std::lock_guard<std::mutex> lock(*lock_holder);

    const auto t0 = Clock::now();
    double query_ms = 0, retrieve_ms = 0;
    std::uint64_t images = 0, bytes = 0;
    std::vector<std::string> warnings;
    std::int64_t local = ArchivedInstances(core.config.state_dir, study, series);
    auto pacs = MakePacsClient(core.config);
    if (pacs) {
        if (progress) progress(0.0, "querying");
        std::int64_t remote = -1;  // -1: the PACS did not answer
        try {
            const auto found = pacs->SearchSeries(study, series);
            remote = found.empty() ? 0 : std::max<std::int64_t>(found.front().instances(), 1);
        } catch (const std::exception& e) {
            // Archived series are complete (retrieves commit whole series): load it regardless.
            if (local == 0) throw;
            warnings.push_back(std::string("the PACS did not answer (") + e.what() +
                               "); loaded the " + std::to_string(local) +
                               " archived image(s) without checking for newer ones.");
        }
        query_ms = MsSince(t0);
        if (remote == 0 && local == 0) {
            Fail(ErrorCode::kNotFound,
                 "series_uid: the series is neither in the daemon's archive "
                 "nor on the PACS (" +
                     pacs->Display() + ").");
        }
        if (remote > local) {
            const auto t1 = Clock::now();
            if (progress) progress(0.02, "retrieving");
            const auto got = pacs->RetrieveSeries(
                study, series, core.config.state_dir, core.store.TempDir(),
                [&](std::uint64_t n, std::uint64_t) {
                    if (progress) {
                        progress(0.02 + 0.6 * std::min(1.0, static_cast<double>(n) /
                                                                static_cast<double>(remote)),
                                 "retrieving");
                    }
                });
            images = got.images;
            bytes = got.bytes;
            retrieve_ms = MsSince(t1);
            local = ArchivedInstances(core.config.state_dir, study, series);
            if (local < remote) {
                warnings.push_back("the PACS lists " + std::to_string(remote) +
                                   " image(s) in the series but sent " + std::to_string(images) +
                                   "; " + std::to_string(local) + " are in the archive.");
            }
        }
    } else if (local == 0) {
        Fail(ErrorCode::kNotFound,
             "series_uid: the series is not in the daemon's archive and no PACS is configured "
             "(--pacs-dicomweb or --pacs-dimse).");
    }
    if (local == 0) {
        Fail(ErrorCode::kNotFound, "series_uid: the PACS sent no image of the series.");
    }

    const auto t2 = Clock::now();
    if (progress) progress(0.65, "reading");
    io::ReadOptions o;
    o.limits.max_bytes = core.config.max_volume_bytes;
    o.frame = req.frame();
    o.series_uid = series;
    Volume v;
    try {
        v = io::ReadVolume(dir, o);
    } catch (const Error& e) {
        // The reader names the folder; show the series instead of the daemon's path.
        std::string m = e.what();
        for (std::size_t p; (p = m.find(dir.string())) != std::string::npos;) {
            m.replace(p, dir.string().size(), "the archived series");
        }
        Fail(e.code(), m);
    }
    const double read_ms = MsSince(t2);
    for (auto& w : warnings) v.warnings.push_back(std::move(w));
    const auto t3 = Clock::now();
    if (progress) progress(0.8, "storing");
    std::string name = v.identity.series_description.empty() ? std::string("DICOM series")
                                                             : v.identity.series_description;
    if (v.identity.series_number != 0)
        name += " (series " + std::to_string(v.identity.series_number) + ")";
    auto r = core.store.Put(std::move(v), name);
    const double store_ms = MsSince(t3);
    const auto& h = r.entry->header;
    std::ostringstream log;  // ids, sizes and times only
    log << "surlens-server: volume " << r.entry->id << " " << h.dims[0] << "x" << h.dims[1] << "x"
        << h.dims[2] << " " << ScalarTypeName(h.type) << " from "
        << (images > 0 ? "the PACS" : "the archive") << ": " << images << " images, " << bytes
        << " bytes retrieved; query " << query_ms << " ms, retrieve " << retrieve_ms << " ms, read "
        << read_ms << " ms, store " << store_ms << " ms" << (r.created ? "" : " (already stored)")
        << "\n";
    std::cerr << log.str();
    if (progress) progress(1.0, "done");
    return r.entry;
}

grpc::ServerUnaryReactor* PacsServiceImpl::SearchStudies(grpc::CallbackServerContext* ctx,
                                                         const pb::SearchStudiesRequest* req,
                                                         pb::SearchStudiesResponse* resp) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    const bool queued = core_.job_pool.Submit([this, reactor, req, resp] {
        try {
            *resp = server::SearchStudies(core_, *req);
            reactor->Finish(grpc::Status::OK);
        } catch (...) {
            FinishWithCurrentException(core_, reactor);
        }
    });
    if (!queued) {
        reactor->Finish(core_
                            .Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                                    "the daemon's job queue is full; retry shortly."})
                            .ToGrpc());
    }
    return reactor;
}

grpc::ServerUnaryReactor* PacsServiceImpl::SearchSeries(grpc::CallbackServerContext* ctx,
                                                        const pb::SearchSeriesRequest* req,
                                                        pb::SearchSeriesResponse* resp) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    const bool queued = core_.job_pool.Submit([this, reactor, req, resp] {
        try {
            *resp = server::SearchSeries(core_, *req);
            reactor->Finish(grpc::Status::OK);
        } catch (...) {
            FinishWithCurrentException(core_, reactor);
        }
    });
    if (!queued) {
        reactor->Finish(core_
                            .Count({grpc::StatusCode::RESOURCE_EXHAUSTED,
                                    "the daemon's job queue is full; retry shortly."})
                            .ToGrpc());
    }
    return reactor;
}

}  // namespace surlens::server
