// GPU tests (CTest label "gpu"): the CUDA backend against the CPU backend on the Foundation's
// scenes, determinism, the memory budget and a volume beyond 2048 voxels per axis. Without a CUDA
// device every test is skipped with a message saying so.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "cuda/cuda_renderer.h"
#include "renderer/cpu_renderer.h"
#include "renderer/error.h"
#include "renderer/io/reader.h"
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
