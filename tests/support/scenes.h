// The bench's scenes: real MR data (Colin27 at 1 mm and 0.5 mm), a synthetic CT built from it, a
// 512^3 volume for scale and closed-form phantoms. Every scene is a volume, a transfer function,
// a camera and a blend mode; a scene name may stand for several (one per blend mode).
//
// Synthetic CT ("ct-bone", "ct-soft"): there is no CT series in data/ (data/pydicom/CT_small.dcm
// is one 128x128 slice), so Colin27's T1 (ch2.nii.gz) and its brain mask (ch2bet.nii.gz) are
// mapped to Hounsfield-like units, voxel by voxel:
//   outside the head outline (no T1 tissue > 15 on both sides along x, y and z)  -> -1000 HU (air)
//   inside the brain mask                      -> 5 + 0.33 * T1 HU     (CSF ~5, grey/white 25..45)
//   inside the head, outside the brain, T1 < 40 -> 1400 - 20 * T1 HU   (dark T1 band: skull)
//   inside the head, outside the brain, T1 >= 40 -> 40 - 0.9 * (T1 - 40) HU, clamped to -120..60
//                                                  (scalp, muscle; bright T1 fat goes negative)
// then a [1 2 1]/4 blur along each axis (a scanner's partial-volume edge), stored as i16. It is a
// stand-in with CT-like values and edges, not a CT: its purpose is to exercise the CT presets'
// transfer functions (CT-Bone's ramp, CT-Soft-Tissue's 7 HU opacity step) on real anatomy.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "renderer/cores.h"
#include "renderer/error.h"
#include "renderer/histogram.h"
#include "renderer/io/reader.h"
#include "renderer/scene.h"

namespace surlens::bench {

// One panel of the chart: a scene under one blend mode.
struct Case {
    std::string scene;   // "colin1mm"
    std::string mode;    // "dvr", "mip", ...
    std::string preset;  // transfer function name
    std::string about;   // one line for people
    Scene base;          // volume, camera, TF and blend mode; width/height set by the caller
    bool composite = false;
    // Closed-form sphere phantom: radius and extinction for the analytic check of the reference.
    double sphere_radius_mm = 0, sphere_sigma = 0;
};

inline std::shared_ptr<const Volume> LoadCached(const std::filesystem::path& path) {
    static std::map<std::string, std::shared_ptr<const Volume>> cache;
    const std::string key = path.string();
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
    auto v = std::make_shared<const Volume>(io::ReadVolume(path));
    cache[key] = v;
    return v;
}

// Splits [0, n) over the machine's cores.
template <class F>
void ParallelRange(std::int64_t n, F f) {
    const int threads = std::min(16, UsableCoreCount());
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) {
        pool.emplace_back([=, &f] {
            for (std::int64_t i = t; i < n; i += threads) f(i);
        });
    }
    for (auto& th : pool) th.join();
}

inline std::shared_ptr<const Volume> SyntheticCt(const Volume& t1, const Volume& bet) {
    if (t1.dims != bet.dims || t1.type != ScalarType::kU8 || bet.type != ScalarType::kU8) {
        Fail(ErrorCode::kInvalidArgument,
             "synthetic CT: ch2.nii.gz and ch2bet.nii.gz must be u8 volumes on one grid.");
    }
    const std::int64_t nx = t1.dims[0], ny = t1.dims[1], nz = t1.dims[2];
    const std::uint8_t* a = t1.As<std::uint8_t>();
    const std::uint8_t* b = bet.As<std::uint8_t>();
    const std::size_t n = static_cast<std::size_t>(t1.VoxelCount());
    auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
        return static_cast<std::size_t>(i + nx * (j + ny * k));
    };
    // Inside the head outline: tissue on both sides along every axis.
    std::vector<std::uint8_t> inside(n, 1);
    const std::int64_t len[3] = {nx, ny, nz};
    for (int axis = 0; axis < 3; ++axis) {
        const std::int64_t u = axis == 0 ? ny : nx, w = axis == 2 ? ny : nz;
        for (std::int64_t q = 0; q < w; ++q) {
            for (std::int64_t p = 0; p < u; ++p) {
                auto idx = [&](std::int64_t s) {
                    if (axis == 0) return at(s, p, q);
                    if (axis == 1) return at(p, s, q);
                    return at(p, q, s);
                };
                std::int64_t first = len[axis], last = -1;
                for (std::int64_t s = 0; s < len[axis]; ++s) {
                    if (a[idx(s)] > 15) {
                        first = std::min(first, s);
                        last = s;
                    }
                }
                for (std::int64_t s = 0; s < len[axis]; ++s) {
                    if (s < first || s > last) inside[idx(s)] = 0;
                }
            }
        }
    }
    std::vector<float> hu(n);
    for (std::size_t i = 0; i < n; ++i) {
        const double x = a[i];
        double h;
        if (!inside[i]) {
            h = -1000;
        } else if (b[i] > 0) {
            h = 5 + 0.33 * x;
        } else if (x < 40) {
            h = 1400 - 20 * x;
        } else {
            h = std::clamp(40 - 0.9 * (x - 40), -120.0, 60.0);
        }
        hu[i] = static_cast<float>(h);
    }
    // [1 2 1] / 4 along each axis, clamped at the borders.
    std::vector<float> tmp(n);
    const std::int64_t stride[3] = {1, nx, nx * ny};
    for (int axis = 0; axis < 3; ++axis) {
        for (std::int64_t k = 0; k < nz; ++k) {
            for (std::int64_t j = 0; j < ny; ++j) {
                for (std::int64_t i = 0; i < nx; ++i) {
                    const std::int64_t c[3] = {i, j, k};
                    const std::size_t o = at(i, j, k);
                    const std::size_t lo = c[axis] > 0 ? o - stride[axis] : o;
                    const std::size_t hi = c[axis] + 1 < len[axis] ? o + stride[axis] : o;
                    tmp[o] = 0.25f * hu[lo] + 0.5f * hu[o] + 0.25f * hu[hi];
                }
            }
        }
        hu.swap(tmp);
    }
    auto v = std::make_shared<Volume>();
    v->dims = t1.dims;
    v->spacing = t1.spacing;
    v->origin = t1.origin;
    v->axes = t1.axes;
    v->type = ScalarType::kI16;
    v->modality = "CT";
    v->description =
        "synthetic CT from Colin27 ch2.nii.gz + ch2bet.nii.gz (tests/support/scenes.h)";
    v->data.resize(v->ByteCount());
    auto* out = reinterpret_cast<std::int16_t*>(v->data.data());
    for (std::size_t i = 0; i < n; ++i)
        out[i] = static_cast<std::int16_t>(std::lround(std::clamp(hu[i], -1024.f, 3071.f)));
    return v;
}

// Colin27 at 0.5 mm resampled (trilinear) to n^3 voxels over the same extent, u16 (T1 * 256).
inline std::shared_ptr<const Volume> Resampled(const Volume& src, int n) {
    if (src.type != ScalarType::kU8)
        Fail(ErrorCode::kInvalidArgument, "resampled volume: the source must be u8.");
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    for (int a = 0; a < 3; ++a)
        v->spacing[static_cast<std::size_t>(a)] =
            src.spacing[static_cast<std::size_t>(a)] *
            static_cast<double>(src.dims[static_cast<std::size_t>(a)] - 1) / (n - 1);
    v->origin = src.origin;
    v->axes = src.axes;
    v->type = ScalarType::kU16;
    v->modality = src.modality;
    v->description = "Colin27 ch2better.nii.gz resampled to " + std::to_string(n) + "^3 (u16)";
    v->data.resize(v->ByteCount());
    auto* out = reinterpret_cast<std::uint16_t*>(v->data.data());
    const std::uint8_t* s = src.As<std::uint8_t>();
    const std::int64_t sx = src.dims[0], sy = src.dims[1], sz = src.dims[2];
    const double fx = static_cast<double>(sx - 1) / (n - 1),
                 fy = static_cast<double>(sy - 1) / (n - 1),
                 fz = static_cast<double>(sz - 1) / (n - 1);
    ParallelRange(n, [&](std::int64_t k) {
        const double z = static_cast<double>(k) * fz;
        const std::int64_t k0 = std::min<std::int64_t>(static_cast<std::int64_t>(z), sz - 2);
        const double wz = z - static_cast<double>(k0);
        for (std::int64_t j = 0; j < n; ++j) {
            const double y = static_cast<double>(j) * fy;
            const std::int64_t j0 = std::min<std::int64_t>(static_cast<std::int64_t>(y), sy - 2);
            const double wy = y - static_cast<double>(j0);
            for (std::int64_t i = 0; i < n; ++i) {
                const double x = static_cast<double>(i) * fx;
                const std::int64_t i0 =
                    std::min<std::int64_t>(static_cast<std::int64_t>(x), sx - 2);
                const double wx = x - static_cast<double>(i0);
                auto g = [&](std::int64_t a, std::int64_t b, std::int64_t c) {
                    return static_cast<double>(s[a + sx * (b + sy * c)]);
                };
                const double c00 = g(i0, j0, k0) + (g(i0 + 1, j0, k0) - g(i0, j0, k0)) * wx;
                const double c10 =
                    g(i0, j0 + 1, k0) + (g(i0 + 1, j0 + 1, k0) - g(i0, j0 + 1, k0)) * wx;
                const double c01 =
                    g(i0, j0, k0 + 1) + (g(i0 + 1, j0, k0 + 1) - g(i0, j0, k0 + 1)) * wx;
                const double c11 = g(i0, j0 + 1, k0 + 1) +
                                   (g(i0 + 1, j0 + 1, k0 + 1) - g(i0, j0 + 1, k0 + 1)) * wx;
                const double c0 = c00 + (c10 - c00) * wy, c1 = c01 + (c11 - c01) * wy;
                out[static_cast<std::size_t>(i + n * (j + static_cast<std::int64_t>(n) * k))] =
                    static_cast<std::uint16_t>(std::lround((c0 + (c1 - c0) * wz) * 256.0));
            }
        }
    });
    return v;
}

// Closed-form phantom: a sphere of radius R (mm) as the clamped ramp R - r + 0.5 (0.5 at r = R),
// 1 mm voxels, f32, centred at the origin.
inline std::shared_ptr<const Volume> SpherePhantom(int n, double R) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    const double c = (n - 1) / 2.0;
    v->origin = {-c, -c, -c};
    v->type = ScalarType::kF32;
    v->description = "sphere phantom";
    v->data.resize(v->ByteCount());
    auto* p = reinterpret_cast<float*>(v->data.data());
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                const double r =
                    std::sqrt((i - c) * (i - c) + (j - c) * (j - c) + (k - c) * (k - c));
                p[static_cast<std::size_t>(i) +
                  static_cast<std::size_t>(n) * (j + static_cast<std::size_t>(n) * k)] =
                    static_cast<float>(std::clamp(R - r + 0.5, 0.0, 1.0));
            }
    return v;
}

inline std::uint32_t Hash3(std::int64_t i, std::int64_t j, std::int64_t k) {
    std::uint32_t h = static_cast<std::uint32_t>(i) * 0x8da6b343u ^
                      static_cast<std::uint32_t>(j) * 0xd8163841u ^
                      static_cast<std::uint32_t>(k) * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

// MRA-like phantom: n^3 u16 at 0.5 mm, background 200 +- 25 (deterministic noise), three
// vessels one voxel wide (26-connected digital lines, value 1200) and one tube of radius 2 voxels
// with a smooth profile.
inline std::shared_ptr<const Volume> VesselPhantom(int n) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    v->spacing = {0.5, 0.5, 0.5};
    const double c = (n - 1) / 2.0;
    v->origin = {-c * 0.5, -c * 0.5, -c * 0.5};
    v->type = ScalarType::kU16;
    v->modality = "MR";
    v->description = "vessel phantom";
    v->data.resize(v->ByteCount());
    auto* p = reinterpret_cast<std::uint16_t*>(v->data.data());
    auto idx = [n](std::int64_t i, std::int64_t j, std::int64_t k) {
        return static_cast<std::size_t>(i + n * (j + static_cast<std::int64_t>(n) * k));
    };
    for (std::int64_t k = 0; k < n; ++k)
        for (std::int64_t j = 0; j < n; ++j)
            for (std::int64_t i = 0; i < n; ++i)
                p[idx(i, j, k)] = static_cast<std::uint16_t>(175 + Hash3(i, j, k) % 51);
    // Thin vessels between pairs of points (fractions of n).
    const double lines[3][6] = {{0.1, 0.2, 0.15, 0.9, 0.7, 0.85},
                                {0.15, 0.8, 0.2, 0.85, 0.3, 0.75},
                                {0.5, 0.1, 0.1, 0.45, 0.9, 0.9}};
    for (const auto& L : lines) {
        const double a[3] = {L[0] * (n - 1), L[1] * (n - 1), L[2] * (n - 1)};
        const double b[3] = {L[3] * (n - 1), L[4] * (n - 1), L[5] * (n - 1)};
        const double d =
            std::max({std::abs(b[0] - a[0]), std::abs(b[1] - a[1]), std::abs(b[2] - a[2])});
        const int steps = static_cast<int>(std::ceil(d));
        for (int s = 0; s <= steps; ++s) {
            const double t = static_cast<double>(s) / steps;
            const std::int64_t i = std::lround(a[0] + (b[0] - a[0]) * t),
                               j = std::lround(a[1] + (b[1] - a[1]) * t),
                               k = std::lround(a[2] + (b[2] - a[2]) * t);
            p[idx(i, j, k)] = 1200;
        }
    }
    // A thick tube along x at (y, z) = (0.3, 0.6) n, radius 2 voxels.
    const double ty = 0.3 * (n - 1), tz = 0.6 * (n - 1);
    for (std::int64_t k = 0; k < n; ++k)
        for (std::int64_t j = 0; j < n; ++j) {
            const double r = std::hypot(static_cast<double>(j) - ty, static_cast<double>(k) - tz);
            const double w = std::clamp(2.5 - r, 0.0, 1.0);
            if (w <= 0) continue;
            for (std::int64_t i = n / 8; i < n - n / 8; ++i) {
                const double x = p[idx(i, j, k)] + w * (1000 - p[idx(i, j, k)]);
                p[idx(i, j, k)] = static_cast<std::uint16_t>(std::lround(x));
            }
        }
    return v;
}

// Grey window: white, opacity and colour ramps from the background to the `pct` percentile.
inline TransferFunction GreyWindow(const Histogram& h, double pct, double opacity) {
    TransferFunction tf;
    tf.name = "grey-window";
    const double lo = h.background, hi = std::max(h.Percentile(pct), lo + 1);
    tf.colour = {{lo, 0, 0, 0}, {hi, 1, 1, 1}};
    tf.opacity = {{lo, 0}, {hi, opacity}};
    tf.shade = false;
    return tf;
}

inline Camera ObliqueCamera(const Volume& v, double zoom) {
    Camera c = DefaultCamera(v);
    Azimuth(c, 30);
    Elevation(c, 15);
    Zoom(c, zoom);
    return c;
}

inline Case MakeCase(const std::string& scene, const std::string& about,
                     std::shared_ptr<const Volume> v, TransferFunction tf, BlendMode mode,
                     Camera cam) {
    Case c;
    c.scene = scene;
    c.mode = BlendModeName(mode);
    c.preset = tf.name;
    c.about = about;
    c.base.volume = std::move(v);
    c.base.tf = std::move(tf);
    c.base.camera = cam;
    c.base.settings.mode = mode;
    c.composite = mode == BlendMode::kComposite;
    return c;
}

inline std::vector<std::string> SceneNames() {
    return {"colin1mm", "colin05mm", "ct-bone", "ct-soft", "big512", "sphere", "vessel"};
}

// Scenes kept out of the calibration ("all" does not include them) to check what it predicts on
// data it never saw: "macaque" (the INIA19 macaque T1 brain, another species, scanner and voxel
// size) and "ct-side" (the synthetic CT under other presets, CT-Muscle and CT-Soft-Tissue, and a
// lateral view; no real CT volume is in data/). See docs/ACCURACY.md, "Error targets".
inline std::vector<std::string> HeldOutSceneNames() { return {"macaque", "ct-side"}; }

// The synthetic CT of Colin27, made once.
inline std::shared_ptr<const Volume> CachedSyntheticCt(const std::filesystem::path& data) {
    static std::shared_ptr<const Volume> ct;
    if (!ct) {
        ct = SyntheticCt(*LoadCached(data / "mricron/ch2.nii.gz"),
                         *LoadCached(data / "mricron/ch2bet.nii.gz"));
    }
    return ct;
}

inline Camera SideCamera(const Volume& v, double azimuth, double elevation, double zoom) {
    Camera c = DefaultCamera(v);
    Azimuth(c, azimuth);
    Elevation(c, elevation);
    Zoom(c, zoom);
    return c;
}

// The cases of one scene name (or of a volume file: DVR with MR-Default or CT-Bone, and MIP).
// `quick` keeps the big volume's modes to DVR.
inline std::vector<Case> MakeCases(const std::string& name, const std::filesystem::path& data,
                                   bool quick) {
    std::vector<Case> out;
    if (name == "colin1mm") {
        auto v = LoadCached(data / "mricron/ch2.nii.gz");
        const Histogram h = ComputeHistogram(*v);
        const Camera cam = ObliqueCamera(*v, 1.3);
        const std::string about = "Colin27 T1, 181x217x181 u8, 1 mm";
        out.push_back(
            MakeCase(name, about, v, MakePreset("MR-Default", h), BlendMode::kComposite, cam));
        out.push_back(MakeCase(name, about, v, MakePreset("MR-MIP", h), BlendMode::kMip, cam));
        Case iso =
            MakeCase(name, about, v, MakePreset("MR-Default", h), BlendMode::kIsosurface, cam);
        iso.base.settings.iso_value = h.Percentile(0.35);
        out.push_back(iso);
        out.push_back(MakeCase(name, about, v, GreyWindow(h, 0.5, 1.0), BlendMode::kAverage, cam));
        // MinIP inside the head (crop box): ventricles and sulci.
        Case mn = MakeCase(name, about + ", cropped to the brain's interior", v,
                           GreyWindow(h, 0.95, 1.0), BlendMode::kMinip, cam);
        mn.base.settings.crop = {0.3, 0.3, 0.35, 0.7, 0.7, 0.75};
        out.push_back(mn);
    } else if (name == "colin05mm") {
        auto v = LoadCached(data / "mricron/ch2better.nii.gz");
        const Histogram h = ComputeHistogram(*v);
        const Camera cam = ObliqueCamera(*v, 1.3);
        const std::string about = "Colin27 T1, 301x370x316 u8, 0.5 mm";
        out.push_back(
            MakeCase(name, about, v, MakePreset("MR-Default", h), BlendMode::kComposite, cam));
        if (!quick)
            out.push_back(MakeCase(name, about, v, MakePreset("MR-MIP", h), BlendMode::kMip, cam));
    } else if (name == "ct-bone" || name == "ct-soft") {
        const std::shared_ptr<const Volume> ct = CachedSyntheticCt(data);
        const Histogram h = ComputeHistogram(*ct);
        const Camera cam = ObliqueCamera(*ct, 1.3);
        const std::string about = "synthetic CT from Colin27 (HU), 181x217x181 i16, 1 mm";
        out.push_back(MakeCase(name, about, ct,
                               MakePreset(name == "ct-bone" ? "CT-Bone" : "CT-Soft-Tissue", h),
                               BlendMode::kComposite, cam));
        if (name == "ct-bone" && !quick)
            out.push_back(MakeCase(name, about, ct, MakePreset("CT-MIP", h), BlendMode::kMip, cam));
    } else if (name == "macaque") {
        auto v = LoadCached(data / "mricron/inia19-t1-brain.nii.gz");
        const Histogram h = ComputeHistogram(*v);
        const Camera cam = SideCamera(*v, -60, 25, 1.2);
        const std::string about = "INIA19 macaque T1 brain (held out of the calibration)";
        out.push_back(
            MakeCase(name, about, v, MakePreset("MR-Default", h), BlendMode::kComposite, cam));
        out.push_back(MakeCase(name, about, v, MakePreset("MR-MIP", h), BlendMode::kMip, cam));
    } else if (name == "ct-side") {
        const std::shared_ptr<const Volume> ct = CachedSyntheticCt(data);
        const Histogram h = ComputeHistogram(*ct);
        const Camera cam = SideCamera(*ct, 90, 10, 1.1);
        const std::string about = "synthetic CT, lateral view (held out of the calibration)";
        out.push_back(
            MakeCase(name, about, ct, MakePreset("CT-Muscle", h), BlendMode::kComposite, cam));
        out.push_back(
            MakeCase(name, about, ct, MakePreset("CT-Soft-Tissue", h), BlendMode::kComposite, cam));
        out.push_back(MakeCase(name, about, ct, MakePreset("CT-MIP", h), BlendMode::kMip, cam));
    } else if (name == "big512") {
        static std::shared_ptr<const Volume> big;
        if (!big) big = Resampled(*LoadCached(data / "mricron/ch2better.nii.gz"), 512);
        const Histogram h = ComputeHistogram(*big);
        const Camera cam = ObliqueCamera(*big, 1.3);
        const std::string about = "Colin27 0.5 mm resampled to 512^3 u16 (0.29-0.36 mm)";
        out.push_back(
            MakeCase(name, about, big, MakePreset("MR-Default", h), BlendMode::kComposite, cam));
        if (!quick)
            out.push_back(
                MakeCase(name, about, big, MakePreset("MR-MIP", h), BlendMode::kMip, cam));
    } else if (name == "sphere") {
        const double R = 24;
        auto v = SpherePhantom(56, R);
        TransferFunction tf;
        tf.name = "step 0.03/mm";
        tf.colour = {{0, 1, 1, 1}, {1, 1, 1, 1}};
        tf.opacity = {{0.5 - 1e-4, 0}, {0.5, 0.03}, {1, 0.03}};
        tf.shade = false;
        Camera cam;
        cam.orthographic = true;
        cam.focal_point = {0, 0, 0};
        cam.position = {0, -500, 0};
        cam.view_up = {0, 0, 1};
        cam.parallel_scale = 28;
        Case c = MakeCase(name, "closed-form sphere R 24 mm, 56^3 f32 ramp", v, tf,
                          BlendMode::kComposite, cam);
        c.sphere_radius_mm = R;
        c.sphere_sigma = -std::log(1 - 0.03);
        out.push_back(c);
    } else if (name == "vessel") {
        auto v = VesselPhantom(quick ? 96 : 160);
        TransferFunction mip;
        mip.name = "vessel window";
        mip.colour = {{150, 0, 0, 0}, {1200, 1, 1, 1}};
        mip.opacity = {{150, 1}, {1200, 1}};
        mip.shade = false;
        TransferFunction dvr;
        dvr.name = "vessel ramp";
        dvr.colour = {{0, 0.9, 0.3, 0.2}, {1200, 1, 0.9, 0.8}};
        dvr.opacity = {{300, 0}, {600, 0.5}, {1200, 0.9}};
        dvr.shade = true;
        const Camera cam = ObliqueCamera(*v, 1.2);
        const std::string about = "MRA-like phantom: 1-voxel vessels, 0.5 mm u16";
        out.push_back(MakeCase(name, about, v, mip, BlendMode::kMip, cam));
        out.push_back(MakeCase(name, about, v, dvr, BlendMode::kComposite, cam));
    } else {
        const std::filesystem::path path(name);
        if (!std::filesystem::exists(path)) {
            std::string list;
            for (const auto& s : SceneNames()) list += (list.empty() ? "" : ", ") + s;
            for (const auto& s : HeldOutSceneNames()) list += ", " + s;
            Fail(ErrorCode::kNotFound, "--scene " + name + ": neither a scene name (" + list +
                                           ", all) nor a volume file or folder.");
        }
        auto v = LoadCached(path);
        const Histogram h = ComputeHistogram(*v);
        const bool ct = v->modality == "CT" || h.lo < -500;
        const Camera cam = ObliqueCamera(*v, 1.3);
        const std::string about = path.filename().string();
        std::string scene = path.filename().string();  // a CSV field and a file name part
        for (char& ch : scene)
            if (ch == ',' || ch == '"' || ch == ' ') ch = '_';
        out.push_back(MakeCase(scene, about, v, MakePreset(ct ? "CT-Bone" : "MR-Default", h),
                               BlendMode::kComposite, cam));
        out.push_back(MakeCase(scene, about, v, MakePreset(ct ? "CT-MIP" : "MR-MIP", h),
                               BlendMode::kMip, cam));
    }
    return out;
}

}  // namespace surlens::bench
