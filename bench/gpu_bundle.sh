#!/usr/bin/env bash
# Packs what bench/gpu_streamed.sh runs on a GPU machine that has no Debian packages (the device
# machine: Ubuntu 24.04, an NVIDIA driver, CUDA's nvJPEG): the daemon, the load generator, the GPU
# tests, the GPU benchmark and the speed/accuracy bench, with every non-system shared library they
# load, and the volumes they read (Colin27, its brain mask, the macaque held-out scene), into
# build-gpu/bundle.tar.xz.
# Usage: cmake --build build --target surlens-server surlens-probe surlens-loadgen cuda_test \
#          surlens-gpu-bench surlens-bench
#        bench/gpu_bundle.sh [BASELINE_DAEMON]
# BASELINE_DAEMON (optional): an older surlens-server binary, carried as surlens-server-baseline so
# that the same run measures before and after.
set -euo pipefail
cd "$(dirname "$0")/.."
out=build-gpu
b=$out/bundle
baseline=${1:-}
if [ -n "$baseline" ]; then cp "$baseline" "$out/surlens-server-baseline.tmp"; fi
rm -rf "$b" && mkdir -p "$b/bin" "$b/lib" "$b/data/mricron"
cp build/server/surlens-server build/server/surlens-probe build/bench/surlens-loadgen build/bench/surlens-gpu-bench \
  build/bench/surlens-bench build/tests/cuda_test "$b/bin/"
if [ -n "$baseline" ]; then mv "$out/surlens-server-baseline.tmp" "$b/bin/surlens-server-baseline"; fi
cp -r web-client "$b/"
cp data/mricron/ch2better.nii.gz data/mricron/ch2.nii.gz data/mricron/ch2bet.nii.gz data/mricron/aal.nii.gz \
  data/mricron/inia19-t1-brain.nii.gz "$b/data/mricron/"
# Every library but the C runtime's (the target's own glibc and libstdc++ are newer).
for bin in "$b"/bin/*; do
  ldd "$bin" | awk '$3 ~ /^\// {print $3}'
done | sort -u | grep -v -E '/(libc|libm|libpthread|libdl|librt|libstdc\+\+|libgcc_s)\.so' |
  while read -r lib; do cp -L "$lib" "$b/lib/"; done
tar -C "$out" -cJf "$out/bundle.tar.xz" bundle
du -h "$out/bundle.tar.xz"
