#!/usr/bin/env bash
# Sets up, builds and runs every test: unit, integration (the real daemon), browser end-to-end,
# a short fuzz run of every reader, and the GPU tests (skipped, loudly, without a GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
if [ -f package.json ]; then
  npm ci --no-audit --no-fund --loglevel=error
fi
scripts/fuzz.sh --seconds "${SURLENS_FUZZ_SECONDS:-15}"
ctest --test-dir build --output-on-failure -j "${SURLENS_JOBS:-$(nproc)}"
