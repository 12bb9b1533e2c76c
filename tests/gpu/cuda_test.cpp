// GPU tests (CTest label "gpu"): the CUDA backend against the CPU backend on the Foundation's
// scenes, determinism, the memory budget and a volume beyond 2048 voxels per axis. Without a CUDA
// device every test is skipped with a message saying so.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "cuda/cuda_renderer.h"
#include "renderer/cpu_renderer.h"
#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/mesh/mesh.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

#define REQUIRE_GPU()                                                                             \
    do {                                                                                          \
        std::string why;                                                                          \
        if (!cuda::DevicePresent(&why)) {                                                         \
            std::fprintf(stderr, "*** GPU TEST SKIPPED: no CUDA device (%s) ***\n", why.c_str()); \
            GTEST_SKIP() << "no CUDA device: " << why;                                            \
        }                                                                                         \
    } while (0)

std::shared_ptr<const Volume> Colin() {
    static auto v = std::make_shared<Volume>(io::ReadVolume(test::DataPath("mricron/ch2.nii.gz")));
    return v;
}

Scene ColinScene(BlendMode mode, const std::string& preset) {
    Scene s;
    s.volume = Colin();
    s.tf = MakePreset(preset, ComputeHistogram(*s.volume));
    s.camera = DefaultCamera(*s.volume);
    Azimuth(s.camera, 35);
    Elevation(s.camera, 15);
    s.settings.mode = mode;
    s.width = s.height = 384;
    return s;
}

// A volume of the given type holding a smooth blob and a ramp, for type coverage.
std::shared_ptr<Volume> Phantom(ScalarType type, int n = 48) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    v->type = type;
    v->data.resize(v->ByteCount());
    const double c = (n - 1) / 2.0;
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                const double r =
                    std::sqrt((i - c) * (i - c) + (j - c) * (j - c) + (k - c) * (k - c));
                const double x = 100.0 * std::clamp(1.2 - r / (0.4 * n), 0.0, 1.0) + 0.5 * i;
                const std::size_t idx = static_cast<std::size_t>(i + n * (j + n * k));
                switch (type) {
                    case ScalarType::kU8:
                        v->data[idx] = static_cast<std::uint8_t>(x);
                        break;
                    case ScalarType::kI8:
                        reinterpret_cast<std::int8_t*>(v->data.data())[idx] =
                            static_cast<std::int8_t>(x - 60);
                        break;
                    case ScalarType::kU16:
                        reinterpret_cast<std::uint16_t*>(v->data.data())[idx] =
                            static_cast<std::uint16_t>(x * 100);
                        break;
                    case ScalarType::kI16:
                        reinterpret_cast<std::int16_t*>(v->data.data())[idx] =
                            static_cast<std::int16_t>(x * 50 - 1000);
                        break;
                    case ScalarType::kU32:
                        reinterpret_cast<std::uint32_t*>(v->data.data())[idx] =
                            static_cast<std::uint32_t>(x * 1000);
                        break;
                    case ScalarType::kI32:
                        reinterpret_cast<std::int32_t*>(v->data.data())[idx] =
                            static_cast<std::int32_t>(x * 1000 - 5000);
                        break;
                    case ScalarType::kF32:
                        reinterpret_cast<float*>(v->data.data())[idx] =
                            static_cast<float>(x * 0.01);
                        break;
                    case ScalarType::kF64:
                        reinterpret_cast<double*>(v->data.data())[idx] = x * 0.01;
                        break;
                }
            }
    return v;
}

double Psnr(const Image& a, const Image& b) { return CompareImages(a, b).psnr_db; }

TEST(CudaAgreement, ColinScenesMatchTheCpu) {
    REQUIRE_GPU();
    CpuRenderer cpu;
    auto gpu = cuda::CreateCudaRenderer();
    std::printf("device: %s\n", gpu->Name().c_str());
    const std::pair<BlendMode, const char*> scenes[] = {{BlendMode::kComposite, "MR-Default"},
                                                        {BlendMode::kMip, "MR-MIP"},
                                                        {BlendMode::kAverage, "MR-MIP"},
                                                        {BlendMode::kIsosurface, "MR-Default"}};
    for (const auto& [mode, preset] : scenes) {
        for (bool hw : {true, false}) {
            Scene s = ColinScene(mode, preset);
            s.settings.hardware_trilinear = hw;
            const double p = Psnr(cpu.Render(s), gpu->Render(s));
            std::printf("PSNR cpu vs cuda, Colin27 %s (%s), %s trilinear: %.2f dB\n",
                        BlendModeName(mode), preset, hw ? "hardware" : "software", p);
            EXPECT_GE(p, 45.0) << BlendModeName(mode) << (hw ? " hardware" : " software");
        }
    }
}

TEST(CudaAgreement, FeaturesMatchTheCpu) {
    REQUIRE_GPU();
    CpuRenderer cpu;
    auto gpu = cuda::CreateCudaRenderer();
    auto check = [&](const Scene& s, const char* what) {
        const double p = Psnr(cpu.Render(s), gpu->Render(s));
        std::printf("PSNR cpu vs cuda, %s: %.2f dB\n", what, p);
        EXPECT_GE(p, 45.0) << what;
    };
    Scene s = ColinScene(BlendMode::kComposite, "MR-Default");
    s.settings.gradient_opacity = true;
    check(s, "gradient opacity");
    s = ColinScene(BlendMode::kComposite, "MR-Default");
    s.settings.crop = {0.1, 0.3, 0.2, 0.9, 0.8, 0.9};
    s.settings.clip_planes.push_back({VolumeBounds(*s.volume).Centre(), {1, 0.2, 0}});
    check(s, "crop box and clip plane");
    s = ColinScene(BlendMode::kComposite, "MR-Default");
    const auto r = Colin()->ValueRange();
    s.settings.highlight = Highlight{r[0] + 0.6 * (r[1] - r[0]), r[1], 1, 0, 0, 0.7};
    check(s, "highlight");
    s.settings.highlight.reset();
    s.settings.stereo_anaglyph = true;
    check(s, "anaglyph");
    s = ColinScene(BlendMode::kComposite, "MR-Default");
    s.settings.quality = Quality::kInteractive;
    check(s, "interactive quality");
    // Pre-integrated classification with a smooth TF and with a sharp one (CT-Soft-Tissue's
    // 7-unit opacity step, placed on this MR's values), at both levels.
    for (Quality q : {Quality::kStill, Quality::kInteractive}) {
        s = ColinScene(BlendMode::kComposite, "MR-Default");
        s.settings.quality = q;
        s.settings.preintegration = Preintegration::kOn;
        check(s, q == Quality::kStill ? "pre-integration on, still"
                                      : "pre-integration on, interactive");
        s.tf = MakePreset("CT-Soft-Tissue", ComputeHistogram(*s.volume));
        s.tf.Shift(100 - s.tf.VisibleRange()[0]);
        check(s, q == Quality::kStill ? "sharp TF, pre-integrated, still"
                                      : "sharp TF, pre-integrated, interactive");
        s.settings.preintegration = Preintegration::kOff;
        check(s, q == Quality::kStill ? "sharp TF, post-classified, still"
                                      : "sharp TF, post-classified, interactive");
    }
    s.settings.quality = Quality::kReference;
    s.width = s.height = 128;
    check(s, "reference quality (double)");
    // Labels: the AAL atlas alone and over the T1.
    auto aal = std::make_shared<Volume>(io::ReadVolume(test::DataPath("mricron/aal.nii.gz")));
    Scene la = ColinScene(BlendMode::kComposite, "MR-Default");
    la.volume = aal;
    la.labels_only = true;
    la.label_colours = LabelColours::Default(static_cast<int>(aal->ValueRange()[1]) + 1);
    check(la, "label map alone");
    Scene over = ColinScene(BlendMode::kComposite, "MR-Default");
    over.labels = aal;
    over.label_colours = la.label_colours;
    over.settings.crop = {0, 0, 0.5, 1, 1, 1};
    check(over, "labels over T1");
}

TEST(CudaAgreement, EveryScalarType) {
    REQUIRE_GPU();
    CpuRenderer cpu;
    auto gpu = cuda::CreateCudaRenderer();
    for (ScalarType t : {ScalarType::kU8, ScalarType::kI8, ScalarType::kU16, ScalarType::kI16,
                         ScalarType::kU32, ScalarType::kI32, ScalarType::kF32, ScalarType::kF64}) {
        Scene s;
        s.volume = Phantom(t);
        const auto range = s.volume->ValueRange();
        s.tf.colour = {{range[0], 0.8, 0.4, 0.3}, {range[1], 1, 1, 0.9}};
        s.tf.opacity = {
            {range[0], 0}, {range[0] + 0.5 * (range[1] - range[0]), 0.05}, {range[1], 0.6}};
        s.camera = DefaultCamera(*s.volume);
        Azimuth(s.camera, 25);
        s.width = s.height = 160;
        const double p = Psnr(cpu.Render(s), gpu->Render(s));
        std::printf("PSNR cpu vs cuda, phantom %s: %.2f dB\n", ScalarTypeName(t), p);
        EXPECT_GE(p, 45.0) << ScalarTypeName(t);
    }
}

TEST(CudaBackend, DeterministicAndClosedForm) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    Scene s = ColinScene(BlendMode::kComposite, "MR-Default");
    const Image a = gpu->Render(s), b = gpu->Render(s);
    EXPECT_EQ(a.rgba, b.rgba);
    // Constant-extinction box: transmittance exp(-sigma * 32 mm), as on the CPU.
    auto v = std::make_shared<Volume>();
    v->dims = {33, 33, 33};
    v->type = ScalarType::kF32;
    v->data.assign(v->ByteCount(), 0);
    for (std::size_t i = 0; i < v->VoxelCount(); ++i)
        reinterpret_cast<float*>(v->data.data())[i] = 1.0f;
    Scene box;
    box.volume = v;
    box.tf.colour = {{0, 1, 1, 1}, {1, 1, 1, 1}};
    box.tf.opacity = {{0.4999, 0}, {0.5, 0.05}, {2, 0.05}};
    box.tf.shade = false;
    box.camera.orthographic = true;
    box.camera.focal_point = {16, 16, 16};
    box.camera.position = {16, -500, 16};
    box.camera.parallel_scale = 10;
    box.settings.early_termination = 1.0;
    box.width = box.height = 32;
    const Image img = gpu->Render(box);
    const double expected = 255.0 * (1 - std::pow(0.95, 32.0));
    for (std::size_t p = 0; p < img.PixelCount(); ++p)
        ASSERT_NEAR(img.rgba[p * 4 + 3], expected, 1.0);
}

TEST(CudaBackend, SkipGridVisibilityIsBuiltOnTheGpu) {
    REQUIRE_GPU();
    CpuRenderer cpu;
    auto gpu = cuda::CreateCudaRenderer();
    for (BlendMode mode : {BlendMode::kComposite, BlendMode::kIsosurface}) {
        Scene s = ColinScene(mode, "MR-Default");
        s.tf.Shift(30);  // another TF than the other tests: the grid follows it
        RenderStats cs, gs;
        const Image a = cpu.Render(s, &cs), b = gpu->Render(s, &gs);
        std::printf(
            "%s: skip-grid visibility on the GPU %.4f ms; skipped %llu of %llu samples "
            "(CPU skipped %llu); PSNR %.2f dB\n",
            BlendModeName(mode), gs.skip_grid_ms, static_cast<unsigned long long>(gs.skipped),
            static_cast<unsigned long long>(gs.samples + gs.skipped),
            static_cast<unsigned long long>(cs.skipped), Psnr(a, b));
        EXPECT_GT(gs.skip_grid_ms, 0.0);
        EXPECT_GT(gs.skipped, 0u);
        EXPECT_GE(Psnr(a, b), 45.0);
    }
}

TEST(CudaBackend, JpegOnTheGpuMatchesTheHostEncoder) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    std::printf("JPEG encoder: %s\n", gpu->JpegEncoder().c_str());
    for (Quality q : {Quality::kInteractive, Quality::kStill}) {
        Scene s = ColinScene(BlendMode::kComposite, "MR-Default");
        s.settings.quality = q;
        s.width = 640;
        s.height = 480;
        const Image lossless = gpu->Render(s);
        for (int quality : {85, 95}) {
            RenderStats st;
            const EncodedFrame f = gpu->RenderEncoded(s, {false, quality}, &st);
            const EncodedFrame host = EncodeOnHost(lossless, {false, quality});
            const Image decoded = DecodeJpeg(f.bytes.data(), f.bytes.size());
            ASSERT_EQ(decoded.width, 640);
            ASSERT_EQ(decoded.height, 480);
            const double p_gpu = Psnr(lossless, decoded);
            const double p_host = Psnr(lossless, DecodeJpeg(host.bytes.data(), host.bytes.size()));
            std::printf(
                "%s q%d: %s %zu bytes %.3f ms, PSNR %.2f dB vs lossless; host %zu bytes "
                "%.3f ms, %.2f dB\n",
                q == Quality::kStill ? "still" : "interactive", quality, f.encoder.c_str(),
                f.bytes.size(), f.encode_ms, p_gpu, host.bytes.size(), host.encode_ms, p_host);
            EXPECT_FALSE(f.png);
            // Same quality setting and chroma rule: within 1.5 dB of the host encoder.
            EXPECT_GE(p_gpu, p_host - 1.5);
            EXPECT_GE(p_gpu, 34.0);
        }
    }
    // PNG stills still go through the host's lossless encoder, pixel for pixel.
    Scene s = ColinScene(BlendMode::kComposite, "MR-Default");
    const EncodedFrame png = gpu->RenderEncoded(s, {true, 85});
    const Image decoded = DecodePng(png.bytes.data(), png.bytes.size());
    const Image direct = gpu->Render(s);
    ASSERT_EQ(decoded.rgba.size(), direct.rgba.size());
    std::size_t differ = 0;  // RGB: the PNG of a frame carries no alpha
    for (std::size_t i = 0; i < direct.rgba.size(); ++i) {
        if (i % 4 != 3 && decoded.rgba[i] != direct.rgba[i]) ++differ;
    }
    EXPECT_EQ(differ, 0u);
}

// Canonical form of a mesh: triangles as sorted position triples (rotated to start at the
// smallest vertex, orientation kept), for comparing extractors that number vertices differently.
std::vector<std::array<float, 9>> Canonical(const mesh::Mesh& m) {
    std::vector<std::array<float, 9>> out;
    out.reserve(m.triangles.size());
    for (const auto& t : m.triangles) {
        std::array<mesh::Vec3f, 3> p = {m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]};
        const int first = static_cast<int>(std::min_element(p.begin(), p.end()) - p.begin());
        std::rotate(p.begin(), p.begin() + first, p.end());
        out.push_back(
            {p[0][0], p[0][1], p[0][2], p[1][0], p[1][1], p[1][2], p[2][0], p[2][1], p[2][2]});
    }
    std::sort(out.begin(), out.end());
    return out;
}

void ExpectSameMesh(const mesh::Mesh& cpu, const mesh::Mesh& gpu, const char* what) {
    const mesh::MeshStats a = mesh::ComputeStats(cpu), b = mesh::ComputeStats(gpu);
    std::printf(
        "%s: CPU %llu triangles %.3f mm2 %.3f mm3; GPU %llu triangles %.3f mm2 %.3f mm3, "
        "watertight %d\n",
        what, static_cast<unsigned long long>(a.triangles), a.area_mm2, a.volume_mm3,
        static_cast<unsigned long long>(b.triangles), b.area_mm2, b.volume_mm3,
        b.Watertight() ? 1 : 0);
    EXPECT_EQ(a.triangles, b.triangles) << what;
    EXPECT_EQ(a.vertices, b.vertices) << what;
    EXPECT_EQ(a.Watertight(), b.Watertight()) << what;
    EXPECT_NEAR(a.area_mm2, b.area_mm2, 1e-6 * a.area_mm2) << what;
    EXPECT_NEAR(a.volume_mm3, b.volume_mm3, 1e-6 * std::abs(a.volume_mm3)) << what;
    const auto ca = Canonical(cpu), cb = Canonical(gpu);
    ASSERT_EQ(ca.size(), cb.size());
    std::size_t differ = 0;
    float worst = 0;
    for (std::size_t i = 0; i < ca.size(); ++i) {
        for (int k = 0; k < 9; ++k) worst = std::max(worst, std::abs(ca[i][k] - cb[i][k]));
        if (ca[i] != cb[i]) ++differ;
    }
    std::printf("%s: %zu of %zu triangles differ in any coordinate, worst %.3g mm\n", what, differ,
                ca.size(), static_cast<double>(worst));
    EXPECT_LE(worst, 1e-4f) << what;
}

TEST(CudaMesh, SameSurfaceAsTheCpuExtractor) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    const auto colin = Colin();
    mesh::ExtractOptions o;
    o.iso_value = 60;
    cuda::GpuMeshTimings t;
    const mesh::Mesh g = gpu->ExtractIsosurfaceTimed(colin, o, &t);
    ASSERT_TRUE(t.on_gpu);
    std::printf(
        "Colin27 ch2 iso 60 on the GPU: total %.2f ms (classify %.2f, scan %.2f, emit "
        "%.2f, download %.2f, normals %.2f), %llu MiB scratch\n",
        t.total_ms, t.classify_ms, t.scan_ms, t.emit_ms, t.download_ms, t.normals_ms,
        static_cast<unsigned long long>(t.device_bytes >> 20));
    const mesh::Mesh c = mesh::ExtractIsosurface(*colin, o);
    ExpectSameMesh(c, g, "Colin27 iso 60");
    // Normals: unit, and the CPU's up to summation order (matched through sorted positions).
    ASSERT_EQ(g.normals.size(), g.positions.size());
    std::vector<std::pair<mesh::Vec3f, mesh::Vec3f>> ca, cg;
    for (std::size_t i = 0; i < c.positions.size(); ++i)
        ca.push_back({c.positions[i], c.normals[i]});
    for (std::size_t i = 0; i < g.positions.size(); ++i)
        cg.push_back({g.positions[i], g.normals[i]});
    std::sort(ca.begin(), ca.end());
    std::sort(cg.begin(), cg.end());
    ASSERT_EQ(ca.size(), cg.size());
    double worst = 0;
    std::size_t off = 0;  // vertices whose faces nearly cancel amplify the summation order
    for (std::size_t i = 0; i < ca.size(); ++i) {
        ASSERT_EQ(ca[i].first, cg[i].first);
        double d = 0;
        for (int k = 0; k < 3; ++k) {
            d = std::max(d, static_cast<double>(std::abs(ca[i].second[k] - cg[i].second[k])));
        }
        worst = std::max(worst, d);
        if (d > 1e-4) ++off;
    }
    std::printf("normals: worst component difference CPU vs GPU %.3g; %zu of %zu over 1e-4\n",
                worst, off, ca.size());
    EXPECT_LE(off, ca.size() / 10000);
    // Deterministic.
    const mesh::Mesh g2 = gpu->ExtractIsosurface(colin, o);
    EXPECT_EQ(g2.positions, g.positions);
    EXPECT_EQ(g2.normals, g.normals);
    EXPECT_EQ(g2.triangles, g.triangles);
    // A crop box, and every scalar type (f64 goes through f32 on the GPU).
    o.crop = mesh::CropBox{{20, 30, 10}, {150, 160, 120}};
    ExpectSameMesh(mesh::ExtractIsosurface(*colin, o), gpu->ExtractIsosurface(colin, o),
                   "Colin27 iso 60, crop box");
    for (ScalarType type : {ScalarType::kU8, ScalarType::kI8, ScalarType::kU16, ScalarType::kI16,
                            ScalarType::kU32, ScalarType::kI32, ScalarType::kF32}) {
        auto v = Phantom(type);
        v->spacing = {0.8, 0.9, 1.7};
        v->axes = {{{-1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};  // a mirrored axis: winding flips
        const auto range = v->ValueRange();
        mesh::ExtractOptions po;
        po.iso_value = range[0] + 0.55 * (range[1] - range[0]);
        ExpectSameMesh(mesh::ExtractIsosurface(*v, po), gpu->ExtractIsosurface(v, po),
                       ScalarTypeName(type));
    }
}

TEST(CudaMesh, ErrorsAreTheCpuErrors) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    const auto colin = Colin();
    mesh::ExtractOptions o;
    o.iso_value = 1e9;  // outside the range
    try {
        gpu->ExtractIsosurface(colin, o);
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("outside the data range"), std::string::npos);
    }
    o.iso_value = 60;
    o.max_triangles = 1000;
    try {
        gpu->ExtractIsosurface(colin, o);
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kResourceExhausted);
    }
    // The renderer keeps serving afterwards.
    o.max_triangles = 200'000'000;
    EXPECT_GT(gpu->ExtractIsosurface(colin, o).triangles.size(), 1000u);
}

TEST(CudaBackend, ConcurrentSessionsGetTheirOwnFrames) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    // Four sessions with different cameras and modes render at once, repeatedly; every frame must
    // equal the frame the same scene gives alone.
    std::vector<Scene> scenes;
    std::vector<Image> alone;
    for (int t = 0; t < 4; ++t) {
        Scene s = ColinScene(t % 2 ? BlendMode::kMip : BlendMode::kComposite,
                             t % 2 ? "MR-MIP" : "MR-Default");
        Azimuth(s.camera, 40.0 * t);
        s.settings.quality = t < 2 ? Quality::kInteractive : Quality::kStill;
        scenes.push_back(s);
        alone.push_back(gpu->Render(s));
    }
    std::vector<int> mismatches(4, 0);
    std::vector<std::thread> pool;
    for (int t = 0; t < 4; ++t) {
        pool.emplace_back([&, t] {
            for (int f = 0; f < 25; ++f) {
                if (gpu->Render(scenes[static_cast<std::size_t>(t)]).rgba !=
                    alone[static_cast<std::size_t>(t)].rgba)
                    ++mismatches[static_cast<std::size_t>(t)];
            }
        });
    }
    for (auto& th : pool) th.join();
    for (int t = 0; t < 4; ++t) EXPECT_EQ(mismatches[static_cast<std::size_t>(t)], 0) << t;
}

TEST(CudaBackend, MemoryBudgetEvictsAndRefusesClearly) {
    REQUIRE_GPU();
    cuda::CudaOptions o;
    o.memory_budget_bytes = 3u << 20;  // 3 MiB: one 1 MiB volume at a time... and a bit
    auto gpu = cuda::CreateCudaRenderer(o);
    auto a = Phantom(ScalarType::kU16, 80);  // 1 MB
    auto b = Phantom(ScalarType::kU16, 80);
    auto c = Phantom(ScalarType::kU16, 80);
    EXPECT_GT(gpu->Upload(a), 1000000u);
    gpu->Upload(b);
    gpu->Upload(c);  // evicts the least recently used idle one
    EXPECT_LE(gpu->MemoryStats().used, o.memory_budget_bytes);
    auto big = Phantom(ScalarType::kF32, 100);  // 4 MB: cannot fit
    try {
        gpu->Upload(big);
        ADD_FAILURE() << "a volume over the budget was accepted";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kResourceExhausted);
        EXPECT_NE(std::string(e.what()).find("budget"), std::string::npos) << e.what();
    }
    // The renderer still serves.
    Scene s;
    s.volume = a;
    s.tf.colour = {{0, 1, 1, 1}, {20000, 1, 1, 1}};
    s.tf.opacity = {{0, 0}, {20000, 0.5}};
    s.camera = DefaultCamera(*a);
    s.width = s.height = 64;
    EXPECT_EQ(gpu->Render(s).width, 64);
}

TEST(CudaBackend, RendersDoNotWaitBehindAnotherVolumesUpload) {
    REQUIRE_GPU();
    auto gpu = cuda::CreateCudaRenderer();
    Scene small = ColinScene(BlendMode::kComposite, "MR-Default");
    small.settings.quality = Quality::kInteractive;
    small.width = small.height = 256;
    gpu->Render(small);  // Colin27 resident, kernels warm
    std::vector<double> alone;
    for (int i = 0; i < 50; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        gpu->Render(small);
        alone.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count());
    }
    std::sort(alone.begin(), alone.end());
    const double frame_ms = alone[alone.size() / 2];
    // 1024 x 1024 x 1024 u16 (2 GiB): its skip grid and upload take far longer than a frame.
    auto big = std::make_shared<Volume>();
    big->dims = {1024, 1024, 1024};
    big->type = ScalarType::kU16;
    big->data.resize(big->ByteCount());
    auto* p = reinterpret_cast<std::uint16_t*>(big->data.data());
    for (std::size_t i = 0; i < big->VoxelCount(); ++i) p[i] = static_cast<std::uint16_t>(i * 7);
    std::atomic<bool> uploading{true};
    double upload_ms = 0;
    std::thread loader([&] {
        const auto t0 = std::chrono::steady_clock::now();
        gpu->Upload(big);
        upload_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count();
        uploading = false;
    });
    // Frames that finish while the upload is still running; before the lock was narrowed every
    // render waited for the whole upload, so none could.
    int during = 0, late = 0;
    double worst_ms = 0;
    while (uploading) {
        const auto t0 = std::chrono::steady_clock::now();
        gpu->Render(small);
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        if (uploading) {
            ++during;
            worst_ms = std::max(worst_ms, ms);
            if (ms > 3 * frame_ms) ++late;  // delayed by more than two frame times
        }
    }
    loader.join();
    const cuda::DeviceMemoryStats st = gpu->MemoryStats();
    std::printf(
        "2 GiB upload %.0f ms (skip grid %.0f, allocation %.1f, copy in slabs %.0f); %d frames of "
        "another volume finished during it (%.2f ms each alone), slowest %.1f ms, %d delayed by "
        "more than two frame times\n",
        upload_ms, st.last_grid_ms, st.last_alloc_ms, st.last_copy_ms, during, frame_ms, worst_ms,
        late);
    EXPECT_GE(during, 3);
    // The whole-volume pageable copy stalled one frame for 17 % of the upload (481 of 2855 ms).
    EXPECT_LT(worst_ms, upload_ms / 10);

    // Two threads asking for the same new volume at once share one upload.
    auto v = Phantom(ScalarType::kU16, 200);
    const int before = gpu->MemoryStats().volumes;
    std::thread a([&] { gpu->Upload(v); });
    std::thread b([&] { gpu->Upload(v); });
    a.join();
    b.join();
    EXPECT_EQ(gpu->MemoryStats().volumes, before + 1);
}

TEST(CudaBackend, VolumeBeyond2048PerAxis) {
    REQUIRE_GPU();
    // 2048 x 2048 x 1024 u16 (8 GiB): the texture path has no 2048-per-axis cap.
    auto v = std::make_shared<Volume>();
    v->dims = {2048, 2048, 1024};
    v->spacing = {0.1, 0.1, 0.2};
    v->type = ScalarType::kU16;
    v->data.resize(v->ByteCount());
    auto* p = reinterpret_cast<std::uint16_t*>(v->data.data());
    for (std::int64_t k = 0; k < 1024; ++k)
        for (std::int64_t j = 0; j < 2048; ++j)
            for (std::int64_t i = 0; i < 2048; ++i)
                p[i + 2048 * (j + 2048 * k)] =
                    static_cast<std::uint16_t>(((i / 128 + j / 128 + k / 64) % 2) ? 30000 : 1000);
    auto gpu = cuda::CreateCudaRenderer();
    const auto t0 = std::chrono::steady_clock::now();
    const std::uint64_t bytes = gpu->Upload(v);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::printf("2048x2048x1024 u16: %.0f MiB on the device (native %.0f MiB), upload %.0f ms\n",
                static_cast<double>(bytes) / 1048576.0,
                static_cast<double>(v->ByteCount()) / 1048576.0, ms);
    EXPECT_LE(static_cast<double>(bytes), 1.05 * static_cast<double>(v->ByteCount()));
    Scene s;
    s.volume = v;
    s.tf.colour = {{0, 1, 1, 1}, {65535, 1, 1, 1}};
    s.tf.opacity = {{0, 0}, {20000, 0}, {30000, 0.3}, {65535, 0.3}};
    s.tf.shade = false;
    s.camera = DefaultCamera(*v);
    Azimuth(s.camera, 30);
    s.width = s.height = 256;
    const Image img = gpu->Render(s);
    std::size_t lit = 0;
    for (std::size_t i = 0; i < img.PixelCount(); ++i) lit += img.rgba[i * 4 + 3] > 0;
    EXPECT_GT(lit, img.PixelCount() / 10);
}

}  // namespace
}  // namespace surlens
