// The volume store in process: exact round trips of a stored volume's geometry through meta.json
// (a restart must find every volume it stored) and quarantine instead of deletion when a stored
// copy fails its check. Real voxels (Colin27) under an oblique, rescaled geometry like a DICOM
// series'.
#include "server/volume_store.h"

#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "server/json.h"
#include "tests/test_util.h"

namespace surlens::server {
namespace {

namespace fs = std::filesystem;

// Colin27 with the geometry of an oblique int16 DICOM series (row (1,0,0), column
// (0, cos 20°, sin 20°), slice spacing from positions ≈ 1.9999997 mm, slope 0.5, intercept 50):
// the doubles a DICOM reader computes, several of which Boost 1.81's parser reads back rounded.
Volume ObliqueColin() {
    Volume v = io::ReadVolume(test::DataPath("mricron/ch2.nii.gz"));
    const double a = 20.0 * std::numbers::pi / 180.0;
    const double c = std::cos(a), s = std::sin(a);
    v.axes = {Vec3d{1, 0, 0}, Vec3d{0, c, s}, Vec3d{0, -s, c}};
    v.spacing = {0.95000000000000007, 1.1500000000000001, 1.9999997};
    v.origin = {-90.0 + 0.1 * 3, 1.9999997 * c, 1.9999997 * s - 72.0};
    v.slope = 0.5;
    v.intercept = 50;
    v.modality = "MR";
    v.description = "T1 OBLIQUE (rescaled)";
    return v;
}

// A file's bytes, to compare a kept copy with the original.
std::string Bytes(const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(JsonExact, DoublesReadBackBitForBit) {
    std::mt19937_64 rng(20261217);
    std::uniform_real_distribution<double> dist(-1000, 1000);
    int rounded_by_boost = 0;
    for (int i = 0; i < 20000; ++i) {
        const double d = i % 2 ? dist(rng) : std::ldexp(dist(rng), -(i % 300));
        const std::string text = boost::json::serialize(boost::json::array{d});
        boost::system::error_code ec;
        const boost::json::value exact = ParseJsonExact(text, ec);
        ASSERT_FALSE(ec) << text;
        ASSERT_EQ(exact.as_array()[0].as_double(), d) << text;
        if (boost::json::parse(text).as_array()[0].as_double() != d) ++rounded_by_boost;
    }
    // The reason this parser exists: if Boost's own parser ever becomes exact, say so here.
    EXPECT_GT(rounded_by_boost, 0) << "boost::json::parse is exact now; ParseJsonExact can go";
}

TEST(JsonExact, ParsesLikeBoost) {
    const std::string text =
        R"({"a":[1,-2,18446744073709551615,2.5e-3,true,false,null],"b":{"c":"d\u00e9"},"e":[]})";
    boost::system::error_code ec;
    EXPECT_EQ(ParseJsonExact(text, ec), boost::json::parse(text));
    EXPECT_FALSE(ec);
    for (const char* bad : {"{", "[1,]", "{} x", "", "[1e999999]x"}) {
        boost::system::error_code bec;
        ParseJsonExact(bad, bec);
        EXPECT_TRUE(bec) << bad;
    }
}

struct StoreTest : ::testing::Test {
    fs::path state = test::ScratchDir(
        std::string("store_") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
};

TEST_F(StoreTest, ObliqueRescaledVolumeSurvivesARestart) {
    Volume v = ObliqueColin();
    const std::string id = ContentId(v);
    const std::vector<std::uint8_t> voxels = v.data;
    {
        VolumeStore store(state, 1ull << 30, {});
        store.Open(nullptr);
        EXPECT_EQ(store.Put(std::move(v), "oblique").entry->id, id);
    }
    VolumeStore again(state, 1ull << 30, {});
    std::vector<std::string> problems;
    EXPECT_EQ(again.Open(&problems), 1u);
    EXPECT_TRUE(problems.empty()) << problems.front();
    const auto entry = again.Info(id);
    const Volume expected = ObliqueColin();
    EXPECT_EQ(entry->header.axes, expected.axes);
    EXPECT_EQ(entry->header.spacing, expected.spacing);
    EXPECT_EQ(entry->header.origin, expected.origin);
    const auto loaded = again.Get(id);  // the content id check passes
    EXPECT_EQ(loaded->data, voxels);
    EXPECT_TRUE(again.Notices().empty());
}

Volume Identified(const std::string& patient, const std::string& study) {
    Volume v = ObliqueColin();
    v.identity.study_uid = study;
    v.identity.series_uid = study + ".1";
    v.identity.patient_name = patient;
    v.identity.patient_id = patient + "-ID";
    return v;
}

// The same voxels under two patients (an anonymised copy, a study re-sent under another name) are
// two volumes, each shown with its own patient; the same series twice is still one.
TEST_F(StoreTest, EqualVoxelsOfTwoPatientsAreTwoVolumes) {
    VolumeStore store(state, 1ull << 30, {});
    store.Open(nullptr);
    const auto jane = store.Put(Identified("Doe^Jane", "1.2.3"), "jane");
    const auto anon = store.Put(Identified("ANONYMOUS", "9.8.7"), "anon");
    EXPECT_TRUE(jane.created);
    EXPECT_TRUE(anon.created) << "an anonymised copy was taken for the original";
    EXPECT_NE(jane.entry->id, anon.entry->id);
    EXPECT_EQ(jane.entry->header.identity.patient_name, "Doe^Jane");
    EXPECT_EQ(anon.entry->header.identity.patient_name, "ANONYMOUS");
    const auto again = store.Put(Identified("Doe^Jane", "1.2.3"), "jane again");
    EXPECT_FALSE(again.created);
    EXPECT_EQ(again.entry->id, jane.entry->id);
    VolumeStore reopened(state, 1ull << 30, {});
    std::vector<std::string> problems;
    EXPECT_EQ(reopened.Open(&problems), 2u);
    EXPECT_TRUE(problems.empty()) << problems.front();
    EXPECT_EQ(reopened.Get(anon.entry->id)->identity.patient_name, "ANONYMOUS");
    EXPECT_EQ(reopened.Get(jane.entry->id)->identity.patient_name, "Doe^Jane");
}

// A DICOM entry stored before the identity was part of the id (its id over voxels and geometry
// only) still opens and verifies: nothing is quarantined by the change.
TEST_F(StoreTest, EntriesFromBeforeTheIdentityWasHashedStillVerify) {
    std::string id_new;
    {
        VolumeStore store(state, 1ull << 30, {});
        store.Open(nullptr);
        id_new = store.Put(Identified("Doe^Jane", "1.2.3"), "jane").entry->id;
    }
    Volume plain = Identified("Doe^Jane", "1.2.3");
    plain.identity = {};
    const std::string id_old = ContentId(plain);
    ASSERT_NE(id_old, id_new);
    const fs::path dir = state / "volumes";
    fs::rename(dir / id_new, dir / id_old);
    std::string meta = Bytes(dir / id_old / "meta.json");
    for (auto p = meta.find(id_new); p != std::string::npos; p = meta.find(id_new)) {
        meta.replace(p, id_new.size(), id_old);
    }
    std::ofstream(dir / id_old / "meta.json", std::ios::trunc) << meta;
    VolumeStore store(state, 1ull << 30, {});
    std::vector<std::string> problems;
    EXPECT_EQ(store.Open(&problems), 1u);
    EXPECT_TRUE(problems.empty()) << problems.front();
    const auto v = store.Get(id_old);  // the content id check passes with the old formula
    EXPECT_EQ(v->identity.patient_name, "Doe^Jane");
    EXPECT_TRUE(store.Notices().empty());
}

TEST_F(StoreTest, DamagedVoxelsAreQuarantinedNotDeleted) {
    std::string id;
    {
        VolumeStore store(state, 1ull << 30, {});
        store.Open(nullptr);
        id = store.Put(ObliqueColin(), "oblique").entry->id;
    }
    const fs::path raw = state / "volumes" / id / "voxels.raw";
    {
        std::fstream f(raw, std::ios::binary | std::ios::in | std::ios::out);
        f.seekp(12345);
        f.put('\x7f');
    }
    const std::string damaged = Bytes(raw);
    VolumeStore store(state, 1ull << 30, {});
    EXPECT_EQ(store.Open(nullptr), 1u);  // the catalogue entry itself is fine
    try {
        store.Get(id);
        FAIL() << "a damaged copy was served";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kNotFound);
        EXPECT_NE(std::string(e.what()).find("quarantine/" + id), std::string::npos) << e.what();
        EXPECT_EQ(std::string(e.what()).find(state.string()), std::string::npos)
            << "the message names the daemon's folders: " << e.what();
    }
    EXPECT_EQ(store.Find(id), nullptr);
    ASSERT_EQ(store.Notices().size(), 1u);
    EXPECT_NE(store.Notices()[0].find(id), std::string::npos);
    // The files are kept, byte for byte.
    std::vector<fs::path> kept;
    for (const auto& d : fs::directory_iterator(state / "quarantine")) kept.push_back(d.path());
    ASSERT_EQ(kept.size(), 1u);
    EXPECT_EQ(kept[0].filename().string().rfind(id, 0), 0u);
    EXPECT_EQ(Bytes(kept[0] / "voxels.raw"), damaged);
    EXPECT_TRUE(fs::exists(kept[0] / "meta.json"));
    // Loading the file again stores a fresh copy under the same id.
    EXPECT_TRUE(store.Put(ObliqueColin(), "oblique").created);
    EXPECT_EQ(store.Get(id)->data, ObliqueColin().data);
}

TEST_F(StoreTest, BrokenCatalogueEntryIsQuarantinedAtOpen) {
    std::string id;
    {
        VolumeStore store(state, 1ull << 30, {});
        store.Open(nullptr);
        id = store.Put(ObliqueColin(), "oblique").entry->id;
    }
    const fs::path meta = state / "volumes" / id / "meta.json";
    std::ofstream(meta, std::ios::trunc) << "{\"format\": \"surlens-volume\", \"version\": 1";
    VolumeStore store(state, 1ull << 30, {});
    std::vector<std::string> problems;
    EXPECT_EQ(store.Open(&problems), 0u);
    ASSERT_EQ(problems.size(), 1u);
    EXPECT_NE(problems[0].find(id), std::string::npos);
    EXPECT_NE(problems[0].find("quarantine/"), std::string::npos) << problems[0];
    EXPECT_EQ(store.Notices(), problems);
    EXPECT_FALSE(fs::exists(state / "volumes" / id));
    std::size_t kept = 0;
    for (const auto& d : fs::directory_iterator(state / "quarantine")) {
        ++kept;
        EXPECT_EQ(fs::file_size(d.path() / "voxels.raw"), ObliqueColin().data.size());
    }
    EXPECT_EQ(kept, 1u);
}

}  // namespace
}  // namespace surlens::server
