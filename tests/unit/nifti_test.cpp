// Tests of the NIfTI reader on the real mricron volumes, on files converted from them (NIfTI-2,
// .hdr/.img pairs, big-endian, every datatype, 4-D, oblique qform) and on malformed inputs.
//
// Expected values for the real files come from tests/fixtures/nifti_expect.py, run at test time
// with /usr/bin/python3 + numpy: an independent reading of the header and the voxels. A few are
// also hard-coded (ch2: 181x217x181 u8 1 mm, sform 1 0 0 -90 / 0 1 0 -125 / 0 0 1 -71, checked by
// hand with a struct.unpack one-liner on the gunzipped header).

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <zlib.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "renderer/volume.h"
#include "tests/prerequisites.h"
#include "tests/test_util.h"

namespace surlens::io {
namespace {

namespace fs = std::filesystem;
using test::DataPath;
using test::ScratchDir;
using Bytes = std::vector<std::uint8_t>;

// ---------------------------------------------------------------------------------------------
// File helpers.

Bytes ReadPlain(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

Bytes ReadGz(const fs::path& p) {
    gzFile gz = gzopen(p.c_str(), "rb");
    if (!gz) throw std::runtime_error("cannot open " + p.string());
    Bytes out;
    std::uint8_t buf[1 << 16];
    for (;;) {
        const int got = gzread(gz, buf, sizeof(buf));
        if (got < 0) throw std::runtime_error("gzread failed on " + p.string());
        if (got == 0) break;
        out.insert(out.end(), buf, buf + got);
    }
    gzclose(gz);
    return out;
}

void WriteFile(const fs::path& p, const Bytes& bytes, bool gzip) {
    if (gzip) {
        gzFile gz = gzopen(p.c_str(), "wb1");
        ASSERT_NE(gz, nullptr);
        std::size_t done = 0;
        while (done < bytes.size()) {
            const auto n =
                static_cast<unsigned>(std::min<std::size_t>(bytes.size() - done, 1 << 24));
            ASSERT_EQ(gzwrite(gz, bytes.data() + done, n), static_cast<int>(n));
            done += n;
        }
        ASSERT_EQ(gzclose(gz), Z_OK);
        return;
    }
    std::ofstream out(p, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
    ASSERT_TRUE(out.good());
}

// ---------------------------------------------------------------------------------------------
// A small NIfTI writer: the header fields are set by hand, at the offsets of nifti1.h / nifti2.h.

struct Spec {
    int version = 1;  // 1 or 2
    bool big_endian = false;
    bool pair = false;     // .hdr/.img
    bool gzip = false;     // .nii.gz, or .hdr.gz + .img.gz
    bool analyze = false;  // empty magic (Analyze 7.5)
    std::string magic;     // written instead of the right magic when not empty
    std::array<std::int64_t, 8> dim{3, 1, 1, 1, 1, 1, 1, 1};
    std::array<double, 8> pixdim{1, 1, 1, 1, 1, 1, 1, 1};
    int datatype = 2;
    int bitpix = 8;
    double vox_offset = -1;  // -1: right after the header (352 / 544; 0 in a pair)
    double slope = 1;
    double inter = 0;
    int xyzt_units = 2 | 8;  // mm, s
    int intent = 0;
    int qform_code = 0;
    int sform_code = 0;
    std::array<double, 3> quat{};
    std::array<double, 3> qoff{};
    std::array<std::array<double, 4>, 3> srow{};
    std::string descrip;
    std::int32_t sizeof_hdr = 0;  // 0: the right one
};

class HeaderBuffer {
  public:
    HeaderBuffer(std::size_t n, bool big_endian)
        : bytes(n, 0), swap_(big_endian == HostIsLittleEndian()) {}
    template <typename T>
    void Put(std::size_t off, T v) {
        std::uint8_t b[sizeof(T)];
        std::memcpy(b, &v, sizeof(T));
        if (swap_) std::reverse(b, b + sizeof(T));
        std::memcpy(bytes.data() + off, b, sizeof(T));
    }
    void PutText(std::size_t off, const std::string& s, std::size_t max) {
        std::memcpy(bytes.data() + off, s.data(), std::min(s.size(), max));
    }
    Bytes bytes;

  private:
    bool swap_;
};

Bytes HeaderBytes(const Spec& s) {
    if (s.version == 1) {
        HeaderBuffer h(348, s.big_endian);
        h.Put<std::int32_t>(0, s.sizeof_hdr ? s.sizeof_hdr : 348);
        for (int n = 0; n < 8; ++n) {
            h.Put<std::int16_t>(40 + 2 * n, static_cast<std::int16_t>(s.dim[n]));
            h.Put<float>(76 + 4 * n, static_cast<float>(s.pixdim[n]));
        }
        h.Put<std::int16_t>(68, static_cast<std::int16_t>(s.intent));
        h.Put<std::int16_t>(70, static_cast<std::int16_t>(s.datatype));
        h.Put<std::int16_t>(72, static_cast<std::int16_t>(s.bitpix));
        const double off = s.vox_offset >= 0 || std::isnan(s.vox_offset) ? s.vox_offset
                           : s.pair                                      ? 0.0
                                                                         : 352.0;
        h.Put<float>(108, static_cast<float>(off));
        h.Put<float>(112, static_cast<float>(s.slope));
        h.Put<float>(116, static_cast<float>(s.inter));
        h.bytes[123] = static_cast<std::uint8_t>(s.xyzt_units);
        h.PutText(148, s.descrip, 80);
        if (!s.analyze) {
            h.Put<std::int16_t>(252, static_cast<std::int16_t>(s.qform_code));
            h.Put<std::int16_t>(254, static_cast<std::int16_t>(s.sform_code));
            for (int n = 0; n < 3; ++n) {
                h.Put<float>(256 + 4 * n, static_cast<float>(s.quat[n]));
                h.Put<float>(268 + 4 * n, static_cast<float>(s.qoff[n]));
            }
            for (int r = 0; r < 3; ++r) {
                for (int c = 0; c < 4; ++c) {
                    h.Put<float>(280 + 16 * r + 4 * c, static_cast<float>(s.srow[r][c]));
                }
            }
            const std::string magic = !s.magic.empty() ? s.magic
                                      : s.pair         ? std::string("ni1\0", 4)
                                                       : std::string("n+1\0", 4);
            h.PutText(344, magic, 4);
        }
        return h.bytes;
    }
    HeaderBuffer h(540, s.big_endian);
    h.Put<std::int32_t>(0, s.sizeof_hdr ? s.sizeof_hdr : 540);
    const std::string magic = !s.magic.empty() ? s.magic
                              : s.pair         ? std::string("ni2\0\r\n\x1a\n", 8)
                                               : std::string("n+2\0\r\n\x1a\n", 8);
    h.PutText(4, magic, 8);
    h.Put<std::int16_t>(12, static_cast<std::int16_t>(s.datatype));
    h.Put<std::int16_t>(14, static_cast<std::int16_t>(s.bitpix));
    for (int n = 0; n < 8; ++n) {
        h.Put<std::int64_t>(16 + 8 * n, s.dim[n]);
        h.Put<double>(104 + 8 * n, s.pixdim[n]);
    }
    const double off = s.vox_offset >= 0 ? s.vox_offset : s.pair ? 0.0 : 544.0;
    h.Put<std::int64_t>(168, static_cast<std::int64_t>(off));
    h.Put<double>(176, s.slope);
    h.Put<double>(184, s.inter);
    h.PutText(240, s.descrip, 80);
    h.Put<std::int32_t>(344, s.qform_code);
    h.Put<std::int32_t>(348, s.sform_code);
    for (int n = 0; n < 3; ++n) {
        h.Put<double>(352 + 8 * n, s.quat[n]);
        h.Put<double>(376 + 8 * n, s.qoff[n]);
    }
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) h.Put<double>(400 + 32 * r + 8 * c, s.srow[r][c]);
    }
    h.Put<std::int32_t>(500, s.xyzt_units);
    h.Put<std::int32_t>(504, s.intent);
    return h.bytes;
}

// Writes `voxels` (host byte order, elements of `elem` bytes) as a NIfTI file or pair named
// `stem`; returns the path of the header (.nii / .hdr, with .gz when gzipped).
fs::path WriteNifti(const fs::path& dir, const std::string& stem, const Spec& s,
                    const Bytes& voxels, std::size_t elem) {
    Bytes data = voxels;
    if (s.big_endian == HostIsLittleEndian())
        SwapBytesInPlace(data.data(), data.size() / elem, elem);
    const Bytes header = HeaderBytes(s);
    const std::string gz = s.gzip ? ".gz" : "";
    if (!s.pair) {
        Bytes file = header;
        const std::size_t offset =
            s.vox_offset >= 0 ? static_cast<std::size_t>(s.vox_offset) : header.size() + 4;
        file.resize(std::max(offset, file.size()), 0);
        file.insert(file.end(), data.begin(), data.end());
        const fs::path p = dir / (stem + ".nii" + gz);
        WriteFile(p, file, s.gzip);
        return p;
    }
    Bytes image(s.vox_offset > 0 ? static_cast<std::size_t>(s.vox_offset) : 0, 0);
    image.insert(image.end(), data.begin(), data.end());
    const fs::path hdr = dir / (stem + ".hdr" + gz);
    WriteFile(hdr, header, s.gzip);
    WriteFile(dir / (stem + ".img" + gz), image, s.gzip);
    return hdr;
}

// ---------------------------------------------------------------------------------------------
// The real ch2 volume, read independently of the reader (gunzip, vox_offset from the header).

constexpr std::int64_t kNx = 181, kNy = 217, kNz = 181;

struct Ch2 {
    Bytes voxels;  // u8, i fastest
    Volume vol;    // as ReadNifti returns it
};

const Ch2& Ch2Data() {
    static const Ch2 ch2 = [] {
        Ch2 c;
        const Bytes file = ReadGz(DataPath("mricron/ch2.nii.gz"));
        float vox_offset = 0;
        std::memcpy(&vox_offset, file.data() + 108, 4);
        const auto begin = file.begin() + static_cast<std::ptrdiff_t>(vox_offset);
        c.voxels.assign(begin, begin + kNx * kNy * kNz);
        c.vol = ReadNifti(DataPath("mricron/ch2.nii.gz"), ReadOptions{});
        return c;
    }();
    return ch2;
}

// The header of ch2.nii.gz, as its bytes say (verified with python's struct.unpack).
Spec Ch2Spec() {
    Spec s;
    s.dim = {3, kNx, kNy, kNz, 1, 1, 1, 1};
    s.pixdim = {1, 1, 1, 1, 0, 0, 0, 0};
    s.sform_code = 4;
    s.srow = {{{1, 0, 0, -90}, {0, 1, 0, -125}, {0, 0, 1, -71}}};
    s.descrip = "spm - algebra";
    return s;
}

// A real sub-block of ch2: 80 x 100 x 60 voxels from (40, 50, 40), to keep converted files small.
constexpr std::int64_t kCx = 80, kCy = 100, kCz = 60, kC0 = 40, kC1 = 50, kC2 = 40;

Bytes Ch2Crop() {
    const Bytes& v = Ch2Data().voxels;
    Bytes out;
    out.reserve(kCx * kCy * kCz);
    for (std::int64_t k = 0; k < kCz; ++k) {
        for (std::int64_t j = 0; j < kCy; ++j) {
            for (std::int64_t i = 0; i < kCx; ++i) {
                out.push_back(
                    v[static_cast<std::size_t>((i + kC0) + kNx * ((j + kC1) + kNy * (k + kC2)))]);
            }
        }
    }
    return out;
}

Spec CropSpec() {
    Spec s = Ch2Spec();
    s.dim = {3, kCx, kCy, kCz, 1, 1, 1, 1};
    for (auto& row : s.srow) row[3] += row[0] * kC0 + row[1] * kC1 + row[2] * kC2;
    return s;
}

template <typename T>
Bytes ToBytes(const std::vector<T>& values) {
    Bytes out(values.size() * sizeof(T));
    std::memcpy(out.data(), values.data(), out.size());
    return out;
}

void ExpectSameGeometry(const Volume& a, const Volume& b, double tol = 1e-9) {
    EXPECT_EQ(a.dims, b.dims);
    for (int n = 0; n < 3; ++n) {
        EXPECT_NEAR(a.spacing[n], b.spacing[n], tol) << "spacing " << n;
        EXPECT_NEAR(a.origin[n], b.origin[n], tol) << "origin " << n;
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.axes[n][c], b.axes[n][c], tol) << "axis " << n;
    }
}

// The geometry a crop of ch2 must have: ch2's, with the origin at ch2's voxel (40, 50, 40).
void ExpectCropGeometry(const Volume& v, double tol = 1e-9) {
    const Volume& ref = Ch2Data().vol;
    EXPECT_EQ(v.dims, (Dims3{kCx, kCy, kCz}));
    const Vec3d o = ref.IndexToLps(kC0, kC1, kC2);
    for (int n = 0; n < 3; ++n) {
        EXPECT_NEAR(v.spacing[n], ref.spacing[n], tol);
        EXPECT_NEAR(v.origin[n], o[n], tol);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(v.axes[n][c], ref.axes[n][c], tol);
    }
}

bool Contains(const std::string& s, const std::string& needle) {
    return s.find(needle) != std::string::npos;
}

bool AnyWarningContains(const Volume& v, const std::string& needle) {
    for (const auto& w : v.warnings) {
        if (Contains(w, needle)) return true;
    }
    return false;
}

// ReadNifti must throw `code` with a message naming `file_name` and holding `needle`.
void ExpectFails(const fs::path& p, const ReadOptions& options, ErrorCode code,
                 const std::string& needle, std::string file_name = "") {
    if (file_name.empty()) file_name = p.filename().string();
    try {
        ReadNifti(p, options);
        ADD_FAILURE() << p << ": read without error; expected \"" << needle << "\"";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), code) << e.what();
        EXPECT_TRUE(Contains(e.what(), needle)) << e.what() << "\n  expected: " << needle;
        EXPECT_TRUE(Contains(e.what(), file_name))
            << e.what() << "\n  expected name: " << file_name;
    }
}

// ---------------------------------------------------------------------------------------------
// Must not allocate what a header claims. First in the file so that the process' peak RSS is
// still low when it runs (gtest runs tests in order of definition).

long PeakRssKiB() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_maxrss;
}

TEST(NiftiLimits, HugeClaimsFailFastWithoutAllocating) {
    const fs::path dir = ScratchDir("nifti_huge");
    const long rss_before = PeakRssKiB();
    const auto t0 = std::chrono::steady_clock::now();

    // 21544^3 = 1.0e13 voxels: refused by the limits, before anything is read.
    Spec s;
    s.dim = {3, 21544, 21544, 21544, 1, 1, 1, 1};
    const Bytes some(4096, 7);
    ExpectFails(WriteNifti(dir, "e13", s, some, 1), ReadOptions{}, ErrorCode::kResourceExhausted,
                "over the limit");
    s.gzip = true;
    ExpectFails(WriteNifti(dir, "e13gz", s, some, 1), ReadOptions{}, ErrorCode::kResourceExhausted,
                "over the limit");

    // 2000^3 u8 = 8 GB fits the default limits, but the file holds 4 KiB: truncated, and the
    // reader must not have allocated 8 GB on the way.
    s.dim = {3, 2000, 2000, 2000, 1, 1, 1, 1};
    s.gzip = false;
    ExpectFails(WriteNifti(dir, "g8", s, some, 1), ReadOptions{}, ErrorCode::kInvalidArgument,
                "truncated");
    s.gzip = true;
    ExpectFails(WriteNifti(dir, "g8gz", s, some, 1), ReadOptions{}, ErrorCode::kInvalidArgument,
                "truncated");

    // Tight limits refuse the real ch2 (7.1 M voxels).
    ReadOptions tight;
    tight.limits.max_voxels = 1u << 20;
    tight.limits.max_bytes = 1u << 20;
    ExpectFails(DataPath("mricron/ch2.nii.gz"), tight, ErrorCode::kResourceExhausted,
                "over the limit of 1048576");
    tight.limits.max_dim = 128;
    ExpectFails(DataPath("mricron/ch2.nii.gz"), tight, ErrorCode::kInvalidArgument,
                "over the limit of 128 voxels per axis");

    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(seconds, 2.0);
    // A zero-filled 8 GB buffer would raise the peak RSS by 8 GB; the reader grows its buffer in
    // 64 MiB chunks only as data arrives.
    EXPECT_LT(PeakRssKiB() - rss_before, 512L * 1024) << "peak RSS grew too much";
}

// ---------------------------------------------------------------------------------------------
// Real files, against what python + numpy read from them.

std::map<std::string, std::vector<std::string>> PythonFacts(const fs::path& file) {
    if (auto have = test::Have({test::kPython, test::kNumpy}); !have) {
        throw std::runtime_error(have.message());
    }
    const std::string cmd = "/usr/bin/python3 '" SURLENS_SOURCE_DIR
                            "/tests/fixtures/nifti_expect.py' '" +
                            file.string() + "'";
    std::FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) throw std::runtime_error("cannot run " + cmd);
    std::string text;
    char buf[4096];
    while (std::size_t got = std::fread(buf, 1, sizeof(buf), pipe)) text.append(buf, got);
    const int rc = pclose(pipe);
    if (rc != 0) throw std::runtime_error(cmd + " failed with status " + std::to_string(rc));
    std::map<std::string, std::vector<std::string>> facts;
    std::istringstream lines(text);
    std::string line;
    while (std::getline(lines, line)) {
        std::istringstream words(line);
        std::string key;
        words >> key;
        if (key == "descrip") {
            facts[key] = {line.size() > 8 ? line.substr(8) : ""};
            continue;
        }
        std::string w;
        while (words >> w) facts[key].push_back(w);
    }
    return facts;
}

ScalarType TypeOfCode(int code) {
    switch (code) {
        case 2:
            return ScalarType::kU8;
        case 4:
            return ScalarType::kI16;
        case 8:
            return ScalarType::kI32;
        case 16:
            return ScalarType::kF32;
        case 64:
            return ScalarType::kF64;
        case 256:
            return ScalarType::kI8;
        case 512:
            return ScalarType::kU16;
        case 768:
            return ScalarType::kU32;
    }
    throw std::runtime_error("unexpected datatype " + std::to_string(code));
}

class RealNifti : public ::testing::TestWithParam<const char*> {};

TEST_P(RealNifti, MatchesIndependentReading) {
    const std::string name = GetParam();
    const fs::path path = DataPath("mricron/" + name);
    auto facts = PythonFacts(path);
    const auto num = [&](const std::string& key, std::size_t i) {
        return std::stod(facts.at(key).at(i));
    };
    const Volume v = ReadNifti(path, ReadOptions{});

    EXPECT_EQ(v.dims, (Dims3{std::stoll(facts.at("dims").at(0)), std::stoll(facts.at("dims").at(1)),
                             std::stoll(facts.at("dims").at(2))}));
    EXPECT_EQ(v.frames, std::stoll(facts.at("frames").at(0)));
    EXPECT_EQ(v.frame, 0);
    const int datatype = std::stoi(facts.at("datatype").at(0));
    EXPECT_EQ(v.type, TypeOfCode(datatype));
    for (int n = 0; n < 3; ++n) {
        EXPECT_NEAR(v.spacing[n], num("spacing", n), 1e-6) << "spacing " << n;
        EXPECT_NEAR(v.origin[n], num("origin", n), 1e-5) << "origin " << n;
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(v.axes[n][c], num("axis" + std::to_string(n), c), 1e-6) << "axis " << n;
        }
    }
    const auto range = v.ValueRange();
    EXPECT_NEAR(range[0], num("range", 0), 1e-4 * std::max(1.0, std::abs(num("range", 0))));
    EXPECT_NEAR(range[1], num("range", 1), 1e-4 * std::max(1.0, std::abs(num("range", 1))));
    double sum = 0;
    for (std::uint64_t n = 0; n < v.VoxelCount(); ++n) sum += v.StoredAt(n);
    EXPECT_NEAR(sum, num("checksum", 0), 1e-9 * std::abs(num("checksum", 0)) + 1e-6);

    const std::string descrip = facts.at("descrip").at(0);
    EXPECT_EQ(v.description, "NIfTI-1 " + name + (descrip.empty() ? "" : " (" + descrip + ")"));

    const bool table =
        fs::exists(DataPath("mricron/" + name.substr(0, name.size() - 3) + ".lut")) ||
        fs::exists(DataPath("mricron/" + name.substr(0, name.size() - 3) + ".txt"));
    const bool integer = datatype != 16 && datatype != 64;
    EXPECT_EQ(v.is_label_map, std::stoi(facts.at("intent").at(0)) == 1002 || (integer && table));

    const bool disagree = num("form_disagreement", 0) > 0.1;
    EXPECT_EQ(AnyWarningContains(v, "disagree"), disagree);
    if (!disagree) {
        EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
    }
}

INSTANTIATE_TEST_SUITE_P(Mricron, RealNifti,
                         ::testing::Values("ch2.nii.gz", "ch2better.nii.gz", "ch2bet.nii.gz",
                                           "aal.nii.gz", "brodmann.nii.gz", "AICHAmc.nii.gz",
                                           "HarvardOxford-cort-maxprob-thr0-1mm.nii.gz",
                                           "JHU-WhiteMatter-labels-1mm.nii.gz",
                                           "JHU-WhiteMatter-labels-2mm.nii.gz",
                                           "inia19-NeuroMaps.nii.gz", "inia19-t1-brain.nii.gz",
                                           "jhu189.nii.gz", "natbrainlab.nii.gz"),
                         [](const ::testing::TestParamInfo<const char*>& param) {
                             std::string n = param.param;
                             n = n.substr(0, n.find('.'));
                             for (char& c : n) {
                                 if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                             }
                             return n;
                         });

TEST(NiftiReal, Ch2HandChecked) {
    const Ch2& c = Ch2Data();
    const Volume& v = c.vol;
    EXPECT_EQ(v.dims, (Dims3{181, 217, 181}));
    EXPECT_EQ(v.type, ScalarType::kU8);
    EXPECT_EQ(v.spacing, (Vec3d{1, 1, 1}));
    // sform: RAS origin (-90, -125, -71), axes +x, +y, +z; in LPS:
    EXPECT_EQ(v.origin, (Vec3d{90, 125, -71}));
    EXPECT_EQ(v.axes[0], (Vec3d{-1, 0, 0}));
    EXPECT_EQ(v.axes[1], (Vec3d{0, -1, 0}));
    EXPECT_EQ(v.axes[2], (Vec3d{0, 0, 1}));
    // Voxel (90, 125, 71) is the MNI origin (the anterior commissure).
    EXPECT_EQ(v.IndexToLps(90, 125, 71), (Vec3d{0, 0, 0}));
    EXPECT_EQ(v.slope, 1.0);
    EXPECT_EQ(v.intercept, 0.0);
    EXPECT_FALSE(v.is_label_map);
    EXPECT_EQ(v.description, "NIfTI-1 ch2.nii.gz (spm - algebra)");
    EXPECT_EQ(v.data, c.voxels);
    EXPECT_TRUE(v.warnings.empty());
}

TEST(NiftiReal, AalIsALabelMap) {
    const Volume v = ReadNifti(DataPath("mricron/aal.nii.gz"), ReadOptions{});
    EXPECT_TRUE(v.is_label_map);
    EXPECT_EQ(v.description, "NIfTI-1 aal.nii.gz");
    ExpectSameGeometry(v, Ch2Data().vol);  // aal lies on Colin27's grid
    EXPECT_EQ(v.ValueRange(), (std::array<double, 2>{0, 116}));
}

// ---------------------------------------------------------------------------------------------
// Conversions of the real ch2: same voxels, same geometry.

TEST(NiftiConvert, Nifti2SingleFile) {
    const fs::path dir = ScratchDir("nifti_v2");
    const Ch2& c = Ch2Data();
    for (bool gzip : {false, true}) {
        Spec s = Ch2Spec();
        s.version = 2;
        s.gzip = gzip;
        const Volume v = ReadNifti(WriteNifti(dir, gzip ? "ch2v2gz" : "ch2v2", s, c.voxels, 1), {});
        EXPECT_EQ(v.data, c.voxels);
        ExpectSameGeometry(v, c.vol);
        EXPECT_EQ(v.type, ScalarType::kU8);
        EXPECT_EQ(v.description, std::string("NIfTI-2 ") + (gzip ? "ch2v2gz.nii.gz" : "ch2v2.nii") +
                                     " (spm - algebra)");
        EXPECT_TRUE(v.warnings.empty());
    }
}

TEST(NiftiConvert, HeaderImagePairs) {
    const fs::path dir = ScratchDir("nifti_pair");
    const Ch2& c = Ch2Data();
    for (int version : {1, 2}) {
        for (bool gzip : {false, true}) {
            Spec s = Ch2Spec();
            s.version = version;
            s.pair = true;
            s.gzip = gzip;
            const std::string stem = "pair" + std::to_string(version) + (gzip ? "gz" : "");
            const fs::path hdr = WriteNifti(dir, stem, s, c.voxels, 1);
            const fs::path img = dir / (stem + (gzip ? ".img.gz" : ".img"));
            for (const fs::path& p : {hdr, img}) {
                SCOPED_TRACE(p.filename().string());
                const Volume v = ReadNifti(p, {});
                EXPECT_EQ(v.data, c.voxels);
                ExpectSameGeometry(v, c.vol);
                EXPECT_TRUE(Contains(v.description, "NIfTI-" + std::to_string(version) + " " +
                                                        p.filename().string()));
            }
        }
    }
    // A plain header beside a gzipped image, and a vox_offset inside the .img.
    Spec s = Ch2Spec();
    s.pair = true;
    s.vox_offset = 1024;
    const fs::path hdr = WriteNifti(dir, "mixed", s, c.voxels, 1);
    fs::rename(dir / "mixed.img", dir / "mixed.tmp");
    WriteFile(dir / "mixed.img.gz", ReadPlain(dir / "mixed.tmp"), true);
    fs::remove(dir / "mixed.tmp");
    const Volume v = ReadNifti(hdr, {});
    EXPECT_EQ(v.data, c.voxels);
}

TEST(NiftiConvert, BigEndian) {
    const fs::path dir = ScratchDir("nifti_be");
    const Ch2& c = Ch2Data();
    std::vector<std::int16_t> values(c.voxels.size());
    for (std::size_t n = 0; n < values.size(); ++n) {
        values[n] = static_cast<std::int16_t>(c.voxels[n] * 100 - 12000);
    }
    for (int version : {1, 2}) {
        for (bool gzip : {false, true}) {
            Spec s = Ch2Spec();
            s.version = version;
            s.big_endian = true;
            s.gzip = gzip;
            s.datatype = 4;
            s.bitpix = 16;
            s.slope = 0.01;
            s.inter = 120;
            const std::string stem = "be" + std::to_string(version) + (gzip ? "gz" : "");
            const Volume v = ReadNifti(WriteNifti(dir, stem, s, ToBytes(values), 2), {});
            ASSERT_EQ(v.type, ScalarType::kI16);
            ASSERT_EQ(v.VoxelCount(), values.size());
            EXPECT_EQ(std::memcmp(v.data.data(), values.data(), v.data.size()), 0);
            ExpectSameGeometry(v, c.vol, 1e-6);
            EXPECT_NEAR(v.slope, 0.01, 1e-8);
            EXPECT_NEAR(v.intercept, 120, 1e-9);
            // value * 0.01 + 120 recovers the original u8 values.
            EXPECT_NEAR(v.ValueAt(90, 125, 71), c.voxels[90 + kNx * (125 + kNy * 71)], 1e-4);
            const auto range = v.ValueRange();
            EXPECT_NEAR(range[0], 0, 1e-4);
            EXPECT_NEAR(range[1], 254, 1e-4);
        }
    }
}

struct TypeCase {
    int code;
    ScalarType type;
    std::function<Bytes(const Bytes&)> convert;
    std::function<double(std::uint8_t)> expect;
};

template <typename T>
std::function<Bytes(const Bytes&)> Converter(std::function<T(std::uint8_t)> f) {
    return [f](const Bytes& u8) {
        std::vector<T> out(u8.size());
        for (std::size_t n = 0; n < u8.size(); ++n) out[n] = f(u8[n]);
        return ToBytes(out);
    };
}

TEST(NiftiConvert, EveryDatatype) {
    const fs::path dir = ScratchDir("nifti_types");
    const Bytes crop = Ch2Crop();
    const std::vector<TypeCase> cases = {
        {2, ScalarType::kU8, Converter<std::uint8_t>([](std::uint8_t v) { return v; }),
         [](std::uint8_t v) { return double(v); }},
        {256, ScalarType::kI8,
         Converter<std::int8_t>([](std::uint8_t v) { return static_cast<std::int8_t>(v - 128); }),
         [](std::uint8_t v) { return double(v) - 128; }},
        {512, ScalarType::kU16, Converter<std::uint16_t>([](std::uint8_t v) {
             return static_cast<std::uint16_t>(v * 257);
         }),
         [](std::uint8_t v) { return double(v) * 257; }},
        {4, ScalarType::kI16, Converter<std::int16_t>([](std::uint8_t v) {
             return static_cast<std::int16_t>(v * 100 - 12000);
         }),
         [](std::uint8_t v) { return double(v) * 100 - 12000; }},
        {768, ScalarType::kU32,
         Converter<std::uint32_t>([](std::uint8_t v) { return std::uint32_t{v} * 16000000u + 7u; }),
         [](std::uint8_t v) { return double(v) * 16000000 + 7; }},
        {8, ScalarType::kI32, Converter<std::int32_t>([](std::uint8_t v) {
             return std::int32_t{v} * 8000000 - 1000000000;
         }),
         [](std::uint8_t v) { return double(v) * 8000000 - 1000000000; }},
        {16, ScalarType::kF32,
         Converter<float>([](std::uint8_t v) { return static_cast<float>(v) * 0.5f + 0.25f; }),
         [](std::uint8_t v) { return double(static_cast<float>(v) * 0.5f + 0.25f); }},
        {64, ScalarType::kF64,
         Converter<double>([](std::uint8_t v) { return double(v) / 3.0 + 1e-3; }),
         [](std::uint8_t v) { return double(v) / 3.0 + 1e-3; }},
    };
    for (const TypeCase& tc : cases) {
        for (bool big : {false, true}) {
            for (int version : {1, 2}) {
                std::string stem = std::to_string(tc.code);
                stem += big ? "be" : "le";
                stem += std::to_string(version);
                SCOPED_TRACE(stem);
                Spec s = CropSpec();
                s.version = version;
                s.big_endian = big;
                s.datatype = tc.code;
                s.bitpix = static_cast<int>(8 * ScalarSize(tc.type));
                const Volume v =
                    ReadNifti(WriteNifti(dir, stem, s, tc.convert(crop), ScalarSize(tc.type)), {});
                ASSERT_EQ(v.type, tc.type);
                ASSERT_EQ(v.data.size(), crop.size() * ScalarSize(tc.type));
                std::size_t wrong = 0;
                for (std::size_t n = 0; n < crop.size(); ++n) {
                    if (v.StoredAt(n) != tc.expect(crop[n])) ++wrong;
                }
                EXPECT_EQ(wrong, 0u);
                ExpectCropGeometry(v);
                EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
                EXPECT_FALSE(v.is_label_map);
            }
        }
    }
}

TEST(NiftiConvert, RefusedDatatypesNameTheirCode) {
    const fs::path dir = ScratchDir("nifti_badtypes");
    const Bytes crop = Ch2Crop();
    const std::vector<std::pair<int, std::string>> refused = {
        {128, "datatype 128 (RGB24) is not supported"},
        {32, "datatype 32 (complex64) is not supported"},
        {1024, "datatype 1024 (int64) is not supported; 64-bit integers"},
        {1280, "datatype 1280 (uint64)"},
        {2304, "datatype 2304 (RGBA32)"},
        {1, "datatype 1 (binary"},
        {999, "datatype 999 is not a NIfTI datatype code"},
        {0, "datatype 0 is not a NIfTI datatype code"},
    };
    for (const auto& [code, message] : refused) {
        Spec s = CropSpec();
        s.datatype = code;
        ExpectFails(WriteNifti(dir, "dt" + std::to_string(code), s, crop, 1), {},
                    ErrorCode::kInvalidArgument, message);
    }
}

TEST(NiftiConvert, BitpixMismatchWarns) {
    const fs::path dir = ScratchDir("nifti_bitpix");
    Spec s = CropSpec();
    s.bitpix = 16;
    const Volume v = ReadNifti(WriteNifti(dir, "bp", s, Ch2Crop(), 1), {});
    EXPECT_EQ(v.data, Ch2Crop());
    EXPECT_TRUE(AnyWarningContains(v, "bitpix is 16"));
}

// ---------------------------------------------------------------------------------------------
// 4-D files and frame selection.

TEST(NiftiFrames, SelectsEachFrame) {
    const fs::path dir = ScratchDir("nifti_4d");
    const Bytes crop = Ch2Crop();
    constexpr int kFrames = 3;
    std::vector<std::int16_t> all;
    for (int f = 0; f < kFrames; ++f) {
        for (std::uint8_t v : crop) all.push_back(static_cast<std::int16_t>(v + 1000 * f - 500));
    }
    for (int version : {1, 2}) {
        for (bool gzip : {false, true}) {
            for (bool big : {false, true}) {
                Spec s = CropSpec();
                s.version = version;
                s.gzip = gzip;
                s.big_endian = big;
                s.datatype = 4;
                s.bitpix = 16;
                s.dim = {4, kCx, kCy, kCz, kFrames, 1, 1, 1};
                s.pixdim[4] = 2.5;
                const std::string stem =
                    "f" + std::to_string(version) + (gzip ? "gz" : "") + (big ? "be" : "le");
                SCOPED_TRACE(stem);
                const fs::path p = WriteNifti(dir, stem, s, ToBytes(all), 2);
                for (int f = 0; f < kFrames; ++f) {
                    ReadOptions o;
                    o.frame = f;
                    const Volume v = ReadNifti(p, o);
                    EXPECT_EQ(v.frames, kFrames);
                    EXPECT_EQ(v.frame, f);
                    ASSERT_EQ(v.data.size(), crop.size() * 2);
                    EXPECT_EQ(
                        std::memcmp(v.data.data(), all.data() + crop.size() * f, v.data.size()), 0)
                        << "frame " << f;
                    ExpectCropGeometry(v);
                }
                ReadOptions o;
                o.frame = kFrames;
                ExpectFails(p, o, ErrorCode::kInvalidArgument,
                            "frame 3 was requested but the file holds 3 frames");
                o.frame = -1;
                ExpectFails(p, o, ErrorCode::kInvalidArgument, "frame -1 was requested");
            }
        }
    }
}

TEST(NiftiFrames, HigherDimensions) {
    const fs::path dir = ScratchDir("nifti_5d");
    const Bytes crop = Ch2Crop();
    Spec s = CropSpec();
    s.dim = {5, kCx, kCy, kCz, 1, 1, 1, 1};
    const Volume v = ReadNifti(WriteNifti(dir, "five", s, crop, 1), {});  // dim[5] = 1: fine
    EXPECT_EQ(v.data, crop);
    EXPECT_EQ(v.frames, 1);
    s.dim = {5, kCx, kCy, kCz, 1, 2, 1, 1};
    Bytes twice = crop;
    twice.insert(twice.end(), crop.begin(), crop.end());
    ExpectFails(WriteNifti(dir, "five2", s, twice, 1), {}, ErrorCode::kInvalidArgument,
                "dim[5] is 2; volumes with more than four dimensions are not supported");
    s.dim = {7, kCx, kCy, kCz, 1, 1, 1, 3};
    ExpectFails(WriteNifti(dir, "seven", s, twice, 1), {}, ErrorCode::kInvalidArgument,
                "dim[7] is 3");
    // dim[0] < 3: the trailing dims are ignored, whatever they hold.
    s.dim = {2, kCx, kCy, 0, -4, 9, 9, 9};
    const Bytes slice(crop.begin(), crop.begin() + kCx * kCy);
    const Volume flat = ReadNifti(WriteNifti(dir, "two", s, slice, 1), {});
    EXPECT_EQ(flat.dims, (Dims3{kCx, kCy, 1}));
    EXPECT_EQ(flat.data, slice);
}

// ---------------------------------------------------------------------------------------------
// Geometry.

// Rotation by `degrees` about the unit axis `k` (Rodrigues), independent of the quaternion code.
std::array<Vec3d, 3> RotationRows(Vec3d k, double degrees) {
    const double n = std::sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2]);
    for (double& x : k) x /= n;
    const double t = degrees * 3.14159265358979323846 / 180.0;
    const double c = std::cos(t), s = std::sin(t), C = 1 - c;
    return {Vec3d{c + k[0] * k[0] * C, k[0] * k[1] * C - k[2] * s, k[0] * k[2] * C + k[1] * s},
            Vec3d{k[1] * k[0] * C + k[2] * s, c + k[1] * k[1] * C, k[1] * k[2] * C - k[0] * s},
            Vec3d{k[2] * k[0] * C - k[1] * s, k[2] * k[1] * C + k[0] * s, c + k[2] * k[2] * C}};
}

TEST(NiftiGeometry, ObliqueQformOnly) {
    const fs::path dir = ScratchDir("nifti_qform");
    const Bytes crop = Ch2Crop();
    const Vec3d k{1, 2, 3};
    const double degrees = 30;
    const auto R = RotationRows(k, degrees);
    const double kn = std::sqrt(14.0);
    const double half = degrees * 3.14159265358979323846 / 360.0;
    for (int version : {1, 2}) {
        for (double qfac : {1.0, -1.0}) {
            Spec s = CropSpec();
            s.version = version;
            s.sform_code = 0;
            s.qform_code = 1;
            s.quat = {std::sin(half) * k[0] / kn, std::sin(half) * k[1] / kn,
                      std::sin(half) * k[2] / kn};
            s.qoff = {10, -20, 30};
            s.pixdim = {qfac, 0.9, 1.1, 1.3, 0, 0, 0, 0};
            SCOPED_TRACE(version * 10 + static_cast<int>(qfac));
            const Volume v = ReadNifti(
                WriteNifti(dir, "q" + std::to_string(version) + (qfac < 0 ? "m" : "p"), s, crop, 1),
                {});
            const double tol = version == 1 ? 2e-6 : 1e-12;
            EXPECT_EQ(v.data, crop);
            EXPECT_NEAR(v.spacing[0], 0.9, tol);
            EXPECT_NEAR(v.spacing[1], 1.1, tol);
            EXPECT_NEAR(v.spacing[2], 1.3, tol);
            EXPECT_NEAR(v.origin[0], -10, tol);
            EXPECT_NEAR(v.origin[1], 20, tol);
            EXPECT_NEAR(v.origin[2], 30, tol);
            for (int a = 0; a < 3; ++a) {
                const double f = a == 2 ? qfac : 1.0;
                // RAS column a of R (third one times qfac), with x and y negated for LPS.
                EXPECT_NEAR(v.axes[a][0], -R[0][a] * f, tol) << "axis " << a;
                EXPECT_NEAR(v.axes[a][1], -R[1][a] * f, tol) << "axis " << a;
                EXPECT_NEAR(v.axes[a][2], R[2][a] * f, tol) << "axis " << a;
            }
            // The far corner, by the NIfTI formula (RAS = R * diag(pixdim) * [i j qfac*k] + q).
            const double ijk[3] = {kCx - 1.0, kCy - 1.0, kCz - 1.0};
            const double pix[3] = {0.9, 1.1, 1.3};
            Vec3d ras{10, -20, 30};
            for (int r = 0; r < 3; ++r) {
                for (int a = 0; a < 3; ++a)
                    ras[r] += R[r][a] * pix[a] * ijk[a] * (a == 2 ? qfac : 1);
            }
            const Vec3d lps = v.IndexToLps(ijk[0], ijk[1], ijk[2]);
            EXPECT_NEAR(lps[0], -ras[0], 1e-4);
            EXPECT_NEAR(lps[1], -ras[1], 1e-4);
            EXPECT_NEAR(lps[2], ras[2], 1e-4);
            EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
        }
    }
}

TEST(NiftiGeometry, QuaternionLongerThanOneIsNormalised) {
    const fs::path dir = ScratchDir("nifti_quat");
    Spec s = CropSpec();
    s.version = 2;
    s.sform_code = 0;
    s.qform_code = 2;
    s.quat = {1e300, 0, 0};  // (b, c, d) normalised to (1, 0, 0): 180 degrees about x
    const Volume v = ReadNifti(WriteNifti(dir, "long", s, Ch2Crop(), 1), {});
    EXPECT_TRUE(AnyWarningContains(v, "quaternion"));
    // RAS axes (1, 0, 0), (0, -1, 0), (0, 0, -1); in LPS:
    EXPECT_EQ(v.axes[0], (Vec3d{-1, 0, 0}));
    EXPECT_EQ(v.axes[1], (Vec3d{0, 1, 0}));
    EXPECT_EQ(v.axes[2], (Vec3d{0, 0, -1}));
    // A quaternion that is not finite: the qform is ignored.
    s.quat = {std::nan(""), 0, 0};
    const Volume w = ReadNifti(WriteNifti(dir, "nan", s, Ch2Crop(), 1), {});
    EXPECT_TRUE(AnyWarningContains(w, "the qform (code 2) holds a value that is not finite"));
    EXPECT_EQ(w.axes[2], (Vec3d{0, 0, 1}));
}

TEST(NiftiGeometry, SformWinsAndDisagreementWarns) {
    const fs::path dir = ScratchDir("nifti_forms");
    const Bytes crop = Ch2Crop();
    // qform equal to ch2's sform: no warning.
    Spec s = CropSpec();
    s.qform_code = 1;
    s.qoff = {s.srow[0][3], s.srow[1][3], s.srow[2][3]};
    Volume v = ReadNifti(WriteNifti(dir, "agree", s, crop, 1), {});
    ExpectCropGeometry(v);
    EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
    // qform shifted by 5 mm: the sform is used, with a warning.
    s.qoff[2] += 5;
    v = ReadNifti(WriteNifti(dir, "disagree", s, crop, 1), {});
    ExpectCropGeometry(v);
    ASSERT_TRUE(AnyWarningContains(v, "the sform and the qform disagree by up to 5 mm"))
        << (v.warnings.empty() ? "" : v.warnings.front());
    // An unusable sform: the qform is used, with a warning.
    s.srow = {};
    v = ReadNifti(WriteNifti(dir, "zerosform", s, crop, 1), {});
    EXPECT_TRUE(AnyWarningContains(v, "the sform (code 4) has a zero column; it was ignored"));
    EXPECT_NEAR(v.origin[2], CropSpec().srow[2][3] + 5, 1e-5);
    // NaN in the sform, no qform: pixdim only.
    s = CropSpec();
    s.srow[1][1] = std::nan("");
    v = ReadNifti(WriteNifti(dir, "nansform", s, crop, 1), {});
    EXPECT_TRUE(AnyWarningContains(v, "not finite"));
    EXPECT_EQ(v.origin, (Vec3d{0, 0, 0}));
}

TEST(NiftiGeometry, ShearedSformWarns) {
    const fs::path dir = ScratchDir("nifti_shear");
    Spec s = CropSpec();
    s.srow[0][1] = 0.25;  // j moves 0.25 mm right per voxel as well as 1 mm anterior
    const Volume v = ReadNifti(WriteNifti(dir, "shear", s, Ch2Crop(), 1), {});
    EXPECT_TRUE(AnyWarningContains(v, "not orthogonal"));
    EXPECT_NEAR(v.spacing[1], std::sqrt(1.0625), 1e-9);
    // Voxel (0, 8, 0): RAS offset (2, 8, 0) from the origin, so LPS (-2, -8, 0).
    const Vec3d p = v.IndexToLps(0, 8, 0);
    EXPECT_NEAR(p[0] - v.origin[0], -2, 1e-9);
    EXPECT_NEAR(p[1] - v.origin[1], -8, 1e-9);
    EXPECT_NEAR(p[2] - v.origin[2], 0, 1e-9);
}

TEST(NiftiGeometry, PixdimOnlyAndZeroPixdim) {
    const fs::path dir = ScratchDir("nifti_pixdim");
    Spec s = CropSpec();
    s.sform_code = 0;
    s.pixdim = {0, 2, 0, -4, 0, 0, 0, 0};
    const Volume v = ReadNifti(WriteNifti(dir, "pix", s, Ch2Crop(), 1), {});
    EXPECT_EQ(v.spacing, (Vec3d{2, 1, 4}));
    EXPECT_EQ(v.origin, (Vec3d{0, 0, 0}));
    EXPECT_EQ(v.axes[0], (Vec3d{-1, 0, 0}));
    EXPECT_EQ(v.axes[1], (Vec3d{0, -1, 0}));
    EXPECT_EQ(v.axes[2], (Vec3d{0, 0, 1}));
    EXPECT_TRUE(AnyWarningContains(v, "pixdim[2] is 0; using 1 instead"));
    EXPECT_TRUE(AnyWarningContains(v, "pixdim[3] is negative"));
    EXPECT_TRUE(AnyWarningContains(v, "neither sform nor qform"));
}

TEST(NiftiGeometry, SpatialUnits) {
    const fs::path dir = ScratchDir("nifti_units");
    Spec s = CropSpec();
    for (auto& row : s.srow) {
        for (double& x : row) x *= 0.001;  // metres
    }
    s.xyzt_units = 1 | 8;
    const Volume v = ReadNifti(WriteNifti(dir, "metres", s, Ch2Crop(), 1), {});
    ExpectCropGeometry(v, 1e-4);
}

TEST(NiftiGeometry, Analyze75Pair) {
    const fs::path dir = ScratchDir("nifti_analyze");
    Spec s = CropSpec();
    s.analyze = true;
    s.pair = true;
    s.pixdim = {0, 1.5, 1.5, 2, 0, 0, 0, 0};
    const fs::path hdr = WriteNifti(dir, "old", s, Ch2Crop(), 1);
    const Volume v = ReadNifti(hdr, {});
    EXPECT_EQ(v.data, Ch2Crop());
    EXPECT_EQ(v.description, "Analyze 7.5 old.hdr (spm - algebra)");
    EXPECT_EQ(v.spacing, (Vec3d{1.5, 1.5, 2}));
    EXPECT_EQ(v.axes[0], (Vec3d{-1, 0, 0}));
    EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
    // The same empty magic in a single .nii is refused.
    s.pair = false;
    ExpectFails(WriteNifti(dir, "old", s, Ch2Crop(), 1), {}, ErrorCode::kInvalidArgument,
                "bad magic");
}

// ---------------------------------------------------------------------------------------------
// Values, labels, description.

TEST(NiftiValues, SlopeAndIntercept) {
    const fs::path dir = ScratchDir("nifti_slope");
    const Bytes crop = Ch2Crop();
    struct Case {
        double slope, inter, want_slope, want_inter;
        bool warn;
    };
    for (const Case& c :
         {Case{2, -5, 2, -5, false}, Case{0, 7, 1, 0, false}, Case{std::nan(""), 7, 1, 0, false},
          Case{INFINITY, 7, 1, 0, false}, Case{2, std::nan(""), 2, 0, true}}) {
        Spec s = CropSpec();
        s.slope = c.slope;
        s.inter = c.inter;
        const Volume v = ReadNifti(WriteNifti(dir, "s", s, crop, 1), {});
        EXPECT_EQ(v.slope, c.want_slope);
        EXPECT_EQ(v.intercept, c.want_inter);
        EXPECT_EQ(AnyWarningContains(v, "scl_inter"), c.warn);
        EXPECT_EQ(v.ValueAt(3, 4, 5), crop[3 + kCx * (4 + kCy * 5)] * c.want_slope + c.want_inter);
    }
}

TEST(NiftiValues, LabelMapHeuristic) {
    const fs::path dir = ScratchDir("nifti_labels");
    const Bytes crop = Ch2Crop();
    Spec s = CropSpec();
    s.gzip = true;
    EXPECT_FALSE(ReadNifti(WriteNifti(dir, "plain", s, crop, 1), {}).is_label_map);
    const fs::path lab = WriteNifti(dir, "lab", s, crop, 1);
    WriteFile(dir / "lab.nii.lut", Bytes(768, 1), false);
    EXPECT_TRUE(ReadNifti(lab, {}).is_label_map);
    const fs::path txt = WriteNifti(dir, "txt", s, crop, 1);
    WriteFile(dir / "txt.nii.txt", Bytes{'1', ' ', 'a', '\n'}, false);
    EXPECT_TRUE(ReadNifti(txt, {}).is_label_map);
    // Float data is never a label map by the table heuristic.
    Spec f = s;
    f.datatype = 16;
    f.bitpix = 32;
    std::vector<float> values(crop.begin(), crop.end());
    const fs::path flt = WriteNifti(dir, "flt", f, ToBytes(values), 4);
    WriteFile(dir / "flt.nii.lut", Bytes(768, 1), false);
    EXPECT_FALSE(ReadNifti(flt, {}).is_label_map);
    // intent_code NIFTI_INTENT_LABEL, no table.
    s.intent = 1002;
    EXPECT_TRUE(ReadNifti(WriteNifti(dir, "intent", s, crop, 1), {}).is_label_map);
}

TEST(NiftiValues, DescriptionIsCleaned) {
    const fs::path dir = ScratchDir("nifti_descrip");
    Spec s = CropSpec();
    s.descrip = "  Colin\t27 \xc3\xa9\xff  ";
    EXPECT_EQ(ReadNifti(WriteNifti(dir, "d", s, Ch2Crop(), 1), {}).description,
              "NIfTI-1 d.nii (Colin 27 \xc3\xa9?)");
    s.descrip = std::string(80, 'x');  // no terminating NUL
    EXPECT_EQ(ReadNifti(WriteNifti(dir, "d", s, Ch2Crop(), 1), {}).description,
              "NIfTI-1 d.nii (" + std::string(80, 'x') + ")");
    s.descrip = "   ";
    EXPECT_EQ(ReadNifti(WriteNifti(dir, "d", s, Ch2Crop(), 1), {}).description, "NIfTI-1 d.nii");
}

// ---------------------------------------------------------------------------------------------
// Malformed inputs.

TEST(NiftiMalformed, TruncatedHeader) {
    const fs::path dir = ScratchDir("nifti_trunc_hdr");
    const Bytes file = ReadGz(DataPath("mricron/ch2.nii.gz"));
    const Bytes head(file.begin(), file.begin() + 200);
    WriteFile(dir / "h.nii", head, false);
    ExpectFails(dir / "h.nii", {}, ErrorCode::kInvalidArgument, "truncated (header)");
    WriteFile(dir / "h.nii.gz", head, true);
    ExpectFails(dir / "h.nii.gz", {}, ErrorCode::kInvalidArgument, "truncated (header)");
    WriteFile(dir / "tiny.nii", Bytes{0x5c, 0x01}, false);
    ExpectFails(dir / "tiny.nii", {}, ErrorCode::kInvalidArgument, "truncated (header)");
    WriteFile(dir / "empty.nii", Bytes{}, false);
    ExpectFails(dir / "empty.nii", {}, ErrorCode::kInvalidArgument, "truncated (header)");
}

TEST(NiftiMalformed, TruncatedData) {
    const fs::path dir = ScratchDir("nifti_trunc_data");
    const Bytes file = ReadGz(DataPath("mricron/ch2.nii.gz"));
    const Bytes half(file.begin(), file.begin() + static_cast<std::ptrdiff_t>(file.size() / 2));
    WriteFile(dir / "half.nii", half, false);
    ExpectFails(dir / "half.nii", {}, ErrorCode::kInvalidArgument,
                "truncated: it holds " + std::to_string(half.size() - 352) +
                    " bytes of voxel data where the header needs 7109137");
    WriteFile(dir / "half.nii.gz", half, true);
    ExpectFails(dir / "half.nii.gz", {}, ErrorCode::kInvalidArgument, "truncated");
    // A truncated .img of a pair.
    Spec s = CropSpec();
    s.pair = true;
    const fs::path hdr = WriteNifti(dir, "p", s, Bytes(1000, 3), 1);
    ExpectFails(hdr, {}, ErrorCode::kInvalidArgument, "truncated", "p.img");
}

TEST(NiftiMalformed, BadDims) {
    const fs::path dir = ScratchDir("nifti_dims");
    const Bytes crop = Ch2Crop();
    Spec s = CropSpec();
    s.dim[2] = -5;
    ExpectFails(WriteNifti(dir, "neg", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "dim[2] is -5; every dimension must be at least 1");
    s = CropSpec();
    s.dim[3] = 0;
    ExpectFails(WriteNifti(dir, "zero", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "dim[3] is 0");
    for (std::int64_t d0 : {0, 8, -1}) {
        s = CropSpec();
        s.dim[0] = d0;
        ExpectFails(WriteNifti(dir, "d0", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                    "dim[0] is " + std::to_string(d0) + "; it must be 1 to 7");
    }
    s = CropSpec();
    s.version = 2;
    s.dim = {3, 70000, 2, 2, 1, 1, 1, 1};
    ExpectFails(WriteNifti(dir, "wide", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "dimension 0 is 70000, over the limit of 65536");
    s.dim = {4, 10, 10, 10, 1ll << 40, 1, 1, 1};
    ExpectFails(WriteNifti(dir, "long", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "frames, over the limit");
    s.dim = {3, 1ll << 62, 1ll << 62, 4, 1, 1, 1, 1};
    ReadOptions big;
    big.limits.max_dim = std::numeric_limits<std::int64_t>::max();
    ExpectFails(WriteNifti(dir, "overflow", s, crop, 1), big, ErrorCode::kResourceExhausted,
                "over the limit");
}

TEST(NiftiMalformed, BadMagicAndHeaderSize) {
    const fs::path dir = ScratchDir("nifti_magic");
    const Bytes crop = Ch2Crop();
    Spec s = CropSpec();
    s.magic = std::string("n+3\0", 4);
    ExpectFails(WriteNifti(dir, "m1", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "bad magic: a NIfTI-1 header must end in \"n+1\"");
    s.version = 2;
    s.magic = std::string("nx2\0\r\n\x1a\n", 8);
    ExpectFails(WriteNifti(dir, "m2", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "bad magic: a NIfTI-2 header");
    s.magic = std::string("n+2\0\n\n\x1a\n", 8);
    ExpectFails(WriteNifti(dir, "m3", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "NIfTI-2 signature is damaged");
    s = CropSpec();
    s.sizeof_hdr = 1234;
    ExpectFails(WriteNifti(dir, "size", s, crop, 1), {}, ErrorCode::kInvalidArgument,
                "not a NIfTI file: the header size field is 1234");
    // A PNG named .nii.
    WriteFile(dir / "png.nii", Bytes{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'}, false);
    ExpectFails(dir / "png.nii", {}, ErrorCode::kInvalidArgument, "not a NIfTI file");
}

TEST(NiftiMalformed, VoxOffset) {
    const fs::path dir = ScratchDir("nifti_offset");
    const Bytes crop = Ch2Crop();
    Spec s = CropSpec();
    s.vox_offset = 352;
    const fs::path good = WriteNifti(dir, "good", s, crop, 1);
    EXPECT_EQ(ReadNifti(good, {}).data, crop);
    // Past the end of an uncompressed file: the bytes are there, but the offset points beyond.
    Bytes file = ReadPlain(good);
    const float far = 1e6f;
    std::memcpy(file.data() + 108, &far, 4);
    WriteFile(dir / "far.nii", file, false);
    ExpectFails(dir / "far.nii", {}, ErrorCode::kInvalidArgument,
                "vox_offset 1000000 points past the end of the file");
    WriteFile(dir / "far.nii.gz", file, true);
    ExpectFails(dir / "far.nii.gz", {}, ErrorCode::kInvalidArgument,
                "truncated (header extensions)");
    for (double bad : {100.0, -352.0, 3e9, static_cast<double>(NAN)}) {
        const float f = static_cast<float>(bad);
        std::memcpy(file.data() + 108, &f, 4);
        WriteFile(dir / "bad.nii", file, false);
        ExpectFails(dir / "bad.nii", {}, ErrorCode::kInvalidArgument, "is out of range");
    }
    // vox_offset 0 in a single file (old writers): the voxels follow the header and its flag.
    const float zero = 0;
    std::memcpy(file.data() + 108, &zero, 4);
    WriteFile(dir / "zero.nii", file, false);
    const Volume z = ReadNifti(dir / "zero.nii", {});
    EXPECT_EQ(z.data, crop);
    EXPECT_TRUE(AnyWarningContains(z, "vox_offset is 0"));
    // A fractional vox_offset is truncated, with a warning.
    const float frac = 352.5f;
    std::memcpy(file.data() + 108, &frac, 4);
    WriteFile(dir / "frac.nii", file, false);
    const Volume fr = ReadNifti(dir / "frac.nii", {});
    EXPECT_EQ(fr.data, crop);
    EXPECT_TRUE(AnyWarningContains(fr, "vox_offset 352.5 is not a whole number; 352 was used"));
    // vox_offset inside the extension area is fine (352 + a 16-byte extension).
    s.vox_offset = 368;
    EXPECT_EQ(ReadNifti(WriteNifti(dir, "ext", s, crop, 1), {}).data, crop);
}

TEST(NiftiMalformed, CorruptGzip) {
    const fs::path dir = ScratchDir("nifti_gzip");
    Bytes gz = ReadPlain(DataPath("mricron/ch2.nii.gz"));
    // Garbage in the middle of the deflate stream.
    Bytes mid = gz;
    for (std::size_t n = 0; n < 256; ++n) mid[gz.size() / 2 + n] ^= 0x5A;
    WriteFile(dir / "mid.nii.gz", mid, false);
    ExpectFails(dir / "mid.nii.gz", {}, ErrorCode::kInvalidArgument, "corrupt");
    // Only the CRC-32 of the trailer is wrong: the voxels decode, the check must still fail.
    Bytes crc = gz;
    crc[crc.size() - 8] ^= 0xFF;
    WriteFile(dir / "crc.nii.gz", crc, false);
    ExpectFails(dir / "crc.nii.gz", {}, ErrorCode::kInvalidArgument, "corrupt");
    // Cut in half.
    Bytes half(gz.begin(), gz.begin() + static_cast<std::ptrdiff_t>(gz.size() / 2));
    WriteFile(dir / "half.nii.gz", half, false);
    ExpectFails(dir / "half.nii.gz", {}, ErrorCode::kInvalidArgument, "truncated");
    // A gzip magic followed by garbage.
    Bytes junk(4096, 0x33);
    junk[0] = 0x1f;
    junk[1] = 0x8b;
    WriteFile(dir / "junk.nii.gz", junk, false);
    try {
        ReadNifti(dir / "junk.nii.gz", {});
        ADD_FAILURE() << "junk.nii.gz read without error";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << e.what();
        EXPECT_TRUE(Contains(e.what(), "junk.nii.gz")) << e.what();
    }
}

TEST(NiftiMalformed, MissingFiles) {
    const fs::path dir = ScratchDir("nifti_missing");
    ExpectFails(dir / "nothing.nii.gz", {}, ErrorCode::kNotFound, "no such file");
    Spec s = CropSpec();
    s.pair = true;
    const fs::path hdr = WriteNifti(dir, "lonely", s, Ch2Crop(), 1);
    fs::remove(dir / "lonely.img");
    ExpectFails(hdr, {}, ErrorCode::kNotFound, "no image file (.img)");
    const fs::path hdr2 = WriteNifti(dir, "orphan", s, Ch2Crop(), 1);
    fs::remove(hdr2);
    ExpectFails(dir / "orphan.img", {}, ErrorCode::kNotFound, "no header file (.hdr)");
    // An .img whose .hdr says single file.
    s.pair = false;
    const fs::path single = WriteNifti(dir, "single", s, Ch2Crop(), 1);
    fs::rename(single, dir / "single.hdr");
    WriteFile(dir / "single.img", Ch2Crop(), false);
    ExpectFails(dir / "single.img", {}, ErrorCode::kInvalidArgument, "single-file NIfTI",
                "single.hdr");
    // ... while the .hdr itself reads as the single file it is.
    EXPECT_EQ(ReadNifti(dir / "single.hdr", {}).data, Ch2Crop());
}

}  // namespace
}  // namespace surlens::io
