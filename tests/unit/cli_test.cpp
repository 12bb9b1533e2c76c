// surlens-render as a user runs it: JSON from info, PNG from render, exit statuses and messages.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>
#include <vector>

#include "renderer/image.h"
#include "renderer/io/source.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

struct CliRun {
    int status;
    std::string out;
};

// Runs the CLI with `args`; stderr is folded into the output after stdout.
CliRun Cli(const std::string& args) {
    const std::string cmd =
        std::string(SURLENS_BINARY_DIR) + "/renderer/cli/surlens-render " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    CliRun r{-1, ""};
    if (!p) return r;
    std::array<char, 4096> buf;
    while (std::fgets(buf.data(), buf.size(), p)) r.out += buf.data();
    const int st = pclose(p);
    r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return r;
}

bool Contains(const std::string& s, const std::string& n) { return s.find(n) != std::string::npos; }

TEST(Cli, InfoPrintsTheGeometryAsJson) {
    const CliRun r = Cli("info " + test::DataPath("mricron/ch2.nii.gz").string());
    ASSERT_EQ(r.status, 0) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"dims\": [181, 217, 181]")) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"spacing\": [1, 1, 1]")) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"origin\": [90, 125, -71]"))
        << r.out;  // LPS of voxel 0 (sform, RAS -90,-125,-71)
    EXPECT_TRUE(Contains(r.out, "\"axes\": [[-1, "))
        << r.out;  // RAS file: i runs towards patient right
    EXPECT_TRUE(Contains(r.out, "\"scalar_type\": \"u8\"")) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"value_range\": [")) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"warnings\": [")) << r.out;
}

TEST(Cli, RenderWritesAPngOfTheRequestedSize) {
    const auto dir = test::ScratchDir("cli-render");
    const auto out = (dir / "head.png").string();
    const CliRun r =
        Cli("render " + test::DataPath("mricron/ch2.nii.gz").string() + " -o " + out +
            " --size 200x150 --azimuth 30 --elevation 10 --mode dvr --quality interactive");
    ASSERT_EQ(r.status, 0) << r.out;
    EXPECT_TRUE(Contains(r.out, "\"render_ms\"")) << r.out;
    auto src = io::ByteSource::Open(out);
    const auto bytes = src->ReadAll(1 << 26);
    const Image img = DecodePng(bytes.data(), bytes.size());
    EXPECT_EQ(img.width, 200);
    EXPECT_EQ(img.height, 150);
}

TEST(Cli, EveryModeAndOptionRenders) {
    const auto dir = test::ScratchDir("cli-modes");
    const std::string in = test::DataPath("mricron/ch2.nii.gz").string();
    const std::vector<std::string> options = {
        "--mode mip",
        "--mode minip",
        "--mode average",
        "--mode iso --iso-value 60",
        "--preset MR-Angio --shift 10",
        "--highlight 60:90:#ff0000",
        "--stereo anaglyph",
        "--labels " + test::DataPath("mricron/aal.nii.gz").string(),
        "--format jpeg",
        "--preintegration on --preset CT-Soft-Tissue",
        "--backend cpu --step 2 --zoom 1.5 --ortho"};
    for (const std::string& opts : options) {
        const CliRun r =
            Cli("render " + in + " -o " + (dir / "x.img").string() + " --size 64x64 " + opts);
        EXPECT_EQ(r.status, 0) << opts << ": " << r.out;
    }
}

TEST(Cli, ErrorsAndUsageErrors) {
    CliRun r = Cli("render /nonexistent/volume.nii -o /tmp/x.png");
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.out.rfind("error: ", 0), 0u) << r.out;
    r = Cli("render " + test::DataPath("mricron/ch2.nii.gz").string() +
            " -o /tmp/x.png --size 100000x10");
    EXPECT_EQ(r.status, 1) << r.out;
    EXPECT_TRUE(Contains(r.out, "viewport")) << r.out;
    r = Cli("render " + test::DataPath("mricron/ch2.nii.gz").string() +
            " -o /tmp/x.png --preset NoSuchPreset");
    EXPECT_EQ(r.status, 1) << r.out;
    EXPECT_TRUE(Contains(r.out, "CT-Bone")) << r.out;  // the message lists the presets
    r = Cli("render " + test::DataPath("mricron/ch2.nii.gz").string() +
            " -o /tmp/x.png --mode sideways");
    EXPECT_EQ(r.status, 2) << r.out;
    r = Cli("render " + test::DataPath("mricron/ch2.nii.gz").string() +
            " -o /tmp/x.png --preintegration sometimes");
    EXPECT_EQ(r.status, 2) << r.out;
    EXPECT_TRUE(Contains(r.out, "--preintegration")) << r.out;
    r = Cli("render");
    EXPECT_EQ(r.status, 2) << r.out;
    r = Cli("frobnicate x");
    EXPECT_EQ(r.status, 2) << r.out;
    r = Cli("info " + test::DataPath("mricron/ch2.nii.gz").string() + " --raw 10x10:u8");
    EXPECT_EQ(r.status, 2) << r.out;
}

}  // namespace
}  // namespace surlens
