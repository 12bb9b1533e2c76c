#!/usr/bin/env bash
# clang-tidy with the repository's .clang-tidy over the given sources (default: every .cpp under
# renderer/, which CTest Lint.ClangTidy checks), two at a time, using build/compile_commands.json.
# Exit status 1 when any check fires (WarningsAsErrors), naming the file and line.
#   scripts/tidy.sh [FILE.cpp...]      e.g. scripts/tidy.sh server/*.cpp
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -f build/compile_commands.json ]; then
  echo "tidy: build/compile_commands.json is missing; run scripts/build.sh first" >&2
  exit 2
fi
if [ $# -eq 0 ]; then
  set -- $(find renderer -name '*.cpp' | sort)
fi
printf '%s\n' "$@" | xargs -P "${SURLENS_JOBS:-2}" -n 1 clang-tidy -p build --quiet
