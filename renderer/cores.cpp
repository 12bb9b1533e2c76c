#include "renderer/cores.h"

#include <sched.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <iterator>
#include <sstream>
#include <thread>
#include <vector>

namespace surlens {

namespace fs = std::filesystem;

namespace {

std::string_view Trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\n')) {
        s.remove_prefix(1);
    }
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\n')) {
        s.remove_suffix(1);
    }
    return s;
}

std::optional<long long> ParseInt(std::string_view s) {
    s = Trim(s);
    long long v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
    return v;
}

// A cgroup file's first line (they are one line); empty if unreadable.
std::string ReadLine(const fs::path& p) {
    std::ifstream in(p);
    std::string line;
    if (in) std::getline(in, line);
    return line;
}

std::string ReadAll(const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void KeepSmaller(std::optional<double>* best, std::optional<double> v) {
    if (v && (!*best || *v < **best)) *best = v;
}

// Every existing directory from base/rel up to base, leaf first.
std::vector<fs::path> Levels(const fs::path& base, std::string_view cgroup_path) {
    std::vector<fs::path> out;
    fs::path rel = fs::path(std::string(cgroup_path)).relative_path();
    for (int guard = 0; guard < 64; ++guard) {
        std::error_code ec;
        const fs::path dir = rel.empty() ? base : base / rel;
        if (fs::is_directory(dir, ec)) out.push_back(dir);
        if (rel.empty()) break;
        rel = rel.parent_path();
    }
    return out;
}

int AffinityCount() {
    cpu_set_t set;
    CPU_ZERO(&set);
    if (sched_getaffinity(0, sizeof(set), &set) != 0) return 0;
    return CPU_COUNT(&set);
}

std::string Cores(double n) {
    std::ostringstream s;
    s << n;
    return s.str();
}

}  // namespace

std::optional<double> CfsQuotaCores(std::string_view quota_us, std::string_view period_us) {
    const auto q = ParseInt(quota_us);
    const auto p = ParseInt(period_us);
    if (!q || !p || *q <= 0 || *p <= 0) return std::nullopt;  // -1: no quota
    return static_cast<double>(*q) / static_cast<double>(*p);
}

std::optional<double> CpuMaxCores(std::string_view cpu_max) {
    // "QUOTA PERIOD" in microseconds, as v1's two files hold them; QUOTA "max": no limit.
    cpu_max = Trim(cpu_max);
    const std::size_t space = cpu_max.find(' ');
    const std::string_view quota = cpu_max.substr(0, space);
    if (quota == "max") return std::nullopt;
    return CfsQuotaCores(quota, space == std::string_view::npos ? std::string_view("100000")
                                                                : cpu_max.substr(space + 1));
}

std::optional<double> CgroupQuotaCores(std::string_view proc_self_cgroup, const fs::path& root) {
    std::optional<double> best;
    std::istringstream lines{std::string(proc_self_cgroup)};
    std::string line;
    while (std::getline(lines, line)) {
        // hierarchy-id:controllers:path
        const std::size_t a = line.find(':');
        const std::size_t b = a == std::string::npos ? a : line.find(':', a + 1);
        if (b == std::string::npos) continue;
        const std::string id = line.substr(0, a), controllers = line.substr(a + 1, b - a - 1);
        const std::string path = line.substr(b + 1);
        std::error_code ec;
        if (id == "0" && controllers.empty()) {
            for (const fs::path& base : {root, root / "unified"}) {
                if (!fs::exists(base / "cgroup.controllers", ec)) continue;
                for (const fs::path& dir : Levels(base, path)) {
                    KeepSmaller(&best, CpuMaxCores(ReadLine(dir / "cpu.max")));
                }
                break;
            }
            continue;
        }
        bool cpu = false;
        std::istringstream names(controllers);
        for (std::string n; std::getline(names, n, ',');) cpu = cpu || n == "cpu";
        if (!cpu) continue;
        for (const fs::path& base : {root / "cpu", root / "cpu,cpuacct", root / "cpuacct,cpu"}) {
            if (!fs::is_directory(base, ec)) continue;
            for (const fs::path& dir : Levels(base, path)) {
                KeepSmaller(&best, CfsQuotaCores(ReadLine(dir / "cpu.cfs_quota_us"),
                                                 ReadLine(dir / "cpu.cfs_period_us")));
            }
            break;
        }
    }
    return best;
}

CoreCount DetectUsableCores() {
    const int host = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    const int mask = AffinityCount();
    CoreCount c;
    c.cores = mask > 0 ? mask : host;
    c.why = mask > 0 && mask < host ? "the affinity mask: " + std::to_string(mask) + " of " +
                                          std::to_string(host) + " CPUs"
                                    : "every CPU of the host";
    const auto quota = CgroupQuotaCores(ReadAll("/proc/self/cgroup"), "/sys/fs/cgroup");
    if (quota) {
        const int q = std::max(1, static_cast<int>(std::ceil(*quota - 1e-9)));
        if (q < c.cores) {
            c.cores = q;
            c.why = "the cgroup's CPU quota: " + Cores(*quota) + " of " + std::to_string(host) +
                    " CPUs";
        }
    }
    return c;
}

const CoreCount& UsableCores() {
    static const CoreCount c = DetectUsableCores();
    return c;
}

int UsableCoreCount() { return UsableCores().cores; }

}  // namespace surlens
