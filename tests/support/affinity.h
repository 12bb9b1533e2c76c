// The first CPU of this thread's affinity mask, for tests that pin a thread or a child process to
// one CPU (taskset, sched_setaffinity); -1 if the mask cannot be read.
#pragma once

#include <sched.h>

namespace surlens::test {

inline int FirstAllowedCpu() {
    cpu_set_t mine;
    CPU_ZERO(&mine);
    if (sched_getaffinity(0, sizeof(mine), &mine) != 0) return -1;
    for (int c = 0; c < CPU_SETSIZE; ++c) {
        if (CPU_ISSET(c, &mine)) return c;
    }
    return -1;
}

}  // namespace surlens::test
