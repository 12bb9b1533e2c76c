#!/usr/bin/env bash
# Configures and builds SurLens into ./build (Release). Usage: scripts/build.sh [TARGET...]
# (no target: everything, tests and benchmarks included). SURLENS_CMAKE_ARGS adds CMake options.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${SURLENS_JOBS:-$(nproc)}
launcher=()
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$(pwd)}
# ccache makes a rebuild after a branch switch or a fresh clone take minutes instead of a quarter hour.
if command -v ccache >/dev/null; then
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
fi
# shellcheck disable=SC2086 # SURLENS_CMAKE_ARGS is a list of options
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DSURLENS_BUILD_SERVER=ON \
  -DSURLENS_BUILD_TESTS=ON "${launcher[@]}" ${SURLENS_CMAKE_ARGS:-} >/dev/null
if [ $# -gt 0 ]; then
  cmake --build build -j "$jobs" --target "$@"
else
  cmake --build build -j "$jobs"
fi
