#!/usr/bin/env bash
# Side by side on this machine, in one run: VTK 9.1's CPU ray caster (vtkFixedPointVolumeRayCastMapper,
# ../shared/peer/vtk_peer.py) and SurLens's CPU backend on the same scene (../shared/peer/scene.json).
# Needs python3-vtk9 and xvfb (scripts/setup.sh installs them). Writes OUT/vtk.md and OUT/surlens.md.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-/tmp/surlens-cpu-vs-vtk}
mkdir -p "$out"
peer=${SURLENS_PEER_DIR:-../shared/peer}
echo "machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), load $(cut -d' ' -f1-3 /proc/loadavg)" | tee "$out/machine.txt"
xvfb-run -a /usr/bin/python3 "$peer/vtk_peer.py" --no-gpu-sw --volume data/mricron/ch2better.nii.gz --out "$out/vtk" > "$out/vtk.log" 2>&1
cp "$out"/vtk/*.md "$out/vtk.md" 2>/dev/null || true
build/bench/surlens-peer-scene --volume data/mricron/ch2better.nii.gz --sizes 512,1024 --steps 1,0.75,0.5,0.25 | tee "$out/surlens.md"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$out/machine.txt"
