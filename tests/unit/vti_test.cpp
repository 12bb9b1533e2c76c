// VTK XML ImageData reader: real data (Colin27 ch2.nii.gz) written as .vti in every layout by
// tests/fixtures/convert_volume.py (by hand) and by VTK's own vtkXMLImageDataWriter (python3-vtk9),
// read back and compared voxel for voxel, in geometry and against VTK's own index-to-physical
// transform; malformed files written here, each refused with its message.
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
using io::ReadVti;

using test::Ch2;
using test::LoadCh2;

struct Expect {
    std::map<std::string, std::vector<double>> num;                  // "FILE key" -> numbers
    std::map<std::string, std::string> values;                       // FILE -> values kind
    std::map<std::string, std::vector<std::vector<double>>> points;  // FILE -> i j k x y z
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
        if (key == "point") {
            e.points[name].push_back(v);
        } else {
            e.num[name + " " + key] = v;
        }
    }
    return e;
}

// Runs convert_volume.py with `flag` into a folder of this process (ctest runs test cases as
// parallel processes) and reads back what it wrote. Removed when the test ends.
class VtiFiles : public ::testing::Test {
  protected:
    void Generate(const std::string& flag) {
        dir_ = test::ScratchDir("vti_py" + flag.substr(1) + "_" + std::to_string(getpid()));
        // --vtk needs python3-vtk9: VTK itself writes those files.
        ASSERT_TRUE(test::Have({test::kPython, test::kNumpy}));
        if (flag == "--vtk") {
            ASSERT_TRUE(test::Have({test::kVtkPython}));
        }
        const std::string cmd =
            "/usr/bin/python3 '" SURLENS_SOURCE_DIR "/tests/fixtures/convert_volume.py' '" +
            test::DataPath("mricron/ch2.nii.gz").string() + "' '" + dir_.string() + "' " + flag;
        ASSERT_EQ(std::system(cmd.c_str()), 0)
            << cmd << " failed; python3-numpy (and python3-vtk9 for --vtk) are needed.";
        expect_ = LoadExpect(dir_ / "expect.txt");
        ch2_ = LoadCh2();
    }
    void TearDown() override {
        if (!dir_.empty()) fs::remove_all(dir_);
    }

    void CheckFile(const std::string& file) {
        SCOPED_TRACE(file);
        const Volume v = ReadVti(dir_ / file, {});
        const Expect& e = expect_;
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
        // VTK's own TransformIndexToPhysicalPoint, when VTK wrote the file.
        if (e.points.count(file)) {
            for (const auto& p : e.points.at(file)) {
                const Vec3d q = v.IndexToLps(p[0], p[1], p[2]);
                for (int c = 0; c < 3; ++c)
                    EXPECT_NEAR(q[c], p[3 + c], 1e-6) << p[0] << " " << p[1];
            }
        }
        const std::string& kind = e.values.at(file);
        const auto& src = ch2_.voxels;
        ASSERT_EQ(v.VoxelCount(), src.size());
        std::size_t bad = 0;
        if (kind == "u8") {
            ASSERT_EQ(v.type, ScalarType::kU8);
            EXPECT_TRUE(v.data == src);
        } else if (kind == "i16") {
            ASSERT_EQ(v.type, ScalarType::kI16);
            for (std::size_t n = 0; n < src.size(); ++n) bad += v.StoredAt(n) != 7.0 * src[n] - 300;
        } else if (kind == "f32") {
            ASSERT_EQ(v.type, ScalarType::kF32);
            for (std::size_t n = 0; n < src.size(); ++n)
                bad += v.StoredAt(n) != 0.5 * src[n] + 0.25;
        } else {
            FAIL() << "unknown kind " << kind;
        }
        EXPECT_EQ(bad, 0u);
        ++checked_;
    }

    fs::path dir_;
    Expect expect_;
    Ch2 ch2_;
    int checked_ = 0;
};

// Written by convert_volume.py from the VTK file-format document.
TEST_F(VtiFiles, HandWrittenLayoutsMatchCh2) {
    Generate("--vti");
    for (const char* f : {
             "ch2_ascii.vti",                 // ascii
             "ch2_binary.vti",                // inline base64, uncompressed
             "ch2_binary_zlib.vti",           // inline, zlib, header and blocks as two base64 runs
             "ch2_binary_zlib_onerun.vti",    // inline, zlib, one base64 run
             "ch2_appended_raw.vti",          // appended raw
             "ch2_appended_raw_zlib.vti",     // appended raw, zlib
             "ch2_appended_base64.vti",       // appended base64
             "ch2_appended_base64_zlib.vti",  // appended base64, zlib
             "ch2_uint64_zlib.vti",           // UInt64 headers, zlib
             "ch2_uint64_appended.vti",       // UInt64 headers, appended raw
             "ch2_two_arrays.vti",            // Scalars= names the second of two arrays
             "ch2_i16_big_zlib.vti",  // Int16 big endian, oblique Direction, extent from (5,-3,10)
             "ch2_i16_big_appended.vti",  // the same, appended raw
             "ch2_i16_big_base64.vti",    // the same, appended base64 zlib
             "ch2_f32_binary.vti",        // Float32, zlib
         }) {
        CheckFile(f);
    }
    EXPECT_EQ(checked_, 15);
}

// Written by VTK 9's vtkXMLImageDataWriter; positions checked against VTK's own transform.
TEST_F(VtiFiles, VtkWrittenFilesMatchCh2AndVtkGeometry) {
    Generate("--vtk");
    for (const char* f : {
             "vtk_default.vti",                   // appended, base64, zlib: VTK's defaults
             "vtk_binary_zlib.vti",               // inline base64, zlib
             "vtk_binary_none.vti",               // inline base64, uncompressed
             "vtk_appended_raw_zlib_uint64.vti",  // appended raw, zlib, UInt64 headers
             "vtk_appended_raw_none.vti",         // appended raw, uncompressed
             "vtk_ascii.vti",                     // ascii
             "vtk_binary_zlib_big_blocks.vti",    // zlib with 1 MiB blocks
         }) {
        ASSERT_EQ(expect_.points.count(f), 1u) << f;
        EXPECT_EQ(expect_.points.at(f).size(), 5u) << f;
        CheckFile(f);
    }
    EXPECT_EQ(checked_, 7);
}

// ---- Files written here ------------------------------------------------------------------------

std::string B64(const std::string& bytes) {
    static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    std::size_t i = 0;
    for (; i + 2 < bytes.size(); i += 3) {
        const unsigned v = static_cast<unsigned char>(bytes[i]) << 16 |
                           static_cast<unsigned char>(bytes[i + 1]) << 8 |
                           static_cast<unsigned char>(bytes[i + 2]);
        out += {k[v >> 18], k[(v >> 12) & 63], k[(v >> 6) & 63], k[v & 63]};
    }
    if (i + 1 == bytes.size()) {
        const unsigned v = static_cast<unsigned char>(bytes[i]) << 16;
        out += {k[v >> 18], k[(v >> 12) & 63], '=', '='};
    } else if (i + 2 == bytes.size()) {
        const unsigned v = static_cast<unsigned char>(bytes[i]) << 16 |
                           static_cast<unsigned char>(bytes[i + 1]) << 8;
        out += {k[v >> 18], k[(v >> 12) & 63], k[(v >> 6) & 63], '='};
    }
    return out;
}

std::string U32(std::uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); }

std::string Zlib(const std::string& plain) {
    uLongf n = compressBound(static_cast<uLong>(plain.size()));
    std::string out(n, '\0');
    EXPECT_EQ(
        compress(reinterpret_cast<Bytef*>(out.data()), &n,
                 reinterpret_cast<const Bytef*>(plain.data()), static_cast<uLong>(plain.size())),
        Z_OK);
    out.resize(n);
    return out;
}

class VtiSmall : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = test::ScratchDir(std::string("vti_") +
                                ::testing::UnitTest::GetInstance()->current_test_info()->name());
        for (int i = 0; i < 24; ++i) bytes_ += static_cast<char>(i * 10 + 3);
    }
    void TearDown() override { fs::remove_all(dir_); }

    // A 4x3x2 file: `array` is the DataArray element (with its content), `tail` what follows
    // </ImageData>, `root` extra attributes of <VTKFile>, `image` of <ImageData>.
    fs::path Write(const std::string& name, const std::string& array, const std::string& tail = "",
                   const std::string& root = "", const std::string& image = "",
                   const std::string& extent = "0 3 0 2 0 1") {
        const std::string xml =
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" "
            "byte_order=\"LittleEndian\"" +
            root + ">\n<ImageData WholeExtent=\"" + extent +
            "\" Origin=\"0 0 0\" Spacing=\"1 1 1\"" + image + ">\n<Piece Extent=\"" + extent +
            "\">\n<PointData Scalars=\"s\">\n" + array +
            "\n</PointData>\n</Piece>\n</ImageData>\n" + tail + "</VTKFile>\n";
        return WriteRaw(name, xml);
    }
    fs::path WriteRaw(const std::string& name, const std::string& text) {
        const fs::path p = dir_ / name;
        std::ofstream(p, std::ios::binary) << text;
        return p;
    }
    std::string Binary(const std::string& content, const std::string& type = "UInt8") {
        return "<DataArray type=\"" + type + "\" Name=\"s\" format=\"binary\">" + content +
               "</DataArray>";
    }
    std::string AppendedArray(std::size_t offset = 0) {
        return "<DataArray type=\"UInt8\" Name=\"s\" format=\"appended\" offset=\"" +
               std::to_string(offset) + "\"/>";
    }
    static void ExpectError(const fs::path& path, ErrorCode code,
                            const std::vector<std::string>& parts) {
        try {
            const Volume v = ReadVti(path, {});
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
    // A compressed block header + blocks for bytes_ in blocks of `block` bytes.
    std::pair<std::string, std::string> Compressed(std::size_t block) {
        std::vector<std::string> packed;
        for (std::size_t i = 0; i < bytes_.size(); i += block)
            packed.push_back(Zlib(bytes_.substr(i, block)));
        const std::size_t last = bytes_.size() % block;
        std::string head = U32(static_cast<std::uint32_t>(packed.size())) +
                           U32(static_cast<std::uint32_t>(block)) +
                           U32(static_cast<std::uint32_t>(last));
        std::string data;
        for (const auto& p : packed) {
            head += U32(static_cast<std::uint32_t>(p.size()));
            data += p;
        }
        return {head, data};
    }
    fs::path dir_;
    std::string bytes_;
};

TEST_F(VtiSmall, BinaryWithWhitespaceInsideTheBase64) {
    const std::string plain = B64(U32(24) + bytes_);
    const std::string text =
        plain.substr(0, 8) + "\n   " + plain.substr(8, 9) + "\t" + plain.substr(17) + "\n";
    const Volume v = ReadVti(Write("ws.vti", Binary(text)), {});
    EXPECT_EQ(std::string(v.data.begin(), v.data.end()), bytes_);
    EXPECT_EQ(v.dims, (Dims3{4, 3, 2}));
}

TEST_F(VtiSmall, MultipleCompressedBlocksWithAPartialLastBlock) {
    const auto [head, data] = Compressed(10);  // blocks of 10, 10, 4
    const Volume v = ReadVti(
        Write("z.vti", Binary(B64(head) + B64(data)), "", " compressor=\"vtkZLibDataCompressor\""),
        {});
    EXPECT_EQ(std::string(v.data.begin(), v.data.end()), bytes_);
    const auto [head8, data8] = Compressed(8);  // exact multiple: last block size 0 = full
    const Volume w = ReadVti(
        Write("z8.vti", Binary(B64(head8 + data8)), "", " compressor=\"vtkZLibDataCompressor\""),
        {});
    EXPECT_EQ(std::string(w.data.begin(), w.data.end()), bytes_);
}

TEST_F(VtiSmall, AsciiSignedAndFloatValues) {
    std::string values;
    for (int i = 0; i < 24; ++i) values += std::to_string(i * 100 - 1000) + " ";
    const Volume v =
        ReadVti(Write("a.vti", "<DataArray type=\"Int16\" Name=\"s\" format=\"ascii\">" + values +
                                   "</DataArray>"),
                {});
    EXPECT_EQ(v.type, ScalarType::kI16);
    EXPECT_EQ(v.StoredAt(23), 1300);
    EXPECT_EQ(v.StoredAt(0), -1000);
    std::string f;
    for (int i = 0; i < 24; ++i) f += std::to_string(i) + ".5e-1\n";
    const Volume w =
        ReadVti(Write("f.vti", "<DataArray type=\"Float64\" Name=\"s\" format=\"ascii\">" + f +
                                   "</DataArray>"),
                {});
    EXPECT_DOUBLE_EQ(w.StoredAt(7), 0.75);
}

TEST_F(VtiSmall, NegativeSpacingFlipsTheAxis) {
    const fs::path p = WriteRaw(
        "neg.vti",
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 3 0 2 0 1\" Origin=\"10 20 30\" "
        "Spacing=\"-2 1 1\"><Piece Extent=\"0 3 0 2 0 1\"><PointData><DataArray type=\"UInt8\" "
        "Name=\"s\" format=\"binary\">" +
            B64(U32(24) + bytes_) + "</DataArray></PointData></Piece></ImageData></VTKFile>");
    const Volume v = ReadVti(p, {});
    EXPECT_EQ(v.spacing[0], 2);
    EXPECT_EQ(v.axes[0], (Vec3d{-1, 0, 0}));
    const Vec3d q = v.IndexToLps(3, 0, 0);
    EXPECT_DOUBLE_EQ(q[0], 4);  // VTK: 10 + (-2) * 3
}

TEST_F(VtiSmall, MissingScalarsArrayWarnsAndReadsTheFirst) {
    const fs::path p = WriteRaw(
        "sc.vti",
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 3 0 2 0 1\"><Piece><PointData "
        "Scalars=\"nope\"><DataArray type=\"UInt8\" Name=\"a\" format=\"binary\">" +
            B64(U32(24) + bytes_) + "</DataArray></PointData></Piece></ImageData></VTKFile>");
    const Volume v = ReadVti(p, {});
    ASSERT_EQ(v.warnings.size(), 1u);
    EXPECT_NE(v.warnings[0].find("nope"), std::string::npos);
    EXPECT_EQ(v.data[1], 13);
}

TEST_F(VtiSmall, RefusesBadBase64) {
    std::string text = B64(U32(24) + bytes_);
    text[10] = '*';
    ExpectError(Write("b.vti", Binary(text)), ErrorCode::kInvalidArgument,
                {"b.vti", "base64", "invalid character"});
    ExpectError(Write("p.vti", Binary("A===" + text)), ErrorCode::kInvalidArgument,
                {"p.vti", "base64", "padding"});
    ExpectError(Write("s.vti", Binary(text.substr(0, 12))), ErrorCode::kInvalidArgument,
                {"s.vti", "truncated"});
}

TEST_F(VtiSmall, RefusesCorruptZlib) {
    auto [head, data] = Compressed(10);
    for (std::size_t i = 2; i < data.size(); i += 3) data[i] = static_cast<char>(data[i] ^ 0x5a);
    ExpectError(
        Write("z.vti", Binary(B64(head) + B64(data)), "", " compressor=\"vtkZLibDataCompressor\""),
        ErrorCode::kInvalidArgument, {"z.vti", "corrupt"});
}

TEST_F(VtiSmall, RefusesInconsistentCompressionHeaders) {
    const auto [head, data] = Compressed(10);
    std::string wrong = head;
    wrong.replace(0, 4, U32(200));  // 200 blocks of 10 bytes for 24 voxels
    ExpectError(
        Write("n.vti", Binary(B64(wrong) + B64(data)), "", " compressor=\"vtkZLibDataCompressor\""),
        ErrorCode::kInvalidArgument, {"n.vti", "blocks"});
    std::string big = head;
    big.replace(12, 4, U32(1u << 30));  // first block claims 1 GiB compressed
    ExpectError(
        Write("s.vti", Binary(B64(big) + B64(data)), "", " compressor=\"vtkZLibDataCompressor\""),
        ErrorCode::kInvalidArgument, {"s.vti", "truncated"});
    // One block claiming 1 GiB from a few bytes: refused before any allocation.
    const std::string tiny = Zlib(std::string(1000, 'x'));
    const std::string claim =
        U32(1) + U32(1u << 30) + U32(0) + U32(static_cast<std::uint32_t>(tiny.size()));
    ExpectError(Write("gib.vti", Binary(B64(claim) + B64(tiny)), "",
                      " compressor=\"vtkZLibDataCompressor\"", "", "0 1023 0 1023 0 1023"),
                ErrorCode::kInvalidArgument, {"gib.vti", "far too small"});
    std::string zero = head;
    zero.replace(4, 4, U32(0));
    ExpectError(
        Write("0.vti", Binary(B64(zero) + B64(data)), "", " compressor=\"vtkZLibDataCompressor\""),
        ErrorCode::kInvalidArgument, {"0.vti", "compression header is invalid"});
    ExpectError(
        Write("lz4.vti", Binary(B64(head) + B64(data)), "", " compressor=\"vtkLZ4DataCompressor\""),
        ErrorCode::kInvalidArgument, {"lz4.vti", "vtkLZ4DataCompressor", "not supported"});
}

TEST_F(VtiSmall, RefusesArraysOfTheWrongSize) {
    ExpectError(Write("short.vti", Binary(B64(U32(20) + bytes_.substr(0, 20)))),
                ErrorCode::kInvalidArgument, {"short.vti", "holds 20 bytes", "24"});
    ExpectError(Write("lie.vti", Binary(B64(U32(24) + bytes_.substr(0, 12)))),
                ErrorCode::kInvalidArgument, {"lie.vti", "truncated"});
    ExpectError(Write("asc.vti",
                      "<DataArray type=\"UInt8\" Name=\"s\" format=\"ascii\">1 2 3 4 5 "
                      "6 7 8 9 10 11 12 13 14 15 16 17 18 19 20</DataArray>"),
                ErrorCode::kInvalidArgument, {"asc.vti", "ascii", "24"});
    std::string big;
    for (int i = 0; i < 24; ++i) big += i == 5 ? "300 " : "1 ";
    ExpectError(Write("r.vti", "<DataArray type=\"UInt8\" Name=\"s\" format=\"ascii\">" + big +
                                   "</DataArray>"),
                ErrorCode::kInvalidArgument, {"r.vti", "ascii value 5", "300"});
}

TEST_F(VtiSmall, RefusesTruncatedAndMisplacedAppendedData) {
    const std::string tail_ok =
        "<AppendedData encoding=\"raw\">\n _" + U32(24) + bytes_ + "\n</AppendedData>\n";
    const Volume v = ReadVti(Write("ok.vti", AppendedArray(), tail_ok), {});
    EXPECT_EQ(std::string(v.data.begin(), v.data.end()), bytes_);
    const fs::path cut = dir_ / "cut.vti";
    {
        const std::string full = [&] {
            std::ifstream in(dir_ / "ok.vti", std::ios::binary);
            return std::string(std::istreambuf_iterator<char>(in), {});
        }();
        WriteRaw("cut.vti", full.substr(0, full.find(" _") + 2 + 4 + 10));
    }
    ExpectError(cut, ErrorCode::kInvalidArgument, {"cut.vti", "truncated"});
    ExpectError(Write("past.vti", AppendedArray(100000), tail_ok), ErrorCode::kInvalidArgument,
                {"past.vti", "offset 100000", "past the end"});
    ExpectError(Write("none.vti", AppendedArray()), ErrorCode::kInvalidArgument,
                {"none.vti", "no <AppendedData>"});
    ExpectError(Write("enc.vti", AppendedArray(),
                      "<AppendedData encoding=\"hex\">_" + U32(24) + bytes_ + "</AppendedData>"),
                ErrorCode::kInvalidArgument, {"enc.vti", "hex"});
    ExpectError(Write("mark.vti", AppendedArray(), "<AppendedData encoding=\"raw\">" + bytes_),
                ErrorCode::kInvalidArgument, {"mark.vti", "'_'"});
}

TEST_F(VtiSmall, RefusesUnknownTypesAndComponents) {
    const std::string data = B64(U32(24) + bytes_);
    ExpectError(Write("t.vti", Binary(data, "Int64")), ErrorCode::kInvalidArgument,
                {"t.vti", "Int64", "not supported"});
    ExpectError(Write("c.vti",
                      "<DataArray type=\"UInt8\" Name=\"s\" NumberOfComponents=\"3\" "
                      "format=\"binary\">" +
                          data + "</DataArray>"),
                ErrorCode::kInvalidArgument, {"c.vti", "NumberOfComponents = 3"});
    ExpectError(
        Write("f.vti", "<DataArray type=\"UInt8\" Name=\"s\" format=\"hex\">00</DataArray>"),
        ErrorCode::kInvalidArgument, {"f.vti", "format 'hex'"});
    ExpectError(Write("e.vti", Binary(data), "", " header_type=\"UInt16\""),
                ErrorCode::kInvalidArgument, {"e.vti", "header_type"});
}

TEST_F(VtiSmall, RefusesHugeAndNonPositiveExtents) {
    const std::string data = B64(U32(24) + bytes_);
    ExpectError(Write("huge.vti", Binary(data), "", "", "", "0 59999 0 59999 0 2999"),
                ErrorCode::kResourceExhausted, {"huge.vti", "voxels", "limit"});
    ExpectError(Write("neg.vti", Binary(data), "", "", "", "0 -5 0 2 0 1"),
                ErrorCode::kInvalidArgument, {"neg.vti", "dimension 0 is -4"});
    ExpectError(Write("far.vti", Binary(data), "", "", "", "0 3 0 2 0 99999999999999999"),
                ErrorCode::kInvalidArgument, {"far.vti", "WholeExtent"});
    ExpectError(Write("few.vti", Binary(data), "", "", "", "0 3 0 2"), ErrorCode::kInvalidArgument,
                {"few.vti", "WholeExtent has 4 values"});
}

TEST_F(VtiSmall, RefusesPiecesThatDoNotCoverTheWholeExtent) {
    const fs::path p = WriteRaw(
        "pc.vti",
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 3 0 2 0 1\"><Piece Extent=\"0 3 "
        "0 2 0 0\"><PointData><DataArray type=\"UInt8\" Name=\"a\" format=\"binary\">" +
            B64(U32(12) + bytes_.substr(0, 12)) +
            "</DataArray></PointData></Piece></ImageData></VTKFile>");
    ExpectError(p, ErrorCode::kInvalidArgument, {"pc.vti", "Piece", "WholeExtent"});
}

TEST_F(VtiSmall, RefusesBrokenXmlAndOtherFiles) {
    const std::string good = [&] {
        Write("g.vti", Binary(B64(U32(24) + bytes_)));
        std::ifstream in(dir_ / "g.vti", std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    }();
    ExpectError(WriteRaw("cut.vti", good.substr(0, good.size() / 2)), ErrorCode::kInvalidArgument,
                {"cut.vti", "XML"});
    ExpectError(WriteRaw("bin.vti", std::string("\x89PNG\r\n\x1a\n\0\0", 10)),
                ErrorCode::kInvalidArgument, {"bin.vti", "not XML"});
    ExpectError(WriteRaw("empty.vti", ""), ErrorCode::kInvalidArgument, {"empty.vti"});
    ExpectError(WriteRaw("poly.vti", "<VTKFile type=\"PolyData\"><PolyData/></VTKFile>"),
                ErrorCode::kInvalidArgument, {"poly.vti", "PolyData", "ImageData"});
    ExpectError(WriteRaw("mis.vti", "<VTKFile type=\"ImageData\"><ImageData></Piece></VTKFile>"),
                ErrorCode::kInvalidArgument, {"mis.vti", "</Piece>", "does not match"});
    ExpectError(WriteRaw("q.vti", "<VTKFile type=ImageData></VTKFile>"),
                ErrorCode::kInvalidArgument, {"q.vti", "not quoted"});
    ExpectError(WriteRaw("noimg.vti", "<VTKFile type=\"ImageData\"></VTKFile>"),
                ErrorCode::kInvalidArgument, {"noimg.vti", "<ImageData>"});
    std::string deep = "<VTKFile type=\"ImageData\">";
    for (int i = 0; i < 100; ++i) deep += "<a>";
    ExpectError(WriteRaw("deep.vti", deep), ErrorCode::kInvalidArgument, {"deep.vti", "deeper"});
    ExpectError(dir_ / "nothere.vti", ErrorCode::kNotFound, {"nothere.vti"});
}

}  // namespace
}  // namespace surlens
