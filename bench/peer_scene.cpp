// The VTK peer scene (../shared/peer/scene.json) rendered by SurLens's CPU backend, timed and
// compared against SurLens's own converged reference exactly as ../shared/peer/vtk_peer.py does
// for VTK: 10 frames rotated +1 degree in azimuth after a warm-up, PSNR of the warm-up frame
// against a 0.05 mm reference.
//   surlens-peer-scene --volume data/mricron/ch2better.nii.gz [--sizes 512,1024] [--steps
//   1,0.5,0.25]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/cpu_renderer.h"
#include "renderer/io/reader.h"

using namespace surlens;

namespace {

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

std::vector<double> ParseList(const std::string& s) {
    std::vector<double> v;
    std::stringstream in(s);
    std::string item;
    while (std::getline(in, item, ',')) v.push_back(std::stod(item));
    return v;
}

// scene.json: VTK data coordinates are index * spacing with the origin at voxel (0,0,0) and the
// index axes along +x, +y, +z; the peer's camera, light, transfer function and material follow.
Scene PeerScene(std::shared_ptr<Volume> v, int size) {
    v->origin = {0, 0, 0};
    v->axes = {Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};
    Scene s;
    s.volume = v;
    s.width = s.height = size;
    s.camera.position = {271.70838519118695, 288.95838519118695, 275.45838519118695};
    s.camera.focal_point = {75.0, 92.25, 78.75};
    s.camera.view_up = {-0.40824829046386313, -0.40824829046386313, 0.8164965809277258};
    s.camera.view_angle_deg = 30;
    s.camera.near_mm = 196.67631291400048;
    s.camera.far_mm = 484.74152193792963;
    TransferFunction& tf = s.tf;
    tf.name = "peer MR brain";
    tf.opacity = {{0, 0}, {40, 0}, {60, 0.03}, {80, 0.12}, {100, 0.4}, {115, 0.8}, {130, 0.9}};
    tf.colour = {{0, 0, 0, 0},
                 {50, 0.6, 0.3, 0.2},
                 {80, 0.95, 0.7, 0.6},
                 {105, 1, 0.95, 0.85},
                 {130, 1, 1, 1}};
    tf.shade = true;
    tf.ambient = 0.2;
    tf.diffuse = 0.7;
    tf.specular = 0.3;
    tf.specular_power = 10;
    tf.unit_distance_mm = 1.0;
    s.settings.jitter = false;  // as the peer
    return s;
}

}  // namespace

int main(int argc, char** argv) {
    std::string volume_path = "data/mricron/ch2better.nii.gz";
    std::vector<double> sizes = {512, 1024}, steps = {1, 0.5, 0.25};
    int threads = 0, frames = 10;
    double reference_step = 0.05, early_termination = 0;
    Preintegration preintegration = Preintegration::kAuto;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string k = argv[i];
        if (k == "--volume")
            volume_path = argv[i + 1];
        else if (k == "--sizes")
            sizes = ParseList(argv[i + 1]);
        else if (k == "--steps")
            steps = ParseList(argv[i + 1]);
        else if (k == "--threads")
            threads = std::stoi(argv[i + 1]);
        else if (k == "--frames")
            frames = std::stoi(argv[i + 1]);
        else if (k == "--reference-step")
            reference_step = std::stod(argv[i + 1]);
        else if (k == "--early-termination")
            early_termination = std::stod(argv[i + 1]);
        else if (k == "--preintegration" && ParsePreintegration(argv[i + 1], &preintegration))
            continue;
        else {
            std::fprintf(stderr,
                         "usage: %s [--volume PATH] [--sizes 512,1024] [--steps 1,0.5,0.25] "
                         "[--threads N] [--frames N] [--reference-step MM] [--early-termination A] "
                         "[--preintegration auto|on|off]\n",
                         argv[0]);
            return 2;
        }
    }
    try {
        CpuRenderer renderer(threads);
        // First frame: file to pixels, in this process.
        const auto t0 = std::chrono::steady_clock::now();
        auto v = std::make_shared<Volume>(io::ReadVolume(volume_path));
        const auto t1 = std::chrono::steady_clock::now();
        Scene first = PeerScene(v, 512);
        first.settings.step_mm = 0.5;
        first.settings.early_termination = 0.99;
        renderer.Render(first);
        const auto t2 = std::chrono::steady_clock::now();
        std::printf("# SurLens CPU backend on the VTK peer scene (%s)\n\n",
                    renderer.Name().c_str());
        std::printf(
            "First frame (512 px, 0.5 mm): read %.1f ms, first render %.1f ms, total %.1f ms\n\n",
            Ms(t0, t1), Ms(t1, t2), Ms(t0, t2));
        std::printf(
            "| size | step mm | median s/frame | min s/frame | PSNR dB | max abs err | mean abs "
            "err | samples/frame |\n");
        std::printf("|---|---|---|---|---|---|---|---|\n");
        for (double size : sizes) {
            Scene ref = PeerScene(v, static_cast<int>(size));
            ref.settings.quality = Quality::kReference;
            ref.settings.step_mm = reference_step;
            const auto r0 = std::chrono::steady_clock::now();
            const Image reference = renderer.Render(ref);
            const auto r1 = std::chrono::steady_clock::now();
            for (double step : steps) {
                Scene s = PeerScene(v, static_cast<int>(size));
                s.settings.step_mm = step;
                s.settings.early_termination = early_termination;
                s.settings.preintegration = preintegration;
                RenderStats st;
                const Image warm = renderer.Render(s, &st);
                const ImageDiff d = CompareImages(warm, reference);
                std::vector<double> times;
                for (int f = 1; f <= frames; ++f) {
                    Scene rot = s;
                    Azimuth(rot.camera, f);
                    const auto a = std::chrono::steady_clock::now();
                    renderer.Render(rot);
                    times.push_back(Ms(a, std::chrono::steady_clock::now()) / 1000.0);
                }
                std::sort(times.begin(), times.end());
                std::printf("| %d | %g | %.4f | %.4f | %.2f | %d | %.3f | %llu |\n",
                            static_cast<int>(size), step, times[times.size() / 2], times.front(),
                            d.psnr_db, d.max_abs_error, d.mean_abs_error,
                            static_cast<unsigned long long>(st.samples));
                std::fflush(stdout);
            }
            std::printf("| %d | %g (reference, double) | %.3f | | | | | |\n",
                        static_cast<int>(size), reference_step, Ms(r0, r1) / 1000.0);
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
