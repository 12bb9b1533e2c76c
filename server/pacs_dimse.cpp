#include "server/pacs_dimse.h"

#include <algorithm>
#include <sstream>
#include <string_view>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcuid.h"
#include "dcmtk/dcmnet/diutil.h"
#include "dcmtk/dcmnet/scu.h"
#include "renderer/error.h"
#include "server/errors.h"

namespace surlens::server {

namespace {

std::string Text(DcmItem* ds, const DcmTagKey& tag, std::size_t max_len = 64) {
    OFString v;
    if (ds == nullptr || ds->findAndGetOFString(tag, v).bad()) return {};
    std::string out;
    for (std::size_t n = 0; n < v.size() && out.size() < max_len; ++n) {
        const unsigned char c = static_cast<unsigned char>(v[n]);
        out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    return out;
}

std::int64_t Number(DcmItem* ds, const DcmTagKey& tag) {
    const std::string s = Text(ds, tag, 20);
    std::int64_t v = 0;
    for (char c : s) {
        if (c < '0' || c > '9' || v > (INT64_MAX - 9) / 10) break;
        v = v * 10 + (c - '0');
    }
    return v;
}

void CheckKey(const std::string& value, const char* field) {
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

// Reports C-MOVE progress: each pending response counts the sub-operations done so far.
class Scu final : public DcmSCU {
  public:
    PacsClient::Progress progress;
    std::uint64_t completed = 0, failed = 0;

    OFCondition handleMOVEResponse(const T_ASC_PresentationContextID pc, RetrieveResponse* r,
                                   OFBool& wait_for_next) override {
        const OFCondition c = DcmSCU::handleMOVEResponse(pc, r, wait_for_next);
        if (r != nullptr) {
            completed = r->m_numberOfCompletedSubops + r->m_numberOfWarningSubops;
            failed = r->m_numberOfFailedSubops;
            if (progress) progress(completed, 0);
        }
        return c;
    }
};

class DimseClient final : public PacsClient {
  public:
    DimseClient(std::string calling, std::string called, std::string host, int port)
        : calling_(std::move(calling)),
          called_(std::move(called)),
          host_(std::move(host)),
          port_(port) {
        display_ = "DIMSE " + called_ + "@" + host_ + ":" + std::to_string(port_);
    }

    std::vector<pb::StudyRecord> SearchStudies(const pb::SearchStudiesRequest& req) override {
        CheckKey(req.patient_name(), "patient_name");
        CheckKey(req.patient_id(), "patient_id");
        CheckKey(req.accession_number(), "accession_number");
        CheckKey(req.modality(), "modality");
        std::string dates;
        for (const std::string* d : {&req.study_date_from(), &req.study_date_to()}) {
            if (!d->empty() && (d->size() != 8 || !std::all_of(d->begin(), d->end(), [](char c) {
                                    return c >= '0' && c <= '9';
                                }))) {
                Fail(ErrorCode::kInvalidArgument, "study_date_from/study_date_to: use YYYYMMDD.");
            }
        }
        if (!req.study_date_from().empty() || !req.study_date_to().empty()) {
            dates = req.study_date_from() == req.study_date_to()
                        ? req.study_date_from()
                        : req.study_date_from() + "-" + req.study_date_to();
        }
        const int limit = req.limit() <= 0 ? 100 : std::min(req.limit(), 1000);
        DcmDataset q;
        q.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "STUDY");
        q.putAndInsertOFStringArray(DCM_StudyInstanceUID, "");
        q.putAndInsertOFStringArray(DCM_PatientName, req.patient_name().c_str());
        q.putAndInsertOFStringArray(DCM_PatientID, req.patient_id().c_str());
        q.putAndInsertOFStringArray(DCM_PatientBirthDate, "");
        q.putAndInsertOFStringArray(DCM_PatientSex, "");
        q.putAndInsertOFStringArray(DCM_StudyDate, dates.c_str());
        q.putAndInsertOFStringArray(DCM_StudyDescription, "");
        q.putAndInsertOFStringArray(DCM_AccessionNumber, req.accession_number().c_str());
        q.putAndInsertOFStringArray(DCM_ModalitiesInStudy, req.modality().c_str());
        q.putAndInsertOFStringArray(DCM_NumberOfStudyRelatedSeries, "");
        q.putAndInsertOFStringArray(DCM_NumberOfStudyRelatedInstances, "");
        std::vector<pb::StudyRecord> out;
        Find(&q, [&](DcmDataset* ds) {
            pb::StudyRecord r;
            r.set_study_instance_uid(Text(ds, DCM_StudyInstanceUID));
            if (!IsDicomUid(r.study_instance_uid()) ||
                out.size() >= static_cast<std::size_t>(limit))
                return;
            r.set_patient_name(Text(ds, DCM_PatientName, 324));
            r.set_patient_id(Text(ds, DCM_PatientID));
            r.set_patient_birth_date(Text(ds, DCM_PatientBirthDate, 8));
            r.set_patient_sex(Text(ds, DCM_PatientSex, 16));
            r.set_study_date(Text(ds, DCM_StudyDate, 8));
            r.set_study_description(Text(ds, DCM_StudyDescription));
            r.set_accession_number(Text(ds, DCM_AccessionNumber, 16));
            OFString mod;
            for (unsigned long i = 0;
                 i < 64 && ds->findAndGetOFString(DCM_ModalitiesInStudy, mod, i).good(); ++i) {
                r.add_modalities(mod.c_str());
            }
            r.set_series(Number(ds, DCM_NumberOfStudyRelatedSeries));
            r.set_instances(Number(ds, DCM_NumberOfStudyRelatedInstances));
            r.set_on_pacs(true);
            out.push_back(std::move(r));
        });
        return out;
    }

    std::vector<pb::SeriesRecord> SearchSeries(const std::string& study_uid,
                                               const std::string& series_uid) override {
        if (!IsDicomUid(study_uid) || (!series_uid.empty() && !IsDicomUid(series_uid))) {
            Fail(ErrorCode::kInvalidArgument,
                 "study_instance_uid: not a DICOM UID (digits and dots, at most 64 characters).");
        }
        DcmDataset q;
        q.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "SERIES");
        q.putAndInsertOFStringArray(DCM_StudyInstanceUID, study_uid.c_str());
        q.putAndInsertOFStringArray(DCM_SeriesInstanceUID, series_uid.c_str());
        q.putAndInsertOFStringArray(DCM_Modality, "");
        q.putAndInsertOFStringArray(DCM_SeriesDescription, "");
        q.putAndInsertOFStringArray(DCM_SeriesNumber, "");
        q.putAndInsertOFStringArray(DCM_NumberOfSeriesRelatedInstances, "");
        std::vector<pb::SeriesRecord> out;
        Find(&q, [&](DcmDataset* ds) {
            pb::SeriesRecord r;
            r.set_study_instance_uid(study_uid);
            r.set_series_instance_uid(Text(ds, DCM_SeriesInstanceUID));
            if (!IsDicomUid(r.series_instance_uid()) || out.size() >= 10000) return;
            r.set_modality(Text(ds, DCM_Modality, 16));
            r.set_series_description(Text(ds, DCM_SeriesDescription));
            r.set_series_number(Number(ds, DCM_SeriesNumber));
            r.set_instances(Number(ds, DCM_NumberOfSeriesRelatedInstances));
            r.set_on_pacs(true);
            out.push_back(std::move(r));
        });
        return out;
    }

    // C-MOVE to our own AE title: the PACS opens associations to SurLens's storage node
    // (server/dicom_scp.h), which stores every image in the archive before answering it; the final
    // C-MOVE response comes after the last of them, so the series is complete when this returns.
    Retrieved RetrieveSeries(const std::string& study_uid, const std::string& series_uid,
                             DicomArchive& archive, const Progress& progress) override {
        archive.SeriesDir(study_uid, series_uid);  // validates both UIDs
        Scu scu;
        scu.progress = progress;
        Setup(&scu, UID_MOVEStudyRootQueryRetrieveInformationModel);
        DcmDataset q;
        q.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "SERIES");
        q.putAndInsertOFStringArray(DCM_StudyInstanceUID, study_uid.c_str());
        q.putAndInsertOFStringArray(DCM_SeriesInstanceUID, series_uid.c_str());
        OFList<RetrieveResponse*> responses;
        const T_ASC_PresentationContextID pc =
            scu.findPresentationContextID(UID_MOVEStudyRootQueryRetrieveInformationModel, "");
        const OFCondition cond = scu.sendMOVERequest(pc, calling_.c_str(), &q, &responses);
        Uint16 status = 0xffff;
        std::string comment;
        if (!responses.empty()) {
            status = responses.back()->m_status;
            if (DcmDataset* d = responses.back()->m_statusDetail) {
                comment = Text(d, DCM_ErrorComment, 120);
            }
        }
        for (auto* r : responses) delete r;
        if (cond.good()) {
            scu.releaseAssociation();
        } else {
            scu.abortAssociation();
        }
        if (cond.bad()) {
            Fail(ErrorCode::kUnavailable, "retrieve from " + display_ + " failed after " +
                                              std::to_string(scu.completed) + " image(s) (" +
                                              cond.text() + "); retry when the PACS is available.");
        }
        if (status != STATUS_Success || scu.failed > 0) {
            std::ostringstream hex;
            hex << std::hex << status;
            Fail(ErrorCode::kUnavailable,
                 "retrieve from " + display_ + ": the PACS ended the C-MOVE with status 0x" +
                     hex.str() + " after " + std::to_string(scu.completed) + " image(s), " +
                     std::to_string(scu.failed) + " failed" +
                     (comment.empty() ? "" : " (" + comment + ")") +
                     "; check that the PACS knows the AE title " + calling_ +
                     " with this daemon's host and --dicom-port, and that SurLens lists the PACS "
                     "in --dicom-peers (docs/PACS.md).");
        }
        return {scu.completed, 0};
    }

    std::string Display() const override { return display_; }

  private:
    void Setup(Scu* scu, const char* model) {
        scu->setAETitle(calling_.c_str());
        scu->setPeerAETitle(called_.c_str());
        scu->setPeerHostName(host_.c_str());
        scu->setPeerPort(static_cast<Uint16>(port_));
        scu->setConnectionTimeout(30);
        scu->setACSETimeout(30);
        scu->setDIMSEBlockingMode(DIMSE_NONBLOCKING);
        scu->setDIMSETimeout(60);
        OFList<OFString> xfers;
        xfers.push_back(UID_LittleEndianExplicitTransferSyntax);
        xfers.push_back(UID_LittleEndianImplicitTransferSyntax);
        scu->addPresentationContext(model, xfers);
        OFCondition c = scu->initNetwork();
        if (c.bad()) {
            Fail(ErrorCode::kUnavailable,
                 "DIMSE: the network cannot be set up (" + std::string(c.text()) + ").");
        }
        c = scu->negotiateAssociation();
        if (c.bad()) {
            Fail(ErrorCode::kUnavailable,
                 "the PACS " + display_ + " refused or did not answer the association (" +
                     std::string(c.text()) + "); check that it runs and knows the AE title " +
                     calling_ + ".");
        }
        if (scu->findPresentationContextID(model, "") == 0) {
            scu->abortAssociation();
            Fail(ErrorCode::kUnavailable,
                 "the PACS " + display_ + " does not offer Study Root query/retrieve (" +
                     std::string(std::string_view(model) ==
                                         UID_FINDStudyRootQueryRetrieveInformationModel
                                     ? "C-FIND"
                                     : "C-MOVE") +
                     ").");
        }
    }

    template <class F>
    void Find(DcmDataset* q, F&& each) {
        Scu scu;
        Setup(&scu, UID_FINDStudyRootQueryRetrieveInformationModel);
        OFList<QRResponse*> responses;
        const T_ASC_PresentationContextID pc =
            scu.findPresentationContextID(UID_FINDStudyRootQueryRetrieveInformationModel, "");
        const OFCondition cond = scu.sendFINDRequest(pc, q, &responses);
        Uint16 status = 0xffff;
        for (auto* r : responses) {
            if (r->m_dataset) each(r->m_dataset);
            status = r->m_status;
        }
        for (auto* r : responses) delete r;
        if (cond.good()) {
            scu.releaseAssociation();
        } else {
            scu.abortAssociation();
            Fail(ErrorCode::kUnavailable,
                 "search on " + display_ + " failed (" + std::string(cond.text()) + ").");
        }
        if (status != STATUS_Success) {
            std::ostringstream hex;
            hex << std::hex << status;
            Fail(ErrorCode::kUnavailable,
                 "search on " + display_ + ": the PACS answered C-FIND status 0x" + hex.str() +
                     " (does it allow C-FIND from AE title " + calling_ + "?).");
        }
    }

    std::string calling_, called_, host_;
    int port_;
    std::string display_;
};

}  // namespace

std::unique_ptr<PacsClient> MakeDimseClient(const std::string& calling_ae,
                                            const std::string& called_ae, const std::string& host,
                                            int port) {
    return std::make_unique<DimseClient>(calling_ae, called_ae, host, port);
}

}  // namespace surlens::server
