// Thumbnails of DICOM series for the viewer's studies panel (ThumbnailRequest, docs/PACS.md): a
// small maximum intensity projection of the series' volume along its slice direction (rows down,
// as a slice is shown), rendered with the daemon's renderer at still quality. Runs on the job pool;
// throws surlens::Error / ApiError like any request.
//
// Only a series the daemon has as a volume gets an image: nothing is retrieved from the PACS for a
// thumbnail (a series only there, or one still arriving, answers available = false with a
// reason). Bounded: at most kMaxThumbnailRenders render at once (RESOURCE_EXHAUSTED beyond, to be
// retried), and the last kThumbnailCacheEntries images are kept, by volume id (a content address)
// and size, so that reopening a study renders nothing.
#pragma once

#include "server/daemon_context.h"

namespace surlens::server {

constexpr int kMaxThumbnailSize = 128;
constexpr int kMinThumbnailSize = 16;
constexpr int kMaxThumbnailRenders = 2;
constexpr std::size_t kThumbnailCacheEntries = 256;

// The thumbnail of the request's series. INVALID_ARGUMENT for malformed UIDs or size; NOT_FOUND
// for a series that is neither a volume, nor in the archive, nor on the PACS; the PACS's error
// when it must be asked and cannot answer.
pb::Thumbnail MakeThumbnail(DaemonContext& core, const pb::ThumbnailRequest& req);

}  // namespace surlens::server
