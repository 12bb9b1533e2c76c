#include "server/mesh_job.h"

#include <cctype>
#include <cerrno>
#include <iostream>
#include <sstream>

#include "renderer/io/formats.h"
#include "server/random_name.h"
#include "server/resolve.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

double MsSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string TempName() { return "mesh-" + RandomHex(); }

bool EndsWithNoCase(const std::string& s, const std::string& suffix) {
    if (s.size() < suffix.size()) return false;
    for (std::size_t i = 0; i < suffix.size(); ++i) {
        const auto a = static_cast<unsigned char>(s[s.size() - suffix.size() + i]);
        if (std::tolower(a) != suffix[i]) return false;
    }
    return true;
}

// [A-Za-z0-9._-] only, runs of anything else as one '_', no leading or trailing '_' or '.'.
std::string Sanitise(const std::string& s, std::size_t max_chars) {
    std::string out;
    for (char c : s) {
        const auto u = static_cast<unsigned char>(c);
        const bool keep = std::isalnum(u) || c == '.' || c == '-' || c == '_';
        if (keep && u < 0x80) {
            out += c;
        } else if (!out.empty() && out.back() != '_') {
            out += '_';
        }
        if (out.size() >= max_chars) break;
    }
    while (!out.empty() && (out.back() == '_' || out.back() == '.')) out.pop_back();
    std::size_t a = 0;
    while (a < out.size() && (out[a] == '_' || out[a] == '.')) ++a;
    return out.substr(a);
}

}  // namespace

MeshFile::MeshFile(MeshFile&& o) noexcept
    : path(std::move(o.path)),
      bytes(o.bytes),
      stats(o.stats),
      format(o.format),
      extension(std::move(o.extension)),
      ms(o.ms),
      decimate_floor(o.decimate_floor) {
    o.path.clear();
}

MeshFile& MeshFile::operator=(MeshFile&& o) noexcept {
    if (this != &o) {
        Remove();
        path = std::move(o.path);
        o.path.clear();
        bytes = o.bytes;
        stats = o.stats;
        format = o.format;
        extension = std::move(o.extension);
        ms = o.ms;
        decimate_floor = o.decimate_floor;
    }
    return *this;
}

void MeshFile::Remove() {
    if (path.empty()) return;
    std::error_code ec;
    fs::remove(path, ec);
    path.clear();
}

MeshFile RunMeshJob(DaemonContext& core, const pb::ExtractMeshRequest& req, MeshApi api,
                    const std::function<bool()>& cancelled) {
    const auto t0 = Clock::now();
    const bool http = api == MeshApi::kHttp;
    const auto check = [&cancelled] {
        if (cancelled && cancelled()) {
            Refuse(grpc::StatusCode::CANCELLED, "the client went away; the mesh was dropped.");
        }
    };
    try {
        MeshJob job = MeshFromProto(req, core.store, core.config.max_mesh_triangles);
        check();
        // The one extraction call of the daemon.
        // The backend extracts: the CUDA backend on the GPU from the resident texture.
        mesh::Mesh m = core.renderer->ExtractIsosurface(job.volume, job.extract);
        job.volume.reset();
        check();
        if (job.largest_component) mesh::KeepLargestComponent(&m);
        if (job.smooth_passes > 0) {
            mesh::SmoothOptions so;
            so.passes = job.smooth_passes;
            mesh::TaubinSmooth(&m, so);
            check();
        }
        if (job.decimate_to > 0 && job.decimate_to < m.triangles.size()) {
            mesh::DecimateOptions d;
            d.target_triangles = job.decimate_to;
            mesh::Decimate(&m, d);
            check();
        }
        MeshFile f;
        f.stats = mesh::ComputeStats(m);
        if (job.decimate_to > 0 && f.stats.triangles > job.decimate_to) {
            f.decimate_floor = f.stats.triangles;
        }
        f.format = job.format;
        f.extension = job.extension;
        f.path = core.store.TempDir() / (TempName() + job.extension);
        try {
            errno = 0;
            mesh::WriteMesh(m, f.path);  // by the extension
            f.bytes = static_cast<std::uint64_t>(fs::file_size(f.path));
        } catch (const std::exception& x) {
            // The writer's message names the daemon's temporary file: keep it in the log.
            const int err = errno;
            std::cerr << "surlens-server: mesh of volume " << req.volume_id()
                      << ": writing failed: " << x.what() << "\n";
            std::error_code ec;
            const auto space = fs::space(core.store.TempDir(), ec);
            const std::uint64_t need = f.stats.triangles * 50ull + (1ull << 20);
            f.Remove();
            if (err == ENOSPC || err == EDQUOT || err == EFBIG || (!ec && space.available < need)) {
                Refuse(grpc::StatusCode::RESOURCE_EXHAUSTED,
                       "the daemon's disk has no room for this mesh (" +
                           std::to_string(f.stats.triangles) +
                           " triangles); ask for fewer (decimate_to, a crop) or tell the "
                           "daemon's operator that its state folder is full.");
            }
            Refuse(grpc::StatusCode::UNAVAILABLE,
                   "the daemon could not write the mesh file (its state folder is not writable); "
                   "tell the daemon's operator.");
        }
        f.ms = MsSince(t0);
        core.metrics.MeshDone(http, true, f.ms, f.stats.triangles);
        std::cerr << "surlens-server: mesh of volume " << req.volume_id() << " ("
                  << (http ? "http" : "grpc") << "): " << f.stats.triangles << " triangles, "
                  << f.bytes << " bytes, " << static_cast<long long>(f.ms) << " ms\n";
        return f;
    } catch (...) {
        core.metrics.MeshDone(http, false, MsSince(t0), 0);
        throw;
    }
}

ApiStatus MeshRefusal(const DaemonContext& core) {
    if (core.draining) {
        return {grpc::StatusCode::UNAVAILABLE,
                "the daemon is shutting down; retry once it has restarted."};
    }
    return {grpc::StatusCode::RESOURCE_EXHAUSTED,
            "the daemon is busy with " + std::to_string(core.MeshJobs()) +
                " other long jobs (meshes and movies: --mesh-workers, --max-mesh-queue); retry "
                "in a few seconds."};
}

std::string DownloadStem(const VolumeEntry& entry) {
    // The readers' extensions (renderer/io/formats.h), and archive or DICOM folder suffixes.
    std::vector<std::string> extensions = {".gz", ".bz2", ".zip", ".dicom"};
    for (const io::VolumeExtension& e : io::kVolumeExtensions) {
        extensions.push_back(std::string(".") + e.ext);
    }
    std::string stem = entry.name;
    for (bool again = true; again;) {
        again = false;
        for (const std::string& e : extensions) {
            if (stem.size() > e.size() && EndsWithNoCase(stem, e)) {
                stem.resize(stem.size() - e.size());
                again = true;
            }
        }
    }
    std::string base = Sanitise(stem, 64);
    if (base.empty()) base = Sanitise(entry.header.description, 64);
    if (base.empty()) base = "volume-" + entry.id.substr(0, 12);
    return base;
}

std::string MeshFileName(const VolumeEntry& entry, double iso_value, const std::string& extension) {
    std::ostringstream iso;
    iso.precision(6);
    iso << iso_value;
    return DownloadStem(entry) + "-iso" + Sanitise(iso.str(), 24) + extension;
}

}  // namespace surlens::server
