#!/usr/bin/env bash
# Side by side on this machine, in one run: VTK 9.1's CPU ray caster (vtkFixedPointVolumeRayCastMapper,
# ../shared/peer/vtk_peer.py) and SurLens's CPU backend on the same scene (../shared/peer/scene.json).
# Needs python3-vtk9 and xvfb (scripts/setup.sh installs them). Writes OUT/vtk.md, OUT/surlens.md
# and OUT/surlens-et099.md.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-/tmp/surlens-cpu-vs-vtk}
mkdir -p "$out"
peer=${SURLENS_PEER_DIR:-../shared/peer}
echo "machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), load $(cut -d' ' -f1-3 /proc/loadavg)" | tee "$out/machine.txt"
xvfb-run -a /usr/bin/python3 "$peer/vtk_peer.py" --no-gpu-sw --volume data/mricron/ch2better.nii.gz --out "$out/vtk" > "$out/vtk.log" 2>&1
cp "$out"/vtk/*.md "$out/vtk.md" 2>/dev/null || true
build/bench/surlens-peer-scene --volume data/mricron/ch2better.nii.gz --sizes 512,1024 --steps 1,0.75,0.5,0.25 | tee "$out/surlens.md"
# The same scene with early termination at 0.99 instead of the still level's 0.999, at the steps
# where it meets VTK's accuracy at 0.5 mm (44.3 dB) and at 0.25 mm (45.3 dB).
build/bench/surlens-peer-scene --volume data/mricron/ch2better.nii.gz --sizes 512,1024 --steps 0.7,0.65,0.6 \
  --early-termination 0.99 | tee "$out/surlens-et099.md"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$out/machine.txt"
