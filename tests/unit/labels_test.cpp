// Label tables beside label maps: mricron .lut + .txt (the real atlases), ITK-SNAP label
// description files, FreeSurfer colour tables, and malformed sidecars (a warning, never a failed
// load).
#include "renderer/io/labels.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/scene.h"
#include "renderer/slice.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

namespace fs = std::filesystem;
using io::LabelSidecars;
using io::ReadLabelSidecars;
using io::ReadLabelText;
using io::ReadMricronLut;
using test::DataPath;
using test::ScratchDir;

std::string ReadBytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

void Write(const fs::path& p, const std::string& bytes) {
    std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes;
}

// The colour of label `v` in a planar 768-byte .lut, read here independently of the reader.
std::array<std::uint8_t, 3> LutColour(const std::string& lut, std::size_t v) {
    return {static_cast<std::uint8_t>(lut[v]), static_cast<std::uint8_t>(lut[256 + v]),
            static_cast<std::uint8_t>(lut[512 + v])};
}

const LabelInfo* Find(const std::vector<LabelInfo>& t, std::int64_t value) {
    for (const auto& l : t) {
        if (l.value == value) return &l;
    }
    return nullptr;
}

// The message of the Error that `f` throws ("" when it does not throw).
template <typename F>
std::string ErrorOf(F&& f) {
    try {
        f();
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << e.what();
        return e.what();
    }
    return "";
}

bool Contains(const std::string& s, const std::string& part) {
    return s.find(part) != std::string::npos;
}

// ---------------------------------------------------------------------------------------------
// The real mricron atlases.

TEST(LabelsReal, AalNamesAndColoursFromItsSidecars) {
    const Volume v = io::ReadVolume(DataPath("mricron/aal.nii.gz"));
    EXPECT_TRUE(v.is_label_map);
    EXPECT_TRUE(v.warnings.empty());
    EXPECT_EQ(v.label_source, "aal.nii.lut + aal.nii.txt");
    ASSERT_EQ(v.label_table.size(), 116u);
    const std::string lut = ReadBytes(DataPath("mricron/aal.nii.lut"));
    ASSERT_EQ(lut.size(), 768u);
    for (std::size_t i = 0; i < v.label_table.size(); ++i) {
        const LabelInfo& l = v.label_table[i];
        EXPECT_EQ(l.value, static_cast<std::int64_t>(i + 1));
        const auto c = LutColour(lut, static_cast<std::size_t>(l.value));
        EXPECT_EQ(l.rgba, (std::array<std::uint8_t, 4>{c[0], c[1], c[2], 255})) << l.value;
    }
    EXPECT_EQ(v.label_table[0].name, "Precentral_L");
    EXPECT_EQ(Find(v.label_table, 5)->name, "Frontal_Sup_Orb_L");
    EXPECT_EQ(v.label_table.back().name, "Vermis_10");  // CRLF and a blank last line
    // Planar, not interleaved: label 5 is blue in mricron (61, 61, 203).
    EXPECT_EQ(Find(v.label_table, 5)->rgba, (std::array<std::uint8_t, 4>{61, 61, 203, 255}));
}

TEST(LabelsReal, JhuNamesLabelZeroAndTabs) {
    for (const char* f : {"mricron/JHU-WhiteMatter-labels-1mm.nii.gz",
                          "mricron/JHU-WhiteMatter-labels-2mm.nii.gz"}) {
        const Volume v = io::ReadVolume(DataPath(f));
        EXPECT_TRUE(v.is_label_map) << f;
        for (const auto& w : v.warnings) EXPECT_FALSE(Contains(w, "label")) << f << ": " << w;
        ASSERT_EQ(v.label_table.size(), 49u) << f;  // 0..48
        EXPECT_EQ(v.label_table[0].value, 0);
        EXPECT_EQ(v.label_table[0].name, "Unclassified");
        EXPECT_EQ(v.label_table[0].rgba[3], 0);  // the background stays hidden
        EXPECT_EQ(Find(v.label_table, 2)->name, "Pontine_crossing_tract_(a_part_of_MCP)");
        EXPECT_EQ(Find(v.label_table, 48)->name, "Tapetum_L");
        EXPECT_EQ(Find(v.label_table, 3)->rgba, (std::array<std::uint8_t, 4>{203, 149, 149, 255}));
    }
}

TEST(LabelsReal, AichaAndBrodmannLutOnly) {
    const Volume aicha = io::ReadVolume(DataPath("mricron/AICHAmc.nii.gz"));
    EXPECT_EQ(aicha.label_table.size(), 192u);
    EXPECT_EQ(aicha.label_table[0].name, "G_Frontal_Sup-1");
    // brodmann ships only a colour table: values 1..48 (its largest), no names.
    const Volume b = io::ReadVolume(DataPath("mricron/brodmann.nii.gz"));
    EXPECT_TRUE(b.is_label_map);
    EXPECT_EQ(b.label_source, "brodmann.nii.lut");
    ASSERT_EQ(b.label_table.size(), 48u);
    const std::string lut = ReadBytes(DataPath("mricron/brodmann.nii.lut"));
    for (const LabelInfo& l : b.label_table) {
        EXPECT_TRUE(l.name.empty());
        const auto c = LutColour(lut, static_cast<std::size_t>(l.value));
        EXPECT_EQ(l.rgba, (std::array<std::uint8_t, 4>{c[0], c[1], c[2], 255}));
    }
    // An image without sidecars has no table.
    const Volume ch2 = io::ReadVolume(DataPath("mricron/ch2.nii.gz"));
    EXPECT_FALSE(ch2.is_label_map);
    EXPECT_TRUE(ch2.label_table.empty());
    EXPECT_TRUE(ch2.label_source.empty());
}

TEST(LabelsReal, ColoursAndSlicesUseTheTable) {
    const Volume v = io::ReadVolume(DataPath("mricron/aal.nii.gz"));
    const LabelColours c = LabelColours::For(v, v.ValueRange()[1]);
    ASSERT_EQ(c.rgba.size(), 117u);
    EXPECT_EQ(c.rgba[0][3], 0.0f);
    EXPECT_FLOAT_EQ(c.rgba[5][0], 61 / 255.0f);
    EXPECT_FLOAT_EQ(c.rgba[5][2], 203 / 255.0f);
    // A slice drawn by label: every pixel is exactly a table colour (nearest, never a blend of
    // two labels) or black.
    const SlicePlane plane = StandardSlicePlane(v, SliceOrientation::kAxial);
    const Image img = RenderLabelSlice(v, plane, c, 181, 217);
    std::size_t coloured = 0;
    for (int y = 0; y < img.height; ++y) {
        for (int x = 0; x < img.width; ++x) {
            const std::uint8_t* p = img.Pixel(x, y);
            if (p[0] == 0 && p[1] == 0 && p[2] == 0) continue;
            bool known = false;
            for (const LabelInfo& l : v.label_table) {
                known = known || (p[0] == l.rgba[0] && p[1] == l.rgba[1] && p[2] == l.rgba[2]);
            }
            EXPECT_TRUE(known) << x << "," << y;
            if (!known) return;
            ++coloured;
        }
    }
    EXPECT_GT(coloured, 5000u);
}

// ---------------------------------------------------------------------------------------------
// Other formats.

TEST(LabelsFormats, ItkSnapLabelDescription) {
    const fs::path dir = ScratchDir("labels_itk");
    Write(dir / "seg.label",
          "################################################\n"
          "# ITK-SnAP Label Description File\n"
          "# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL\n"
          "################################################\n"
          "    0     0    0    0        0  0  0    \"Clear Label\"\n"
          "    1   255    0    0        1  1  1    \"Left hippocampus\"\r\n"
          "   12     0  128  255      0.5  1  0    \"Caf\xc3\xa9 \\\"quoted\\\"\"\n"
          "    3    10   20   30        1  0  1    \"Hidden one\"\n");
    const io::LabelText t = ReadLabelText(dir / "seg.label");
    EXPECT_TRUE(t.itk_snap);
    ASSERT_EQ(t.labels.size(), 4u);
    EXPECT_EQ(t.labels[0].name, "Clear Label");
    EXPECT_EQ(t.labels[1].value, 1);
    EXPECT_EQ(t.labels[1].name, "Left hippocampus");
    EXPECT_EQ(t.labels[1].rgba, (std::array<std::uint8_t, 4>{255, 0, 0, 255}));
    EXPECT_EQ(t.labels[2].value, 3);    // sorted by value
    EXPECT_EQ(t.labels[2].rgba[3], 0);  // VIS 0
    EXPECT_EQ(t.labels[3].value, 12);
    EXPECT_EQ(t.labels[3].rgba, (std::array<std::uint8_t, 4>{0, 128, 255, 128}));
    EXPECT_EQ(t.labels[3].name, "Caf\xc3\xa9 \\\"quoted\\\"");

    // Beside a volume: found as seg.label, used with its own colours.
    const Volume v = io::ReadVolume(DataPath("mricron/aal.nii.gz"));
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/aal.nii.gz"), dir / "seg.nii.gz"));
    const Volume s = io::ReadVolume(dir / "seg.nii.gz");
    EXPECT_TRUE(s.warnings.empty());
    EXPECT_EQ(s.label_source, "seg.label");
    ASSERT_EQ(s.label_table.size(), 4u);
    EXPECT_EQ(Find(s.label_table, 12)->rgba, (std::array<std::uint8_t, 4>{0, 128, 255, 128}));
    EXPECT_EQ(s.data, v.data);
}

TEST(LabelsFormats, FreeSurferColourTableAndPaletteForNamesOnly) {
    const fs::path dir = ScratchDir("labels_fs");
    Write(dir / "fs.txt",
          "#No. Label Name:                            R   G   B   A\n"
          "0   Unknown                                 0   0   0   0\n"
          "17  Left-Hippocampus                      220 216  20   0\n"
          "2000 ctx-lh-unknown                        25   5  25  64\n");
    const io::LabelText t = ReadLabelText(dir / "fs.txt");
    EXPECT_FALSE(t.itk_snap);
    ASSERT_EQ(t.labels.size(), 3u);
    EXPECT_TRUE(t.has_colour[1]);
    EXPECT_EQ(t.labels[1].rgba, (std::array<std::uint8_t, 4>{220, 216, 20, 255}));
    EXPECT_EQ(t.labels[2].rgba, (std::array<std::uint8_t, 4>{25, 5, 25, 191}));

    // A names list without colours and without a .lut: the default palette's colours.
    Write(dir / "names.txt", "1 one 2001\n7 seven\n");
    std::string source;
    const auto table = ReadLabelSidecars(LabelSidecars{{}, dir / "names.txt"}, 7, &source);
    EXPECT_EQ(source, "names.txt");
    ASSERT_EQ(table.size(), 2u);
    const LabelColours palette = LabelColours::Default(8);
    EXPECT_EQ(table[1].rgba[0], static_cast<std::uint8_t>(std::lround(palette.rgba[7][0] * 255)));
    EXPECT_EQ(table[1].rgba[3], 255);
}

// ---------------------------------------------------------------------------------------------
// Malformed sidecars: a clear error from the reader, a warning (and a normal volume) on load.

TEST(LabelsMalformed, ReadersNameTheFileAndLine) {
    const fs::path dir = ScratchDir("labels_bad");
    struct Case {
        std::string content, expect;
    };
    const std::vector<Case> cases = {
        {"", "holds no labels"},
        {"# only a comment\n\n", "holds no labels"},
        {"1 a\nx b\n", "bad.txt line 2: the first column must be a label value"},
        {"70000 big\n", "line 1: the first column must be a label value, an integer 0..65535"},
        {"-1 neg\n", "line 1: the first column"},
        {"1\n", "line 1: expected \"VALUE NAME\""},
        {"1 a\n2 b\n1 c\n", "label value 1 is listed twice"},
        {std::string("1 a\0b\n", 6), "NUL bytes"},
        {"1 " + std::string(129, 'n') + "\n", "longer than 128 bytes"},
        {"1 bad\xff\xfe\n", "not UTF-8"},
        {"1 0 0 0 1 1 1 \"a\"\n2 0 0 0 1 1 \"b\"\n", "line 2: expected IDX R G B A VIS MSH"},
        {"1 300 0 0 1 1 1 \"a\"\n", "R must be an integer 0..255"},
        {"1 0 0 0 1.5 1 1 \"a\"\n", "A must be a number 0..1"},
        {"1 0 0 0 1 2 1 \"a\"\n", "VIS must be 0 or 1"},
        {"1 0 0 0 1 1 1 \"unterminated\n", "expected IDX R G B A VIS MSH"},
    };
    for (const Case& c : cases) {
        Write(dir / "bad.txt", c.content);
        const std::string m = ErrorOf([&] { ReadLabelText(dir / "bad.txt"); });
        EXPECT_TRUE(Contains(m, "bad.txt")) << m;
        EXPECT_TRUE(Contains(m, c.expect)) << "content " << c.content << " -> " << m;
        EXPECT_FALSE(Contains(m, dir.string())) << "no folders in messages: " << m;
    }
    // Too many labels, too many bytes.
    std::string many;
    for (int i = 0; i <= 4096; ++i) many += std::to_string(i) + " l\n";
    Write(dir / "many.txt", many);
    EXPECT_TRUE(Contains(ErrorOf([&] { ReadLabelText(dir / "many.txt"); }), "more than 4096"));
    Write(dir / "huge.txt", std::string((4u << 20) + 1, '#'));
    EXPECT_TRUE(Contains(ErrorOf([&] { ReadLabelText(dir / "huge.txt"); }), "more than a label"));
    // A .lut of the wrong size.
    Write(dir / "short.lut", std::string(767, '\1'));
    EXPECT_TRUE(Contains(ErrorOf([&] { ReadMricronLut(dir / "short.lut"); }),
                         "short.lut: 767 bytes; a mricron colour table (.lut) holds 768"));
    // A file whose content must not be echoed.
    Write(dir / "secret.txt", "root:x:0:0:root:/root:/bin/bash\n");
    const std::string m = ErrorOf([&] { ReadLabelText(dir / "secret.txt"); });
    EXPECT_FALSE(m.empty());
    EXPECT_FALSE(Contains(m, "root")) << m;
}

TEST(LabelsMalformed, ABadSidecarIsAWarningAndTheVolumeLoads) {
    const fs::path dir = ScratchDir("labels_bad_load");
    const Volume good = io::ReadVolume(DataPath("mricron/aal.nii.gz"));
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/aal.nii.gz"), dir / "aal.nii.gz"));
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/aal.nii.lut"), dir / "aal.nii.lut"));
    Write(dir / "aal.nii.txt", "1 Precentral_L\nnot a label line\n");
    Volume v = io::ReadVolume(dir / "aal.nii.gz");
    EXPECT_EQ(v.data, good.data);
    EXPECT_TRUE(v.is_label_map);
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_TRUE(Contains(v.warnings[0], "aal.nii.txt line 2")) << v.warnings[0];
    EXPECT_TRUE(Contains(v.warnings[0], "ignored")) << v.warnings[0];
    EXPECT_FALSE(Contains(v.warnings[0], dir.string())) << v.warnings[0];
    // The .lut still colours it (no names).
    EXPECT_EQ(v.label_source, "aal.nii.lut");
    ASSERT_EQ(v.label_table.size(), 116u);
    EXPECT_EQ(v.label_table[4].rgba, good.label_table[4].rgba);
    EXPECT_TRUE(v.label_table[4].name.empty());

    // Both broken: two warnings, no table, the header decides (aal's intent is NIFTI_INTENT_LABEL).
    Write(dir / "aal.nii.lut", "short");
    v = io::ReadVolume(dir / "aal.nii.gz");
    EXPECT_EQ(v.warnings.size(), 2u);
    EXPECT_TRUE(v.label_table.empty());
    EXPECT_TRUE(v.is_label_map);
    EXPECT_EQ(v.data, good.data);

    // Integer data without a label intent and a broken sidecar: not made a label map.
    const fs::path plain = dir / "plain";
    fs::create_directories(plain);
    Write(plain / "notes.txt", "scanned on Monday\n");
    const Volume ch2 = io::ReadVolume(DataPath("mricron/ch2.nii.gz"));
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/ch2.nii.gz"), plain / "notes.nii.gz"));
    const Volume n = io::ReadVolume(plain / "notes.nii.gz");
    EXPECT_FALSE(n.is_label_map);
    EXPECT_EQ(n.warnings.size(), ch2.warnings.size() + 1);

    // Off for uploads.
    io::ReadOptions off;
    off.label_sidecars = false;
    EXPECT_TRUE(io::ReadVolume(plain / "notes.nii.gz", off).warnings == ch2.warnings);
}

TEST(LabelsMalformed, ALinkOutOfTheFolderIsNotFollowed) {
    const fs::path dir = ScratchDir("labels_link");
    const fs::path outside = dir / "outside";
    const fs::path vols = dir / "volumes";
    fs::create_directories(outside);
    fs::create_directories(vols);
    Write(outside / "secret.txt", "1 Secret_name\n");
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/aal.nii.gz"), vols / "aal.nii.gz"));
    ASSERT_TRUE(fs::copy_file(DataPath("mricron/aal.nii.lut"), vols / "aal.nii.lut"));
    fs::create_symlink(outside / "secret.txt", vols / "aal.nii.txt");
    const Volume v = io::ReadVolume(vols / "aal.nii.gz");
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_TRUE(Contains(v.warnings[0], "aal.nii.txt: a link out of the volume's folder"))
        << v.warnings[0];
    for (const auto& l : v.label_table) EXPECT_NE(l.name, "Secret_name");
    EXPECT_EQ(v.label_source, "aal.nii.lut");
    // Without warnings the reader throws.
    std::string source;
    EXPECT_TRUE(
        Contains(ErrorOf([&] {
                     ReadLabelSidecars(LabelSidecars{{}, vols / "aal.nii.txt"}, 116, &source);
                 }),
                 "link out of the volume's folder"));
}

}  // namespace
}  // namespace surlens
