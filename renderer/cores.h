// How many cores this process may use. std::thread::hardware_concurrency() counts the host's CPUs;
// a daemon in a container started with --cpus=4 (a CFS quota) or --cpuset-cpus=0-3 (an affinity
// mask) on a 64-CPU host would otherwise start 64 render threads and be throttled by the kernel
// mid-frame. Every thread count that defaults to "one per core" asks here.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace surlens {

struct CoreCount {
    int cores = 1;    // at least 1
    std::string why;  // what limits it, for the daemon's start-up line
};

// The CPUs in this process's affinity mask, capped by the CPU quota of its cgroup (v2 cpu.max or
// v1 cpu.cfs_quota_us / cpu.cfs_period_us, at every level from its own cgroup up to the root,
// rounded up to whole cores). Found once, at the first call.
const CoreCount& UsableCores();
int UsableCoreCount();  // UsableCores().cores

// The same, found now (tests change the affinity mask).
CoreCount DetectUsableCores();

// The parts, for tests. A quota in cores (quota / period), or none where unlimited or unreadable.
std::optional<double> CpuMaxCores(std::string_view cpu_max);  // v2: "max 100000", "150000 100000"
std::optional<double> CfsQuotaCores(std::string_view quota_us, std::string_view period_us);  // v1
// The smallest quota over this process's cgroups, given /proc/self/cgroup's text and the cgroup
// mount root (/sys/fs/cgroup): the v2 hierarchy at the root (or at unified/ on a hybrid host) and
// the v1 cpu controller at cpu/ or cpu,cpuacct/. Levels whose directory does not exist are passed
// over (a container sees its own cgroup at the root of the mount).
std::optional<double> CgroupQuotaCores(std::string_view proc_self_cgroup,
                                       const std::filesystem::path& root);

}  // namespace surlens
