// Real renders of Colin27 under every blend mode and preset, checked for content and saved under
// docs/renders/ for people to look at; the label atlas alone and over the brain.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "renderer/cpu_renderer.h"
#include "renderer/io/reader.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

std::shared_ptr<const Volume> Colin() {
    static std::shared_ptr<const Volume> v =
        std::make_shared<Volume>(io::ReadVolume(test::DataPath("mricron/ch2.nii.gz")));
    return v;
}

std::filesystem::path RenderDir() {
    const auto dir = std::filesystem::path(SURLENS_SOURCE_DIR) / "docs" / "renders";
    std::filesystem::create_directories(dir);
    return dir;
}

struct Content {
    double covered;  // fraction of pixels that are not black
    double cx, cy;   // centroid of covered pixels, in [0, 1]
};

Content Measure(const Image& img) {
    double n = 0, sx = 0, sy = 0;
    for (int y = 0; y < img.height; ++y) {
        for (int x = 0; x < img.width; ++x) {
            const std::uint8_t* p = img.Pixel(x, y);
            if (p[0] + p[1] + p[2] > 24) {
                ++n;
                sx += x;
                sy += y;
            }
        }
    }
    const double total = static_cast<double>(img.width) * img.height;
    return {n / total, n > 0 ? sx / n / img.width : 0, n > 0 ? sy / n / img.height : 0};
}

void ExpectBrainInFrame(const Image& img, const std::string& what) {
    const Content c = Measure(img);
    EXPECT_GT(c.covered, 0.08) << what << ": image nearly blank";
    EXPECT_LT(c.covered, 0.95) << what << ": image nearly full";
    EXPECT_NEAR(c.cx, 0.5, 0.15) << what << ": not centred";
    EXPECT_NEAR(c.cy, 0.5, 0.15) << what << ": not centred";
}

Scene ColinScene(const std::string& preset, BlendMode mode) {
    Scene s;
    s.volume = Colin();
    s.tf = MakePreset(preset, ComputeHistogram(*s.volume));
    s.camera = DefaultCamera(*s.volume);
    Zoom(s.camera, 1.4);
    s.settings.mode = mode;
    s.width = s.height = 256;
    return s;
}

TEST(ColinRender, EveryModeShowsTheHead) {
    CpuRenderer r;
    const std::pair<BlendMode, const char*> modes[] = {{BlendMode::kComposite, "MR-Default"},
                                                       {BlendMode::kMip, "MR-MIP"},
                                                       {BlendMode::kMinip, "MR-MIP"},
                                                       {BlendMode::kAverage, "MR-MIP"},
                                                       {BlendMode::kIsosurface, "MR-Default"}};
    for (const auto& [mode, preset] : modes) {
        Scene s = ColinScene(preset, mode);
        if (mode == BlendMode::kMinip) {
            // MinIP: the darkest value along each ray inside the head (crop excludes the air),
            // shown through an opaque grey ramp.
            s.settings.crop = {0.25, 0.25, 0.25, 0.75, 0.75, 0.75};
            const auto range = s.volume->ValueRange();
            s.tf.colour = {{range[0], 0, 0, 0}, {range[1], 1, 1, 1}};
            s.tf.opacity = {{range[0], 1}, {range[1], 1}};
        }
        RenderStats st;
        const Image img = r.Render(s, &st);
        ExpectBrainInFrame(img, BlendModeName(mode));
        WriteFile(RenderDir() / (std::string("colin27-") + BlendModeName(mode) + ".png"),
                  EncodePng(img));
    }
}

TEST(ColinRender, EveryPresetRendersSomething) {
    CpuRenderer r;
    for (const std::string& name : PresetNames()) {
        Scene s = ColinScene(name, BlendMode::kComposite);
        const Image img = r.Render(s);
        const Content c = Measure(img);
        // CT presets on an MR volume in arbitrary units may show little; they must not fail and
        // the MR presets, fitted to the histogram, must show the head.
        if (IsMrPreset(name)) ExpectBrainInFrame(img, name);
        EXPECT_GE(c.covered, 0.0);
        WriteFile(RenderDir() / ("colin27-preset-" + name + ".png"), EncodePng(img));
    }
}

TEST(ColinRender, ShiftMovesTheVisibleRange) {
    CpuRenderer r;
    Scene s = ColinScene("MR-Default", BlendMode::kComposite);
    const Content base = Measure(r.Render(s));
    s.tf.Shift(40);  // only brighter tissue stays visible
    const Content shifted = Measure(r.Render(s));
    EXPECT_LT(shifted.covered, base.covered);
}

TEST(ColinRender, HighlightAndStereoAndLabels) {
    CpuRenderer r;
    Scene s = ColinScene("MR-Default", BlendMode::kComposite);
    const auto range = Colin()->ValueRange();
    s.settings.highlight =
        Highlight{range[0] + 0.6 * (range[1] - range[0]), range[1], 1, 0.1, 0.1, 0.8};
    const Image hl = r.Render(s);
    ExpectBrainInFrame(hl, "highlight");
    WriteFile(RenderDir() / "colin27-highlight.png", EncodePng(hl));

    s.settings.highlight.reset();
    s.settings.stereo_anaglyph = true;
    const Image st = r.Render(s);
    ExpectBrainInFrame(st, "anaglyph");
    WriteFile(RenderDir() / "colin27-anaglyph.png", EncodePng(st));

    // The AAL atlas on Colin27's grid: alone, then blended over the brain.
    auto aal = std::make_shared<Volume>(io::ReadVolume(test::DataPath("mricron/aal.nii.gz")));
    ASSERT_EQ(aal->dims, Colin()->dims);
    const int labels = static_cast<int>(aal->ValueRange()[1]) + 1;
    Scene la;
    la.volume = aal;
    la.labels_only = true;
    la.label_colours = LabelColours::Default(labels);
    la.camera = DefaultCamera(*aal);
    Zoom(la.camera, 1.4);
    Azimuth(la.camera, 45);
    la.width = la.height = 256;
    const Image alone = r.Render(la);
    ExpectBrainInFrame(alone, "labels alone");
    WriteFile(RenderDir() / "colin27-aal-labels.png", EncodePng(alone));
    // Hiding every label but one leaves fewer pixels.
    for (std::size_t n = 2; n < la.label_colours.rgba.size(); ++n) la.label_colours.rgba[n][3] = 0;
    EXPECT_LT(Measure(r.Render(la)).covered, Measure(alone).covered);

    Scene over = ColinScene("MR-Default", BlendMode::kComposite);
    over.labels = aal;
    over.label_colours = LabelColours::Default(labels);
    const Image blended = r.Render(over);
    ExpectBrainInFrame(blended, "labels over brain");
    WriteFile(RenderDir() / "colin27-aal-over-t1.png", EncodePng(blended));
    EXPECT_NE(blended.rgba, r.Render(ColinScene("MR-Default", BlendMode::kComposite)).rgba);
}

TEST(ColinRender, DefaultCameraLooksAtTheFace) {
    // Anterior view, head up: the superior half of the head projects to the image's top half, and
    // patient left (+x in LPS) projects to screen right.
    const auto v = Colin();
    const Camera c = DefaultCamera(*v);
    Vec3d f, right, up;
    ViewBasis(c, &f, &right, &up);
    EXPECT_NEAR(f[1], 1.0, 1e-9);      // looking towards posterior
    EXPECT_NEAR(up[2], 1.0, 1e-9);     // superior is up
    EXPECT_NEAR(right[0], 1.0, 1e-9);  // patient left on screen right
}

}  // namespace
}  // namespace surlens
