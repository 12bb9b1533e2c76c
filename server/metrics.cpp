#include "server/metrics.h"

#include <sstream>

namespace surlens::server {

void Metrics::FrameDone(Quality quality, double render_ms) {
    ++frames_[static_cast<std::size_t>(quality)];
    std::lock_guard<std::mutex> lock(mutex_);
    std::size_t b = 0;
    while (b < kBuckets.size() && render_ms > kBuckets[b]) ++b;
    ++render_buckets_[b];
    render_sum_ += render_ms;
    ++render_count_;
}

void Metrics::MeshDone(bool http, bool ok, double ms, std::uint64_t triangles) {
    ++mesh_jobs_[(http ? 2u : 0u) + (ok ? 1u : 0u)];
    if (ok) mesh_triangles_ += triangles;
    std::lock_guard<std::mutex> lock(mutex_);
    mesh_ms_sum_ += ms;
    ++mesh_ms_count_;
}

void Metrics::Error(const std::string& code) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++errors_[code];
}

namespace {
std::string Escape(const std::string& s) {
    std::string out;
    for (char c : s) {
        if (c == '\\' || c == '"') out += '\\';
        if (c == '\n') {
            out += "\\n";
            continue;
        }
        out += c;
    }
    return out;
}
}  // namespace

std::string Metrics::Render(const Gauges& g) const {
    std::ostringstream o;
    o.precision(17);
    o << "# HELP surlens_info The daemon's renderer backend.\n"
         "# TYPE surlens_info gauge\n"
         "surlens_info{backend=\""
      << Escape(g.backend) << "\"} 1\n";
    o << "# HELP surlens_frames_total Frames sent, by quality.\n"
         "# TYPE surlens_frames_total counter\n";
    for (int q = 0; q < 3; ++q) {
        o << "surlens_frames_total{quality=\"" << QualityName(static_cast<Quality>(q)) << "\"} "
          << frames_[static_cast<std::size_t>(q)].load() << "\n";
    }
    {
        std::lock_guard<std::mutex> lock(mutex_);
        o << "# HELP surlens_frame_render_ms Time spent rendering one frame, in milliseconds.\n"
             "# TYPE surlens_frame_render_ms histogram\n";
        std::uint64_t cum = 0;
        for (std::size_t b = 0; b < kBuckets.size(); ++b) {
            cum += render_buckets_[b];
            o << "surlens_frame_render_ms_bucket{le=\"" << kBuckets[b] << "\"} " << cum << "\n";
        }
        cum += render_buckets_.back();
        o << "surlens_frame_render_ms_bucket{le=\"+Inf\"} " << cum << "\n";
        o << "surlens_frame_render_ms_sum " << render_sum_ << "\n";
        o << "surlens_frame_render_ms_count " << render_count_ << "\n";
        o << "# HELP surlens_mesh_job_ms Time one mesh job took (voxels, extraction, clean-up, "
             "file), in milliseconds.\n"
             "# TYPE surlens_mesh_job_ms summary\n"
             "surlens_mesh_job_ms_sum "
          << mesh_ms_sum_ << "\n"
          << "surlens_mesh_job_ms_count " << mesh_ms_count_ << "\n";
        o << "# HELP surlens_dicom_refusals_total DICOM associations and instances refused, by "
             "reason.\n"
             "# TYPE surlens_dicom_refusals_total counter\n";
        if (dicom_refusals_.empty()) o << "surlens_dicom_refusals_total{reason=\"quota\"} 0\n";
        for (const auto& [reason, n] : dicom_refusals_) {
            o << "surlens_dicom_refusals_total{reason=\"" << Escape(reason) << "\"} " << n << "\n";
        }
        o << "# HELP surlens_errors_total Requests answered with an error, by status code.\n"
             "# TYPE surlens_errors_total counter\n";
        if (errors_.empty()) o << "surlens_errors_total{code=\"INTERNAL\"} 0\n";
        for (const auto& [code, n] : errors_) {
            o << "surlens_errors_total{code=\"" << Escape(code) << "\"} " << n << "\n";
        }
    }
    o << "# HELP surlens_bytes_sent_total Frame and message bytes sent to clients.\n"
         "# TYPE surlens_bytes_sent_total counter\n"
         "surlens_bytes_sent_total "
      << bytes_sent_.load() << "\n";
    o << "# HELP surlens_scene_updates_total Scene updates received.\n"
         "# TYPE surlens_scene_updates_total counter\n"
         "surlens_scene_updates_total "
      << updates_.load() << "\n";
    o << "# HELP surlens_scene_updates_coalesced_total Updates replaced by a newer one before they "
         "were rendered.\n"
         "# TYPE surlens_scene_updates_coalesced_total counter\n"
         "surlens_scene_updates_coalesced_total "
      << coalesced_.load() << "\n";
    o << "# HELP surlens_still_previews_total Still frames sent in two passes: first passes sent.\n"
         "# TYPE surlens_still_previews_total counter\n"
         "surlens_still_previews_total "
      << still_previews_.load() << "\n";
    o << "# HELP surlens_stills_cancelled_total Still frames abandoned for a newer update.\n"
         "# TYPE surlens_stills_cancelled_total counter\n"
         "surlens_stills_cancelled_total "
      << stills_cancelled_.load() << "\n";
    o << "# HELP surlens_h264_frames_total Moving frames sent as H.264, and of those key frames.\n"
         "# TYPE surlens_h264_frames_total counter\n"
         "surlens_h264_frames_total "
      << h264_frames_.load() << "\n"
      << "# HELP surlens_h264_key_frames_total H.264 key frames (IDR) sent.\n"
         "# TYPE surlens_h264_key_frames_total counter\n"
         "surlens_h264_key_frames_total "
      << h264_key_frames_.load() << "\n"
      << "# HELP surlens_h264_encoders H.264 encoders the views hold now (about 6 MB each at "
         "480x270).\n"
         "# TYPE surlens_h264_encoders gauge\n"
         "surlens_h264_encoders "
      << h264_encoders_.load() << "\n";
    o << "# HELP surlens_mesh_jobs_total Mesh jobs that ran, by API and outcome.\n"
         "# TYPE surlens_mesh_jobs_total counter\n";
    for (std::size_t i = 0; i < mesh_jobs_.size(); ++i) {
        o << "surlens_mesh_jobs_total{api=\"" << (i >= 2 ? "http" : "grpc") << "\",outcome=\""
          << (i % 2 ? "ok" : "error") << "\"} " << mesh_jobs_[i].load() << "\n";
    }
    o << "# HELP surlens_mesh_triangles_total Triangles in the meshes extracted.\n"
         "# TYPE surlens_mesh_triangles_total counter\n"
         "surlens_mesh_triangles_total "
      << mesh_triangles_.load() << "\n";
    o << "# HELP surlens_mesh_queue_jobs Mesh jobs waiting or running.\n"
         "# TYPE surlens_mesh_queue_jobs gauge\n"
         "surlens_mesh_queue_jobs "
      << g.mesh_queue << "\n";
    o << "# HELP surlens_dicom_associations_total DICOM associations accepted.\n"
         "# TYPE surlens_dicom_associations_total counter\n"
         "surlens_dicom_associations_total "
      << dicom_associations_.load() << "\n";
    o << "# HELP surlens_dicom_instances_received_total DICOM instances stored (C-STORE).\n"
         "# TYPE surlens_dicom_instances_received_total counter\n"
         "surlens_dicom_instances_received_total "
      << dicom_instances_.load() << "\n";
    o << "# HELP surlens_dicom_received_bytes_total Bytes of the DICOM instances stored.\n"
         "# TYPE surlens_dicom_received_bytes_total counter\n"
         "surlens_dicom_received_bytes_total "
      << dicom_bytes_.load() << "\n";
    o << "# HELP surlens_dicom_series_assembled_total Received series turned into volumes.\n"
         "# TYPE surlens_dicom_series_assembled_total counter\n"
         "surlens_dicom_series_assembled_total "
      << dicom_series_.load() << "\n";
    o << "# HELP surlens_sessions_active Interactive sessions (gRPC streams and WebSockets).\n"
         "# TYPE surlens_sessions_active gauge\n"
         "surlens_sessions_active "
      << sessions_.load() << "\n";
    o << "# HELP surlens_volumes_loaded Volumes in the store.\n"
         "# TYPE surlens_volumes_loaded gauge\n"
         "surlens_volumes_loaded "
      << g.volumes << "\n";
    o << "# HELP surlens_volume_cache_bytes Voxel bytes held in memory.\n"
         "# TYPE surlens_volume_cache_bytes gauge\n"
         "surlens_volume_cache_bytes "
      << g.cached_volume_bytes << "\n";
    o << "# HELP surlens_render_queue_jobs Render jobs waiting or running.\n"
         "# TYPE surlens_render_queue_jobs gauge\n"
         "surlens_render_queue_jobs "
      << g.render_queue << "\n";
    o << "# HELP surlens_gpu_memory_bytes GPU memory used by the renderer (0 on the CPU backend).\n"
         "# TYPE surlens_gpu_memory_bytes gauge\n"
         "surlens_gpu_memory_bytes "
      << g.gpu_memory_bytes << "\n";
    return o.str();
}

void Metrics::DicomRefused(const std::string& reason) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++dicom_refusals_[reason];
}

}  // namespace surlens::server
