#!/usr/bin/env bash
# Frames over a slow link: one surlens-loadgen session (Colin27 ch2, 256x256, 10 s drag at 120
# updates/s) whose reading is capped at 0.4 and 2 Mbit/s, and uncapped, against the daemon with
# the kernel's send queue (--send-lowat-bytes 0) and with the default (16K). Prints each run's
# summary; docs/BENCHMARKS.md ("Slow links") has the figures. Usage: bench/slow_link.sh [OUT_DIR]
set -u
cd "$(dirname "$0")/.."
LG=${LG:-build/bench/surlens-loadgen}
SRV=${SRV:-build/server/surlens-server}
out=${1:-/tmp/surlens-slow-link}
rm -rf "$out"
mkdir -p "$out"
for lowat in 0 16K; do
  st=$(mktemp -d)
  $SRV --backend cpu --no-demo --host 127.0.0.1 --grpc-port 0 --http-port 18778 --data-root data \
    --state-dir "$st" --send-lowat-bytes $lowat > "$out/daemon-$lowat.log" 2>&1 &
  pid=$!
  for _ in $(seq 100); do curl -sf http://127.0.0.1:18778/healthz > /dev/null && break; sleep 0.1; done
  for mbit in 0.4 2 none; do
    cap=(--bandwidth-mbit "$mbit")
    [ "$mbit" = none ] && cap=()
    run="$out/lowat-$lowat-mbit-$mbit"
    $LG --url ws://127.0.0.1:18778/ws --sessions 1 --seconds 10 --size 256x256 "${cap[@]}" \
      --volume mricron/ch2.nii.gz --stall-ms 60000 --out "$run" > "$run.txt" 2>&1
    echo "send-lowat-bytes $lowat, $mbit Mbit/s: loadgen exit $?"
    /usr/bin/python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['total']; print({k: t.get(k) for k in ('frames', 'fps', 'still_ms', 'latency_ms')})" "$run/summary.json"
  done
  kill $pid; wait $pid 2>/dev/null; rm -rf "$st"
done
