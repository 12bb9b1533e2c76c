// Previews of a series while its images arrive from the PACS (LoadVolumeRequest.preview_width,
// docs/PACS.md): over a hospital link a 512x512x200 CT takes half a minute, and the reader should
// see the study build up instead of a progress bar. A preview is a 3-D frame of the images
// archived so far, assembled by the same DICOM reader as the final volume and rendered by the
// same renderer (interactive quality, the volume's default preset), framed as the whole series
// will be (the zoom the final view has) so that the picture grows rather than jumps. It is marked
// as what it is: a LoadProgress with images_received of images_expected, never a volume (nothing is
// stored, no id exists).
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "server/daemon_context.h"
#include "surlens/v1/surlens.pb.h"

namespace surlens::server {

namespace pb = surlens::v1;

constexpr int kMaxPreviewSide = 1024;
// The first preview comes once the retrieve has run this long (a loopback retrieve of a whole CT
// ends before it, and a preview would only delay the real frame) ...
constexpr double kFirstPreviewAfterS = 1.0;
// ... and the next ones after at least this long, or three times what the last one cost (reading
// the archived images again and rendering), whichever is longer: previews take at most about a
// quarter of the load's time.
constexpr double kPreviewIntervalS = 1.0;

// INVALID_ARGUMENT unless preview_width and preview_height are both 0 or both 1..kMaxPreviewSide.
void CheckPreviewSize(const pb::LoadVolumeRequest& req);

using PreviewFn = std::function<void(pb::LoadProgress&&)>;

class SeriesPreviewer {
  public:
    // Renders nothing unless width and height are positive and `send` is set. `expected`: the
    // images the PACS lists for the series (frames the preview as the whole series).
    SeriesPreviewer(DaemonContext& core, std::filesystem::path series_dir, std::string series_uid,
                    int width, int height, std::int64_t expected, PreviewFn send);

    // The retrieve's progress: `received` images archived so far, `fraction` the load's own.
    // Makes and sends a preview when one is due. Never throws: a preview that cannot be made (too
    // few images yet, a reader error on a partial series) is skipped.
    void Received(std::int64_t received, double fraction);

    int sent() const { return sent_; }

  private:
    void Make(std::int64_t received, double fraction);

    DaemonContext& core_;
    const std::filesystem::path dir_;
    const std::string series_;
    const int width_, height_;
    const std::int64_t expected_;
    const PreviewFn send_;
    const std::chrono::steady_clock::time_point start_;
    std::chrono::steady_clock::time_point next_;
    std::int64_t last_received_ = 0;
    int sent_ = 0;
};

}  // namespace surlens::server
