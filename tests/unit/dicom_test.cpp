// DICOM series reader: real files from pydicom's test set (checked against pydicom as a second
// reader) and series built from a real volume (Colin27) by tests/fixtures/make_dicom_series.py,
// whose expectation files say what a correct reader must return.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/volume.h"
#include "tests/prerequisites.h"
#include "tests/test_util.h"

namespace surlens::io {
namespace {

namespace fs = std::filesystem;
using test::DataPath;
using test::ScratchDir;

constexpr const char* kPython = "/usr/bin/python3";

std::string Quote(const fs::path& p) { return "'" + p.string() + "'"; }

std::vector<std::uint8_t> ReadBytes(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(in), {});
}

// Runs the fixture script for `cases` into a fresh scratch folder.
::testing::AssertionResult Generate(const std::string& name, const std::vector<std::string>& cases,
                                    fs::path* out) {
    *out = ScratchDir("dicom_" + name);
    if (auto have = test::Have({test::kPython, test::kNumpy, test::kPydicom}); !have) return have;
    std::string cmd = std::string(kPython) + " " +
                      Quote(fs::path(SURLENS_SOURCE_DIR) / "tests/fixtures/make_dicom_series.py") +
                      " " + Quote(SURLENS_DATA_DIR) + " " + Quote(*out);
    for (const auto& c : cases) cmd += " " + c;
    const int rc = std::system(cmd.c_str());
    if (rc != 0) return ::testing::AssertionFailure() << "fixture script failed: " << cmd;
    return ::testing::AssertionSuccess();
}

// "key value ..." lines written by the fixture script.
struct Expectation {
    std::map<std::string, std::vector<std::string>> values;
    std::vector<std::string> warnings;
    std::map<int, Vec3d> positions;

    double Num(const std::string& key, std::size_t n = 0) const {
        return std::stod(values.at(key).at(n));
    }
    std::string Str(const std::string& key) const {
        const auto it = values.find(key);
        if (it == values.end()) return {};
        std::string s;
        for (const auto& part : it->second) s += (s.empty() ? "" : " ") + part;
        return s;
    }
};

Expectation LoadExpectation(const fs::path& path) {
    Expectation e;
    std::ifstream in(path);
    EXPECT_TRUE(in.good()) << path;
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream ss(line);
        std::string key;
        ss >> key;
        if (key == "warn") {
            std::string rest;
            std::getline(ss, rest);
            e.warnings.push_back(rest.substr(rest.find_first_not_of(' ')));
        } else if (key == "position") {
            int k = 0;
            Vec3d p{};
            ss >> k >> p[0] >> p[1] >> p[2];
            e.positions[k] = p;
        } else {
            std::string word;
            while (ss >> word) e.values[key].push_back(word);
        }
    }
    return e;
}

std::string Joined(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& w : v) s += "\n  " + w;
    return s;
}

bool HasWarning(const Volume& v, const std::string& part) {
    return std::any_of(v.warnings.begin(), v.warnings.end(),
                       [&](const std::string& w) { return w.find(part) != std::string::npos; });
}

// Nothing from the patient module may leak (the fixtures write PatientName Doe^Jane).
void ExpectNoPatientData(const Volume& v) {
    for (const char* secret : {"Doe", "Jane", "SURLENS-TEST-0001"}) {
        EXPECT_EQ(v.description.find(secret), std::string::npos) << v.description;
        for (const auto& w : v.warnings) EXPECT_EQ(w.find(secret), std::string::npos) << w;
    }
}

// Compares a loaded volume with OUT/NAME.txt and OUT/NAME.raw.
void ExpectMatches(const Volume& v, const fs::path& out, const std::string& name) {
    SCOPED_TRACE(name);
    const Expectation e = LoadExpectation(out / (name + ".txt"));
    for (int a = 0; a < 3; ++a) {
        EXPECT_EQ(v.dims[a], static_cast<std::int64_t>(e.Num("dims", a))) << "axis " << a;
        EXPECT_NEAR(v.spacing[a], e.Num("spacing", a), 1e-4) << "axis " << a;
        EXPECT_NEAR(v.origin[a], e.Num("origin", a), 1e-3) << "axis " << a;
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(v.axes[a][c], e.Num("axis" + std::to_string(a), c), 1e-4)
                << "axes[" << a << "][" << c << "]";
        }
    }
    EXPECT_EQ(ScalarTypeName(v.type), e.Str("type"));
    EXPECT_NEAR(v.slope, e.Num("slope"), 1e-9);
    EXPECT_NEAR(v.intercept, e.Num("intercept"), 1e-9);
    EXPECT_EQ(v.frames, static_cast<std::int64_t>(e.Num("frames")));
    EXPECT_EQ(v.modality, e.Str("modality"));
    if (!e.Str("description").empty()) {
        EXPECT_EQ(v.description, e.Str("description"));
    }
    for (const auto& w : e.warnings) {
        EXPECT_TRUE(HasWarning(v, w))
            << "no warning contains '" << w << "'; warnings:" << Joined(v.warnings);
    }
    for (const auto& [k, p] : e.positions) {
        const Vec3d got = v.IndexToLps(0, 0, k);
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(got[c], p[c], 2e-3) << "slice " << k << " coordinate " << c;
        }
    }
    const std::vector<std::uint8_t> raw = ReadBytes(out / (name + ".raw"));
    ASSERT_EQ(v.data.size(), raw.size());
    const auto mismatch = std::mismatch(v.data.begin(), v.data.end(), raw.begin());
    EXPECT_TRUE(mismatch.first == v.data.end())
        << "first differing byte at " << (mismatch.first - v.data.begin()) << " (voxel "
        << (mismatch.first - v.data.begin()) / static_cast<std::ptrdiff_t>(ScalarSize(v.type))
        << ")";
    ExpectNoPatientData(v);
    EXPECT_NO_THROW(v.Validate(name));
}

// Expects ReadDicomSeries(path) to fail with `code` and a message containing every part.
void ExpectError(const fs::path& path, ErrorCode code, const std::vector<std::string>& parts,
                 const ReadOptions& options = {}) {
    SCOPED_TRACE(path.string());
    try {
        ReadDicomSeries(path, options);
        ADD_FAILURE() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(ErrorCodeName(e.code()), std::string(ErrorCodeName(code))) << e.what();
        for (const auto& part : parts) {
            EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
                << "'" << part << "' not in: " << e.what();
        }
    }
}

// pydicom as the second reader: pixel_array and the geometry attributes of one file.
struct PyDicom {
    std::vector<std::int64_t> shape;
    std::string dtype;  // "i2", "u2", "u4", "u1"
    std::map<std::string, std::vector<double>> attrs;
    std::vector<std::uint8_t> data;
};

constexpr const char* kPydicomScript = R"PY(
import sys, warnings
warnings.simplefilter("ignore")
import numpy as np
import pydicom
ds = pydicom.dcmread(sys.argv[1])
a = ds.pixel_array
np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<")).tofile(sys.argv[2])
print("shape", *a.shape)
print("dtype", a.dtype.kind + str(a.dtype.itemsize))
for key in ["ImagePositionPatient", "ImageOrientationPatient", "PixelSpacing",
            "GridFrameOffsetVector", "RescaleSlope", "RescaleIntercept", "DoseGridScaling"]:
    v = ds.get(key)
    if v is None:
        continue
    if not isinstance(v, (list, pydicom.multival.MultiValue)):
        v = [v]
    print(key, *[repr(float(x)) for x in v])
)PY";

PyDicom ReadWithPydicom(const fs::path& file) {
    const fs::path dir = ScratchDir("dicom_pydicom_" + file.stem().string());
    // pydicom decodes compressed pixel data through Pillow.
    EXPECT_TRUE(test::Have({test::kPython, test::kNumpy, test::kPydicom, test::kPillow}));
    {
        std::ofstream script(dir / "read.py");
        script << kPydicomScript;
    }
    const std::string cmd = std::string(kPython) + " " + Quote(dir / "read.py") + " " +
                            Quote(file) + " " + Quote(dir / "pixels.raw") + " > " +
                            Quote(dir / "out.txt");
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    PyDicom ref;
    std::ifstream in(dir / "out.txt");
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream ss(line);
        std::string key;
        ss >> key;
        if (key == "shape") {
            std::int64_t n;
            while (ss >> n) ref.shape.push_back(n);
        } else if (key == "dtype") {
            ss >> ref.dtype;
        } else {
            double x;
            while (ss >> x) ref.attrs[key].push_back(x);
        }
    }
    ref.data = ReadBytes(dir / "pixels.raw");
    return ref;
}

const char* TypeOfNumpy(const std::string& dtype) {
    if (dtype == "i2") return "i16";
    if (dtype == "u2") return "u16";
    if (dtype == "u4") return "u32";
    if (dtype == "i4") return "i32";
    if (dtype == "u1") return "u8";
    return "?";
}

// Dims, type, voxels and geometry of `v` against pydicom's reading of `file`.
void ExpectMatchesPydicom(const Volume& v, const fs::path& file) {
    SCOPED_TRACE(file.filename().string());
    const PyDicom ref = ReadWithPydicom(file);
    ASSERT_FALSE(ref.shape.empty());
    const bool multi = ref.shape.size() == 3;
    EXPECT_EQ(v.dims[0], ref.shape.back());
    EXPECT_EQ(v.dims[1], ref.shape[ref.shape.size() - 2]);
    EXPECT_EQ(v.dims[2], multi ? ref.shape[0] : 1);
    EXPECT_EQ(ScalarTypeName(v.type), std::string(TypeOfNumpy(ref.dtype)));
    EXPECT_TRUE(v.data == ref.data) << "voxels differ from pydicom's pixel_array";
    const auto& a = ref.attrs;
    if (a.count("ImagePositionPatient")) {
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(v.origin[c], a.at("ImagePositionPatient")[c], 1e-6);
    }
    if (a.count("ImageOrientationPatient")) {
        const auto& iop = a.at("ImageOrientationPatient");
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(v.axes[0][c], iop[c], 1e-6);
            EXPECT_NEAR(v.axes[1][c], iop[3 + c], 1e-6);
        }
    }
    if (a.count("PixelSpacing")) {
        // PixelSpacing is (between rows, between columns): index i steps across columns.
        EXPECT_NEAR(v.spacing[0], a.at("PixelSpacing")[1], 1e-9);
        EXPECT_NEAR(v.spacing[1], a.at("PixelSpacing")[0], 1e-9);
    }
    double slope = 1, intercept = 0;
    if (a.count("RescaleSlope")) slope = a.at("RescaleSlope")[0];
    if (a.count("DoseGridScaling")) slope = a.at("DoseGridScaling")[0];
    if (a.count("RescaleIntercept")) intercept = a.at("RescaleIntercept")[0];
    EXPECT_DOUBLE_EQ(v.slope, slope);
    EXPECT_DOUBLE_EQ(v.intercept, intercept);
    if (multi && a.count("GridFrameOffsetVector") && a.count("ImagePositionPatient")) {
        // RT dose: frame k lies at IPP + offset[k] along the normal.
        const auto& off = a.at("GridFrameOffsetVector");
        const auto& ipp = a.at("ImagePositionPatient");
        for (std::int64_t k = 0; k < v.dims[2]; ++k) {
            const Vec3d p = v.IndexToLps(0, 0, static_cast<double>(k));
            for (int c = 0; c < 3; ++c) {
                EXPECT_NEAR(p[c], ipp[c] + v.axes[2][c] * (off[k] - off[0]), 1e-6);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Real files (pydicom's test data).

TEST(DicomFiles, CtSmallMatchesPydicom) {
    const Volume v = ReadDicomSeries(DataPath("pydicom/CT_small.dcm"), {});
    EXPECT_EQ(v.dims, (Dims3{128, 128, 1}));
    EXPECT_EQ(v.type, ScalarType::kI16);
    EXPECT_EQ(v.intercept, -1024.0);
    EXPECT_EQ(v.slope, 1.0);
    EXPECT_EQ(v.modality, "CT");
    EXPECT_EQ(v.spacing[2], 5.0);  // one slice: SpacingBetweenSlices
    EXPECT_EQ(v.description, "DICOM series (1 slice)");
    // CT_small's PatientName is CompressedSamples^CT1: it must appear nowhere.
    EXPECT_EQ(v.description.find("CompressedSamples"), std::string::npos);
    for (const auto& w : v.warnings) EXPECT_EQ(w.find("CompressedSamples"), std::string::npos);
    ExpectMatchesPydicom(v, DataPath("pydicom/CT_small.dcm"));
}

TEST(DicomFiles, MrSmallAndItsEncodingsAreIdentical) {
    const Volume ref = ReadDicomSeries(DataPath("pydicom/MR_small.dcm"), {});
    ExpectMatchesPydicom(ref, DataPath("pydicom/MR_small.dcm"));
    EXPECT_EQ(ref.dims, (Dims3{64, 64, 1}));
    EXPECT_EQ(ref.type, ScalarType::kI16);
    EXPECT_EQ(ref.modality, "MR");
    for (const char* name :
         {"MR_small_RLE.dcm", "MR_small_jpeg_ls_lossless.dcm", "MR_small_bigendian.dcm",
          "MR_small_implicit.dcm", "MR_small_expb.dcm", "MR_small_padded.dcm"}) {
        SCOPED_TRACE(name);
        const Volume v = ReadDicomSeries(DataPath(std::string("pydicom/") + name), {});
        EXPECT_EQ(v.dims, ref.dims);
        EXPECT_EQ(v.type, ref.type);
        EXPECT_TRUE(v.data == ref.data) << "voxels differ from MR_small.dcm";
        EXPECT_EQ(v.origin, ref.origin);
        EXPECT_EQ(v.axes, ref.axes);
        EXPECT_EQ(v.spacing, ref.spacing);
        EXPECT_EQ(v.slope, ref.slope);
        EXPECT_EQ(v.intercept, ref.intercept);
    }
    // pydicom decodes RLE itself: a second, independent check of DCMTK's RLE decoder.
    ExpectMatchesPydicom(ReadDicomSeries(DataPath("pydicom/MR_small_RLE.dcm"), {}),
                         DataPath("pydicom/MR_small_RLE.dcm"));
}

TEST(DicomFiles, LosslessJpegAndJpegLsRoundTrip) {
    // DCMTK's command-line encoders (package dcmtk) make lossless JPEG (process 14, selection
    // value 1 and others) and JPEG-LS versions of CT_small and MR_small, which pydicom's data
    // lacks; decoded, they must equal the uncompressed originals (themselves checked against
    // pydicom above).
    ASSERT_TRUE(test::Have({test::kDcmtkTools}));
    const fs::path dir = ScratchDir("dicom_lossless");
    for (const char* name : {"CT_small", "MR_small"}) {
        const fs::path src = DataPath(std::string("pydicom/") + name + ".dcm");
        const Volume ref = ReadDicomSeries(src, {});
        for (const std::string tool : {"dcmcjpeg +e1", "dcmcjpeg +el", "dcmcjpls"}) {
            SCOPED_TRACE(std::string(name) + " " + tool);
            const fs::path out =
                dir / (std::string(name) + "_" + tool.substr(tool.size() - 2) + ".dcm");
            const std::string cmd = "/usr/bin/" + tool + " " + Quote(src) + " " + Quote(out);
            ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
            const Volume v = ReadDicomSeries(out, {});
            EXPECT_EQ(v.dims, ref.dims);
            EXPECT_EQ(v.type, ref.type);
            EXPECT_TRUE(v.data == ref.data);
            EXPECT_EQ(v.origin, ref.origin);
            EXPECT_EQ(v.intercept, ref.intercept);
        }
    }
}

TEST(DicomFiles, LossyJpegDecodes) {
    const Volume a = ReadDicomSeries(DataPath("pydicom/JPGExtended.dcm"), {});
    const Volume b = ReadDicomSeries(DataPath("pydicom/JPEG-lossy.dcm"), {});
    EXPECT_EQ(a.dims, (Dims3{256, 1024, 1}));
    EXPECT_EQ(a.type, ScalarType::kU16);
    EXPECT_EQ(a.modality, "NM");
    EXPECT_NEAR(a.spacing[0], 2.26, 1e-9);
    EXPECT_TRUE(a.data == b.data);
    EXPECT_TRUE(HasWarning(a, "ImagePositionPatient"));  // NM without image plane attributes
    // JPEG2000.dcm is the same NM image compressed with JPEG 2000, which pydicom decodes with
    // Pillow: the two lossy decodings must agree closely.
    const PyDicom j2k = ReadWithPydicom(DataPath("pydicom/JPEG2000.dcm"));
    ASSERT_EQ(j2k.dtype, "i2");
    ASSERT_EQ(j2k.data.size(), a.data.size());
    const auto* x = reinterpret_cast<const std::uint16_t*>(a.data.data());
    const auto* y = reinterpret_cast<const std::int16_t*>(j2k.data.data());
    const std::size_t n = a.data.size() / 2;
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0, se = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const double u = x[i], w = y[i];
        sx += u;
        sy += w;
        sxx += u * u;
        syy += w * w;
        sxy += u * w;
        se += (u - w) * (u - w);
    }
    const double dn = static_cast<double>(n);
    const double corr =
        (sxy - sx * sy / dn) / std::sqrt((sxx - sx * sx / dn) * (syy - sy * sy / dn));
    EXPECT_GT(corr, 0.9);
    EXPECT_LT(std::sqrt(se / dn), 10.0);  // on values up to ~260
    const auto range = a.ValueRange();
    EXPECT_EQ(range[0], 0);
    EXPECT_GT(range[1], 200);
}

TEST(DicomFiles, Jpeg2000IsRefusedClearly) {
    for (const char* name : {"JPEG2000.dcm", "MR_small_jp2klossless.dcm", "693_J2KI.dcm"}) {
        ExpectError(DataPath(std::string("pydicom/") + name), ErrorCode::kInvalidArgument,
                    {name, "JPEG 2000", "does not decode"});
    }
}

TEST(DicomFiles, RtDoseMultiFrameMatchesPydicom) {
    Volume first;
    for (const char* name : {"rtdose.dcm", "rtdose_expb.dcm", "rtdose_rle.dcm"}) {
        SCOPED_TRACE(name);
        const fs::path file = DataPath(std::string("pydicom/") + name);
        const Volume v = ReadDicomSeries(file, {});
        EXPECT_EQ(v.dims, (Dims3{10, 10, 15}));
        EXPECT_EQ(v.type, ScalarType::kU32);
        EXPECT_EQ(v.modality, "RTDOSE");
        EXPECT_DOUBLE_EQ(v.slope, 1e-6);  // DoseGridScaling: stored values to Gy
        EXPECT_NEAR(v.spacing[2], 5.0, 1e-9);
        EXPECT_EQ(v.description, "DICOM series (15 slices)");
        ExpectMatchesPydicom(v, file);
        if (first.data.empty()) {
            first = v;
        } else {
            EXPECT_TRUE(v.data == first.data) << "differs from rtdose.dcm";
        }
    }
    EXPECT_NEAR(first.ValueRange()[1], 1.254, 1e-9);
}

TEST(DicomFiles, DeflatedTransferSyntaxMatchesPydicom) {
    const fs::path file = DataPath("pydicom/image_dfl.dcm");
    const Volume v = ReadDicomSeries(file, {});
    EXPECT_EQ(v.dims, (Dims3{512, 512, 1}));
    EXPECT_EQ(v.type, ScalarType::kU8);
    ExpectMatchesPydicom(v, file);
}

TEST(DicomFiles, ColourIsRefusedClearly) {
    for (const char* name : {"SC_rgb_rle_2frame.dcm", "ExplVR_BigEnd.dcm", "SC_rgb_jpeg_dcmtk.dcm",
                             "SC_ybr_full_422_uncompressed.dcm"}) {
        ExpectError(DataPath(std::string("pydicom/") + name), ErrorCode::kInvalidArgument,
                    {name, "colour", "not a scalar volume"});
    }
}

TEST(DicomFiles, NonImageObjectsAreRefused) {
    ExpectError(DataPath("pydicom/rtplan.dcm"), ErrorCode::kInvalidArgument,
                {"rtplan.dcm", "without image pixel data", "RTPLAN"});
    ExpectError(DataPath("pydicom/test-SR.dcm"), ErrorCode::kInvalidArgument,
                {"test-SR.dcm", "without image pixel data"});
    const fs::path dir = ScratchDir("dicom_nonimage");
    fs::copy_file(DataPath("pydicom/rtplan.dcm"), dir / "rtplan.dcm");
    fs::copy_file(DataPath("pydicom/test-SR.dcm"), dir / "test-SR.dcm");
    ExpectError(dir, ErrorCode::kNotFound,
                {"no DICOM images", "2 DICOM file(s) without image pixel data"});
}

TEST(DicomFiles, OneBitSegmentationIsRefused) {
    ExpectError(DataPath("pydicom/liver_1frame.dcm"), ErrorCode::kInvalidArgument,
                {"liver_1frame.dcm", "BitsAllocated 1"});
}

TEST(DicomFiles, TruncatedFileIsAnErrorAloneAndSkippedInAFolder) {
    ExpectError(DataPath("pydicom/MR_truncated.dcm"), ErrorCode::kInvalidArgument,
                {"MR_truncated.dcm", "truncated"});
    ExpectError(DataPath("pydicom/rtplan_truncated.dcm"), ErrorCode::kInvalidArgument,
                {"rtplan_truncated.dcm"});
    // In a folder the broken file is skipped with a warning naming it.
    const fs::path dir = ScratchDir("dicom_truncated_folder");
    fs::copy_file(DataPath("pydicom/MR_small.dcm"), dir / "MR_small.dcm");
    fs::copy_file(DataPath("pydicom/MR_truncated.dcm"), dir / "MR_truncated.dcm");
    const Volume v = ReadDicomSeries(dir, {});
    const Volume ref = ReadDicomSeries(DataPath("pydicom/MR_small.dcm"), {});
    EXPECT_TRUE(v.data == ref.data);
    EXPECT_TRUE(HasWarning(v, "skipped 1 unreadable DICOM file(s): MR_truncated.dcm"))
        << Joined(v.warnings);
}

TEST(DicomFiles, MissingPathsAndEmptyFolders) {
    ExpectError(ScratchDir("dicom_empty"), ErrorCode::kNotFound, {"no DICOM images"});
    ExpectError(ScratchDir("dicom_missing") / "nope", ErrorCode::kNotFound, {"nope"});
    const fs::path dir = ScratchDir("dicom_text_only");
    std::ofstream(dir / "notes.txt") << "no images here\n";
    ExpectError(dir, ErrorCode::kNotFound, {"no DICOM images", "1 non-DICOM file(s)"});
    ExpectError(dir / "notes.txt", ErrorCode::kInvalidArgument, {"notes.txt", "not a DICOM file"});
    std::ofstream(dir / "zero.dcm").close();
    ExpectError(dir / "zero.dcm", ErrorCode::kInvalidArgument, {"zero.dcm", "not a DICOM file"});
}

TEST(DicomFiles, ConcurrentReadsAgree) {
    // Decoder registration happens once; parallel reads of compressed files give equal volumes.
    const Volume jls = ReadDicomSeries(DataPath("pydicom/MR_small_jpeg_ls_lossless.dcm"), {});
    const Volume rle = ReadDicomSeries(DataPath("pydicom/rtdose_rle.dcm"), {});
    std::vector<int> bad(4, 0);
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
        threads.emplace_back([&, t] {
            for (int n = 0; n < 20; ++n) {
                const bool even = (t + n) % 2 == 0;
                const Volume v =
                    ReadDicomSeries(DataPath(even ? "pydicom/MR_small_jpeg_ls_lossless.dcm"
                                                  : "pydicom/rtdose_rle.dcm"),
                                    {});
                if (v.data != (even ? jls.data : rle.data)) ++bad[t];
            }
        });
    }
    for (auto& th : threads) th.join();
    for (int t = 0; t < 4; ++t) EXPECT_EQ(bad[t], 0) << "thread " << t;
}

// ---------------------------------------------------------------------------------------------
// Series built from Colin27 by the fixture script.

class DicomSeries : public ::testing::Test {
  protected:
    // Generates `cases` and reads OUT/CASE (the first case) with `options`.
    Volume Load(const std::string& name, const std::vector<std::string>& cases,
                const ReadOptions& options = {}) {
        EXPECT_TRUE(Generate(name, cases, &out_));
        return ReadDicomSeries(out_ / cases.front(), options);
    }
    fs::path out_;
};

TEST_F(DicomSeries, AxialMatchesSourceVolume) {
    const Volume v = Load("axial", {"axial"});
    ExpectMatches(v, out_, "axial");
    EXPECT_TRUE(v.warnings.empty()) << Joined(v.warnings);
    // Spacing comes from the positions (1.25 mm), not from SliceThickness (2.0 mm).
    EXPECT_NEAR(v.spacing[2], 1.25, 1e-6);
}

TEST_F(DicomSeries, SingleFileOfASeriesLoadsJustThatSlice) {
    EXPECT_TRUE(Generate("single", {"axial"}, &out_));
    const Volume v = ReadDicomSeries(out_ / "axial" / "slice_005.dcm", {});
    EXPECT_EQ(v.dims, (Dims3{96, 112, 1}));
    const Expectation e = LoadExpectation(out_ / "axial.txt");
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(v.origin[c], e.positions.at(5)[c], 1e-3);
    EXPECT_NEAR(v.spacing[2], 2.0, 1e-9);  // one slice: its SliceThickness
    const std::vector<std::uint8_t> raw = ReadBytes(out_ / "axial.raw");
    const std::size_t slice = v.data.size();
    ASSERT_EQ(raw.size(), 40 * slice);
    EXPECT_TRUE(std::equal(v.data.begin(), v.data.end(), raw.begin() + 5 * slice));
}

TEST_F(DicomSeries, SignedTwelveBitSamplesAreSignExtended) {
    ExpectMatches(Load("bits12", {"bits12"}), out_, "bits12");
}

TEST_F(DicomSeries, ObliqueOrientation) {
    const Volume v = Load("oblique", {"oblique"});
    ExpectMatches(v, out_, "oblique");
    EXPECT_TRUE(v.warnings.empty()) << Joined(v.warnings);
}

TEST_F(DicomSeries, ShuffledNamesAndInstanceNumbersSortByPosition) {
    ExpectMatches(Load("shuffled", {"shuffled"}), out_, "shuffled");
}

TEST_F(DicomSeries, LocalizersAreExcluded) {
    ExpectMatches(Load("localizer", {"localizer"}), out_, "localizer");
}

TEST_F(DicomSeries, TwoSeriesPickLargestOrByUid) {
    const Volume a = Load("two_series", {"two_series"});
    ExpectMatches(a, out_, "two_series");
    const Expectation eb = LoadExpectation(out_ / "two_series_B.txt");
    ReadOptions options;
    options.series_uid = eb.Str("uid");
    const Volume b = ReadDicomSeries(out_ / "two_series", options);
    ExpectMatches(b, out_, "two_series_B");
    options.series_uid = "1.2.3.4.5";
    ExpectError(out_ / "two_series", ErrorCode::kNotFound,
                {"no series 1.2.3.4.5", eb.Str("uid"), "SECOND SERIES"}, options);
}

TEST_F(DicomSeries, TwoSeriesAreListedForAChooser) {
    // Its own scratch folder: ctest runs TwoSeriesPickLargestOrByUid at the same time.
    Load("two_series_chooser", {"two_series"});
    const Expectation ea = LoadExpectation(out_ / "two_series.txt");
    const Expectation eb = LoadExpectation(out_ / "two_series_B.txt");
    const auto list = ListDicomSeries(out_ / "two_series");
    ASSERT_EQ(list.size(), 2u);
    EXPECT_EQ(list[0].uid, ea.Str("uid"));
    EXPECT_TRUE(list[0].preferred);
    EXPECT_EQ(list[0].description, "T1 AXIAL");
    EXPECT_EQ(list[0].modality, "MR");
    EXPECT_EQ(list[0].images, 40);
    EXPECT_EQ(list[0].dims, (Dims3{96, 112, 40}));
    EXPECT_EQ(list[1].uid, eb.Str("uid"));
    EXPECT_FALSE(list[1].preferred);
    EXPECT_EQ(list[1].description, "SECOND SERIES");
    EXPECT_EQ(list[1].images, 24);
    EXPECT_EQ(list[1].dims, (Dims3{64, 64, 24}));
    EXPECT_TRUE(list[1].loadable);
}

// pydicom's test files are one folder of many series, among them a multi-frame RT dose grid with
// more frames than any image series has slices: a reader opening the folder wants an image
// series, and the chooser lists every series.
TEST(DicomFiles, MixedFolderPrefersAnImageSeriesOverADoseGrid) {
    const fs::path folder = DataPath("pydicom");
    const auto list = ListDicomSeries(folder);
    ASSERT_GT(list.size(), 5u);
    ASSERT_TRUE(list[0].preferred);
    EXPECT_NE(list[0].modality, "RTDOSE");
    std::size_t preferred = 0, doses = 0;
    for (const auto& s : list) {
        preferred += s.preferred;
        doses += s.modality == "RTDOSE";
        if (!s.loadable) {
            EXPECT_FALSE(s.problem.empty()) << s.uid;
        }
    }
    EXPECT_EQ(preferred, 1u);
    EXPECT_GE(doses, 1u);
    const Volume v = ReadDicomSeries(folder, {});
    EXPECT_EQ(v.modality, list[0].modality);
    EXPECT_EQ(v.dims, list[0].dims);
    // The others are named in the warnings.
    EXPECT_TRUE(HasWarning(v, "skipped series")) << Joined(v.warnings);
}

TEST_F(DicomSeries, MissingSliceIsFilledAndWarned) {
    ExpectMatches(Load("missing", {"missing"}), out_, "missing");
}

// For previews of a series still arriving: the gap is a copy of its nearer neighbour (slice 16 is
// as near as 18; the lower wins), the geometry and every other slice as for a volume.
TEST_F(DicomSeries, MissingSliceFromItsNeighbourForPreviews) {
    // Its own scratch folder: MissingSliceIsFilledAndWarned writes "missing" at the same time.
    const Volume v = Load("missing_nearest", {"missing"});
    ReadOptions o;
    o.missing_slices_nearest = true;
    const Volume p = ReadDicomSeries(out_ / "missing", o);
    ASSERT_EQ(p.dims, v.dims);
    EXPECT_EQ(p.origin, v.origin);
    EXPECT_EQ(p.spacing, v.spacing);
    const std::size_t slice = static_cast<std::size_t>(v.dims[0] * v.dims[1]) * 2;  // u16
    for (std::int64_t k = 0; k < v.dims[2]; ++k) {
        const auto at = [&](const Volume& x, std::int64_t z) {
            return std::vector<std::uint8_t>(
                x.data.begin() + static_cast<std::ptrdiff_t>(slice * static_cast<std::size_t>(z)),
                x.data.begin() +
                    static_cast<std::ptrdiff_t>(slice * static_cast<std::size_t>(z + 1)));
        };
        if (k == 17) {
            EXPECT_EQ(at(p, 17), at(v, 16)) << "the gap is not its lower neighbour";
            EXPECT_NE(at(p, 17), at(v, 17));
        } else {
            EXPECT_EQ(at(p, k), at(v, k)) << "slice " << k;
        }
    }
    EXPECT_TRUE(HasWarning(p, "with the nearest slice received")) << Joined(p.warnings);
}

TEST_F(DicomSeries, UnevenSpacingIsWarned) {
    const Volume v = Load("uneven", {"uneven"});
    ExpectMatches(v, out_, "uneven");
    EXPECT_TRUE(HasWarning(v, "from 1.25 to 1.4 mm")) << Joined(v.warnings);
}

TEST_F(DicomSeries, GantryTiltFollowsTheSlicePositions) {
    ExpectMatches(Load("tilt", {"tilt"}), out_, "tilt");
}

TEST_F(DicomSeries, JunkFilesSubfoldersAndLinkLoops) {
    ExpectMatches(Load("junk", {"junk"}), out_, "junk");
}

TEST_F(DicomSeries, SignedCtWithIntercept) {
    const Volume v = Load("ct", {"ct"});
    ExpectMatches(v, out_, "ct");
    // Negative stored samples survive as such (i16), then rescale below -1024.
    double lowest = 0;
    for (std::uint64_t n = 0; n < v.VoxelCount(); ++n) lowest = std::min(lowest, v.StoredAt(n));
    EXPECT_EQ(lowest, -232);  // 8 * 21 - 400: the darkest voxel of the crop
    EXPECT_LT(v.ValueRange()[0], -1024);
}

TEST_F(DicomSeries, DifferingRescaleBecomesFloat) {
    ExpectMatches(Load("slopes", {"slopes"}), out_, "slopes");
}

TEST_F(DicomSeries, EnhancedMultiFrameWithFunctionalGroups) {
    const Volume v = Load("enhanced", {"enhanced"});
    ExpectMatches(v, out_, "enhanced");
    // The single file gives the same volume as its folder.
    const Volume f = ReadDicomSeries(out_ / "enhanced" / "enhanced.dcm", {});
    EXPECT_TRUE(f.data == v.data);
    EXPECT_EQ(f.origin, v.origin);
}

TEST_F(DicomSeries, LegacyMultiFrameStackedAtSpacingBetweenSlices) {
    ExpectMatches(Load("multiframe", {"multiframe"}), out_, "multiframe");
}

TEST_F(DicomSeries, FourDimensionalSeriesPicksFrame) {
    const Volume v0 = Load("temporal", {"temporal"});
    ExpectMatches(v0, out_, "temporal");
    ReadOptions options;
    options.frame = 1;
    const Volume v1 = ReadDicomSeries(out_ / "temporal", options);
    ExpectMatches(v1, out_, "temporal_1");
    EXPECT_EQ(v1.frame, 1);
    options.frame = 2;
    ExpectError(out_ / "temporal", ErrorCode::kInvalidArgument, {"frame 2", "2 frames"}, options);
}

TEST_F(DicomSeries, DuplicatePositionKeepsFirstByInstanceNumber) {
    ExpectMatches(Load("duplicate", {"duplicate"}), out_, "duplicate");
}

TEST_F(DicomSeries, FilesWithoutMetaHeader) {
    ExpectMatches(Load("no_meta", {"no_meta"}), out_, "no_meta");
}

TEST_F(DicomSeries, BigEndianAndRleSeries) {
    const Volume be = Load("be_rle", {"bigendian", "rle"});
    ExpectMatches(be, out_, "bigendian");
    ExpectMatches(ReadDicomSeries(out_ / "rle", {}), out_, "rle");
}

TEST_F(DicomSeries, TruncatedSliceInAFolderIsSkippedAndFilled) {
    ExpectMatches(Load("truncated", {"truncated"}), out_, "truncated");
    ExpectError(out_ / "truncated" / "slice_020.dcm", ErrorCode::kInvalidArgument,
                {"slice_020.dcm", "truncated"});
}

TEST_F(DicomSeries, ShortPixelDataIsAnError) {
    EXPECT_TRUE(Generate("short", {"short_pixels"}, &out_));
    ExpectError(out_ / "short_pixels" / "short.dcm", ErrorCode::kInvalidArgument,
                {"short.dcm", "pixel data is truncated", "1000 bytes", "need 21504"});
    ExpectError(out_ / "short_pixels", ErrorCode::kNotFound,
                {"no DICOM images", "short.dcm", "pixel data is truncated"});
}

TEST_F(DicomSeries, HugeHeadersAreRefusedBeforeAllocating) {
    EXPECT_TRUE(Generate("huge", {"huge"}, &out_));
    ExpectError(out_ / "huge" / "frames.dcm", ErrorCode::kResourceExhausted,
                {"frames.dcm", "65535"});
    ExpectError(out_ / "huge" / "one.dcm", ErrorCode::kInvalidArgument, {"one.dcm", "65535"});
    ExpectError(out_ / "huge" / "rle.dcm", ErrorCode::kInvalidArgument,
                {"rle.dcm", "compressed pixel data claim", "not believed"});
}

TEST_F(DicomSeries, CorruptCompressedDataIsCheckedBeforeDcmtkDecodesIt) {
    EXPECT_TRUE(Generate("corrupt", {"bad_rle", "deflate_claim"}, &out_));
    // DCMTK 3.6.7's RLE decoder follows segment offsets blindly (found by the fuzzer).
    ExpectError(out_ / "bad_rle" / "bad.dcm", ErrorCode::kInvalidArgument,
                {"bad.dcm", "invalid segment offset"});
    // A deflated data set is inflated by the reader, so DCMTK checks the 2.7 GB element claim
    // against the bytes present instead of allocating it (found by the fuzzer).
    ExpectError(out_ / "deflate_claim" / "claim.dcm", ErrorCode::kInvalidArgument,
                {"claim.dcm", "truncated"});
}

TEST_F(DicomSeries, ReadLimitsApply) {
    ReadOptions options;
    options.limits.max_voxels = 100000;
    EXPECT_TRUE(Generate("limits", {"axial"}, &out_));
    ExpectError(out_ / "axial", ErrorCode::kResourceExhausted, {"axial", "voxels"}, options);
}

TEST_F(DicomSeries, LargeSeriesLoadTime) {
    const Volume first = Load("large", {"large"});
    ExpectMatches(first, out_, "large");
    double best_ms = 1e30;
    for (int n = 0; n < 3; ++n) {
        const auto t0 = std::chrono::steady_clock::now();
        const Volume v = ReadDicomSeries(out_ / "large", {});
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        best_ms = std::min(best_ms, ms);
        EXPECT_EQ(v.dims, (Dims3{512, 512, 200}));
    }
    const double mb = static_cast<double>(first.ByteCount()) / (1 << 20);
    std::cout << "[ dicom ] 512x512x200 i16 series (200 files, " << mb << " MiB): best load "
              << best_ms << " ms (" << mb / (best_ms / 1000) << " MiB/s)\n";
    RecordProperty("load_ms", std::to_string(best_ms));
}

}  // namespace
}  // namespace surlens::io
