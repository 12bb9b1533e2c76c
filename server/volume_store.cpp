#include "server/volume_store.h"

#include <openssl/evp.h>

#include <algorithm>
#include <boost/json.hpp>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "renderer/error.h"
#include "renderer/io/labels.h"
#include "server/json.h"
#include "server/random_name.h"

namespace surlens::server {

namespace fs = std::filesystem;
namespace json = boost::json;

namespace {

constexpr const char* kFormat = "surlens-volume";
constexpr std::int64_t kVersion = 1;
constexpr std::uintmax_t kMaxMetaBytes = 4u << 20;  // a 256-bin histogram and a few strings

class Sha256 {
  public:
    Sha256() : ctx_(EVP_MD_CTX_new()) {
        if (!ctx_ || EVP_DigestInit_ex(ctx_, EVP_sha256(), nullptr) != 1) {
            Fail(ErrorCode::kInternal, "volume store: OpenSSL could not start a SHA-256 digest.");
        }
    }
    ~Sha256() { EVP_MD_CTX_free(ctx_); }
    Sha256(const Sha256&) = delete;
    Sha256& operator=(const Sha256&) = delete;

    void Add(const void* p, std::size_t n) {
        if (n && EVP_DigestUpdate(ctx_, p, n) != 1) {
            Fail(ErrorCode::kInternal, "volume store: SHA-256 update failed.");
        }
    }
    template <typename T>
    void AddValue(T v) {
        std::uint8_t b[sizeof(T)];
        std::memcpy(b, &v, sizeof(T));  // x86/ARM little endian: the stored order
        Add(b, sizeof(T));
    }
    std::string Hex() {
        unsigned char md[EVP_MAX_MD_SIZE];
        unsigned int len = 0;
        if (EVP_DigestFinal_ex(ctx_, md, &len) != 1) {
            Fail(ErrorCode::kInternal, "volume store: SHA-256 final failed.");
        }
        static const char* kHex = "0123456789abcdef";
        std::string s;
        for (unsigned i = 0; i < len; ++i) {
            s += kHex[md[i] >> 4];
            s += kHex[md[i] & 15];
        }
        return s;
    }

  private:
    EVP_MD_CTX* ctx_;
};

std::string SafeName(const std::string& name) {
    std::string s;
    for (char c : name) {
        if (static_cast<unsigned char>(c) >= 0x20 && c != 0x7f) s += c;
        if (s.size() >= 255) break;
    }
    return s.empty() ? "volume" : s;
}

json::array Vec(const Vec3d& v) { return json::array{v[0], v[1], v[2]}; }

// Typed accessors that throw kInvalidArgument naming the field of a damaged meta.json.
struct Reader {
    const json::object& o;
    std::string what;

    const json::value& At(const char* key) const {
        const json::value* v = o.if_contains(key);
        if (!v) Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is missing.");
        return *v;
    }
    double Double(const json::value& v, const char* key) const {
        if (v.is_double()) return v.get_double();
        if (v.is_int64()) return static_cast<double>(v.get_int64());
        if (v.is_uint64()) return static_cast<double>(v.get_uint64());
        Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not a number.");
    }
    double Double(const char* key) const {
        const double d = Double(At(key), key);
        if (!std::isfinite(d))
            Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not finite.");
        return d;
    }
    std::int64_t Int(const char* key) const {
        const json::value& v = At(key);
        if (v.is_int64()) return v.get_int64();
        if (v.is_uint64() && v.get_uint64() <= static_cast<std::uint64_t>(INT64_MAX)) {
            return static_cast<std::int64_t>(v.get_uint64());
        }
        Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not an integer.");
    }
    std::uint64_t UInt(const json::value& v, const char* key) const {
        if (v.is_uint64()) return v.get_uint64();
        if (v.is_int64() && v.get_int64() >= 0) return static_cast<std::uint64_t>(v.get_int64());
        Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not a count.");
    }
    std::string String(const char* key) const {
        const json::value& v = At(key);
        if (!v.is_string())
            Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not text.");
        return std::string(v.get_string());
    }
    bool Bool(const char* key) const {
        const json::value& v = At(key);
        if (!v.is_bool())
            Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not a bool.");
        return v.get_bool();
    }
    const json::array& Array(const json::value& v, const char* key, std::size_t min,
                             std::size_t max) const {
        if (!v.is_array() || v.get_array().size() < min || v.get_array().size() > max) {
            Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not an array of " +
                                                  std::to_string(min) + ".." + std::to_string(max) +
                                                  " items.");
        }
        return v.get_array();
    }
    Vec3d Vec3(const json::value& v, const char* key) const {
        const json::array& a = Array(v, key, 3, 3);
        Vec3d out{};
        for (std::size_t i = 0; i < 3; ++i) {
            out[i] = Double(a[i], key);
            if (!std::isfinite(out[i])) {
                Fail(ErrorCode::kInvalidArgument, what + ": '" + key + "' is not finite.");
            }
        }
        return out;
    }
};

// The optional label table ("labels", "label_source"; absent in entries without one), checked as
// the sidecar readers check theirs: values 0..65535 ascending, names short, colours bytes.
void ReadLabelTable(const Reader& r, Volume* h) {
    const json::value* labels = r.o.if_contains("labels");
    if (!labels) return;
    for (const auto& item : r.Array(*labels, "labels", 1, io::kMaxLabels)) {
        if (!item.is_object())
            Fail(ErrorCode::kInvalidArgument, r.what + ": a label is not an object.");
        const Reader lr{item.get_object(), r.what + " (labels)"};
        LabelInfo l;
        l.value = lr.Int("value");
        if (l.value < 0 || l.value > io::kMaxLabelValue ||
            (!h->label_table.empty() && l.value <= h->label_table.back().value)) {
            Fail(ErrorCode::kInvalidArgument, r.what + ": label values must ascend within 0.." +
                                                  std::to_string(io::kMaxLabelValue) + ".");
        }
        l.name = lr.String("name");
        if (l.name.size() > io::kMaxLabelName) {
            Fail(ErrorCode::kInvalidArgument, r.what + ": a label name is too long.");
        }
        const json::array& rgba = lr.Array(lr.At("rgba"), "rgba", 4, 4);
        for (std::size_t c = 0; c < 4; ++c) {
            const std::uint64_t b = lr.UInt(rgba[c], "rgba");
            if (b > 255)
                Fail(ErrorCode::kInvalidArgument, r.what + ": a label colour is not 0..255.");
            l.rgba[c] = static_cast<std::uint8_t>(b);
        }
        h->label_table.push_back(std::move(l));
    }
    h->label_source = r.String("label_source");
    if (h->label_source.size() > 1024) {
        Fail(ErrorCode::kInvalidArgument, r.what + ": 'label_source' is too long.");
    }
}

std::int64_t NowUnix() {
    return std::chrono::duration_cast<std::chrono::seconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

void WriteBytes(const fs::path& path, const void* data, std::size_t size) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) {
        Fail(ErrorCode::kUnavailable,
             "volume store: cannot create files in the state folder; check --state-dir.");
    }
    const char* p = static_cast<const char*>(data);
    std::size_t left = size;
    while (left > 0 && out) {
        const std::size_t n = std::min<std::size_t>(left, 64u << 20);
        out.write(p, static_cast<std::streamsize>(n));
        p += n;
        left -= n;
    }
    out.flush();
    if (!out) {
        Fail(ErrorCode::kResourceExhausted,
             "volume store: writing to the state folder failed (disk full?).");
    }
}

}  // namespace

namespace {

// with_identity: a DICOM series' identity (UIDs, patient and study fields) is part of the id, so
// that two series with the same voxels (an anonymised copy, a re-sent study under another patient)
// are two volumes, each shown with its own patient. Ids made before that (2026-12-19) hashed
// voxels and geometry only; stored entries with such an id still verify (ReadVoxels).
std::string ContentIdOf(const Volume& v, bool with_identity) {
    Sha256 h;
    const char tag[] = "surlens-volume-v1";
    h.Add(tag, sizeof(tag));
    for (int a = 0; a < 3; ++a) h.AddValue<std::int64_t>(v.dims[a]);
    for (int a = 0; a < 3; ++a) h.AddValue<double>(v.spacing[a]);
    for (int a = 0; a < 3; ++a) h.AddValue<double>(v.origin[a]);
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) h.AddValue<double>(v.axes[a][b]);
    }
    h.AddValue<std::uint8_t>(static_cast<std::uint8_t>(v.type));
    h.AddValue<double>(v.slope);
    h.AddValue<double>(v.intercept);
    h.AddValue<std::uint8_t>(v.is_label_map ? 1 : 0);
    if (!v.label_table.empty()) {
        // Only volumes with a label table hash one, so every other id stays what it was.
        const char labels[] = "labels";
        h.Add(labels, sizeof(labels));
        h.AddValue<std::uint64_t>(v.label_table.size());
        for (const LabelInfo& l : v.label_table) {
            h.AddValue<std::int64_t>(l.value);
            h.Add(l.rgba.data(), l.rgba.size());
            h.AddValue<std::uint64_t>(l.name.size());
            h.Add(l.name.data(), l.name.size());
        }
    }
    if (with_identity && !v.identity.Empty()) {
        // Only DICOM series hash one, so every other id stays what it was.
        const char dicom[] = "dicom";
        h.Add(dicom, sizeof(dicom));
        const DicomIdentity& d = v.identity;
        for (const std::string* f :
             {&d.study_uid, &d.series_uid, &d.patient_name, &d.patient_id, &d.birth_date, &d.sex,
              &d.study_date, &d.study_description, &d.accession, &d.series_description}) {
            h.AddValue<std::uint64_t>(f->size());
            h.Add(f->data(), f->size());
        }
        h.AddValue<std::int64_t>(d.series_number);
    }
    h.AddValue<std::uint64_t>(v.data.size());
    h.Add(v.data.data(), v.data.size());
    return h.Hex();
}

}  // namespace

std::string ContentId(const Volume& v) { return ContentIdOf(v, true); }

bool LooksLikeId(const std::string& id) {
    if (id.size() != 64) return false;
    return std::all_of(id.begin(), id.end(),
                       [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

VolumeStore::VolumeStore(fs::path state_dir, std::uint64_t cache_bytes, ReadLimits limits)
    : volumes_dir_(state_dir / "volumes"),
      tmp_dir_(state_dir / "tmp"),
      quarantine_dir_(state_dir / "quarantine"),
      cache_budget_(cache_bytes),
      limits_(limits) {}

std::size_t VolumeStore::Open(std::vector<std::string>* problems) {
    std::error_code ec;
    fs::create_directories(volumes_dir_, ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable, "state folder: cannot create " + volumes_dir_.string() +
                                          " (" + ec.message() + "); check --state-dir.");
    }
    // Temporary files of an earlier run are garbage.
    fs::remove_all(tmp_dir_, ec);
    fs::create_directories(tmp_dir_, ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable, "state folder: cannot create " + tmp_dir_.string() + " (" +
                                          ec.message() + "); check --state-dir.");
    }
    std::map<std::string, std::shared_ptr<const VolumeEntry>> found;
    for (fs::directory_iterator it(volumes_dir_, ec), end; !ec && it != end; it.increment(ec)) {
        const fs::path dir = it->path();
        const std::string name = dir.filename().string();
        if (!LooksLikeId(name)) {
            // Half-written entries of a crashed Put (".tmp-...") and anything foreign.
            if (name.rfind(".tmp-", 0) == 0) fs::remove_all(dir, ec);
            continue;
        }
        try {
            auto entry = ReadEntry(dir);
            found[entry->id] = std::move(entry);
        } catch (const Error& e) {
            const std::string notice = Quarantine(dir, name, e.what());
            if (problems) problems->push_back(notice);
        }
    }
    std::lock_guard<std::mutex> lock(mutex_);
    entries_ = std::move(found);
    return entries_.size();
}

std::shared_ptr<const VolumeEntry> VolumeStore::ReadEntry(const fs::path& dir) const {
    const std::string id = dir.filename().string();
    const fs::path meta = dir / "meta.json";
    const std::string what = "meta.json of volume " + id;
    std::error_code ec;
    const auto size = fs::file_size(meta, ec);
    if (ec) Fail(ErrorCode::kInvalidArgument, what + ": missing (an interrupted write).");
    if (size > kMaxMetaBytes) Fail(ErrorCode::kInvalidArgument, what + ": larger than 4 MiB.");
    std::ifstream in(meta, std::ios::binary);
    std::string text(static_cast<std::size_t>(size), '\0');
    in.read(text.data(), static_cast<std::streamsize>(size));
    if (!in) Fail(ErrorCode::kInvalidArgument, what + ": cannot be read.");

    json::error_code jec;
    json::value root = ParseJsonExact(text, jec);
    if (jec || !root.is_object()) Fail(ErrorCode::kInvalidArgument, what + ": not a JSON object.");
    const Reader r{root.get_object(), what};
    if (r.String("format") != kFormat || r.Int("version") != kVersion) {
        Fail(ErrorCode::kInvalidArgument, what + ": not a surlens-volume version 1 file.");
    }
    if (r.String("id") != id) Fail(ErrorCode::kInvalidArgument, what + ": the id does not match.");
    if (r.String("byte_order") != "little") {
        Fail(ErrorCode::kInvalidArgument, what + ": the voxels are not little endian.");
    }

    auto e = std::make_shared<VolumeEntry>();
    e->id = id;
    e->name = SafeName(r.String("name"));
    Volume& h = e->header;
    const json::array& dims = r.Array(r.At("dims"), "dims", 3, 3);
    for (std::size_t a = 0; a < 3; ++a) {
        const std::uint64_t d = r.UInt(dims[a], "dims");
        if (d < 1 || d > static_cast<std::uint64_t>(limits_.max_dim)) {
            Fail(ErrorCode::kInvalidArgument,
                 what + ": a dimension is outside 1.." + std::to_string(limits_.max_dim) + ".");
        }
        h.dims[a] = static_cast<std::int64_t>(d);
    }
    h.spacing = r.Vec3(r.At("spacing"), "spacing");
    h.origin = r.Vec3(r.At("origin"), "origin");
    const json::array& axes = r.Array(r.At("axes"), "axes", 3, 3);
    for (std::size_t a = 0; a < 3; ++a) h.axes[a] = r.Vec3(axes[a], "axes");
    if (!ParseScalarType(r.String("type"), &h.type)) {
        Fail(ErrorCode::kInvalidArgument, what + ": unknown scalar type.");
    }
    h.slope = r.Double("slope");
    h.intercept = r.Double("intercept");
    h.frames = r.Int("frames");
    h.frame = r.Int("frame");
    h.is_label_map = r.Bool("label_map");
    ReadLabelTable(r, &h);
    h.description = r.String("description");
    h.modality = r.String("modality");
    for (const auto& w : r.Array(r.At("warnings"), "warnings", 0, 1000)) {
        if (!w.is_string()) Fail(ErrorCode::kInvalidArgument, what + ": a warning is not text.");
        h.warnings.emplace_back(w.get_string());
    }
    for (int a = 0; a < 3; ++a) {
        if (!(h.spacing[a] > 0)) Fail(ErrorCode::kInvalidArgument, what + ": spacing must be > 0.");
    }
    e->native_bytes = CheckedVoxelBytes(h.dims, h.type, limits_, what);
    if (r.UInt(r.At("voxel_bytes"), "voxel_bytes") != e->native_bytes) {
        Fail(ErrorCode::kInvalidArgument, what + ": voxel_bytes does not match dims and type.");
    }
    const auto raw_size = fs::file_size(dir / "voxels.raw", ec);
    if (ec || raw_size != e->native_bytes) {
        Fail(ErrorCode::kInvalidArgument, "voxels.raw of volume " + id + ": missing or not " +
                                              std::to_string(e->native_bytes) + " bytes long.");
    }
    const json::array& range = r.Array(r.At("value_range"), "value_range", 2, 2);
    e->value_range = {r.Double(range[0], "value_range"), r.Double(range[1], "value_range")};
    const json::value& hv = r.At("histogram");
    if (!hv.is_object())
        Fail(ErrorCode::kInvalidArgument, what + ": 'histogram' is not an object.");
    const Reader hr{hv.get_object(), what + " (histogram)"};
    e->histogram.lo = hr.Double("lo");
    e->histogram.hi = hr.Double("hi");
    e->histogram.background = hr.Double("background");
    e->histogram.non_finite = hr.UInt(hr.At("non_finite"), "non_finite");
    for (const auto& c : hr.Array(hr.At("counts"), "counts", 1, 65536)) {
        e->histogram.counts.push_back(hr.UInt(c, "counts"));
    }
    e->created_unix = r.Int("created_unix");
    if (const json::value* dv = root.get_object().if_contains("dicom")) {  // optional: DICOM only
        if (!dv->is_object())
            Fail(ErrorCode::kInvalidArgument, what + ": 'dicom' is not an object.");
        const Reader dr{dv->get_object(), what + " (dicom)"};
        DicomIdentity& d = h.identity;
        d.study_uid = dr.String("study_uid");
        d.series_uid = dr.String("series_uid");
        d.patient_name = dr.String("patient_name");
        d.patient_id = dr.String("patient_id");
        d.birth_date = dr.String("birth_date");
        d.sex = dr.String("sex");
        d.study_date = dr.String("study_date");
        d.study_description = dr.String("study_description");
        d.accession = dr.String("accession");
        d.series_description = dr.String("series_description");
        d.series_number = dr.Int("series_number");
        d.instances = dr.Int("instances");
    }
    if (root.get_object().if_contains("frame_group")) {  // optional: 4-D frames loaded together
        e->frame_group = r.String("frame_group");
        if (!LooksLikeId(e->frame_group)) {
            Fail(ErrorCode::kInvalidArgument, what + ": 'frame_group' is not a volume id.");
        }
    }
    return e;
}

namespace {

std::string MetaJson(const VolumeEntry& e) {
    const Volume& h = e.header;
    json::object o;
    o["format"] = kFormat;
    o["version"] = kVersion;
    o["id"] = e.id;
    o["name"] = e.name;
    o["byte_order"] = "little";
    o["dims"] = json::array{h.dims[0], h.dims[1], h.dims[2]};
    o["spacing"] = Vec(h.spacing);
    o["origin"] = Vec(h.origin);
    o["axes"] = json::array{Vec(h.axes[0]), Vec(h.axes[1]), Vec(h.axes[2])};
    o["type"] = ScalarTypeName(h.type);
    o["slope"] = h.slope;
    o["intercept"] = h.intercept;
    o["frames"] = h.frames;
    o["frame"] = h.frame;
    o["label_map"] = h.is_label_map;
    if (!h.label_table.empty()) {
        json::array labels;
        for (const LabelInfo& l : h.label_table) {
            json::object lo;
            lo["value"] = l.value;
            lo["name"] = l.name;
            lo["rgba"] = json::array{l.rgba[0], l.rgba[1], l.rgba[2], l.rgba[3]};
            labels.emplace_back(std::move(lo));
        }
        o["labels"] = std::move(labels);
        o["label_source"] = h.label_source;
    }
    o["description"] = h.description;
    o["modality"] = h.modality;
    json::array warnings;
    for (const auto& w : h.warnings) warnings.emplace_back(w);
    o["warnings"] = std::move(warnings);
    o["voxel_bytes"] = e.native_bytes;
    o["value_range"] = json::array{e.value_range[0], e.value_range[1]};
    json::object hist;
    hist["lo"] = e.histogram.lo;
    hist["hi"] = e.histogram.hi;
    hist["background"] = e.histogram.background;
    hist["non_finite"] = e.histogram.non_finite;
    json::array counts;
    for (auto c : e.histogram.counts) counts.emplace_back(c);
    hist["counts"] = std::move(counts);
    o["histogram"] = std::move(hist);
    o["created_unix"] = e.created_unix;
    if (!h.identity.Empty()) {  // optional: DICOM series only
        const DicomIdentity& d = h.identity;
        o["dicom"] = json::object{
            {"study_uid", d.study_uid},         {"series_uid", d.series_uid},
            {"patient_name", d.patient_name},   {"patient_id", d.patient_id},
            {"birth_date", d.birth_date},       {"sex", d.sex},
            {"study_date", d.study_date},       {"study_description", d.study_description},
            {"accession", d.accession},         {"series_description", d.series_description},
            {"series_number", d.series_number}, {"instances", d.instances}};
    }
    if (!e.frame_group.empty()) o["frame_group"] = e.frame_group;
    return json::serialize(o);
}

}  // namespace

void VolumeStore::PublishStaged(const VolumeEntry& e, const fs::path& staged) const {
    const fs::path final_dir = volumes_dir_ / e.id;
    std::error_code ec;
    const std::string text = MetaJson(e);
    WriteBytes(staged / "meta.json", text.data(), text.size());
    fs::remove_all(final_dir, ec);  // a stale copy dropped earlier
    fs::rename(staged, final_dir, ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable,
             "volume store: cannot move a new volume into place in the state folder.");
    }
}

fs::path VolumeStore::StageVoxels(const Volume& v) const {
    const fs::path tmp = volumes_dir_ / (".tmp-new-" + RandomHex());
    std::error_code ec;
    fs::create_directories(tmp, ec);
    if (ec) {
        Fail(ErrorCode::kUnavailable,
             "volume store: cannot create a folder in the state folder; check --state-dir.");
    }
    try {
        WriteBytes(tmp / "voxels.raw", v.data.data(), v.data.size());
    } catch (...) {
        fs::remove_all(tmp, ec);
        throw;
    }
    return tmp;
}

VolumeStore::PutResult VolumeStore::Put(Volume&& volume, const std::string& name,
                                        const std::string& frame_group) {
    volume.Validate(name);
    CheckedVoxelBytes(volume.dims, volume.type, limits_, name);
    // The content id (SHA-256 over every voxel, the longest step: about 0.5 s for 100 MiB on a
    // 2 GHz core) runs beside the histogram, the value range and the voxels' write to disk.
    std::string id;
    std::exception_ptr hash_error;
    std::thread hasher([&] {
        try {
            id = ContentId(volume);
        } catch (...) {
            hash_error = std::current_exception();
        }
    });
    Histogram histogram;
    std::array<double, 2> range{};
    fs::path staged;
    std::exception_ptr work_error;
    try {
        histogram = ComputeHistogram(volume, 256);
        range = volume.ValueRange();
        staged = StageVoxels(volume);
    } catch (...) {
        work_error = std::current_exception();
    }
    hasher.join();
    struct DropStaged {  // unless it became the entry's folder
        fs::path& dir;
        ~DropStaged() {
            std::error_code ec;
            if (!dir.empty()) fs::remove_all(dir, ec);
        }
    } drop{staged};
    if (hash_error) std::rethrow_exception(hash_error);
    if (work_error) std::rethrow_exception(work_error);

    std::lock_guard<std::mutex> write(write_mutex_);
    {
        std::lock_guard<std::mutex> lock(mutex_);
        auto it = entries_.find(id);
        if (it != entries_.end()) {
            auto existing = it->second;
            if (!cache_.count(id)) {
                CacheLocked(id, std::make_shared<const Volume>(std::move(volume)));
            }
            if (frame_group.empty() || existing->frame_group == frame_group) {
                return {existing, false};
            }
        }
    }
    if (auto existing = Find(id)) {
        // Stored alone before, now loaded with its other frames: the group goes into its
        // meta.json (written beside, then renamed over it) and its entry.
        auto regrouped = std::make_shared<VolumeEntry>(*existing);
        regrouped->frame_group = frame_group;
        const fs::path meta = volumes_dir_ / id / "meta.json";
        const fs::path tmp = volumes_dir_ / id / (".meta-" + RandomHex());
        const std::string text = MetaJson(*regrouped);
        WriteBytes(tmp, text.data(), text.size());
        std::error_code ec;
        fs::rename(tmp, meta, ec);
        if (ec) {
            fs::remove(tmp, ec);
            Fail(ErrorCode::kUnavailable, "volume store: cannot update a volume's meta.json.");
        }
        std::lock_guard<std::mutex> lock(mutex_);
        entries_[id] = regrouped;
        return {regrouped, false};
    }
    auto e = std::make_shared<VolumeEntry>();
    e->id = id;
    e->name = SafeName(name);
    e->native_bytes = volume.data.size();
    e->histogram = std::move(histogram);
    e->value_range = range;
    e->created_unix = NowUnix();
    e->frame_group = frame_group;
    {
        Volume& h = e->header;
        h.dims = volume.dims;
        h.spacing = volume.spacing;
        h.origin = volume.origin;
        h.axes = volume.axes;
        h.type = volume.type;
        h.slope = volume.slope;
        h.intercept = volume.intercept;
        h.frames = volume.frames;
        h.frame = volume.frame;
        h.is_label_map = volume.is_label_map;
        h.label_table = volume.label_table;
        h.label_source = volume.label_source;
        h.description = volume.description;
        h.modality = volume.modality;
        h.warnings = volume.warnings;
        h.identity = volume.identity;
    }
    PublishStaged(*e, staged);
    staged.clear();
    std::lock_guard<std::mutex> lock(mutex_);
    entries_[id] = e;
    CacheLocked(id, std::make_shared<const Volume>(std::move(volume)));
    return {e, true};
}

void VolumeStore::CacheLocked(const std::string& id, std::shared_ptr<const Volume> v) {
    if (cache_.count(id)) return;
    lru_.push_front(id);
    cached_bytes_ += v->data.size();
    cache_[id] = Cached{std::move(v), lru_.begin()};
    // Evict the least recently used, never the newest.
    while (cached_bytes_ > cache_budget_ && lru_.size() > 1) {
        const std::string victim = lru_.back();
        lru_.pop_back();
        auto it = cache_.find(victim);
        if (it != cache_.end()) {
            cached_bytes_ -= it->second.volume->data.size();
            cache_.erase(it);
        }
    }
}

std::vector<std::shared_ptr<const VolumeEntry>> VolumeStore::List() const {
    std::vector<std::shared_ptr<const VolumeEntry>> out;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        for (const auto& [id, e] : entries_) out.push_back(e);
    }
    std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
        return a->created_unix < b->created_unix;
    });
    return out;
}

std::shared_ptr<const VolumeEntry> VolumeStore::Find(const std::string& id) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(id);
    return it == entries_.end() ? nullptr : it->second;
}

std::shared_ptr<const VolumeEntry> VolumeStore::Info(const std::string& id) const {
    auto e = Find(id);
    if (!e) {
        if (id.empty()) Fail(ErrorCode::kInvalidArgument, "volume id: empty; give a volume's id.");
        std::string shown = id.substr(0, 80);
        Fail(ErrorCode::kNotFound,
             "volume '" + shown +
                 "' is not loaded; ListVolumes shows the ids, LoadVolume adds one.");
    }
    return e;
}

std::shared_ptr<const Volume> VolumeStore::ReadVoxels(const VolumeEntry& e) const {
    const fs::path path = volumes_dir_ / e.id / "voxels.raw";
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (ec || size != e.native_bytes) {
        Fail(ErrorCode::kNotFound,
             "volume " + e.id + ": its stored voxels are missing or damaged.");
    }
    auto v = std::make_shared<Volume>(e.header);
    v->data.resize(e.native_bytes);
    std::ifstream in(path, std::ios::binary);
    char* p = reinterpret_cast<char*>(v->data.data());
    std::uint64_t left = e.native_bytes;
    while (left > 0 && in) {
        const std::uint64_t n = std::min<std::uint64_t>(left, 64u << 20);
        in.read(p, static_cast<std::streamsize>(n));
        p += n;
        left -= n;
    }
    if (!in) Fail(ErrorCode::kNotFound, "volume " + e.id + ": its stored voxels cannot be read.");
    v->Validate("stored volume " + e.id);
    if (ContentId(*v) != e.id && (v->identity.Empty() || ContentIdOf(*v, false) != e.id)) {
        Fail(ErrorCode::kNotFound, "volume " + e.id + ": its stored voxels are damaged.");
    }
    return v;
}

std::shared_ptr<const Volume> VolumeStore::Get(const std::string& id) {
    auto entry = Info(id);
    {
        std::lock_guard<std::mutex> lock(mutex_);
        auto it = cache_.find(id);
        if (it != cache_.end()) {
            lru_.splice(lru_.begin(), lru_, it->second.lru);
            return it->second.volume;
        }
    }
    std::lock_guard<std::mutex> load(load_mutex_);
    {
        std::lock_guard<std::mutex> lock(mutex_);
        auto it = cache_.find(id);  // loaded by another caller while we waited
        if (it != cache_.end()) {
            lru_.splice(lru_.begin(), lru_, it->second.lru);
            return it->second.volume;
        }
    }
    std::shared_ptr<const Volume> v;
    try {
        v = ReadVoxels(*entry);
    } catch (const Error& e) {
        // Out of the catalogue, so loading the file again stores a fresh copy; the files are kept.
        std::lock_guard<std::mutex> write(write_mutex_);
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!entries_.erase(id)) {
                Fail(ErrorCode::kNotFound,
                     "volume " + id + " was deleted while it was being read.");
            }
        }
        const std::string notice = Quarantine(volumes_dir_ / id, id, e.what());
        std::cerr << "surlens-server: warning: " << notice << "\n";
        Fail(ErrorCode::kNotFound, notice);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    if (!entries_.count(id)) {
        Fail(ErrorCode::kNotFound, "volume " + id + " was deleted while it was being read.");
    }
    CacheLocked(id, v);
    return v;
}

std::shared_ptr<const Volume> VolumeStore::InMemory(const std::string& id) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = cache_.find(id);
    return it == cache_.end() ? nullptr : it->second.volume;
}

bool VolumeStore::Remove(const std::string& id) {
    std::lock_guard<std::mutex> write(write_mutex_);
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!entries_.erase(id)) return false;
        auto it = cache_.find(id);
        if (it != cache_.end()) {
            cached_bytes_ -= it->second.volume->data.size();
            lru_.erase(it->second.lru);
            cache_.erase(it);
        }
    }
    std::error_code ec;
    // Rename first so a crash mid-delete leaves a ".tmp-" folder that Open() clears.
    const fs::path doomed = volumes_dir_ / (".tmp-del-" + id + "-" + RandomHex());
    fs::rename(volumes_dir_ / id, doomed, ec);
    fs::remove_all(ec ? volumes_dir_ / id : doomed, ec);
    return true;
}

std::string VolumeStore::Quarantine(const fs::path& dir, const std::string& id,
                                    const std::string& why) {
    const std::string shown = LooksLikeId(id) ? id : SafeName(id).substr(0, 80);
    const std::string name = shown + "-" + std::to_string(NowUnix()) + "-" + RandomHex();
    std::error_code ec;
    fs::create_directories(quarantine_dir_, ec);
    if (!ec) fs::rename(dir, quarantine_dir_ / name, ec);
    std::string notice = "volume " + shown + " failed its integrity check (" + why + ")";
    if (ec) {
        // Left where it is: never deleted. Open() quarantines it again at the next start.
        notice += "; it could not be moved aside (" + ec.message() +
                  ") and stays in the state folder, out of the catalogue; load the file again.";
    } else {
        notice += "; its files were kept in quarantine/" + name +
                  " under the state folder; load the file again.";
    }
    std::lock_guard<std::mutex> lock(mutex_);
    notices_.push_back(notice);
    return notice;
}

std::vector<std::string> VolumeStore::Notices() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return notices_;
}

std::size_t VolumeStore::Count() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return entries_.size();
}

std::uint64_t VolumeStore::CachedBytes() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return cached_bytes_;
}

}  // namespace surlens::server
