// The error-target table (renderer/calibration.h, "Error targets"): per backend, blend mode, TF
// class and encoder, the settings surlens-bench measured on every calibration scene of that mode
// and class, with the worst error over those scenes and the mean cost relative to the still
// level's frame on the same scene. Settings beaten on cost, PSNR and p99 at once by another are
// left out. Made by bench/target_table.py from the bench's results.csv; re-run both when the core,
// the quality levels or the encoders change. The scenes: docs/ACCURACY.md; the held-out scenes
// that check it ("macaque", "ct-side"): docs/ACCURACY.md, "Error targets".
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "renderer/calibration.h"

namespace surlens {

namespace {

struct Row {
    Backend backend;
    BlendMode mode;
    TfClass tf;
    int jpeg;  // 0: PNG
    double step_vox, et, res;
    bool preint, hw;
    double cost, psnr, p99, max, mean, ssim;
};

// How far a scene unlike the calibration's may fall short of the worst over them, per mode
// (bench/target_table.py: leave-one-out over the calibration cases).
struct Margin {
    Backend backend;
    BlendMode mode;
    double psnr_db;     // subtracted from a row's worst PSNR
    double p99_factor;  // (p99 + 1) is multiplied by it
};

// Short names for the rows below.
constexpr Backend kCpu = Backend::kCpu, kCuda = Backend::kCuda;
constexpr BlendMode kComposite = BlendMode::kComposite, kMip = BlendMode::kMip,
                    kMinip = BlendMode::kMinip, kAverage = BlendMode::kAverage,
                    kIsosurface = BlendMode::kIsosurface;
constexpr TfClass kSmooth = TfClass::kSmooth, kSharp = TfClass::kSharp;

constexpr const char* kCpuSource =
    "surlens-bench --quick --size 512 (CPU backend, 2 threads, AMD EPYC, 2026-12-22, after the "
    "DDA walk), "
    "bench/target_table.py";
constexpr const char* kCudaSource =
    "surlens-bench --backend cuda --size 512 (NVIDIA H100 80GB HBM3, 2026-12-12; "
    "docs/bench-gpu/results.csv), bench/target_table.py";

// clang-format off
constexpr Margin kMargins[] = {
    // CPU: surlens-bench --quick --size 512, 2 threads, 2026-12-22, after the DDA walk
    // margins (leave-one-out): {backend, mode, PSNR dB, p99 factor}
    {kCpu, kAverage, 9.37, 2.83},  // one case: the largest of any mode
    {kCpu, kComposite, 9.37, 2.83},
    {kCpu, kIsosurface, 9.37, 2.83},  // one case: the largest of any mode
    {kCpu, kMinip, 9.37, 2.83},  // one case: the largest of any mode
    {kCpu, kMip, 2.65, 1.50},
    // CUDA: docs/bench-gpu/results.csv, H100, 2026-12-12
    // margins (leave-one-out): {backend, mode, PSNR dB, p99 factor}
    {kCuda, kAverage, 9.36, 2.71},  // one case: the largest of any mode
    {kCuda, kComposite, 9.36, 2.71},
    {kCuda, kIsosurface, 9.36, 2.71},  // one case: the largest of any mode
    {kCuda, kMinip, 9.36, 2.71},  // one case: the largest of any mode
    {kCuda, kMip, 5.71, 1.50},
};

constexpr Row kRows[] = {
    // settings: CPU: surlens-bench --quick --size 512, 2 threads, 2026-12-22, after the DDA walk
    // average, smooth, PNG: colin1mm
    {kCpu, kAverage, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.046, 41.54, 6, 191, 0.542, 0.9949},
    {kCpu, kAverage, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.076, 42.39, 5, 191, 0.437, 0.9965},
    {kCpu, kAverage, kSmooth, 0, 2, 0.95, 0.75, false, false, 0.090, 43.11, 4, 174, 0.414, 0.9959},
    {kCpu, kAverage, kSmooth, 0, 2, 0.99, 1, false, false, 0.150, 44.64, 5, 85, 0.506, 0.9933},
    {kCpu, kAverage, kSmooth, 0, 1, 0.95, 0.75, false, false, 0.158, 44.38, 3, 174, 0.274, 0.9979},
    {kCpu, kAverage, kSmooth, 0, 1, 0.99, 1, false, false, 0.266, 50.16, 3, 45, 0.252, 0.9979},
    {kCpu, kAverage, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.305, 44.75, 2, 174, 0.221, 0.9984},
    {kCpu, kAverage, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.512, 55.28, 1, 18, 0.125, 0.9992},
    {kCpu, kAverage, kSmooth, 0, 0.25, 0.99, 1, false, false, 0.996, 59.31, 1, 10, 0.064, 0.9996},
    {kCpu, kAverage, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.969, 62.44, 1, 4, 0.035, 0.9998},
    // average, smooth, JPEG 50: colin1mm
    {kCpu, kAverage, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.506, 45.16, 5, 66, 0.617, 0.9908},
    // average, smooth, JPEG 75: colin1mm
    {kCpu, kAverage, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.506, 48.44, 3, 32, 0.412, 0.9952},
    // average, smooth, JPEG 85: colin1mm
    {kCpu, kAverage, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.040, 41.33, 6, 194, 0.610, 0.9932},
    {kCpu, kAverage, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.074, 42.10, 5, 194, 0.526, 0.9947},
    {kCpu, kAverage, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.131, 42.25, 5, 194, 0.506, 0.9949},
    {kCpu, kAverage, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.151, 43.79, 3, 177, 0.395, 0.9961},
    {kCpu, kAverage, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.506, 50.60, 3, 22, 0.312, 0.9970},
    // average, smooth, JPEG 95: colin1mm
    {kCpu, kAverage, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.506, 52.59, 2, 19, 0.229, 0.9982},
    // dvr, sharp, PNG: ct-soft
    {kCpu, kComposite, kSharp, 0, 2, 0.95, 0.5, true, false, 0.158, 26.21, 42, 210, 4.741, 0.9110},
    {kCpu, kComposite, kSharp, 0, 1, 0.95, 0.5, true, false, 0.162, 31.45, 16, 206, 2.793, 0.9435},
    {kCpu, kComposite, kSharp, 0, 0.5, 0.99, 0.5, true, false, 0.203, 34.32, 12, 200, 1.273, 0.9617},
    {kCpu, kComposite, kSharp, 0, 0.5, 0.99, 0.75, true, false, 0.397, 37.15, 7, 170, 0.956, 0.9765},
    {kCpu, kComposite, kSharp, 0, 0.5, 0.95, 1, true, false, 0.630, 37.18, 9, 148, 1.841, 0.9833},
    {kCpu, kComposite, kSharp, 0, 0.5, 0.99, 1, true, false, 0.656, 41.05, 5, 145, 0.617, 0.9885},
    {kCpu, kComposite, kSharp, 0, 0.5, 0.999, 1, true, false, 0.698, 41.45, 4, 144, 0.470, 0.9889},
    {kCpu, kComposite, kSharp, 0, 0.25, 0.99, 1, true, false, 0.942, 47.61, 3, 76, 0.360, 0.9962},
    {kCpu, kComposite, kSharp, 0, 0.25, 0.999, 1, true, false, 1.000, 48.36, 2, 76, 0.261, 0.9964},
    {kCpu, kComposite, kSharp, 0, 0.125, 0.99, 1, true, false, 1.544, 51.29, 2, 28, 0.315, 0.9977},
    // dvr, sharp, JPEG 50: ct-soft
    {kCpu, kComposite, kSharp, 50, 0.5, 0.99, 1, true, false, 0.627, 38.60, 9, 134, 1.167, 0.9597},
    // dvr, sharp, JPEG 75: ct-soft
    {kCpu, kComposite, kSharp, 75, 0.5, 0.99, 1, true, false, 0.627, 39.63, 7, 156, 0.998, 0.9701},
    // dvr, sharp, JPEG 85: ct-soft
    {kCpu, kComposite, kSharp, 85, 1, 0.99, 0.5, false, false, 0.086, 10.75, 198, 234, 43.758, 0.5657},
    {kCpu, kComposite, kSharp, 85, 2, 0.95, 0.5, true, false, 0.130, 26.20, 42, 215, 4.761, 0.9085},
    {kCpu, kComposite, kSharp, 85, 1, 0.99, 0.5, true, false, 0.146, 32.39, 16, 202, 1.859, 0.9446},
    {kCpu, kComposite, kSharp, 85, 0.5, 0.95, 0.5, true, false, 0.167, 33.07, 13, 198, 2.245, 0.9531},
    {kCpu, kComposite, kSharp, 85, 0.5, 0.99, 1, true, false, 0.627, 40.02, 6, 146, 0.903, 0.9758},
    // dvr, sharp, JPEG 95: ct-soft
    {kCpu, kComposite, kSharp, 95, 0.5, 0.99, 1, true, false, 0.630, 40.61, 5, 151, 0.769, 0.9826},
    // dvr, smooth, PNG: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCpu, kComposite, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.078, 29.13, 46, 164, 3.966, 0.8357},
    {kCpu, kComposite, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.098, 32.24, 30, 114, 2.914, 0.8992},
    {kCpu, kComposite, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.153, 35.17, 22, 98, 1.989, 0.9384},
    {kCpu, kComposite, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.305, 38.17, 15, 104, 1.389, 0.9659},
    {kCpu, kComposite, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.516, 38.45, 16, 74, 1.283, 0.9612},
    {kCpu, kComposite, kSmooth, 0, 0.5, 0.999, 1, false, false, 0.584, 38.62, 15, 73, 1.282, 0.9613},
    {kCpu, kComposite, kSmooth, 0, 0.25, 0.99, 1, false, false, 0.851, 45.37, 7, 26, 0.588, 0.9923},
    {kCpu, kComposite, kSmooth, 0, 0.25, 0.999, 1, false, false, 1.000, 46.57, 6, 26, 0.475, 0.9925},
    {kCpu, kComposite, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.542, 49.30, 4, 13, 0.437, 0.9987},
    // dvr, smooth, JPEG 50: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCpu, kComposite, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.502, 36.20, 18, 64, 1.990, 0.9517},
    // dvr, smooth, JPEG 75: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCpu, kComposite, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.502, 36.92, 17, 72, 1.805, 0.9586},
    // dvr, smooth, JPEG 85: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCpu, kComposite, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.064, 28.99, 42, 153, 4.169, 0.8315},
    {kCpu, kComposite, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.092, 32.61, 28, 115, 2.830, 0.8960},
    {kCpu, kComposite, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.121, 33.15, 25, 102, 2.827, 0.9308},
    {kCpu, kComposite, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.502, 36.77, 17, 71, 1.799, 0.9560},
    // dvr, smooth, JPEG 95: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCpu, kComposite, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.504, 37.35, 15, 67, 1.628, 0.9541},
    // iso, smooth, PNG: colin1mm
    {kCpu, kIsosurface, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.226, 34.02, 27, 189, 1.202, 0.9433},
    {kCpu, kIsosurface, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.241, 34.75, 26, 160, 1.121, 0.9480},
    {kCpu, kIsosurface, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.268, 34.92, 25, 160, 1.108, 0.9492},
    {kCpu, kIsosurface, kSmooth, 0, 2, 0.95, 0.75, false, false, 0.410, 34.64, 22, 190, 0.879, 0.9580},
    {kCpu, kIsosurface, kSmooth, 0, 1, 0.95, 0.75, false, false, 0.440, 36.02, 19, 187, 0.761, 0.9656},
    {kCpu, kIsosurface, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.498, 36.59, 18, 162, 0.728, 0.9685},
    {kCpu, kIsosurface, kSmooth, 0, 2, 0.99, 1, false, false, 0.635, 34.40, 12, 190, 0.388, 0.9684},
    {kCpu, kIsosurface, kSmooth, 0, 1, 0.99, 1, false, false, 0.691, 37.11, 2, 190, 0.199, 0.9819},
    {kCpu, kIsosurface, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.793, 39.43, 0, 188, 0.105, 0.9893},
    {kCpu, kIsosurface, kSmooth, 0, 0.25, 0.99, 1, false, false, 0.998, 42.38, 0, 188, 0.053, 0.9944},
    {kCpu, kIsosurface, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.419, 45.33, 0, 186, 0.028, 0.9970},
    // iso, smooth, JPEG 50: colin1mm
    {kCpu, kIsosurface, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.734, 35.77, 21, 174, 1.488, 0.9496},
    // iso, smooth, JPEG 75: colin1mm
    {kCpu, kIsosurface, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.735, 36.62, 18, 177, 1.231, 0.9634},
    // iso, smooth, JPEG 85: colin1mm
    {kCpu, kIsosurface, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.170, 33.74, 28, 183, 1.470, 0.9373},
    {kCpu, kIsosurface, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.185, 34.39, 27, 154, 1.394, 0.9417},
    {kCpu, kIsosurface, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.211, 34.54, 27, 152, 1.387, 0.9427},
    {kCpu, kIsosurface, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.382, 35.38, 22, 167, 1.202, 0.9567},
    {kCpu, kIsosurface, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.735, 37.27, 15, 176, 1.059, 0.9720},
    // iso, smooth, JPEG 95: colin1mm
    {kCpu, kIsosurface, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.741, 38.57, 8, 188, 0.687, 0.9830},
    // minip, smooth, PNG: colin1mm
    {kCpu, kMinip, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.180, 34.61, 17, 155, 0.797, 0.9840},
    {kCpu, kMinip, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.202, 35.55, 11, 160, 0.579, 0.9877},
    {kCpu, kMinip, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.249, 35.79, 9, 163, 0.512, 0.9887},
    {kCpu, kMinip, kSmooth, 0, 1, 0.95, 0.75, false, false, 0.323, 37.20, 8, 173, 0.423, 0.9929},
    {kCpu, kMinip, kSmooth, 0, 2, 0.99, 1, false, false, 0.344, 38.94, 13, 86, 0.521, 0.9900},
    {kCpu, kMinip, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.426, 37.61, 6, 173, 0.330, 0.9942},
    {kCpu, kMinip, kSmooth, 0, 1, 0.99, 1, false, false, 0.441, 44.99, 5, 55, 0.231, 0.9972},
    {kCpu, kMinip, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.622, 51.08, 3, 30, 0.104, 0.9992},
    {kCpu, kMinip, kSmooth, 0, 0.25, 0.99, 1, false, false, 0.994, 56.78, 1, 15, 0.048, 0.9998},
    {kCpu, kMinip, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.725, 62.53, 1, 8, 0.021, 0.9999},
    // minip, smooth, JPEG 50: colin1mm
    {kCpu, kMinip, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.566, 43.11, 8, 72, 0.375, 0.9921},
    // minip, smooth, JPEG 75: colin1mm
    {kCpu, kMinip, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.566, 45.82, 6, 42, 0.285, 0.9949},
    // minip, smooth, JPEG 85: colin1mm
    {kCpu, kMinip, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.124, 34.57, 17, 155, 0.817, 0.9830},
    {kCpu, kMinip, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.148, 35.51, 11, 159, 0.605, 0.9867},
    {kCpu, kMinip, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.194, 35.75, 9, 163, 0.541, 0.9877},
    {kCpu, kMinip, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.265, 37.09, 9, 175, 0.468, 0.9915},
    {kCpu, kMinip, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.566, 47.58, 5, 26, 0.237, 0.9966},
    // minip, smooth, JPEG 95: colin1mm
    {kCpu, kMinip, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.575, 49.43, 4, 34, 0.179, 0.9982},
    // mip, smooth, PNG: colin1mm, vessel
    {kCpu, kMip, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.089, 29.27, 34, 196, 4.020, 0.9146},
    {kCpu, kMip, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.115, 34.55, 18, 145, 2.119, 0.9511},
    {kCpu, kMip, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.166, 36.77, 14, 111, 1.645, 0.9592},
    {kCpu, kMip, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.350, 39.82, 10, 94, 1.102, 0.9802},
    {kCpu, kMip, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.596, 43.08, 8, 66, 0.600, 0.9939},
    {kCpu, kMip, kSmooth, 0, 0.25, 0.99, 1, false, false, 1.000, 49.75, 3, 36, 0.249, 0.9985},
    {kCpu, kMip, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.805, 56.42, 2, 14, 0.100, 0.9993},
    // mip, smooth, JPEG 50: colin1mm, vessel
    {kCpu, kMip, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.580, 38.61, 11, 88, 1.428, 0.9674},
    // mip, smooth, JPEG 75: colin1mm, vessel
    {kCpu, kMip, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.580, 40.08, 9, 70, 1.175, 0.9788},
    // mip, smooth, JPEG 85: colin1mm, vessel
    {kCpu, kMip, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.075, 29.25, 34, 190, 4.054, 0.9127},
    {kCpu, kMip, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.102, 34.48, 18, 144, 2.169, 0.9477},
    {kCpu, kMip, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.153, 36.55, 14, 115, 1.710, 0.9553},
    {kCpu, kMip, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.580, 40.99, 9, 68, 1.029, 0.9844},
    // mip, smooth, JPEG 95: colin1mm, vessel
    {kCpu, kMip, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.581, 42.13, 8, 64, 0.829, 0.9903},
    // settings: CUDA: docs/bench-gpu/results.csv, H100, 2026-12-12
    // average, smooth, PNG: colin1mm
    {kCuda, kAverage, kSmooth, 0, 2, 0.95, 0.25, false, false, 0.898, 35.14, 15, 255, 1.245, 0.9811},
    {kCuda, kAverage, kSmooth, 0, 0.5, 0.99, 0.25, false, false, 0.904, 36.31, 15, 225, 1.154, 0.9828},
    {kCuda, kAverage, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.929, 41.27, 5, 207, 0.442, 0.9964},
    {kCuda, kAverage, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.944, 42.33, 5, 191, 0.408, 0.9968},
    {kCuda, kAverage, kSmooth, 0, 1, 0.95, 0.75, false, false, 0.963, 43.50, 3, 227, 0.277, 0.9978},
    {kCuda, kAverage, kSmooth, 0, 0.5, 0.99, 1, false, true, 0.976, 45.76, 1, 255, 0.133, 0.9989},
    {kCuda, kAverage, kSmooth, 0, 0.25, 0.999, 1, false, true, 1.000, 49.27, 1, 255, 0.068, 0.9995},
    {kCuda, kAverage, kSmooth, 0, 0.25, 0.99, 1, false, false, 1.077, 49.27, 1, 255, 0.068, 0.9995},
    {kCuda, kAverage, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.174, 53.83, 1, 176, 0.036, 0.9997},
    // average, smooth, JPEG 50: colin1mm
    {kCuda, kAverage, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.217, 43.20, 5, 255, 0.622, 0.9908},
    // average, smooth, JPEG 75: colin1mm
    {kCuda, kAverage, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.224, 44.36, 3, 255, 0.419, 0.9950},
    // average, smooth, JPEG 85: colin1mm
    {kCuda, kAverage, kSmooth, 85, 2, 0.95, 0.75, false, false, 0.170, 40.52, 5, 239, 0.499, 0.9943},
    {kCuda, kAverage, kSmooth, 85, 1, 0.99, 0.5, false, true, 0.177, 41.05, 5, 212, 0.530, 0.9947},
    {kCuda, kAverage, kSmooth, 85, 1, 0.95, 0.5, false, false, 0.178, 41.06, 5, 212, 0.530, 0.9947},
    {kCuda, kAverage, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.185, 43.13, 3, 225, 0.396, 0.9961},
    {kCuda, kAverage, kSmooth, 85, 0.5, 0.95, 0.75, false, false, 0.206, 44.16, 3, 180, 0.367, 0.9965},
    {kCuda, kAverage, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.223, 44.98, 3, 255, 0.320, 0.9968},
    // average, smooth, JPEG 90: colin1mm
    {kCuda, kAverage, kSmooth, 90, 0.5, 0.99, 1, false, false, 0.296, 45.26, 2, 255, 0.268, 0.9975},
    // average, smooth, JPEG 95: colin1mm
    {kCuda, kAverage, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.300, 45.39, 2, 255, 0.237, 0.9980},
    // average, smooth, JPEG 100: colin1mm
    {kCuda, kAverage, kSmooth, 100, 0.5, 0.99, 1, false, false, 0.324, 45.65, 2, 255, 0.162, 0.9986},
    // dvr, sharp, PNG: ct-soft
    {kCuda, kComposite, kSharp, 0, 0.5, 0.95, 0.25, true, false, 0.825, 30.11, 23, 246, 2.667, 0.9308},
    {kCuda, kComposite, kSharp, 0, 0.5, 0.99, 0.25, true, false, 0.840, 30.69, 23, 246, 1.869, 0.9337},
    {kCuda, kComposite, kSharp, 0, 0.25, 0.99, 0.25, true, false, 0.840, 30.70, 22, 246, 1.818, 0.9338},
    {kCuda, kComposite, kSharp, 0, 0.5, 0.95, 0.5, true, false, 0.868, 33.11, 12, 202, 2.219, 0.9573},
    {kCuda, kComposite, kSharp, 0, 0.25, 0.99, 0.5, true, false, 0.914, 34.62, 11, 199, 1.200, 0.9629},
    {kCuda, kComposite, kSharp, 0, 0.5, 0.95, 0.75, true, false, 0.919, 35.00, 10, 185, 2.029, 0.9713},
    {kCuda, kComposite, kSharp, 0, 0.25, 0.99, 0.75, true, false, 0.956, 37.76, 7, 153, 0.838, 0.9791},
    {kCuda, kComposite, kSharp, 0, 0.5, 0.99, 1, true, false, 0.976, 40.31, 5, 254, 0.623, 0.9883},
    {kCuda, kComposite, kSharp, 0, 0.25, 0.99, 1, true, false, 1.007, 46.54, 3, 227, 0.362, 0.9961},
    {kCuda, kComposite, kSharp, 0, 0.25, 0.999, 1, true, false, 1.009, 47.11, 2, 227, 0.263, 0.9964},
    {kCuda, kComposite, kSharp, 0, 0.125, 0.99, 1, true, false, 1.065, 50.86, 2, 89, 0.316, 0.9976},
    // dvr, sharp, JPEG 50: ct-soft
    {kCuda, kComposite, kSharp, 50, 0.5, 0.99, 1, true, false, 0.215, 38.27, 9, 251, 1.172, 0.9596},
    // dvr, sharp, JPEG 75: ct-soft
    {kCuda, kComposite, kSharp, 75, 0.5, 0.99, 1, true, false, 0.222, 39.12, 7, 246, 1.005, 0.9699},
    // dvr, sharp, JPEG 85: ct-soft
    {kCuda, kComposite, kSharp, 85, 1, 0.99, 0.5, false, true, 0.177, 10.75, 198, 234, 43.776, 0.5657},
    {kCuda, kComposite, kSharp, 85, 1, 0.95, 0.25, true, false, 0.188, 29.29, 30, 251, 3.222, 0.9197},
    {kCuda, kComposite, kSharp, 85, 1, 0.99, 0.25, true, false, 0.192, 29.86, 29, 250, 2.369, 0.9234},
    {kCuda, kComposite, kSharp, 85, 1, 0.95, 0.5, true, false, 0.193, 31.37, 17, 204, 2.821, 0.9402},
    {kCuda, kComposite, kSharp, 85, 0.5, 0.95, 0.5, true, false, 0.195, 33.05, 13, 198, 2.247, 0.9531},
    {kCuda, kComposite, kSharp, 85, 0.5, 0.95, 0.75, true, false, 0.199, 34.85, 11, 182, 2.071, 0.9643},
    {kCuda, kComposite, kSharp, 85, 0.5, 0.99, 0.75, true, false, 0.209, 36.81, 8, 182, 1.082, 0.9692},
    {kCuda, kComposite, kSharp, 85, 0.25, 0.99, 0.75, true, false, 0.226, 37.48, 8, 164, 0.987, 0.9711},
    {kCuda, kComposite, kSharp, 85, 0.5, 0.99, 1, true, false, 0.227, 39.46, 6, 247, 0.909, 0.9757},
    // dvr, sharp, JPEG 90: ct-soft
    {kCuda, kComposite, kSharp, 90, 0.5, 0.99, 1, true, false, 0.293, 39.68, 6, 254, 0.847, 0.9791},
    // dvr, sharp, JPEG 95: ct-soft
    {kCuda, kComposite, kSharp, 95, 0.5, 0.99, 1, true, false, 0.308, 39.95, 5, 252, 0.775, 0.9824},
    // dvr, sharp, JPEG 100: ct-soft
    {kCuda, kComposite, kSharp, 100, 0.5, 0.99, 1, true, false, 0.341, 40.27, 5, 254, 0.638, 0.9876},
    // dvr, smooth, PNG: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 0, 2, 0.95, 0.25, false, false, 0.899, 27.55, 53, 177, 4.925, 0.7931},
    {kCuda, kComposite, kSmooth, 0, 2, 0.99, 0.25, false, false, 0.900, 27.66, 52, 177, 4.903, 0.7937},
    {kCuda, kComposite, kSmooth, 0, 1, 0.95, 0.25, false, false, 0.904, 29.02, 43, 152, 4.197, 0.8264},
    {kCuda, kComposite, kSmooth, 0, 0.5, 0.95, 0.25, false, false, 0.911, 29.85, 39, 142, 3.880, 0.8505},
    {kCuda, kComposite, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.926, 32.24, 30, 114, 2.914, 0.8992},
    {kCuda, kComposite, kSmooth, 0, 0.5, 0.95, 0.5, false, false, 0.935, 33.47, 24, 102, 2.698, 0.9364},
    {kCuda, kComposite, kSmooth, 0, 0.5, 0.99, 1, false, true, 0.953, 38.43, 16, 81, 1.286, 0.9611},
    {kCuda, kComposite, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.966, 38.17, 15, 104, 1.389, 0.9659},
    {kCuda, kComposite, kSmooth, 0, 0.5, 0.99, 1, false, false, 1.003, 38.44, 16, 74, 1.284, 0.9612},
    {kCuda, kComposite, kSmooth, 0, 0.25, 0.999, 1, false, true, 1.021, 46.55, 6, 21, 0.479, 0.9924},
    {kCuda, kComposite, kSmooth, 0, 0.25, 0.999, 1, false, false, 1.111, 46.56, 6, 22, 0.476, 0.9925},
    {kCuda, kComposite, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.241, 49.30, 4, 13, 0.437, 0.9987},
    // dvr, smooth, JPEG 50: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.241, 36.20, 18, 68, 1.990, 0.9516},
    // dvr, smooth, JPEG 75: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.247, 36.91, 17, 72, 1.805, 0.9585},
    // dvr, smooth, JPEG 85: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 85, 2, 0.95, 0.25, false, false, 0.174, 27.48, 52, 170, 5.036, 0.7897},
    {kCuda, kComposite, kSmooth, 85, 2, 0.99, 0.25, false, false, 0.176, 27.59, 50, 170, 5.010, 0.7902},
    {kCuda, kComposite, kSmooth, 85, 2, 0.99, 0.5, false, false, 0.179, 29.16, 41, 153, 4.135, 0.8322},
    {kCuda, kComposite, kSmooth, 85, 1, 0.99, 0.5, false, true, 0.179, 32.61, 28, 115, 2.828, 0.8961},
    {kCuda, kComposite, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.197, 32.73, 27, 100, 2.817, 0.9114},
    {kCuda, kComposite, kSmooth, 85, 1, 0.99, 0.75, false, false, 0.199, 33.55, 24, 97, 2.531, 0.9135},
    {kCuda, kComposite, kSmooth, 85, 0.5, 0.95, 0.75, false, false, 0.219, 34.65, 20, 112, 2.462, 0.9576},
    {kCuda, kComposite, kSmooth, 85, 0.5, 0.99, 0.5, false, false, 0.224, 34.71, 23, 105, 2.157, 0.9328},
    {kCuda, kComposite, kSmooth, 85, 0.5, 0.99, 0.75, false, false, 0.227, 37.02, 17, 109, 1.699, 0.9596},
    {kCuda, kComposite, kSmooth, 85, 0.25, 0.99, 0.75, false, false, 0.288, 38.09, 16, 103, 1.457, 0.9722},
    // dvr, smooth, JPEG 90: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 90, 0.5, 0.99, 1, false, false, 0.334, 37.10, 16, 63, 1.693, 0.9541},
    // dvr, smooth, JPEG 95: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.344, 37.35, 15, 67, 1.629, 0.9541},
    // dvr, smooth, JPEG 100: big512, colin05mm, colin1mm, ct-bone, sphere, vessel
    {kCuda, kComposite, kSmooth, 100, 0.5, 0.99, 1, false, false, 0.406, 38.27, 16, 74, 1.338, 0.9605},
    // iso, smooth, PNG: colin1mm
    {kCuda, kIsosurface, kSmooth, 0, 2, 0.95, 0.25, false, false, 0.896, 31.96, 38, 185, 1.843, 0.9071},
    {kCuda, kIsosurface, kSmooth, 0, 0.5, 0.95, 0.25, false, false, 0.897, 32.27, 38, 166, 1.789, 0.9099},
    {kCuda, kIsosurface, kSmooth, 0, 1, 0.95, 0.5, false, false, 0.911, 34.69, 25, 162, 1.122, 0.9479},
    {kCuda, kIsosurface, kSmooth, 0, 0.5, 0.95, 0.75, false, false, 0.945, 36.60, 18, 162, 0.728, 0.9685},
    {kCuda, kIsosurface, kSmooth, 0, 0.5, 0.99, 1, false, true, 0.986, 39.23, 1, 188, 0.122, 0.9891},
    {kCuda, kIsosurface, kSmooth, 0, 0.25, 0.999, 1, false, true, 1.000, 42.15, 1, 188, 0.070, 0.9943},
    {kCuda, kIsosurface, kSmooth, 0, 0.5, 0.99, 1, false, false, 1.014, 39.24, 0, 188, 0.108, 0.9892},
    {kCuda, kIsosurface, kSmooth, 0, 0.25, 0.99, 1, false, false, 1.083, 42.20, 0, 188, 0.054, 0.9944},
    {kCuda, kIsosurface, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.141, 45.21, 0, 186, 0.029, 0.9969},
    // iso, smooth, JPEG 50: colin1mm
    {kCuda, kIsosurface, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.163, 35.71, 21, 174, 1.490, 0.9495},
    // iso, smooth, JPEG 75: colin1mm
    {kCuda, kIsosurface, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.168, 36.54, 18, 177, 1.233, 0.9634},
    // iso, smooth, JPEG 85: colin1mm
    {kCuda, kIsosurface, kSmooth, 85, 1, 0.99, 0.5, false, true, 0.138, 34.33, 27, 162, 1.395, 0.9416},
    {kCuda, kIsosurface, kSmooth, 85, 2, 0.95, 0.75, false, false, 0.139, 34.11, 23, 172, 1.314, 0.9497},
    {kCuda, kIsosurface, kSmooth, 85, 1, 0.95, 0.5, false, false, 0.146, 34.34, 27, 162, 1.395, 0.9417},
    {kCuda, kIsosurface, kSmooth, 85, 0.5, 0.95, 0.5, false, false, 0.152, 34.53, 27, 152, 1.387, 0.9427},
    {kCuda, kIsosurface, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.154, 35.34, 22, 167, 1.204, 0.9566},
    {kCuda, kIsosurface, kSmooth, 85, 0.5, 0.95, 0.75, false, false, 0.164, 35.82, 21, 158, 1.180, 0.9591},
    {kCuda, kIsosurface, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.173, 37.17, 15, 176, 1.061, 0.9720},
    // iso, smooth, JPEG 90: colin1mm
    {kCuda, kIsosurface, kSmooth, 90, 0.5, 0.99, 1, false, false, 0.243, 37.96, 11, 187, 0.848, 0.9778},
    // iso, smooth, JPEG 95: colin1mm
    {kCuda, kIsosurface, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.264, 38.42, 8, 188, 0.690, 0.9829},
    // iso, smooth, JPEG 100: colin1mm
    {kCuda, kIsosurface, kSmooth, 100, 0.5, 0.99, 1, false, false, 0.327, 39.10, 3, 188, 0.308, 0.9883},
    // minip, smooth, PNG: colin1mm
    {kCuda, kMinip, kSmooth, 0, 2, 0.99, 1, false, false, 0.863, 32.83, 14, 202, 0.691, 0.9824},
    {kCuda, kMinip, kSmooth, 0, 0.5, 0.99, 0.75, false, false, 0.921, 37.53, 6, 200, 0.332, 0.9941},
    {kCuda, kMinip, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.933, 39.14, 3, 201, 0.153, 0.9969},
    {kCuda, kMinip, kSmooth, 0, 0.125, 0.99, 1, false, false, 0.959, 44.95, 1, 201, 0.034, 0.9993},
    // minip, smooth, JPEG 50: colin1mm
    {kCuda, kMinip, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.237, 38.68, 8, 200, 0.417, 0.9906},
    // minip, smooth, JPEG 75: colin1mm
    {kCuda, kMinip, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.235, 38.80, 6, 198, 0.334, 0.9929},
    // minip, smooth, JPEG 85: colin1mm
    {kCuda, kMinip, kSmooth, 85, 2, 0.95, 0.75, false, false, 0.214, 33.86, 15, 200, 0.769, 0.9845},
    {kCuda, kMinip, kSmooth, 85, 1, 0.99, 0.5, false, true, 0.221, 35.38, 11, 169, 0.606, 0.9869},
    {kCuda, kMinip, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.226, 36.37, 9, 199, 0.486, 0.9909},
    {kCuda, kMinip, kSmooth, 85, 0.5, 0.95, 0.75, false, false, 0.233, 37.39, 6, 199, 0.392, 0.9927},
    {kCuda, kMinip, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.234, 38.94, 5, 200, 0.287, 0.9944},
    // minip, smooth, JPEG 90: colin1mm
    {kCuda, kMinip, kSmooth, 90, 0.5, 0.99, 1, false, false, 0.332, 39.01, 4, 200, 0.256, 0.9953},
    // minip, smooth, JPEG 95: colin1mm
    {kCuda, kMinip, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.338, 39.04, 4, 201, 0.228, 0.9960},
    // minip, smooth, JPEG 100: colin1mm
    {kCuda, kMinip, kSmooth, 100, 0.5, 0.99, 1, false, false, 0.362, 39.13, 3, 201, 0.160, 0.9969},
    // mip, smooth, PNG: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 0, 2, 0.95, 0.25, false, false, 0.835, 28.09, 41, 232, 4.759, 0.8809},
    {kCuda, kMip, kSmooth, 0, 1, 0.95, 0.25, false, false, 0.851, 29.95, 36, 232, 3.182, 0.9026},
    {kCuda, kMip, kSmooth, 0, 0.5, 0.95, 0.25, false, false, 0.857, 30.24, 36, 232, 2.846, 0.9052},
    {kCuda, kMip, kSmooth, 0, 2, 0.95, 0.5, false, false, 0.871, 29.27, 34, 217, 4.022, 0.9145},
    {kCuda, kMip, kSmooth, 0, 0.5, 0.99, 0.5, false, false, 0.886, 35.11, 17, 179, 1.645, 0.9593},
    {kCuda, kMip, kSmooth, 0, 1, 0.95, 0.75, false, false, 0.921, 35.89, 16, 201, 1.742, 0.9684},
    {kCuda, kMip, kSmooth, 0, 0.5, 0.95, 0.75, false, false, 0.942, 38.65, 11, 201, 1.102, 0.9802},
    {kCuda, kMip, kSmooth, 0, 0.5, 0.99, 1, false, true, 0.964, 42.52, 8, 238, 0.603, 0.9938},
    {kCuda, kMip, kSmooth, 0, 0.5, 0.99, 1, false, false, 0.986, 42.53, 8, 238, 0.601, 0.9939},
    {kCuda, kMip, kSmooth, 0, 0.25, 0.999, 1, false, true, 1.000, 47.34, 3, 238, 0.252, 0.9974},
    {kCuda, kMip, kSmooth, 0, 0.25, 0.99, 1, false, false, 1.023, 47.35, 3, 238, 0.249, 0.9976},
    {kCuda, kMip, kSmooth, 0, 0.125, 0.99, 1, false, false, 1.144, 50.66, 2, 238, 0.100, 0.9989},
    // mip, smooth, JPEG 50: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 50, 0.5, 0.99, 1, false, false, 0.232, 38.59, 11, 230, 1.428, 0.9674},
    // mip, smooth, JPEG 75: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 75, 0.5, 0.99, 1, false, false, 0.234, 40.06, 9, 238, 1.176, 0.9787},
    // mip, smooth, JPEG 85: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 85, 2, 0.95, 0.25, false, false, 0.173, 28.08, 41, 231, 4.774, 0.8792},
    {kCuda, kMip, kSmooth, 85, 2, 0.95, 0.5, false, false, 0.173, 29.25, 34, 213, 4.055, 0.9126},
    {kCuda, kMip, kSmooth, 85, 2, 0.95, 0.75, false, false, 0.182, 29.51, 33, 212, 3.880, 0.9198},
    {kCuda, kMip, kSmooth, 85, 1, 0.99, 0.5, false, false, 0.183, 33.87, 19, 179, 2.170, 0.9477},
    {kCuda, kMip, kSmooth, 85, 1, 0.99, 0.5, false, true, 0.184, 33.88, 19, 179, 2.168, 0.9477},
    {kCuda, kMip, kSmooth, 85, 1, 0.95, 0.75, false, false, 0.190, 35.68, 16, 194, 1.846, 0.9640},
    {kCuda, kMip, kSmooth, 85, 0.5, 0.95, 0.75, false, false, 0.217, 38.37, 12, 200, 1.265, 0.9740},
    {kCuda, kMip, kSmooth, 85, 0.5, 0.99, 1, false, false, 0.237, 40.95, 9, 238, 1.029, 0.9844},
    // mip, smooth, JPEG 90: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 90, 0.5, 0.99, 1, false, false, 0.314, 41.50, 8, 238, 0.935, 0.9876},
    // mip, smooth, JPEG 95: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 95, 0.5, 0.99, 1, false, false, 0.321, 42.07, 8, 238, 0.829, 0.9903},
    // mip, smooth, JPEG 100: big512, colin05mm, colin1mm, ct-bone, vessel
    {kCuda, kMip, kSmooth, 100, 0.5, 0.99, 1, false, false, 0.350, 42.51, 8, 238, 0.617, 0.9936},
};
// clang-format on

// A row's errors with its mode's margin applied: what a target is held to.
Row WithMargin(const Row& r) {
    Row m = r;
    for (const Margin& g : kMargins) {
        if (g.backend == r.backend && g.mode == r.mode) {
            m.psnr = r.psnr - g.psnr_db;
            m.p99 = std::min(255.0, (r.p99 + 1) * g.p99_factor - 1);
        }
    }
    return m;
}

TargetSetting FromRow(const Row& r) {
    TargetSetting s;
    s.step_vox = r.step_vox;
    s.early_termination = r.et;
    s.resolution_scale = r.res;
    s.preintegration = r.preint;
    s.hardware_trilinear = r.hw;
    s.jpeg_quality = r.jpeg;
    s.relative_cost = r.cost;
    s.error = ErrorEstimate::Measured(r.p99, r.max, r.mean, r.psnr, r.ssim);
    return s;
}

bool Meets(const Row& r, const TargetError& t) {
    return t.metric == ErrorMetric::kPsnrDb ? r.psnr >= t.value : r.p99 <= t.value;
}

// Better by the target's metric (ties: the other metric).
bool MoreAccurate(const Row& a, const Row& b, const TargetError& t) {
    if (t.metric == ErrorMetric::kPsnrDb) return a.psnr != b.psnr ? a.psnr > b.psnr : a.p99 < b.p99;
    return a.p99 != b.p99 ? a.p99 < b.p99 : a.psnr > b.psnr;
}

}  // namespace

TargetChoice ChooseForTarget(const TargetError& target, Backend backend, BlendMode mode, TfClass tf,
                             int jpeg_quality) {
    if (backend == Backend::kAuto) backend = Backend::kCpu;
    std::vector<Row> rows;
    for (const Row& r : kRows) {
        if (r.backend == backend && r.mode == mode && r.tf == tf && r.jpeg == jpeg_quality)
            rows.push_back(WithMargin(r));
    }
    TargetChoice c;
    if (rows.empty()) return c;
    c.calibrated = true;
    double cheapest = std::numeric_limits<double>::infinity();
    for (const Row& r : rows)
        if (Meets(r, target)) cheapest = std::min(cheapest, r.cost);
    const Row* best = nullptr;
    c.met = std::isfinite(cheapest);
    for (const Row& r : rows) {
        if (c.met && !(Meets(r, target) && r.cost <= cheapest * 1.05)) continue;
        if (!best || MoreAccurate(r, *best, target)) best = &r;
    }
    c.setting = FromRow(*best);
    return c;
}

TargetChoice ApplyTargetError(Scene* scene, Backend backend,
                              const std::array<double, 2>& value_range, int jpeg_quality) {
    RenderSettings& st = scene->settings;
    if (!st.target_error || scene->labels_only || !scene->volume) return {};
    const TargetChoice c = ChooseForTarget(
        *st.target_error, backend, st.mode,
        ClassifyTransferFunction(scene->tf, value_range[1] - value_range[0]), jpeg_quality);
    if (!c.calibrated) return c;
    const Volume& v = *scene->volume;
    const double min_spacing = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
    st.step_mm = c.setting.step_vox * min_spacing;
    st.early_termination = c.setting.early_termination;
    st.resolution_scale = c.setting.resolution_scale;
    st.hardware_trilinear = c.setting.hardware_trilinear;
    if (st.mode == BlendMode::kComposite)
        st.preintegration = c.setting.preintegration ? Preintegration::kOn : Preintegration::kOff;
    return c;
}

const char* TargetCalibrationSource(Backend backend) {
    return backend == Backend::kCuda ? kCudaSource : kCpuSource;
}

}  // namespace surlens
