// GPU figures for docs/BENCHMARKS.md: frame times of shaded DVR, MIP and isosurface on a dense
// 512^3 u16 phantom and on Colin27 (0.5 mm), file-to-first-frame for the seed's dataset sizes,
// upload time and device bytes, encode time. Baseline in the same run: the same renderer with
// empty-space skipping off and shading everywhere it classifies (the "plain caster" setting).
//   surlens-gpu-bench --data DIR [--frames N] [--quick]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "cuda/cuda_renderer.h"
#include "renderer/cores.h"
#include "renderer/io/reader.h"
#include "renderer/mesh/mesh.h"

using namespace surlens;
using Clock = std::chrono::steady_clock;

namespace {

double Ms(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

double Median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

// Dense phantom: nested shells and a smooth background, every voxel non-zero.
std::shared_ptr<Volume> DensePhantom(int n) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    v->spacing = {0.5, 0.5, 0.5};
    v->type = ScalarType::kU16;
    v->data.resize(v->ByteCount());
    auto* p = reinterpret_cast<std::uint16_t*>(v->data.data());
    const double c = (n - 1) / 2.0;
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                const double r =
                    std::sqrt((i - c) * (i - c) + (j - c) * (j - c) + (k - c) * (k - c)) / c;
                const double shells = 0.5 + 0.5 * std::cos(r * 18.0);
                const double x = 1000 + 20000 * shells * std::max(0.0, 1.0 - r) +
                                 50.0 * ((i * 7 + j * 13 + k * 3) % 17);
                p[static_cast<std::size_t>(i) +
                  static_cast<std::size_t>(n) * (j + static_cast<std::size_t>(n) * k)] =
                    static_cast<std::uint16_t>(std::min(x, 65535.0));
            }
    return v;
}

TransferFunction ClinicalTf(const Volume& v) {
    // A typical clinical TF: transparent below ~30 % of the range, a soft ramp, shaded.
    const auto r = v.ValueRange();
    const double lo = r[0], span = r[1] - r[0];
    TransferFunction tf;
    tf.colour = {{lo, 0.6, 0.3, 0.2}, {lo + 0.5 * span, 0.95, 0.75, 0.6}, {lo + span, 1, 1, 1}};
    tf.opacity = {{lo, 0}, {lo + 0.3 * span, 0}, {lo + 0.6 * span, 0.3}, {lo + span, 0.8}};
    tf.shade = true;
    tf.ambient = 0.2;
    tf.diffuse = 0.7;
    tf.specular = 0.3;
    tf.specular_power = 10;
    return tf;
}

struct Timing {
    double median_ms, kernel_ms;
    double samples_per_s;
    double skip_grid_ms;
};

Timing Time(cuda::CudaRendererApi& r, Scene s, int frames) {
    RenderStats st;
    r.Render(s, &st);  // warm-up
    std::vector<double> wall, kernel, grid;
    std::uint64_t samples = 0;
    for (int f = 0; f < frames; ++f) {
        Azimuth(s.camera, 1.0);
        const auto a = Clock::now();
        r.Render(s, &st);
        wall.push_back(Ms(a, Clock::now()));
        kernel.push_back(st.kernel_ms);
        grid.push_back(st.skip_grid_ms);
        samples += st.samples;
    }
    const double km = Median(kernel);
    return {Median(wall), km, static_cast<double>(samples) / frames / (km / 1000.0), Median(grid)};
}

// The daemon's path from scene to bytes, median wall ms over `frames` turning frames.
enum class Path { kRenderOnly, kEncodedOnDevice, kRenderThenHostJpeg };
double TimePath(cuda::CudaRendererApi& r, Scene s, int frames, Path path, int quality,
                std::size_t* bytes, double* encode_ms) {
    std::vector<double> wall, enc;
    for (int f = -1; f < frames; ++f) {  // -1: warm-up
        Azimuth(s.camera, 1.0);
        const auto a = Clock::now();
        if (path == Path::kRenderOnly) {
            r.Render(s);
        } else if (path == Path::kEncodedOnDevice) {
            const EncodedFrame e = r.RenderEncoded(s, {false, quality});
            *bytes = e.bytes.size();
            if (f >= 0) enc.push_back(e.encode_ms);
        } else {
            const Image img = r.Render(s);
            const EncodedFrame e = EncodeOnHost(img, {false, quality});
            *bytes = e.bytes.size();
            if (f >= 0) enc.push_back(e.encode_ms);
        }
        if (f >= 0) wall.push_back(Ms(a, Clock::now()));
    }
    if (encode_ms) *encode_ms = Median(enc);
    return Median(wall);
}

void WriteNifti(const std::string& path, const Volume& v) {
    std::vector<char> h(352, 0);
    auto put_i32 = [&](int off, std::int32_t x) {
        std::memcpy(&h[static_cast<std::size_t>(off)], &x, 4);
    };
    auto put_i16 = [&](int off, std::int16_t x) {
        std::memcpy(&h[static_cast<std::size_t>(off)], &x, 2);
    };
    auto put_f32 = [&](int off, float x) { std::memcpy(&h[static_cast<std::size_t>(off)], &x, 4); };
    put_i32(0, 348);
    put_i16(40, 3);
    for (int a = 0; a < 3; ++a)
        put_i16(42 + 2 * a, static_cast<std::int16_t>(v.dims[static_cast<std::size_t>(a)]));
    put_i16(48, 1);
    put_i16(70, 512);  // uint16
    put_i16(72, 16);
    put_f32(76, 1);
    for (int a = 0; a < 3; ++a)
        put_f32(80 + 4 * a, static_cast<float>(v.spacing[static_cast<std::size_t>(a)]));
    put_f32(108, 352);
    put_f32(112, 1);
    std::memcpy(&h[344], "n+1\0", 4);
    std::ofstream out(path, std::ios::binary);
    out.write(h.data(), static_cast<std::streamsize>(h.size()));
    out.write(reinterpret_cast<const char*>(v.data.data()),
              static_cast<std::streamsize>(v.data.size()));
}

}  // namespace

int main(int argc, char** argv) {
    std::string data = "data";
    int frames = 20;
    bool quick = false;
    std::string
        write_volumes;  // --write-volumes DIR: the phantoms as files for the daemon, then exit
    for (int i = 1; i < argc; ++i) {
        const std::string k = argv[i];
        if (k == "--data" && i + 1 < argc)
            data = argv[++i];
        else if (k == "--frames" && i + 1 < argc)
            frames = std::stoi(argv[++i]);
        else if (k == "--quick")
            quick = true;
        else if (k == "--write-volumes" && i + 1 < argc)
            write_volumes = argv[++i];
    }
    if (!write_volumes.empty()) {
        // The dense 512^3 phantom of the tables below and a 1024^3 one (2 GiB), as uncompressed
        // NIfTI, so that bench/gpu_streamed.sh can stream and load them through the daemon.
        for (int n : {512, 1024}) {
            const std::string path = write_volumes + "/dense" + std::to_string(n) + ".nii";
            WriteNifti(path, *DensePhantom(n));
            std::printf("wrote %s\n", path.c_str());
        }
        return 0;
    }
    std::string why;
    if (!cuda::DevicePresent(&why)) {
        std::fprintf(stderr, "error: no CUDA device (%s)\n", why.c_str());
        return 1;
    }
    try {
        auto gpu = cuda::CreateCudaRenderer();
        std::printf("# SurLens CUDA backend on %s\n\n", gpu->Name().c_str());

        auto phantom = DensePhantom(quick ? 256 : 512);
        auto colin = std::make_shared<Volume>(io::ReadVolume(data + "/mricron/ch2better.nii.gz"));
        struct Case {
            std::string name;
            std::shared_ptr<Volume> vol;
        };
        const std::vector<Case> cases = {
            {"dense " + std::to_string(phantom->dims[0]) + "^3 u16 phantom", phantom},
            {"Colin27 ch2better 301x370x316 u8", colin}};
        std::printf(
            "| volume | size | mode | setting | median frame ms (wall) | median kernel ms | "
            "Gsamples/s | skip-grid rebuild ms (GPU) |\n|---|---|---|---|---|---|---|---|\n");
        for (const Case& c : cases) {
            const auto t0 = Clock::now();
            const std::uint64_t bytes = gpu->Upload(c.vol);
            const double up = Ms(t0, Clock::now());
            std::printf("| %s | upload | | %.1f ms, %.1f MiB on device (native %.1f MiB) | | | |\n",
                        c.name.c_str(), up, static_cast<double>(bytes) / 1048576.0,
                        static_cast<double>(c.vol->ByteCount()) / 1048576.0);
            for (auto [w, h] : {std::pair<int, int>{1920, 1080}, {1024, 1024}}) {
                for (BlendMode mode :
                     {BlendMode::kComposite, BlendMode::kMip, BlendMode::kIsosurface}) {
                    Scene s;
                    s.volume = c.vol;
                    s.tf = ClinicalTf(*c.vol);
                    s.camera = DefaultCamera(*c.vol);
                    Azimuth(s.camera, 30);
                    Elevation(s.camera, 20);
                    s.settings.mode = mode;
                    s.settings.step_mm =
                        0.5 * std::min({c.vol->spacing[0], c.vol->spacing[1], c.vol->spacing[2]});
                    s.width = w;
                    s.height = h;
                    const auto range = c.vol->ValueRange();
                    s.settings.iso_value = range[0] + 0.5 * (range[1] - range[0]);
                    const Timing fast = Time(*gpu, s, frames);
                    std::printf(
                        "| %s | %dx%d | %s | skipping, hw trilinear | %.2f | %.2f | %.1f | %.4f "
                        "|\n",
                        c.name.c_str(), w, h, BlendModeName(mode), fast.median_ms, fast.kernel_ms,
                        fast.samples_per_s / 1e9, fast.skip_grid_ms);
                    if (mode == BlendMode::kComposite) {
                        Scene sw = s;
                        sw.settings.hardware_trilinear = false;
                        const Timing soft = Time(*gpu, sw, frames);
                        std::printf(
                            "| %s | %dx%d | %s | skipping, sw trilinear | %.2f | %.2f | %.1f |\n",
                            c.name.c_str(), w, h, BlendModeName(mode), soft.median_ms,
                            soft.kernel_ms, soft.samples_per_s / 1e9);
                        Scene plain = s;
                        plain.settings.empty_space_skipping = false;
                        const Timing base = Time(*gpu, plain, frames);
                        std::printf(
                            "| %s | %dx%d | %s | baseline: no skipping | %.2f | %.2f | %.1f |\n",
                            c.name.c_str(), w, h, BlendModeName(mode), base.median_ms,
                            base.kernel_ms, base.samples_per_s / 1e9);
                        Scene unshaded = s;
                        unshaded.settings.shade = false;
                        const Timing un = Time(*gpu, unshaded, frames);
                        std::printf("| %s | %dx%d | %s | unshaded | %.2f | %.2f | %.1f |\n",
                                    c.name.c_str(), w, h, BlendModeName(mode), un.median_ms,
                                    un.kernel_ms, un.samples_per_s / 1e9);
                    }
                }
            }
        }

        // The seed's dataset sizes: file (uncompressed NIfTI, resampled Colin27) to first frame.
        std::printf(
            "\n| dataset size | file MiB | read ms | upload+first frame ms | file to first frame "
            "ms | fps interactive 1024^2 (JPEG) | fps still 1024^2 (PNG) |\n"
            "|---|---|---|---|---|---|---|\n");
        const int seeds[][3] = {
            {448, 448, 128}, {352, 448, 176}, {128, 128, 322}, {176, 256, 176}, {208, 256, 160}};
        for (const auto& d : seeds) {
            Volume v;
            v.dims = {d[0], d[1], d[2]};
            v.type = ScalarType::kU16;
            v.spacing = {0.5, 0.5, 0.8};
            v.data.resize(v.ByteCount());
            auto* p = reinterpret_cast<std::uint16_t*>(v.data.data());
            for (std::int64_t k = 0; k < d[2]; ++k)
                for (std::int64_t j = 0; j < d[1]; ++j)
                    for (std::int64_t i = 0; i < d[0]; ++i) {
                        const double ci = static_cast<double>(i) * 181.0 / d[0],
                                     cj = static_cast<double>(j) * 217.0 / d[1],
                                     ck = static_cast<double>(k) * 181.0 / d[2];
                        p[i + d[0] * (j + d[1] * k)] = static_cast<std::uint16_t>(
                            colin->ValueAt(std::min<std::int64_t>(
                                               static_cast<std::int64_t>(ci * 301 / 181), 300),
                                           std::min<std::int64_t>(
                                               static_cast<std::int64_t>(cj * 370 / 217), 369),
                                           std::min<std::int64_t>(
                                               static_cast<std::int64_t>(ck * 316 / 181), 315)) *
                            100);
                    }
            const std::string path = "/tmp/surlens-seed-" + std::to_string(d[0]) + "x" +
                                     std::to_string(d[1]) + "x" + std::to_string(d[2]) + ".nii";
            WriteNifti(path, v);
            auto fresh = cuda::CreateCudaRenderer();
            const auto t0 = Clock::now();
            auto loaded = std::make_shared<Volume>(io::ReadVolume(path));
            const auto t1 = Clock::now();
            Scene s;
            s.volume = loaded;
            s.tf = ClinicalTf(*loaded);
            s.camera = DefaultCamera(*loaded);
            s.width = s.height = 1024;
            fresh->Render(s);
            const auto t2 = Clock::now();
            // Frames per second as the daemon produces them (render + encode), turning.
            std::size_t bytes = 0;
            Scene si = s;
            si.settings.quality = Quality::kInteractive;
            const double inter =
                TimePath(*fresh, si, frames, Path::kEncodedOnDevice, 85, &bytes, nullptr);
            std::vector<double> still;
            for (int f = 0; f < std::max(3, frames / 4); ++f) {
                Azimuth(s.camera, 1.0);
                const auto a = Clock::now();
                fresh->RenderEncoded(s, {true, 85});
                still.push_back(Ms(a, Clock::now()));
            }
            std::printf("| %dx%dx%d | %.1f | %.1f | %.1f | %.1f | %.0f | %.1f |\n", d[0], d[1],
                        d[2], static_cast<double>(v.ByteCount()) / 1048576.0, Ms(t0, t1),
                        Ms(t1, t2), Ms(t0, t2), 1000.0 / inter, 1000.0 / Median(still));
            std::remove(path.c_str());
        }

        // From scene to bytes, as the daemon sends frames: render (+ GPU upscale) + encode.
        std::printf("\nJPEG encoder: %s\n\n", gpu->JpegEncoder().c_str());
        std::printf(
            "| volume | size | quality | path | median ms scene to bytes | encode ms | bytes "
            "|\n|---|---|---|---|---|---|---|\n");
        for (const Case& c : cases) {
            for (Quality q : {Quality::kInteractive, Quality::kStill}) {
                Scene s;
                s.volume = c.vol;
                s.tf = ClinicalTf(*c.vol);
                s.camera = DefaultCamera(*c.vol);
                Azimuth(s.camera, 30);
                s.settings.quality = q;
                s.width = 1920;
                s.height = 1080;
                const char* qn = q == Quality::kStill ? "still" : "interactive";
                std::size_t bytes = 0;
                double enc = 0;
                const double only = TimePath(*gpu, s, frames, Path::kRenderOnly, 85, &bytes, &enc);
                std::printf(
                    "| %s | 1920x1080 | %s | Render() to host RGBA, no encode | %.2f | | "
                    "|\n",
                    c.name.c_str(), qn, only);
                const double host =
                    TimePath(*gpu, s, frames, Path::kRenderThenHostJpeg, 85, &bytes, &enc);
                std::printf(
                    "| %s | 1920x1080 | %s | baseline: Render() + libjpeg-turbo q85 | "
                    "%.2f | %.2f | %zu |\n",
                    c.name.c_str(), qn, host, enc, bytes);
                const double dev =
                    TimePath(*gpu, s, frames, Path::kEncodedOnDevice, 85, &bytes, &enc);
                std::printf(
                    "| %s | 1920x1080 | %s | RenderEncoded() q85 (%s) | %.2f | %.2f | %zu "
                    "|\n",
                    c.name.c_str(), qn, gpu->JpegEncoder().c_str(), dev, enc, bytes);
            }
        }
        {
            Scene s;
            s.volume = colin;
            s.tf = ClinicalTf(*colin);
            s.camera = DefaultCamera(*colin);
            s.width = 1920;
            s.height = 1080;
            const Image img = gpu->Render(s);
            std::vector<double> png;
            std::size_t pb = 0;
            for (int f = 0; f < 10; ++f) {
                auto a = Clock::now();
                pb = EncodePng(img).size();
                png.push_back(Ms(a, Clock::now()));
            }
            std::printf("\nPNG (libspng) 1920x1080 still on the host: %.2f ms, %zu bytes\n",
                        Median(png), pb);
        }

        // Concurrent sessions: T threads, each turning its own camera, through RenderEncoded()
        // (interactive JPEG, 1080p, Colin27): aggregate frames per second against one thread.
        std::printf(
            "\n| sessions (threads) | frames | wall s | aggregate fps | per-session fps "
            "|\n|---|---|---|---|---|\n");
        for (int threads : {1, 2, 4, 8}) {
            const int per = std::max(20, frames * 4);
            std::vector<std::thread> pool;
            const auto a = Clock::now();
            for (int t = 0; t < threads; ++t) {
                pool.emplace_back([&, t] {
                    Scene s;
                    s.volume = colin;
                    s.tf = ClinicalTf(*colin);
                    s.camera = DefaultCamera(*colin);
                    Azimuth(s.camera, 10.0 * t);
                    s.settings.quality = Quality::kInteractive;
                    s.width = 1920;
                    s.height = 1080;
                    for (int f = 0; f < per; ++f) {
                        Azimuth(s.camera, 1.0);
                        gpu->RenderEncoded(s, {false, 85});
                    }
                });
            }
            for (auto& th : pool) th.join();
            const double sec = Ms(a, Clock::now()) / 1000.0;
            std::printf("| %d | %d | %.3f | %.0f | %.0f |\n", threads, threads * per, sec,
                        threads * per / sec, per / sec);
        }

        // Isosurface meshes: the GPU extractor against the CPU extractor (all cores) in the
        // same run, same options.
        std::printf(
            "\n| volume | iso | triangles | GPU total ms | classify | scan | emit | download | "
            "normals (host) | GPU scratch MiB | CPU ms (%d threads) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n",
            UsableCoreCount());
        for (const Case& c : cases) {
            const auto range = c.vol->ValueRange();
            mesh::ExtractOptions o;
            o.iso_value = c.vol == colin ? 40.0 : range[0] + 0.5 * (range[1] - range[0]);
            o.threads = UsableCoreCount();
            cuda::GpuMeshTimings t;
            gpu->ExtractIsosurfaceTimed(c.vol, o, &t);  // warm-up
            std::vector<double> total;
            mesh::Mesh m;
            for (int f = 0; f < 5; ++f) {
                m = gpu->ExtractIsosurfaceTimed(c.vol, o, &t);
                total.push_back(t.total_ms);
            }
            std::vector<double> cpu;
            for (int f = 0; f < 3; ++f) {
                const auto a = Clock::now();
                const mesh::Mesh mc = mesh::ExtractIsosurface(*c.vol, o);
                cpu.push_back(Ms(a, Clock::now()));
                if (mc.triangles.size() != m.triangles.size()) {
                    std::printf("MISMATCH: CPU %zu triangles, GPU %zu\n", mc.triangles.size(),
                                m.triangles.size());
                }
            }
            std::printf(
                "| %s | %.1f | %zu | %.1f | %.2f | %.2f | %.2f | %.2f | %.1f | %.0f | %.1f "
                "|\n",
                c.name.c_str(), o.iso_value, m.triangles.size(), Median(total), t.classify_ms,
                t.scan_ms, t.emit_ms, t.download_ms, t.normals_ms,
                static_cast<double>(t.device_bytes) / 1048576.0, Median(cpu));
        }
        const auto ms = gpu->MemoryStats();
        std::printf(
            "Device memory: %.1f MiB held by %d volumes, budget %.0f MiB, device %.0f MiB total\n",
            static_cast<double>(ms.used) / 1048576.0, ms.volumes,
            static_cast<double>(ms.budget) / 1048576.0,
            static_cast<double>(ms.device_total) / 1048576.0);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
