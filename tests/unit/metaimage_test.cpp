// MetaImage reader: real data (Colin27 ch2.nii.gz) converted by tests/fixtures/convert_volume.py
// (an independent writer) into .mha / .mhd in several layouts, read back and compared voxel for
// voxel and in geometry; malformed headers written here, each refused with its message.
#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "tests/ch2_raw.h"
#include "tests/prerequisites.h"
#include "tests/test_util.h"

namespace surlens {
namespace {

namespace fs = std::filesystem;
using io::ReadMetaImage;

// ---- Shared fixtures: ch2 read independently, the python-written files --------------------------

using test::Ch2;
using test::LoadCh2;

struct Expect {
    std::map<std::string, std::vector<double>> num;  // "FILE key" -> numbers
    std::map<std::string, std::string> values;       // FILE -> values kind
};

Expect LoadExpect(const fs::path& file) {
    Expect e;
    std::ifstream in(file);
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream ss(line);
        std::string name, key;
        ss >> name >> key;
        if (key == "values") {
            ss >> e.values[name];
            continue;
        }
        std::vector<double> v;
        double x;
        while (ss >> x) v.push_back(x);
        e.num[name + " " + key] = v;
    }
    return e;
}

class MetaImageFiles : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        // One folder per process: ctest runs each test case as its own process, in parallel.
        dir_ = new fs::path(test::ScratchDir("metaimage_py_" + std::to_string(getpid())));
        ASSERT_TRUE(test::Have({test::kPython, test::kNumpy}));
        const std::string cmd =
            "/usr/bin/python3 '" SURLENS_SOURCE_DIR "/tests/fixtures/convert_volume.py' '" +
            test::DataPath("mricron/ch2.nii.gz").string() + "' '" + dir_->string() + "' --mha";
        ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
        expect_ = new Expect(LoadExpect(*dir_ / "expect.txt"));
        ch2_ = new Ch2(LoadCh2());
    }
    static void TearDownTestSuite() {
        fs::remove_all(*dir_);
        delete dir_;
        delete expect_;
        delete ch2_;
    }

    // Reads `file` and checks it against expect.txt and ch2's voxels.
    static void CheckFile(const std::string& file) {
        SCOPED_TRACE(file);
        const Volume v = ReadMetaImage(*dir_ / file, {});
        const Expect& e = *expect_;
        ASSERT_TRUE(e.values.count(file)) << "expect.txt has no entry for " << file;
        const auto& d = e.num.at(file + " dims");
        ASSERT_EQ(v.dims, (Dims3{static_cast<std::int64_t>(d[0]), static_cast<std::int64_t>(d[1]),
                                 static_cast<std::int64_t>(d[2])}));
        for (int a = 0; a < 3; ++a) {
            EXPECT_NEAR(v.spacing[a], e.num.at(file + " spacing")[a], 1e-9);
            EXPECT_NEAR(v.origin[a], e.num.at(file + " origin")[a], 1e-9);
            const auto& axis = e.num.at(file + " axis" + std::to_string(a));
            for (int c = 0; c < 3; ++c) EXPECT_NEAR(v.axes[a][c], axis[c], 1e-9) << a << "," << c;
        }
        EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
        const std::string& kind = e.values.at(file);
        const auto& src = ch2_->voxels;
        if (kind == "u8") {
            ASSERT_EQ(v.type, ScalarType::kU8);
            EXPECT_TRUE(v.data == src);
        } else if (kind == "i16") {
            ASSERT_EQ(v.type, ScalarType::kI16);
            ASSERT_EQ(v.VoxelCount(), src.size());
            std::size_t bad = 0;
            for (std::size_t n = 0; n < src.size(); ++n) {
                bad += v.StoredAt(n) != 7.0 * src[n] - 300.0;
            }
            EXPECT_EQ(bad, 0u);
        } else if (kind == "f32") {
            ASSERT_EQ(v.type, ScalarType::kF32);
            ASSERT_EQ(v.VoxelCount(), src.size());
            std::size_t bad = 0;
            for (std::size_t n = 0; n < src.size(); ++n) {
                bad += v.StoredAt(n) != 0.5 * src[n] + 0.25;
            }
            EXPECT_EQ(bad, 0u);
        } else if (kind == "slice90") {
            ASSERT_EQ(v.type, ScalarType::kU8);
            const std::size_t plane = static_cast<std::size_t>(ch2_->dims[0] * ch2_->dims[1]);
            ASSERT_EQ(v.data.size(), plane);
            EXPECT_TRUE(std::equal(v.data.begin(), v.data.end(), src.begin() + 90 * plane));
        } else {
            FAIL() << "unknown kind " << kind;
        }
    }

    static fs::path* dir_;
    static Expect* expect_;
    static Ch2* ch2_;
};

fs::path* MetaImageFiles::dir_ = nullptr;
Expect* MetaImageFiles::expect_ = nullptr;
Ch2* MetaImageFiles::ch2_ = nullptr;

TEST_F(MetaImageFiles, Ch2DimensionsAreColin27) {
    EXPECT_EQ(ch2_->dims, (Dims3{181, 217, 181}));
    EXPECT_EQ(ch2_->voxels.size(), 181u * 217u * 181u);
}
TEST_F(MetaImageFiles, MhaUncompressed) { CheckFile("ch2.mha"); }
TEST_F(MetaImageFiles, MhaZlib) { CheckFile("ch2_zlib.mha"); }
TEST_F(MetaImageFiles, MhdWithRaw) { CheckFile("ch2.mhd"); }
TEST_F(MetaImageFiles, MhdWithCompressedRawNoSize) { CheckFile("ch2_z.mhd"); }
TEST_F(MetaImageFiles, Int16BigEndianObliqueWithKeySynonyms) { CheckFile("ch2_i16_msb.mha"); }
TEST_F(MetaImageFiles, Float32HeaderSizeMinusOne) { CheckFile("ch2_f32.mhd"); }
TEST_F(MetaImageFiles, TwoDimensionalImageIsOneSlice) { CheckFile("ch2_slice.mha"); }

TEST_F(MetaImageFiles, GeometryMapsVoxelsToLps) {
    // ch2's sform is RAS (-90, -125, -71) + ijk: voxel (0,0,0) is at LPS (90, 125, -71) and
    // voxel (180, 216, 180) at LPS (-90, -91, 109).
    const Volume v = ReadMetaImage(*dir_ / "ch2.mha", {});
    const Vec3d p0 = v.IndexToLps(0, 0, 0);
    const Vec3d p1 = v.IndexToLps(180, 216, 180);
    EXPECT_DOUBLE_EQ(p0[0], 90);
    EXPECT_DOUBLE_EQ(p0[1], 125);
    EXPECT_DOUBLE_EQ(p0[2], -71);
    EXPECT_DOUBLE_EQ(p1[0], -90);
    EXPECT_DOUBLE_EQ(p1[1], -91);
    EXPECT_DOUBLE_EQ(p1[2], 109);
    EXPECT_EQ(v.description, "MetaImage ch2.mha");
}

// ---- Headers written here ----------------------------------------------------------------------

class MetaImageHeaders : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = test::ScratchDir(std::string("metaimage_") +
                                ::testing::UnitTest::GetInstance()->current_test_info()->name());
    }
    void TearDown() override { fs::remove_all(dir_); }

    fs::path Write(const std::string& name, const std::string& header,
                   const std::string& data = "") {
        const fs::path p = dir_ / name;
        std::ofstream(p, std::ios::binary) << header << data;
        return p;
    }
    // A 4x3x2 MET_UCHAR header with the given extra lines and ElementDataFile.
    static std::string Header(const std::string& extra, const std::string& data_file = "LOCAL",
                              const std::string& dims = "4 3 2",
                              const std::string& type = "MET_UCHAR") {
        return "ObjectType = Image\nNDims = 3\nDimSize = " + dims + "\nElementType = " + type +
               "\n" + extra + "ElementDataFile = " + data_file + "\n";
    }
    static std::string Bytes(std::size_t n) {
        std::string s(n, '\0');
        for (std::size_t i = 0; i < n; ++i) s[i] = static_cast<char>(i * 7 + 1);
        return s;
    }
    // Expects ReadMetaImage(path) to throw `code` with a message holding every piece of `parts`.
    static void ExpectError(const fs::path& path, ErrorCode code,
                            const std::vector<std::string>& parts) {
        try {
            const Volume v = ReadMetaImage(path, {});
            ADD_FAILURE() << path.filename() << " was read as " << v.dims[0] << "x" << v.dims[1]
                          << "x" << v.dims[2];
        } catch (const Error& e) {
            EXPECT_EQ(e.code(), code) << e.what();
            for (const auto& p : parts) {
                EXPECT_NE(std::string(e.what()).find(p), std::string::npos)
                    << "message '" << e.what() << "' lacks '" << p << "'";
            }
        }
    }
    fs::path dir_;
};

TEST_F(MetaImageHeaders, SmallLocalVolumeReadsBytesInOrder) {
    const auto p =
        Write("a.mha", Header("ElementSpacing = 0.5 0.25 2\nOffset = 1 2 3\n"), Bytes(24));
    const Volume v = ReadMetaImage(p, {});
    EXPECT_EQ(v.dims, (Dims3{4, 3, 2}));
    EXPECT_EQ(v.spacing, (Vec3d{0.5, 0.25, 2}));
    EXPECT_EQ(v.origin, (Vec3d{1, 2, 3}));
    EXPECT_EQ(v.ValueAt(3, 2, 1), static_cast<std::uint8_t>(23 * 7 + 1));
    EXPECT_TRUE(v.warnings.empty());
}

TEST_F(MetaImageHeaders, CrLfLinesAndCaseInsensitiveKeys) {
    const std::string h =
        "objecttype = Image\r\nndims = 3\r\ndimsize = 4 3 2\r\nelementtype = MET_UCHAR\r\n"
        "ElementDataFile = LOCAL\r\n";
    const Volume v = ReadMetaImage(Write("crlf.mha", h, Bytes(24)), {});
    EXPECT_EQ(v.data[0], 1);
    EXPECT_EQ(v.data[23], static_cast<std::uint8_t>(23 * 7 + 1));
}

TEST_F(MetaImageHeaders, UnsignedShortLittleAndBigEndian) {
    std::string le, be;
    for (int i = 0; i < 24; ++i) {
        const int x = 1000 + i * 300;
        le += static_cast<char>(x & 255);
        le += static_cast<char>(x >> 8);
        be += static_cast<char>(x >> 8);
        be += static_cast<char>(x & 255);
    }
    const Volume a = ReadMetaImage(
        Write("le.mha", Header("BinaryDataByteOrderMSB = False\n", "LOCAL", "4 3 2", "MET_USHORT"),
              le),
        {});
    const Volume b = ReadMetaImage(
        Write("be.mha", Header("ElementByteOrderMSB = True\n", "LOCAL", "4 3 2", "MET_USHORT"), be),
        {});
    ASSERT_EQ(a.type, ScalarType::kU16);
    for (int i = 0; i < 24; ++i) {
        EXPECT_EQ(a.StoredAt(i), 1000 + i * 300);
        EXPECT_EQ(b.StoredAt(i), 1000 + i * 300);
    }
}

TEST_F(MetaImageHeaders, EveryElementTypeMapsToItsScalarType) {
    const std::pair<const char*, ScalarType> types[] = {
        {"MET_UCHAR", ScalarType::kU8},   {"MET_CHAR", ScalarType::kI8},
        {"MET_USHORT", ScalarType::kU16}, {"MET_SHORT", ScalarType::kI16},
        {"MET_UINT", ScalarType::kU32},   {"MET_INT", ScalarType::kI32},
        {"MET_FLOAT", ScalarType::kF32},  {"MET_DOUBLE", ScalarType::kF64},
    };
    for (const auto& [name, type] : types) {
        const auto p = Write(std::string(name) + ".mha", Header("", "LOCAL", "4 3 2", name),
                             std::string(24 * ScalarSize(type), '\0'));
        const Volume v = ReadMetaImage(p, {});
        EXPECT_EQ(v.type, type) << name;
        EXPECT_EQ(v.data.size(), 24 * ScalarSize(type));
    }
}

TEST_F(MetaImageHeaders, AnatomicalOrientationWithoutMatrixSetsTheAxes) {
    // ITK convention: letters name where each axis comes from; LPI = axes -x, -y, +z in LPS.
    const Volume lpi =
        ReadMetaImage(Write("lpi.mha", Header("AnatomicalOrientation = LPI\n"), Bytes(24)), {});
    EXPECT_EQ(lpi.axes[0], (Vec3d{-1, 0, 0}));
    EXPECT_EQ(lpi.axes[1], (Vec3d{0, -1, 0}));
    EXPECT_EQ(lpi.axes[2], (Vec3d{0, 0, 1}));
    ASSERT_EQ(lpi.warnings.size(), 1u);
    EXPECT_NE(lpi.warnings[0].find("AnatomicalOrientation"), std::string::npos);
    const Volume ras =
        ReadMetaImage(Write("ras.mha", Header("AnatomicalOrientation = RAS\n"), Bytes(24)), {});
    EXPECT_EQ(ras.axes[0], (Vec3d{1, 0, 0}));
    EXPECT_EQ(ras.axes[1], (Vec3d{0, 1, 0}));
    EXPECT_EQ(ras.axes[2], (Vec3d{0, 0, -1}));
    const Volume asl =
        ReadMetaImage(Write("asl.mha", Header("AnatomicalOrientation = ASL\n"), Bytes(24)), {});
    EXPECT_EQ(asl.axes[0], (Vec3d{0, 1, 0}));
    EXPECT_EQ(asl.axes[1], (Vec3d{0, 0, -1}));
    EXPECT_EQ(asl.axes[2], (Vec3d{-1, 0, 0}));
    const Volume rai =
        ReadMetaImage(Write("rai.mha", Header("AnatomicalOrientation = RAI\n"), Bytes(24)), {});
    EXPECT_EQ(rai.axes[0], (Vec3d{1, 0, 0}));
    EXPECT_TRUE(rai.warnings.empty());
}

TEST_F(MetaImageHeaders, MatrixWinsOverADisagreeingOrientationWithAWarning) {
    const Volume v = ReadMetaImage(
        Write("m.mha", Header("TransformMatrix = 0 1 0 1 0 0 0 0 1\nAnatomicalOrientation = RAI\n"),
              Bytes(24)),
        {});
    EXPECT_EQ(v.axes[0], (Vec3d{0, 1, 0}));
    EXPECT_EQ(v.axes[1], (Vec3d{1, 0, 0}));
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_NE(v.warnings[0].find("disagrees"), std::string::npos);
    const Volume w =
        ReadMetaImage(Write("w.mha", Header("AnatomicalOrientation = XYZ\n"), Bytes(24)), {});
    ASSERT_EQ(w.warnings.size(), 1u);
    EXPECT_NE(w.warnings[0].find("not understood"), std::string::npos);
}

TEST_F(MetaImageHeaders, TrailingBytesInDataFileWarn) {
    Write("d.raw", "", Bytes(30));
    const Volume v = ReadMetaImage(Write("d.mhd", Header("", "d.raw")), {});
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_NE(v.warnings[0].find("6 bytes"), std::string::npos);
}

TEST_F(MetaImageHeaders, HeaderSizeSkipsBytesOfTheDataFile) {
    Write("d.raw", "", "HEADER" + Bytes(24));
    const Volume v = ReadMetaImage(Write("d.mhd", Header("HeaderSize = 6\n", "d.raw")), {});
    EXPECT_EQ(v.data[0], 1);
    EXPECT_TRUE(v.warnings.empty());
}

TEST_F(MetaImageHeaders, RefusesTruncatedData) {
    ExpectError(Write("t.mha", Header(""), Bytes(20)), ErrorCode::kInvalidArgument,
                {"t.mha", "truncated", "20 bytes", "24"});
}

TEST_F(MetaImageHeaders, RefusesTenTrillionVoxels) {
    ExpectError(Write("big.mha", Header("", "LOCAL", "60000 60000 3000"), Bytes(24)),
                ErrorCode::kResourceExhausted, {"big.mha", "voxels", "limit"});
}

TEST_F(MetaImageHeaders, RefusesUnknownTypes) {
    ExpectError(Write("s.mha", Header("", "LOCAL", "4 3 2", "MET_STRING"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"s.mha", "MET_STRING", "not supported"});
    ExpectError(Write("ll.mha", Header("", "LOCAL", "4 3 2", "MET_LONG_LONG"), Bytes(200)),
                ErrorCode::kInvalidArgument, {"ll.mha", "64-bit"});
    ExpectError(Write("nt.mha",
                      "ObjectType = Image\nNDims = 3\nDimSize = 4 3 2\n"
                      "ElementDataFile = LOCAL\n"),
                ErrorCode::kInvalidArgument, {"nt.mha", "no ElementType"});
}

TEST_F(MetaImageHeaders, RefusesZeroAndNegativeDimensions) {
    ExpectError(Write("z.mha", Header("", "LOCAL", "0 3 2"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"z.mha", "dimension 0 is 0"});
    ExpectError(Write("n.mha", Header("", "LOCAL", "4 -3 2"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"n.mha", "dimension 1 is -3"});
    ExpectError(Write("c.mha", Header("", "LOCAL", "4 3"), Bytes(24)), ErrorCode::kInvalidArgument,
                {"c.mha", "DimSize has 2 values"});
    ExpectError(Write("x.mha", Header("", "LOCAL", "4 3 2x"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"x.mha", "not an integer"});
}

TEST_F(MetaImageHeaders, RefusesOffsetPastTheEnd) {
    Write("d.raw", "", Bytes(24));
    ExpectError(Write("o.mhd", Header("HeaderSize = 100000\n", "d.raw")),
                ErrorCode::kInvalidArgument, {"d.raw", "past the end"});
    ExpectError(Write("o2.mha", Header("HeaderSize = 100000\n"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"o2.mha", "past the end"});
}

TEST_F(MetaImageHeaders, RefusesDataFilesOutsideTheFolder) {
    ExpectError(Write("p.mhd", Header("", "../../etc/passwd")), ErrorCode::kInvalidArgument,
                {"p.mhd", "outside"});
    ExpectError(Write("a.mhd", Header("", "/etc/passwd")), ErrorCode::kInvalidArgument,
                {"a.mhd", "absolute"});
    // A link inside the folder that points outside is refused too.
    fs::create_symlink("/etc/hostname", dir_ / "link.raw");
    ExpectError(Write("l.mhd", Header("", "link.raw")), ErrorCode::kInvalidArgument,
                {"l.mhd", "outside"});
    // A bare relative header path ("p.mhd", no folder part) is confined to the current folder.
    std::ofstream(dir_.parent_path() / "outside.raw") << Bytes(24);
    const fs::path cwd = fs::current_path();
    fs::current_path(dir_);
    ExpectError(Write("r.mhd", Header("", "../outside.raw")).filename(),
                ErrorCode::kInvalidArgument, {"r.mhd", "outside"});
    Write("in.raw", "", Bytes(24));
    EXPECT_EQ(ReadMetaImage(Write("ok.mhd", Header("", "in.raw")).filename(), {}).data[1], 8);
    fs::current_path(cwd);
    fs::remove(dir_.parent_path() / "outside.raw");
    ExpectError(Write("m.mhd", Header("", "missing.raw")), ErrorCode::kNotFound,
                {"m.mhd", "missing.raw", "does not exist"});
}

TEST_F(MetaImageHeaders, RefusesCorruptAndTruncatedZlib) {
    ExpectError(Write("c.mha", Header("CompressedData = True\n"), "this is not zlib data at all"),
                ErrorCode::kInvalidArgument, {"c.mha", "corrupt"});
    const std::string plain = Bytes(24);
    uLongf packed_size = compressBound(24);
    std::string packed(packed_size, '\0');
    ASSERT_EQ(compress(reinterpret_cast<Bytef*>(packed.data()), &packed_size,
                       reinterpret_cast<const Bytef*>(plain.data()), 24),
              Z_OK);
    packed.resize(packed_size);
    const Volume ok = ReadMetaImage(Write("ok.mha",
                                          Header("CompressedData = True\nCompressedDataSize = " +
                                                 std::to_string(packed.size()) + "\n"),
                                          packed),
                                    {});
    EXPECT_EQ(std::string(ok.data.begin(), ok.data.end()), plain);
    ExpectError(
        Write("h.mha", Header("CompressedData = True\n"), packed.substr(0, packed.size() / 2)),
        ErrorCode::kInvalidArgument, {"h.mha", "truncated"});
    ExpectError(
        Write("s.mha", Header("CompressedData = True\nCompressedDataSize = 999999\n"), packed),
        ErrorCode::kInvalidArgument, {"s.mha", "truncated", "CompressedDataSize"});
    // A stream that inflates to more than the header says.
    const std::string more = Bytes(100);
    uLongf more_size = compressBound(100);
    std::string more_packed(more_size, '\0');
    ASSERT_EQ(compress(reinterpret_cast<Bytef*>(more_packed.data()), &more_size,
                       reinterpret_cast<const Bytef*>(more.data()), 100),
              Z_OK);
    more_packed.resize(more_size);
    ExpectError(Write("m.mha", Header("CompressedData = True\n"), more_packed),
                ErrorCode::kInvalidArgument, {"m.mha", "larger than declared"});
}

TEST_F(MetaImageHeaders, RefusesWhatItDoesNotRead) {
    ExpectError(Write("ch.mha", Header("ElementNumberOfChannels = 3\n"), Bytes(72)),
                ErrorCode::kInvalidArgument,
                {"ch.mha", "ElementNumberOfChannels", "single-channel"});
    ExpectError(Write("list.mhd", Header("", "LIST")), ErrorCode::kInvalidArgument,
                {"list.mhd", "LIST", "not supported"});
    ExpectError(Write("pat.mhd", Header("", "slice%03d.raw 1 2 1")), ErrorCode::kInvalidArgument,
                {"pat.mhd", "pattern"});
    ExpectError(Write("4d.mha",
                      "NDims = 4\nDimSize = 2 2 2 2\nElementType = MET_UCHAR\n"
                      "ElementDataFile = LOCAL\n",
                      Bytes(16)),
                ErrorCode::kInvalidArgument, {"4d.mha", "NDims", "2-D and 3-D"});
    ExpectError(Write("txt.mha", Header("BinaryData = False\n"), "1 2 3"),
                ErrorCode::kInvalidArgument, {"txt.mha", "BinaryData"});
    ExpectError(Write("obj.mha", "ObjectType = Mesh\nNDims = 3\nElementDataFile = LOCAL\n"),
                ErrorCode::kInvalidArgument, {"obj.mha", "Mesh"});
}

TEST_F(MetaImageHeaders, RefusesBadGeometry) {
    ExpectError(Write("sp.mha", Header("ElementSpacing = 1 0 1\n"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"sp.mha", "ElementSpacing", "positive"});
    ExpectError(Write("sp2.mha", Header("ElementSpacing = 1 nan 1\n"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"sp2.mha", "not a finite number"});
    ExpectError(Write("tm.mha", Header("TransformMatrix = 2 0 0 0 1 0 0 0 1\n"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"tm.mha", "not a unit vector"});
    ExpectError(Write("dg.mha", Header("TransformMatrix = 1 0 0 1 0 0 0 0 1\n"), Bytes(24)),
                ErrorCode::kInvalidArgument, {"dg.mha", "degenerate"});
    ExpectError(Write("of.mha", Header("Offset = 1 2\n"), Bytes(24)), ErrorCode::kInvalidArgument,
                {"of.mha", "Offset has 2 values"});
}

TEST_F(MetaImageHeaders, RefusesFilesThatAreNotMetaImage) {
    ExpectError(Write("png.mha", std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16)),
                ErrorCode::kInvalidArgument, {"png.mha", "MetaImage"});
    ExpectError(Write("empty.mha", ""), ErrorCode::kInvalidArgument,
                {"empty.mha", "no ElementDataFile"});
    ExpectError(Write("nodf.mha", "NDims = 3\nDimSize = 1 1 1\n"), ErrorCode::kInvalidArgument,
                {"nodf.mha", "no ElementDataFile"});
    ExpectError(dir_ / "nothere.mha", ErrorCode::kNotFound, {"nothere.mha"});
}

}  // namespace
}  // namespace surlens
