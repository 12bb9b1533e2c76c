// Counters and gauges the daemon exposes at /metrics in the Prometheus text format (0.0.4).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>

#include "renderer/scene.h"

namespace surlens::server {

class Metrics {
  public:
    void FrameDone(Quality quality, double render_ms);
    void BytesSent(std::uint64_t bytes) { bytes_sent_ += bytes; }
    void Error(const std::string& code);
    void SessionOpened() { ++sessions_; }
    void SessionClosed() { --sessions_; }
    void UpdateReceived() { ++updates_; }
    void UpdateCoalesced() { ++coalesced_; }
    // Progressive stills (server/view_scheduler.h): first passes sent, stills cancelled by a newer
    // update before they were done.
    void StillPreview() { ++still_previews_; }
    void StillCancelled() { ++stills_cancelled_; }
    // H.264 moving frames (server/h264_stream.h): frames and key frames sent, and the encoders
    // the views hold now (each holds its reference frames: memory).
    void H264Frame(bool key) {
        ++h264_frames_;
        if (key) ++h264_key_frames_;
    }
    void H264EncoderOpened() { ++h264_encoders_; }
    void H264EncoderClosed() { --h264_encoders_; }
    // A mesh job that ran (refusals before it was queued count as errors only), from the HTTP
    // route or gRPC; `ms` from the start of the job to the file written.
    void MeshDone(bool http, bool ok, double ms, std::uint64_t triangles);
    // The DICOM storage node: associations accepted, instances stored (new ones, with their
    // bytes), refusals by reason (calling_ae, called_ae, host, busy, invalid, mismatch, quota,
    // too_large, io, assembly, internal), series turned into volumes.
    void DicomAssociation() { ++dicom_associations_; }
    void DicomInstance(std::uint64_t bytes) {
        ++dicom_instances_;
        dicom_bytes_ += bytes;
    }
    void DicomRefused(const std::string& reason);
    void DicomSeriesAssembled() { ++dicom_series_; }

    std::int64_t Sessions() const { return sessions_; }
    std::uint64_t Frames(Quality q) const { return frames_[static_cast<int>(q)]; }
    std::uint64_t Updates() const { return updates_; }
    std::uint64_t Coalesced() const { return coalesced_; }
    std::uint64_t StillPreviews() const { return still_previews_; }
    std::uint64_t StillsCancelled() const { return stills_cancelled_; }

    struct Gauges {
        std::size_t volumes = 0;
        std::uint64_t cached_volume_bytes = 0;
        std::uint64_t gpu_memory_bytes = 0;
        std::size_t render_queue = 0;
        std::size_t mesh_queue = 0;
        std::string backend;
    };
    // The exposition text; gauges are sampled by the caller.
    std::string Render(const Gauges& g) const;

  private:
    static constexpr std::array<double, 12> kBuckets = {1,   2,   5,   10,   20,   50,
                                                        100, 200, 500, 1000, 2000, 5000};
    std::array<std::atomic<std::uint64_t>, 3> frames_{};
    std::atomic<std::uint64_t> bytes_sent_{0};
    std::atomic<std::uint64_t> still_previews_{0};
    std::atomic<std::uint64_t> stills_cancelled_{0};
    std::atomic<std::uint64_t> h264_frames_{0}, h264_key_frames_{0};
    std::atomic<std::int64_t> h264_encoders_{0};
    std::atomic<std::int64_t> sessions_{0};
    std::atomic<std::uint64_t> updates_{0};
    std::atomic<std::uint64_t> coalesced_{0};
    std::array<std::atomic<std::uint64_t>, 4> mesh_jobs_{};  // [http][ok]
    std::atomic<std::uint64_t> mesh_triangles_{0};
    std::atomic<std::uint64_t> dicom_associations_{0}, dicom_instances_{0}, dicom_bytes_{0},
        dicom_series_{0};

    mutable std::mutex mutex_;                                         // histogram and error map
    std::array<std::uint64_t, kBuckets.size() + 1> render_buckets_{};  // last: +Inf
    double render_sum_ = 0;
    std::uint64_t render_count_ = 0;
    std::map<std::string, std::uint64_t> errors_;
    double mesh_ms_sum_ = 0;
    std::uint64_t mesh_ms_count_ = 0;
    std::map<std::string, std::uint64_t> dicom_refusals_;
};

}  // namespace surlens::server
