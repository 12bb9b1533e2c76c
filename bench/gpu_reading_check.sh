#!/usr/bin/env bash
# On a GPU machine, from build-gpu/bundle.tar.xz (bench/gpu_bundle.sh): the GPU tests, then a
# rotation movie (RenderService.ExportMovie, through surlens-probe) of Colin27 ch2better on the
# CUDA backend and, for comparison on the same machine, on the CPU backend. Everything lands
# under OUT. Figures: docs/BENCHMARKS.md, "Rotation movies".
set -uo pipefail
cd "$(dirname "$0")/.."
GPU_OUT_DEFAULT=/tmp/gpu-reading
. bench/gpu_common.sh
export LD_LIBRARY_PATH=$b/lib
run_gpu_tests

port=18090
for backend in cuda cpu; do
  state=$(mktemp -d)
  "$b/bin/surlens-server" --backend $backend --host 127.0.0.1 --grpc-port $((port + 1)) \
    --http-port $port --data-root "$b/data" --web-root "$b/web-client" --state-dir "$state" \
    --demo "$b/data/mricron/ch2better.nii.gz" > "$out/daemon-$backend.log" 2>&1 &
  pid=$!
  for _ in $(seq 300); do curl -sf http://127.0.0.1:$port/healthz > /dev/null && break; sleep 0.1; done
  head -3 "$out/daemon-$backend.log"
  for size in 512 1024; do
    timeout 300 "$b/bin/surlens-probe" --grpc 127.0.0.1:$((port + 1)) --wait-s 60 --size $size \
      --out "$out/still-$backend-$size.png" --movie "$out/movie-$backend-$size.mp4" --frames 72 \
      2>&1 | tee "$out/probe-$backend-$size.txt"
  done
  kill $pid; wait $pid
  echo "daemon $backend exit $?"
done
