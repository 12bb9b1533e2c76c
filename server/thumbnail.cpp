#include "server/thumbnail.h"

#include <algorithm>
#include <atomic>
#include <list>
#include <mutex>
#include <string>
#include <utility>

#include "renderer/error.h"
#include "renderer/transfer_function.h"
#include "server/frames.h"
#include "server/pacs_client.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

struct Cached {
    std::string key;  // volume id / size
    std::string png;
    int width = 0, height = 0;
};

class ThumbnailCache {
  public:
    bool Get(const std::string& key, Cached* out) {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto it = entries_.begin(); it != entries_.end(); ++it) {
            if (it->key != key) continue;
            entries_.splice(entries_.begin(), entries_, it);  // most recent first
            *out = entries_.front();
            return true;
        }
        return false;
    }
    void Put(Cached c) {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto it = entries_.begin(); it != entries_.end(); ++it) {
            if (it->key == c.key) {
                entries_.erase(it);
                break;
            }
        }
        entries_.push_front(std::move(c));
        while (entries_.size() > kThumbnailCacheEntries) entries_.pop_back();
    }

  private:
    std::mutex mutex_;
    std::list<Cached> entries_;
};

ThumbnailCache& Cache() {
    static ThumbnailCache cache;
    return cache;
}

std::atomic<int> renders_running{0};

struct RenderSlot {
    RenderSlot() {
        if (renders_running.fetch_add(1) >= kMaxThumbnailRenders) {
            renders_running.fetch_sub(1);
            Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   "thumbnail: " + std::to_string(kMaxThumbnailRenders) +
                       " thumbnails are being rendered already; retry shortly.");
        }
    }
    ~RenderSlot() { renders_running.fetch_sub(1); }
    RenderSlot(const RenderSlot&) = delete;
    RenderSlot& operator=(const RenderSlot&) = delete;
};

// The volume made of the series: the one the archive assembled last, else the newest loaded one
// whose DICOM identity names the series (a DICOM folder under a data root).
std::shared_ptr<const VolumeEntry> SeriesVolume(DaemonContext& core, const std::string& study,
                                                const std::string& series) {
    const std::string assembled = core.dicom_archive.AssembledId(study, series);
    if (!assembled.empty()) {
        if (auto e = core.store.Find(assembled)) return e;
    }
    std::shared_ptr<const VolumeEntry> found;
    for (const auto& e : core.store.List()) {
        const DicomIdentity& id = e->header.identity;
        if (id.study_uid == study && id.series_uid == series) found = e;
    }
    return found;
}

std::int64_t ArchivedFiles(const DicomArchive& archive, const std::string& study,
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

// Looking along the slice stacking direction (i x j), rows down and columns to the right, as a
// slice is shown: a slab MIP of the series, the picture a reader recognises its series by.
// Orthographic, the whole i-j extent in the square.
void SliceViewCamera(const Volume& v, pb::Camera* cam) {
    const Vec3d& i = v.axes[0];
    const Vec3d& j = v.axes[1];
    const Vec3d n{i[1] * j[2] - i[2] * j[1], i[2] * j[0] - i[0] * j[2], i[0] * j[1] - i[1] * j[0]};
    const Vec3d c =
        v.IndexToLps(static_cast<double>(v.dims[0] - 1) / 2, static_cast<double>(v.dims[1] - 1) / 2,
                     static_cast<double>(v.dims[2] - 1) / 2);
    double extent[3];
    for (int a = 0; a < 3; ++a) extent[a] = static_cast<double>(v.dims[a]) * v.spacing[a];
    const double away = extent[0] + extent[1] + extent[2] + 10;
    cam->set_orthographic(true);
    cam->mutable_position()->set_x(c[0] - n[0] * away);
    cam->mutable_position()->set_y(c[1] - n[1] * away);
    cam->mutable_position()->set_z(c[2] - n[2] * away);
    cam->mutable_focal_point()->set_x(c[0]);
    cam->mutable_focal_point()->set_y(c[1]);
    cam->mutable_focal_point()->set_z(c[2]);
    cam->mutable_view_up()->set_x(-j[0]);
    cam->mutable_view_up()->set_y(-j[1]);
    cam->mutable_view_up()->set_z(-j[2]);
    cam->set_parallel_scale(std::max(extent[0], extent[1]) / 2 * 1.02);
}

}  // namespace

pb::Thumbnail MakeThumbnail(DaemonContext& core, const pb::ThumbnailRequest& req) {
    const std::string& study = req.study_instance_uid();
    const std::string& series = req.series_instance_uid();
    if (!IsDicomUid(study)) {
        Fail(ErrorCode::kInvalidArgument,
             "thumbnail.study_instance_uid: not a DICOM UID (digits and dots, at most 64 "
             "characters).");
    }
    if (!IsDicomUid(series)) {
        Fail(ErrorCode::kInvalidArgument,
             "thumbnail.series_instance_uid: not a DICOM UID (digits and dots, at most 64 "
             "characters).");
    }
    const int size = req.size() == 0 ? kMaxThumbnailSize : req.size();
    if (size < kMinThumbnailSize || size > kMaxThumbnailSize) {
        Fail(ErrorCode::kInvalidArgument,
             "thumbnail.size: give " + std::to_string(kMinThumbnailSize) + " to " +
                 std::to_string(kMaxThumbnailSize) +
                 " pixels (0: " + std::to_string(kMaxThumbnailSize) + ").");
    }
    pb::Thumbnail out;
    out.set_request_id(req.request_id());
    out.set_study_instance_uid(study);
    out.set_series_instance_uid(series);

    if (const auto entry = SeriesVolume(core, study, series)) {
        out.set_volume_id(entry->id);
        const std::string key = entry->id + "/" + std::to_string(size);
        Cached c;
        if (!Cache().Get(key, &c)) {
            RenderSlot slot;
            pb::Scene scene;
            scene.set_volume_id(entry->id);
            SliceViewCamera(entry->header, scene.mutable_camera());
            scene.mutable_transfer_function()->set_preset(
                DefaultPreset(entry->header.modality, entry->value_range[0], true));
            scene.mutable_settings()->set_mode(pb::BLEND_MODE_MIP);
            scene.mutable_settings()->set_quality(pb::QUALITY_STILL);
            scene.mutable_settings()->set_format(pb::IMAGE_FORMAT_PNG);
            scene.set_width(size);
            scene.set_height(size);
            pb::Frame f = RenderSceneFrame(core, scene, Quality::kStill, 0, Clock::now());
            c.key = key;
            c.png = std::move(*f.mutable_image());
            c.width = f.width();
            c.height = f.height();
            Cache().Put(c);
        }
        out.set_available(true);
        out.set_width(c.width);
        out.set_height(c.height);
        out.set_png(std::move(c.png));
        return out;
    }

    const std::int64_t archived = ArchivedFiles(core.dicom_archive, study, series);
    if (archived > 0) {
        out.set_reason(std::to_string(archived) +
                       " image(s) received, not yet a volume: the series is still arriving or "
                       "its sender did not complete it.");
        return out;
    }
    auto pacs = MakePacsClient(core.config);
    if (!pacs) {
        Fail(ErrorCode::kNotFound,
             "thumbnail: the series is neither loaded nor in the daemon's archive, and no PACS "
             "is configured.");
    }
    if (pacs->SearchSeries(study, series).empty()) {
        Fail(ErrorCode::kNotFound,
             "thumbnail: the series is neither loaded, nor in the daemon's archive, nor on the "
             "PACS (" +
                 pacs->Display() + ").");
    }
    out.set_reason("not retrieved yet: the series is on the PACS only; load it to see it.");
    return out;
}

}  // namespace surlens::server
