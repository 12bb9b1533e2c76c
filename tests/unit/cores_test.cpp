// How many cores the process may use (renderer/cores.h): cgroup v1 and v2 quotas read from
// cgroup trees built here as a container and a host would show them, and the affinity mask set
// for real.
#include "renderer/cores.h"

#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "tests/support/affinity.h"

namespace surlens {
namespace {

namespace fs = std::filesystem;

class CgroupTree : public ::testing::Test {
  protected:
    void SetUp() override {
        root_ = fs::temp_directory_path() /
                ("surlens-cores-" + std::to_string(::getpid()) + "-" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(root_);
        fs::create_directories(root_);
    }
    void TearDown() override { fs::remove_all(root_); }
    void Write(const fs::path& rel, const std::string& text) {
        fs::create_directories((root_ / rel).parent_path());
        std::ofstream(root_ / rel) << text;
    }
    fs::path root_;
};

TEST(CpuMax, ParsesTheV2QuotaInCores) {
    EXPECT_FALSE(CpuMaxCores("max 100000\n"));
    EXPECT_FALSE(CpuMaxCores("max"));
    EXPECT_DOUBLE_EQ(*CpuMaxCores("200000 100000\n"), 2.0);
    EXPECT_DOUBLE_EQ(*CpuMaxCores("150000 100000"), 1.5);
    EXPECT_DOUBLE_EQ(*CpuMaxCores("50000"), 0.5);  // the period defaults to 100 ms
    EXPECT_FALSE(CpuMaxCores(""));
    EXPECT_FALSE(CpuMaxCores("0 100000"));
    EXPECT_FALSE(CpuMaxCores("100000 0"));
    EXPECT_FALSE(CpuMaxCores("lots 100000"));
    EXPECT_FALSE(CpuMaxCores("-5 100000"));
}

TEST(CpuMax, ParsesTheV1QuotaInCores) {
    EXPECT_FALSE(CfsQuotaCores("-1\n", "100000\n"));  // no quota
    EXPECT_DOUBLE_EQ(*CfsQuotaCores("400000\n", "100000\n"), 4.0);
    EXPECT_DOUBLE_EQ(*CfsQuotaCores("25000", "50000"), 0.5);
    EXPECT_FALSE(CfsQuotaCores("", ""));
    EXPECT_FALSE(CfsQuotaCores("400000", "0"));
    EXPECT_FALSE(CfsQuotaCores("4e5", "100000"));
}

TEST_F(CgroupTree, V2TakesTheSmallestQuotaFromItsCgroupUpToTheRoot) {
    Write("cgroup.controllers", "cpu memory\n");
    Write("cpu.max", "max 100000\n");
    Write("system.slice/cpu.max", "300000 100000\n");
    Write("system.slice/surlens.service/cpu.max", "max 100000\n");
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("0::/system.slice/surlens.service\n", root_), 3.0);
    // A tighter limit below wins over a looser one above.
    Write("system.slice/surlens.service/cpu.max", "150000 100000\n");
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("0::/system.slice/surlens.service\n", root_), 1.5);
    // No limit anywhere.
    Write("system.slice/cpu.max", "max 100000\n");
    Write("system.slice/surlens.service/cpu.max", "max 100000\n");
    EXPECT_FALSE(CgroupQuotaCores("0::/system.slice/surlens.service\n", root_));
}

TEST_F(CgroupTree, AContainerSeesItsOwnCgroupAtTheRootOfTheMount) {
    // podman run --cpus=2: /proc/self/cgroup names the host's path, which the container's
    // mount does not have; its own limit is at the mount's root.
    Write("cgroup.controllers", "cpu memory\n");
    Write("cpu.max", "200000 100000\n");
    EXPECT_DOUBLE_EQ(
        *CgroupQuotaCores("0::/machine.slice/libpod-0123abcd.scope/container\n", root_), 2.0);
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("0::/\n", root_), 2.0);
}

TEST_F(CgroupTree, V1ReadsTheCpuControllerWhereverItIsMounted) {
    Write("cpu,cpuacct/docker/0123/cpu.cfs_quota_us", "150000\n");
    Write("cpu,cpuacct/docker/0123/cpu.cfs_period_us", "100000\n");
    Write("cpu,cpuacct/cpu.cfs_quota_us", "-1\n");
    Write("cpu,cpuacct/cpu.cfs_period_us", "100000\n");
    const std::string self =
        "12:memory:/docker/0123\n4:cpu,cpuacct:/docker/0123\n1:name=systemd:/docker/0123\n";
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores(self, root_), 1.5);
    // cpuacct alone is not the cpu controller.
    EXPECT_FALSE(CgroupQuotaCores("4:cpuacct:/docker/0123\n", root_));
    // This host's layout: cpu mounted on its own, no quota.
    Write("cpu/cpu.cfs_quota_us", "-1\n");
    Write("cpu/cpu.cfs_period_us", "100000\n");
    fs::remove_all(root_ / "cpu,cpuacct");
    EXPECT_FALSE(CgroupQuotaCores("1:cpu:/\n0::/\n", root_));
    Write("cpu/cpu.cfs_quota_us", "100000\n");
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("1:cpu:/\n0::/\n", root_), 1.0);
}

TEST_F(CgroupTree, AHybridHostReadsBothHierarchies) {
    Write("unified/cgroup.controllers", "\n");  // v2 without the cpu controller
    Write("cpu/cpu.cfs_quota_us", "300000\n");
    Write("cpu/cpu.cfs_period_us", "100000\n");
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("1:cpu:/\n0::/\n", root_), 3.0);
    Write("unified/cpu.max", "100000 100000\n");
    EXPECT_DOUBLE_EQ(*CgroupQuotaCores("1:cpu:/\n0::/\n", root_), 1.0);
}

TEST_F(CgroupTree, NothingReadableIsNoLimit) {
    EXPECT_FALSE(CgroupQuotaCores("", root_));
    EXPECT_FALSE(CgroupQuotaCores("garbage\n0::\n::\n", root_));
    EXPECT_FALSE(CgroupQuotaCores("0::/a/b\n", root_ / "missing"));
}

TEST(UsableCores, AnAffinityMaskOfOneCpuGivesOneCore) {
    const int first = test::FirstAllowedCpu();
    ASSERT_GE(first, 0);
    CoreCount seen;
    // On a thread of its own, so that the test's process keeps its mask.
    std::thread t([&] {
        cpu_set_t one;
        CPU_ZERO(&one);
        CPU_SET(first, &one);
        if (sched_setaffinity(0, sizeof(one), &one) == 0) seen = DetectUsableCores();
    });
    t.join();
    EXPECT_EQ(seen.cores, 1) << seen.why;
    if (std::thread::hardware_concurrency() > 1) {
        EXPECT_NE(seen.why.find("the affinity mask: 1 of "), std::string::npos) << seen.why;
    }
    // Without the mask: at least one core, never more than the host has.
    const CoreCount all = DetectUsableCores();
    EXPECT_GE(all.cores, 1);
    EXPECT_LE(all.cores, static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
    EXPECT_FALSE(all.why.empty());
}

}  // namespace
}  // namespace surlens
