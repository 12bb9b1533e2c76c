// A restart finds every stored volume: one of each reader and scalar type, with the geometry that
// once made a restart throw a stored series away (oblique axes, rescale slope 0.5 / intercept 50,
// slice spacing 1.9999997 mm), through a clean stop (SIGTERM) and a crash (SIGKILL).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>

#include "renderer/io/reader.h"
#include "tests/integration/harness.h"
#include "tests/prerequisites.h"

namespace surlens::itest {
namespace {

std::string TestName() { return ::testing::UnitTest::GetInstance()->current_test_info()->name(); }

// Colin27 as float MetaImage with an oblique TransformMatrix and spacings whose shortest decimal
// forms do not survive a rounding parser.
void WriteObliqueMetaImage(const fs::path& mhd) {
    const Volume ch2 = io::ReadVolume(DataDir() / "mricron/ch2.nii.gz");
    const double a = 20.0 * std::numbers::pi / 180.0;
    const double c = std::cos(a), s = std::sin(a);
    std::vector<float> voxels(ch2.VoxelCount());
    for (std::size_t i = 0; i < voxels.size(); ++i) {
        voxels[i] = static_cast<float>(ch2.StoredAt(i) * 0.37 + 0.1);
    }
    std::ofstream h(mhd);
    h.precision(17);
    h << "ObjectType = Image\nNDims = 3\n"
      << "DimSize = " << ch2.dims[0] << " " << ch2.dims[1] << " " << ch2.dims[2] << "\n"
      << "ElementSpacing = 0.95000000000000007 1.1500000000000001 1.9999997\n"
      << "Offset = -89.7 " << 1.9999997 * c << " " << 1.9999997 * s - 72 << "\n"
      << "TransformMatrix = 1 0 0 0 " << c << " " << s << " 0 " << -s << " " << c << "\n"
      << "ElementType = MET_FLOAT\nElementDataFile = oblique.raw\n";
    std::ofstream raw(mhd.parent_path() / "oblique.raw", std::ios::binary);
    raw.write(reinterpret_cast<const char*>(voxels.data()),
              static_cast<std::streamsize>(voxels.size() * sizeof(float)));
}

// Every volume in the list renders, and the list names exactly `ids`, with no warning.
void ExpectAllStored(Daemon& d, const std::vector<std::string>& ids, const std::string& when) {
    SCOPED_TRACE(when);
    pb::ListVolumesResponse list;
    ASSERT_TRUE(d.Volumes()->ListVolumes(Ctx().get(), {}, &list).ok());
    std::vector<std::string> listed;
    for (const auto& v : list.volumes()) listed.push_back(v.id());
    std::vector<std::string> expected = ids;
    std::sort(listed.begin(), listed.end());
    std::sort(expected.begin(), expected.end());
    EXPECT_EQ(listed, expected);
    for (const auto& w : list.warnings()) ADD_FAILURE() << "warning: " << w;
    for (const auto& id : ids) {
        pb::RenderRequest req;
        *req.mutable_scene() = SmallScene(id, 32, 32);
        pb::Frame f;
        const grpc::Status s = d.Renders()->Render(Ctx(60s).get(), req, &f);
        EXPECT_TRUE(s.ok()) << id << ": " << s.error_message();
    }
    EXPECT_EQ(d.Log().find("integrity"), std::string::npos) << d.Log();
}

TEST(StoreRestart, EveryReadersVolumeSurvivesSigtermAndSigkill) {
    ASSERT_TRUE(test::Have({test::kPython, test::kNumpy, test::kPydicom}));
    const fs::path scratch = Scratch(TestName());  // Scratch() empties the folder: call it once
    const fs::path root = scratch / "files";
    fs::create_directories(root / "mha");
    const std::string cmd = "/usr/bin/python3 '" SURLENS_SOURCE_DIR
                            "/tests/fixtures/make_dicom_series.py' '" +
                            DataDir().string() + "' '" + root.string() + "' oblique_rescaled";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    WriteObliqueMetaImage(root / "mha" / "oblique.mhd");

    DaemonOptions o;
    o.state_dir = scratch / "state";
    o.args = {"--data-root", root.string(), "--no-demo"};
    std::vector<std::string> ids;
    std::map<std::string, std::string> voxel_files;  // id -> bytes of voxels.raw before restarts
    {
        Daemon d(TestName() + "_1", o);
        auto stub = d.Volumes();
        for (const char* path : {"mricron/ch2better.nii.gz", "mricron/aal.nii.gz",
                                 "pydicom/CT_small.dcm", "oblique_rescaled", "mha/oblique.mhd"}) {
            const pb::VolumeInfo info = LoadOrDie(*stub, path);
            ids.push_back(info.id());
        }
        for (const auto& id : ids) {
            voxel_files[id] = ReadFile(o.state_dir / "volumes" / id / "voxels.raw");
        }
        ExpectAllStored(d, ids, "before any restart");
        EXPECT_EQ(d.Terminate(), 0) << d.Log();
    }
    {
        Daemon d(TestName() + "_2", o);
        ExpectAllStored(d, ids, "after SIGTERM");
        d.Kill();
    }
    Daemon d(TestName() + "_3", o);
    ExpectAllStored(d, ids, "after SIGKILL");
    for (const auto& id : ids) {
        EXPECT_EQ(ReadFile(o.state_dir / "volumes" / id / "voxels.raw"), voxel_files[id]) << id;
    }
}

}  // namespace
}  // namespace surlens::itest
