// How many frames the daemon renders at once when --render-workers is not given
// (server/daemon_context.h, RenderWorkers).
#include <gtest/gtest.h>

#include "server/daemon_context.h"

namespace surlens::server {
namespace {

TEST(RenderWorkers, TheCpuBackendKeepsTwoWhateverItsCores) {
    // Each CPU frame already renders on every core: more workers only interleave them.
    for (unsigned cores : {0u, 1u, 2u, 16u, 128u}) {
        EXPECT_EQ(RenderWorkers(0, Backend::kCpu, cores), 2) << cores;
    }
}

TEST(RenderWorkers, CudaGetsOnePerCoreFromTwoUpToEight) {
    // On an H100 with 16 cores, 8 workers against 2 (docs/BENCHMARKS.md): 32 sessions on the
    // dense phantom 57 frames/s each against 44, p99 9.1 against 15.3 ms on Colin27.
    EXPECT_EQ(RenderWorkers(0, Backend::kCuda, 0), 2);  // hardware_concurrency() unknown
    EXPECT_EQ(RenderWorkers(0, Backend::kCuda, 1), 2);
    EXPECT_EQ(RenderWorkers(0, Backend::kCuda, 4), 4);
    EXPECT_EQ(RenderWorkers(0, Backend::kCuda, 16), 8);
    EXPECT_EQ(RenderWorkers(0, Backend::kCuda, 128), 8);
}

TEST(RenderWorkers, TheOperatorsNumberWinsOnEitherBackend) {
    EXPECT_EQ(RenderWorkers(1, Backend::kCpu, 64), 1);
    EXPECT_EQ(RenderWorkers(12, Backend::kCpu, 2), 12);
    EXPECT_EQ(RenderWorkers(3, Backend::kCuda, 16), 3);
    EXPECT_EQ(RenderWorkers(32, Backend::kCuda, 16), 32);
}

}  // namespace
}  // namespace surlens::server
