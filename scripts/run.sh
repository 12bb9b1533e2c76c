#!/usr/bin/env bash
# A newcomer's first command: installs what SurLens needs, builds it, and starts the daemon on its
# embedded default (the CPU backend where there is no GPU, Colin27 loaded). Arguments go to
# surlens-server (see `build/server/surlens-server --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
SURLENS_SETUP_BROWSER=0 scripts/setup.sh
# Only what it runs: the daemon and the CLI (the viewer is plain files served from web-client/).
scripts/build.sh surlens-server surlens-render
exec build/server/surlens-server "$@"
