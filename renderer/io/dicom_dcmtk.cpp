// DICOM reader (renderer/io/dicom_internal.h): DCMTK set-up and small helpers.
#include <cmath>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcdict.h"
#include "dcmtk/dcmdata/dcrledrg.h"
#include "dcmtk/dcmdata/dcsequen.h"
#include "dcmtk/dcmdata/dcvr.h"
#include "dcmtk/dcmjpeg/djdecode.h"
#include "dcmtk/dcmjpls/djdecode.h"
#include "dcmtk/oflog/oflog.h"
#include "renderer/error.h"
#include "renderer/io/dicom_internal.h"
#include "renderer/io/dicom_text.h"
#include "renderer/vec3.h"

namespace surlens::io {

namespace dicom {

// ---------------------------------------------------------------------------------------------
// DCMTK set-up: decoders registered once (thread-safe), DCMTK's own logging silenced (problems
// are reported through surlens::Error and Volume::warnings instead).

void InitDcmtk() {
    static std::once_flag once;
    std::call_once(once, [] {
        OFLog::getLogger("dcmtk").setLogLevel(OFLogger::OFF_LOG_LEVEL);
        // Elements written as UN (e.g. by gdcmconv) but known to the dictionary get their real
        // VR back, so their values can be read (process-wide DCMTK setting).
        dcmEnableUnknownVRConversion.set(OFTrue);
        DJDecoderRegistration::registerCodecs();
        DJLSDecoderRegistration::registerCodecs();
        DcmRLEDecoderRegistration::registerCodecs();
    });
    if (!dcmDataDict.isDictionaryLoaded()) {
        Fail(ErrorCode::kInternal,
             "DCMTK's data dictionary is not loaded (install dcmtk's dicom.dic or set "
             "DCMDICTPATH); DICOM files cannot be read.");
    }
}

// ---------------------------------------------------------------------------------------------
// Small helpers.

using vec3::Dot;
using vec3::Norm;
using vec3::Scale;
using vec3::Sub;

std::string Fmt(double v, int digits) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
    return buf;
}

std::string Printable(const OFString& in, std::size_t max_len) {
    std::string out;
    for (std::size_t n = 0; n < in.size() && out.size() < max_len; ++n) {
        const unsigned char c = static_cast<unsigned char>(in[n]);
        out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    while (!out.empty() && out.front() == ' ') out.erase(out.begin());
    return out;
}

bool GetDoubles(DcmItem* item, const DcmTagKey& tag, double* out, unsigned long n) {
    if (item == nullptr) return false;
    for (unsigned long i = 0; i < n; ++i) {
        Float64 v = 0;
        if (item->findAndGetFloat64(tag, v, i).bad() || !std::isfinite(v)) return false;
        out[i] = v;
    }
    return true;
}

bool GetDouble(DcmItem* item, const DcmTagKey& tag, double* out) {
    return GetDoubles(item, tag, out, 1);
}

DcmItem* SequenceItem(DcmItem* item, const DcmTagKey& seq) {
    if (item == nullptr) return nullptr;
    DcmItem* child = nullptr;
    if (item->findAndGetSequenceItem(seq, child, 0).bad()) return nullptr;
    return child;
}

std::vector<DcmItem*> SequenceItems(DcmItem* item, const DcmTagKey& seq, std::size_t max_items) {
    std::vector<DcmItem*> items;
    DcmSequenceOfItems* sq = nullptr;
    if (item == nullptr || item->findAndGetSequence(seq, sq).bad() || sq == nullptr) return items;
    for (DcmObject* obj = sq->nextInContainer(nullptr); obj != nullptr && items.size() < max_items;
         obj = sq->nextInContainer(obj)) {
        items.push_back(static_cast<DcmItem*>(obj));
    }
    return items;
}

bool GetOrientation(DcmItem* item, Vec3d* row, Vec3d* col) {
    double v[6];
    if (!GetDoubles(item, DCM_ImageOrientationPatient, v, 6)) return false;
    Vec3d r{v[0], v[1], v[2]}, c{v[3], v[4], v[5]};
    const double nr = Norm(r), nc = Norm(c);
    if (!(nr > 0.5 && nr < 1.5 && nc > 0.5 && nc < 1.5)) return false;
    r = Scale(r, 1.0 / nr);
    c = Scale(c, 1.0 / nc);
    const double d = Dot(r, c);
    if (std::abs(d) > 0.05) return false;  // not a plane: far from orthogonal
    c = Sub(c, Scale(r, d));
    c = Scale(c, 1.0 / Norm(c));
    *row = r;
    *col = c;
    return true;
}

}  // namespace dicom

std::string DicomText(DcmItem* item, const DcmTagKey& tag, std::size_t max_len) {
    OFString value;
    if (item == nullptr || item->findAndGetOFString(tag, value).bad()) return {};
    return dicom::Printable(value, max_len);
}

}  // namespace surlens::io
