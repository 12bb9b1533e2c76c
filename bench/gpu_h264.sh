#!/usr/bin/env bash
# On a GPU machine: H.264 against JPEG moving frames through the daemon on the CUDA backend, with
# Debian's FFmpeg carried in build-gpu/lean.tar.xz (made here by bench/gpu_h264_bundle.sh: the
# daemon, surlens-loadgen, the libraries that machine lacks, ch2better). At 1080p: 1 session
# unlimited, at 20 and at 5 Mbit/s; 32 sessions; then 32 sessions again with 8 render workers.
# Each run asks for JPEG and then for H.264 from the same daemon. Results under $OUT; figures in
# docs/BENCHMARKS.md, "H.264 on the H100".
# Usage (on the GPU machine, from the repository root): bench/gpu_h264.sh
set -uo pipefail
out=${OUT:-/tmp/gpu9}; mkdir -p "$out"
work=$(mktemp -d); tar -C "$work" -xJf build-gpu/lean.tar.xz; b=$work/bundle
export LD_LIBRARY_PATH=$b/lib
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader; nproc
port=18090; pid=
start() {  # NAME ARGS...
  name=$1; shift
  st=$(mktemp -d)
  "$b/bin/surlens-server" --backend cuda --no-demo --host 127.0.0.1 --grpc-port 0 --http-port $port \
    --data-root "$b/data" --web-root "$b/web-client" --state-dir "$st" --max-update-rate 240 \
    --max-sessions 64 --max-sessions-per-address 64 "$@" > "$out/daemon-$name.log" 2>&1 &
  pid=$!
  for _ in $(seq 300); do curl -sf http://127.0.0.1:$port/healthz > /dev/null && break; sleep 0.1; done
  head -3 "$out/daemon-$name.log"
}
stop() { curl -s http://127.0.0.1:$port/metrics > "$out/metrics-$1.txt"; kill $pid; wait $pid; echo "daemon $1 exit $?"; }
lg() {  # NAME ARGS...
  name=$1; shift
  timeout 100 "$b/bin/surlens-loadgen" --url ws://127.0.0.1:$port/ws --size 1920x1080 \
    --volume mricron/ch2better.nii.gz "$@" --out "$out/$name" > "$out/$name.txt" 2>&1
  rc=$?
  python3 - "$out/$name" "$name" "$rc" <<'PY'
import json, sys
d, name, rc = sys.argv[1:]
try:
    s = json.load(open(d + '/summary.json'))
except Exception as e:
    print(name, 'exit', rc, 'no summary', e); sys.exit()
t = s['total']; per = s['per_session']
fps = [p['fps'] for p in per]
print(name, 'exit', rc, 'fps total', t['fps'], 'per-session min', min(fps), 'lat', t['latency_ms'],
      'bytes/s', t['bytes_per_s'], 'split', t.get('split_ms'), 'h264', sum(p.get('h264_frames', 0) for p in per),
      'keys', sum(p.get('key_frames', 0) for p in per), 'still', t['still_ms'])
PY
}
start main
for f in jpeg h264; do lg s1-$f-nocap --sessions 1 --seconds 10 --rate 240 --format $f; done
for m in 20 5; do for f in jpeg h264; do lg s1-$f-$m --sessions 1 --seconds 10 --rate 240 --bandwidth-mbit $m --format $f; done; done
for f in jpeg h264; do lg s32-$f --sessions 32 --seconds 15 --rate 60 --format $f; done
grep -E '^surlens_h264|^surlens_frames_total' <(curl -s http://127.0.0.1:$port/metrics)
stop main
start w8 --render-workers 8
lg s32-h264-w8 --sessions 32 --seconds 15 --rate 60 --format h264
lg s32-jpeg-w8 --sessions 32 --seconds 15 --rate 60 --format jpeg
stop w8
tar -C "$out" -czf "$out/all.tgz" --exclude='frames.csv' --exclude='*.svg' --exclude='all.tgz' . 2>/dev/null
