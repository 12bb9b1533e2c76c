#!/usr/bin/env bash
# Configures and builds SurLens into ./build (Release). Extra arguments go to CMake.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${SURLENS_JOBS:-$(nproc)}
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DSURLENS_BUILD_SERVER=ON -DSURLENS_BUILD_TESTS=ON "$@" >/dev/null
cmake --build build -j "$jobs"
