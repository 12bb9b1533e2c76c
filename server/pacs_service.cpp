#include "server/pacs_service.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "renderer/error.h"
#include "renderer/io/dicom_text.h"
#include "server/dicom_archive.h"
#include "server/grpc_util.h"
#include "server/pacs_client.h"
#include "server/thumbnail.h"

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

// The local half of a search: the series folders of the DICOM archive, each described by the
// header of one of its files (the patient fields included; the caller strips them).
struct ArchivedSeries {
    DicomIdentity identity;
    std::string modality;
    std::int64_t files = 0;
};

std::vector<fs::path> UidFolders(const fs::path& dir) {
    std::vector<fs::path> out;
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        std::error_code e2;
        if (IsDicomUid(it->path().filename().string()) && it->is_directory(e2)) {
            out.push_back(it->path());
        }
    }
    std::sort(out.begin(), out.end());
    return out;
}

// The .dcm files of one archived series (0 when absent).
std::int64_t ArchivedInstances(const DicomArchive& archive, const std::string& study,
                               const std::string& series) {
    std::error_code ec;
    std::int64_t n = 0;
    for (fs::directory_iterator it(archive.SeriesDir(study, series), ec), end; !ec && it != end;
         it.increment(ec)) {
        std::error_code e2;
        if (it->path().extension() == ".dcm" && it->is_regular_file(e2)) ++n;
    }
    return n;
}

// Every series in the archive (at most `max_series`), or those of one study.
std::vector<ArchivedSeries> ScanArchive(const DicomArchive& archive,
                                        const std::string& study_uid = {},
                                        std::size_t max_series = 10000) {
    std::vector<ArchivedSeries> out;
    std::vector<fs::path> studies;
    if (!study_uid.empty()) {
        if (!IsDicomUid(study_uid)) return out;
        studies.push_back(archive.Root() / study_uid);
    } else {
        studies = UidFolders(archive.Root());
    }
    for (const auto& sdir : studies) {
        for (const auto& dir : UidFolders(sdir)) {
            if (out.size() >= max_series) return out;
            ArchivedSeries a;
            fs::path sample;
            std::error_code ec;
            for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
                std::error_code e2;
                if (it->path().extension() != ".dcm" || !it->is_regular_file(e2)) continue;
                ++a.files;
                if (sample.empty() || it->path() < sample) sample = it->path();
            }
            if (a.files == 0) continue;
            DcmFileFormat ff;
            if (ff.loadFileUntilTag(sample.c_str(), EXS_Unknown, EGL_noChange, 4096, ERM_autoDetect,
                                    DCM_PixelData)
                    .bad()) {
                continue;
            }
            DcmDataset* ds = ff.getDataset();
            DicomIdentity& id = a.identity;
            id.study_uid = sdir.filename().string();
            id.series_uid = dir.filename().string();
            id.patient_name = io::DicomText(ds, DCM_PatientName, 324);
            id.patient_id = io::DicomText(ds, DCM_PatientID);
            id.birth_date = io::DicomText(ds, DCM_PatientBirthDate, 8);
            id.sex = io::DicomText(ds, DCM_PatientSex, 16);
            id.study_date = io::DicomText(ds, DCM_StudyDate, 8);
            id.study_description = io::DicomText(ds, DCM_StudyDescription);
            id.accession = io::DicomText(ds, DCM_AccessionNumber, 16);
            id.series_description = io::DicomText(ds, DCM_SeriesDescription);
            Sint32 number = 0;
            if (ds->findAndGetSint32(DCM_SeriesNumber, number).good()) id.series_number = number;
            id.instances = a.files;
            a.modality = io::DicomText(ds, DCM_Modality, 16);
            out.push_back(std::move(a));
        }
    }
    return out;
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

// The PACS's half of a search: nothing when only the archive is searched; FAILED_PRECONDITION
// when only the PACS is and none is configured; else query()'s results, each UID (key) once, in
// the PACS's order, their positions in `index`. A PACS that fails is a warning while the archive
// can still answer (a malformed request is refused either way).
template <class Item, class Query, class Key>
void AddPacsResults(PacsClient* pacs, pb::SearchSource src, Query query, Key key,
                    google::protobuf::RepeatedPtrField<Item>* items,
                    std::map<std::string, int>* index,
                    google::protobuf::RepeatedPtrField<std::string>* warnings) {
    if (src == pb::SEARCH_SOURCE_LOCAL) return;
    if (!pacs) {
        if (src == pb::SEARCH_SOURCE_PACS) {
            Refuse(grpc::StatusCode::FAILED_PRECONDITION,
                   "no PACS is configured; the daemon's operator sets --pacs-dicomweb or "
                   "--pacs-dimse.");
        }
        return;
    }
    try {
        for (auto& r : query()) {
            const std::string uid = key(r);
            if (index->count(uid)) continue;
            (*index)[uid] = items->size();
            *items->Add() = std::move(r);
        }
    } catch (const Error& e) {
        if (src == pb::SEARCH_SOURCE_PACS || e.code() == ErrorCode::kInvalidArgument) throw;
        warnings->Add(std::string(e.what()) + " Only the local archive was searched.");
    } catch (const ApiError& e) {
        if (src == pb::SEARCH_SOURCE_PACS) throw;
        warnings->Add(std::string(e.what()) + " Only the local archive was searched.");
    }
}

}  // namespace

bool PatientFieldsAllowed(const Config& config) { return !config.token.empty(); }

pb::SearchStudiesResponse SearchStudies(DaemonContext& core, const pb::SearchStudiesRequest& req) {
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
    AddPacsResults(
        pacs.get(), src, [&] { return pacs->SearchStudies(req); },
        [](const pb::StudyRecord& r) { return r.study_instance_uid(); }, out.mutable_studies(),
        &index, out.mutable_warnings());
    if (src != pb::SEARCH_SOURCE_PACS) {
        const std::string dates_from = req.study_date_from(), dates_to = req.study_date_to();
        struct Local {
            DicomIdentity id;
            std::set<std::string> modalities;
            std::int64_t series = 0, instances = 0;
        };
        std::map<std::string, Local> studies;
        for (const auto& s : ScanArchive(core.dicom_archive)) {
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

pb::SearchSeriesResponse SearchSeries(DaemonContext& core, const pb::SearchSeriesRequest& req) {
    CheckSource(req.source());
    const std::string& study = req.study_instance_uid();
    if (!IsDicomUid(study)) {
        Fail(ErrorCode::kInvalidArgument,
             "study_instance_uid: not a DICOM UID (digits and dots, at most 64 characters).");
    }
    const pb::SearchSource src =
        req.source() == pb::SEARCH_SOURCE_UNSPECIFIED ? pb::SEARCH_SOURCE_ALL : req.source();
    pb::SearchSeriesResponse out;
    std::map<std::string, int> index;
    auto pacs = MakePacsClient(core.config);
    AddPacsResults(
        pacs.get(), src, [&] { return pacs->SearchSeries(study); },
        [](const pb::SeriesRecord& r) { return r.series_instance_uid(); }, out.mutable_series(),
        &index, out.mutable_warnings());
    std::map<std::string, std::string> volumes;  // series UID -> volume id
    for (const auto& e : core.store.List()) {
        const DicomIdentity& id = e->header.identity;
        if (id.study_uid == study && !id.series_uid.empty()) volumes.emplace(id.series_uid, e->id);
    }
    for (const auto& s : ScanArchive(core.dicom_archive, study)) {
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
        // Complete: every image the PACS lists, or (the PACS not asked) assembled once.
        r->set_local(r->on_pacs() ? s.files >= r->instances()
                                  : !core.dicom_archive.AssembledId(study, uid).empty());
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

std::shared_ptr<const VolumeEntry> LoadRequested(DaemonContext& core,
                                                 const pb::LoadVolumeRequest& req,
                                                 const ProgressFn& progress,
                                                 const PreviewFn& preview) {
    CheckPreviewSize(req);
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
    DicomArchive& archive = core.dicom_archive;
    archive.SeriesDir(study, series);  // validates both UIDs
    if (req.frame() != 0) {
        Fail(ErrorCode::kInvalidArgument,
             "frame: a series named by its UIDs loads its first frame only (frame 0).");
    }
    const auto lock_holder = SeriesLock(study + "/" + series);
    std::lock_guard<std::mutex> lock(*lock_holder);

    const auto t0 = Clock::now();
    double query_ms = 0, retrieve_ms = 0;
    std::uint64_t images = 0;
    std::int64_t local = ArchivedInstances(archive, study, series);
    // Set once a series was assembled completely (by the storage node, or after a retrieve).
    const std::string assembled = archive.AssembledId(study, series);
    auto pacs = MakePacsClient(core.config);
    if (pacs) {
        if (progress) progress(0.0, "querying");
        std::int64_t remote = -1;  // -1: the PACS did not answer
        try {
            const auto found = pacs->SearchSeries(study, series);
            remote = found.empty() ? 0 : std::max<std::int64_t>(found.front().instances(), 1);
        } catch (const std::exception& e) {
            // Only a series that was complete once is loaded without the PACS's word.
            if (assembled.empty()) throw;
            std::cerr << "surlens-server: warning: the PACS did not answer (" << e.what()
                      << "); loading an archived series without checking for newer images.\n";
        }
        query_ms = MsSince(t0);
        if (remote == 0 && local == 0) {
            Fail(ErrorCode::kNotFound,
                 "series_uid: the series is neither in the daemon's archive nor on the PACS (" +
                     pacs->Display() + ").");
        }
        if (remote > local) {
            const auto t1 = Clock::now();
            if (progress) progress(0.02, "retrieving");
            SeriesPreviewer previewer(core, archive.SeriesDir(study, series), series,
                                      req.preview_width(), req.preview_height(), remote, preview);
            const auto got =
                pacs->RetrieveSeries(study, series, archive, [&](std::uint64_t n, std::uint64_t) {
                    const double f = 0.02 + 0.6 * std::min(1.0, static_cast<double>(n) /
                                                                    static_cast<double>(remote));
                    if (progress) progress(f, "retrieving");
                    previewer.Received(static_cast<std::int64_t>(n), f);
                });
            images = got.images;
            retrieve_ms = MsSince(t1);
            local = ArchivedInstances(archive, study, series);
            if (local < remote) {
                std::cerr << "surlens-server: warning: the PACS lists " << remote
                          << " image(s) in a series but " << local
                          << " are archived after its retrieve; loading those.\n";
            }
        }
    } else if (local == 0) {
        Fail(ErrorCode::kNotFound,
             "series_uid: the series is not in the daemon's archive and no PACS is configured "
             "(--pacs-dicomweb or --pacs-dimse).");
    } else if (assembled.empty()) {
        Fail(ErrorCode::kUnavailable,
             "series_uid: the series is still arriving or its sender did not complete it; retry "
             "once the sender has finished.");
    }
    if (local == 0) {
        Fail(ErrorCode::kNotFound, "series_uid: the PACS sent no image of the series.");
    }

    std::shared_ptr<const VolumeEntry> entry;
    DicomArchive::AssembleTimes times;
    if (images == 0 && !assembled.empty()) entry = core.store.Find(assembled);
    if (!entry) {
        if (progress) progress(0.65, "reading");
        entry = archive.AssembleSeries(study, series, &times);
    }
    const auto& h = entry->header;
    std::ostringstream log;  // ids, sizes and times only
    log << "surlens-server: volume " << entry->id << " " << h.dims[0] << "x" << h.dims[1] << "x"
        << h.dims[2] << " " << ScalarTypeName(h.type) << " from "
        << (images > 0 ? "the PACS" : "the archive") << ": " << images
        << " images retrieved; query " << query_ms << " ms, retrieve " << retrieve_ms
        << " ms, read " << times.read_ms << " ms, store " << times.store_ms << " ms"
        << (times.created ? "" : " (already stored)") << "\n";
    std::cerr << log.str();
    if (progress) progress(1.0, "done");
    return entry;
}

grpc::ServerUnaryReactor* PacsServiceImpl::SearchStudies(grpc::CallbackServerContext* ctx,
                                                         const pb::SearchStudiesRequest* req,
                                                         pb::SearchStudiesResponse* resp) {
    return UnaryOnJobPool(core_, ctx,
                          [this, req, resp] { *resp = server::SearchStudies(core_, *req); });
}

grpc::ServerUnaryReactor* PacsServiceImpl::SearchSeries(grpc::CallbackServerContext* ctx,
                                                        const pb::SearchSeriesRequest* req,
                                                        pb::SearchSeriesResponse* resp) {
    return UnaryOnJobPool(core_, ctx,
                          [this, req, resp] { *resp = server::SearchSeries(core_, *req); });
}

grpc::ServerUnaryReactor* PacsServiceImpl::GetThumbnail(grpc::CallbackServerContext* ctx,
                                                        const pb::ThumbnailRequest* req,
                                                        pb::Thumbnail* resp) {
    auto* reactor = ctx->DefaultReactor();
    const ApiStatus s = AdmitCall(core_, ctx);
    if (!s.ok()) {
        reactor->Finish(s.ToGrpc());
        return reactor;
    }
    const bool queued = core_.job_pool.Submit([this, reactor, req, resp] {
        try {
            *resp = MakeThumbnail(core_, *req);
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
