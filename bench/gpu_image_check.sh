#!/usr/bin/env bash
# On a GPU machine without a container engine: runs the daemon of the CUDA image
# (docker/Dockerfile, SURLENS_CUDA=1) as the NVIDIA container toolkit would, with the image's own
# loader and libraries (build-gpu/image-bundle.tar.xz: /opt/surlens/bin and the ldd closure of
# the daemon, glibc included, taken out of the built image) and only the host's libcuda.so.1 added
# (what the toolkit mounts), and streams frames from it with surlens-loadgen
# (build-gpu/bundle.tar.xz, bench/gpu_bundle.sh); also runs the GPU tests of that bundle.
# Everything lands under OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
GPU_OUT_DEFAULT=/tmp/gpu-image
. bench/gpu_common.sh
tar -C "$work" -xJf build-gpu/image-bundle.tar.xz
img=$work/root
run_gpu_tests

echo "== the CUDA image's daemon"
host_cuda=$(ldconfig -p | awk '/libcuda\.so\.1 / {print $NF; exit}')
mkdir -p "$work/driver" && ln -s "$host_cuda" "$work/driver/libcuda.so.1"
echo "host libcuda: $host_cuda"
state=$(mktemp -d)
port=18090
"$img/lib/ld-linux-x86-64.so.2" --library-path "$img/lib:$work/driver" \
  "$img/surlens/bin/surlens-server" --backend cuda --host 127.0.0.1 --grpc-port 0 \
  --http-port $port --demo "$b/data/mricron/ch2better.nii.gz" --web-root "$b/web-client" \
  --state-dir "$state" > "$out/image-daemon.log" 2>&1 &
pid=$!
for _ in $(seq 300); do curl -sf http://127.0.0.1:$port/healthz > "$out/healthz.json" && break; sleep 0.1; done
cat "$out/healthz.json"; echo
head -8 "$out/image-daemon.log"
for _ in $(seq 200); do grep -q "demo volume" "$out/image-daemon.log" && break; sleep 0.1; done
LD_LIBRARY_PATH=$b/lib timeout 60 "$b/bin/surlens-loadgen" --url ws://127.0.0.1:$port/ws \
  --sessions 4 --seconds 8 --size 1920x1080 --out "$out/loadgen" > "$out/loadgen.txt" 2>&1
echo "loadgen: exit $?"
tail -12 "$out/loadgen.txt"
curl -s http://127.0.0.1:$port/metrics | grep -E "^surlens_(frames|backend|gpu)" | head -12
kill -TERM $pid; wait $pid; echo "image daemon exit $?"
tail -3 "$out/image-daemon.log"
