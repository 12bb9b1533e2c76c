#include "server/pacs_dimse.h"

#include <algorithm>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfilefo.h"
#include "dcmtk/dcmdata/dcuid.h"
#include "dcmtk/dcmnet/diutil.h"
#include "dcmtk/dcmnet/scu.h"
#include "renderer/error.h"
#include "server/errors.h"
#include "server/pacs_archive.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

// The image storage SOP classes offered for C-GET's C-STORE sub-operations.
const char* const kStorageClasses[] = {
    UID_CTImageStorage,
    UID_EnhancedCTImageStorage,
    UID_MRImageStorage,
    UID_EnhancedMRImageStorage,
    UID_PositronEmissionTomographyImageStorage,
    UID_EnhancedPETImageStorage,
    UID_SecondaryCaptureImageStorage,
    UID_MultiframeGrayscaleByteSecondaryCaptureImageStorage,
    UID_MultiframeGrayscaleWordSecondaryCaptureImageStorage,
    UID_NuclearMedicineImageStorage,
    UID_RTDoseStorage,
    UID_XRayAngiographicImageStorage,
    UID_UltrasoundMultiframeImageStorage,
    UID_DigitalXRayImageStorageForPresentation,
};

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

// C-GET's stores land in the archive through a temporary file.
class Scu final : public DcmSCU {
  public:
    RetrieveStaging* staging = nullptr;
    PacsClient::Progress progress;
    std::uint64_t images = 0, bytes = 0, refused = 0;
    std::string first_problem;

    OFCondition handleSTORERequest(const T_ASC_PresentationContextID, DcmDataset* incoming,
                                   OFBool& continue_session, Uint16& status) override {
        continue_session = OFTrue;
        if (incoming == nullptr) {
            status = STATUS_STORE_Error_CannotUnderstand;
            return EC_Normal;
        }
        E_TransferSyntax xfer = incoming->getOriginalXfer();
        if (xfer == EXS_Unknown) xfer = EXS_LittleEndianExplicit;
        DcmFileFormat ff(incoming, OFFalse);  // takes the dataset over
        const fs::path tmp = staging->NewFile();
        if (ff.saveFile(tmp.c_str(), xfer).bad()) {
            staging->Discard(tmp);
            status = STATUS_STORE_Refused_OutOfResources;
            Note("an image could not be written (disk full?)");
            return EC_Normal;
        }
        std::error_code ec;
        const auto size = fs::file_size(tmp, ec);
        try {
            staging->Add(tmp, "C-GET image");
            ++images;
            bytes += ec ? 0 : size;
            status = STATUS_Success;
            if (progress) progress(images, bytes);
        } catch (const std::exception& e) {
            status = STATUS_STORE_Error_CannotUnderstand;
            Note(e.what());
        }
        return EC_Normal;
    }

  private:
    void Note(const std::string& why) {
        ++refused;
        if (first_problem.empty()) first_problem = why;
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
            if (!ValidDicomUid(r.study_instance_uid()) ||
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
        if (!ValidDicomUid(study_uid) || (!series_uid.empty() && !ValidDicomUid(series_uid))) {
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
            if (!ValidDicomUid(r.series_instance_uid()) || out.size() >= 10000) return;
            r.set_modality(Text(ds, DCM_Modality, 16));
            r.set_series_description(Text(ds, DCM_SeriesDescription));
            r.set_series_number(Number(ds, DCM_SeriesNumber));
            r.set_instances(Number(ds, DCM_NumberOfSeriesRelatedInstances));
            r.set_on_pacs(true);
            out.push_back(std::move(r));
        });
        return out;
    }

    Retrieved RetrieveSeries(const std::string& study_uid, const std::string& series_uid,
                             const fs::path& state_dir, const fs::path& tmp_dir,
                             const Progress& progress) override {
        RetrieveStaging staging(state_dir, tmp_dir, study_uid, series_uid);
        Scu scu;
        scu.staging = &staging;
        scu.progress = progress;
        Setup(&scu, UID_GETStudyRootQueryRetrieveInformationModel, true);
        DcmDataset q;
        q.putAndInsertOFStringArray(DCM_QueryRetrieveLevel, "SERIES");
        q.putAndInsertOFStringArray(DCM_StudyInstanceUID, study_uid.c_str());
        q.putAndInsertOFStringArray(DCM_SeriesInstanceUID, series_uid.c_str());
        OFList<RetrieveResponse*> responses;
        const T_ASC_PresentationContextID pc =
            scu.findPresentationContextID(UID_GETStudyRootQueryRetrieveInformationModel, "");
        const OFCondition cond = scu.sendCGETRequest(pc, &q, &responses);
        Uint16 status = 0xffff;
        if (!responses.empty()) status = responses.back()->m_status;
        for (auto* r : responses) delete r;
        if (cond.good()) {
            scu.releaseAssociation();
        } else {
            scu.abortAssociation();
        }
        if (cond.bad()) {
            Fail(ErrorCode::kUnavailable, "retrieve from " + display_ + " failed after " +
                                              std::to_string(scu.images) + " image(s) (" +
                                              cond.text() + "); retry when the PACS is available.");
        }
        if (status != STATUS_Success &&
            !(status == STATUS_GET_Warning_SubOperationsCompleteOneOrMoreFailures &&
              scu.images > 0)) {
            std::ostringstream hex;
            hex << std::hex << status;
            Fail(ErrorCode::kUnavailable,
                 "retrieve from " + display_ + ": the PACS ended the C-GET with status 0x" +
                     hex.str() + " after " + std::to_string(scu.images) + " image(s)" +
                     (scu.first_problem.empty() ? "" : " (" + scu.first_problem + ")") + ".");
        }
        if (scu.refused > 0) {
            Fail(ErrorCode::kUnavailable,
                 "retrieve from " + display_ + ": " + std::to_string(scu.refused) +
                     " image(s) could not be stored (" + scu.first_problem + ").");
        }
        staging.Commit();
        return {scu.images, scu.bytes};
    }

    std::string Display() const override { return display_; }

  private:
    void Setup(Scu* scu, const char* model, bool storage) {
        scu->setAETitle(calling_.c_str());
        scu->setPeerAETitle(called_.c_str());
        scu->setPeerHostName(host_.c_str());
        scu->setPeerPort(static_cast<Uint16>(port_));
        scu->setConnectionTimeout(30);
        scu->setACSETimeout(30);
        scu->setDIMSEBlockingMode(DIMSE_NONBLOCKING);
        scu->setDIMSETimeout(60);
        scu->setStorageMode(DCMSCU_STORAGE_DISK);
        OFList<OFString> xfers;
        xfers.push_back(UID_LittleEndianExplicitTransferSyntax);
        xfers.push_back(UID_LittleEndianImplicitTransferSyntax);
        scu->addPresentationContext(model, xfers);
        if (storage) {
            for (const char* sop : kStorageClasses) {
                scu->addPresentationContext(sop, xfers, ASC_SC_ROLE_SCP);
            }
        }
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
            Fail(ErrorCode::kUnavailable, "the PACS " + display_ +
                                              " does not offer Study Root query/retrieve (" +
                                              std::string(storage ? "C-GET" : "C-FIND") + ").");
        }
    }

    template <class F>
    void Find(DcmDataset* q, F&& each) {
        Scu scu;
        Setup(&scu, UID_FINDStudyRootQueryRetrieveInformationModel, false);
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
