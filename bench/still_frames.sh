#!/usr/bin/env bash
# Still frames of a large view on the CPU backend (the 1x1 layout: 1400x900 by default), in one
# pass (--progressive-still-ms off) and progressive (the default, 20): one surlens-loadgen session
# drags Colin27 ch2better for 4 s at 30 updates/s, then waits for the still frame. Prints each
# run's summary; docs/BENCHMARKS.md ("Still frames of a large view") has the figures.
# Usage: bench/still_frames.sh [OUT_DIR]   (SIZE=WxH to change the view; build first)
set -u
cd "$(dirname "$0")/.."
LG=${LG:-build/bench/surlens-loadgen}
SRV=${SRV:-build/server/surlens-server}
out=${1:-/tmp/surlens-still-frames}
rm -rf "$out"
mkdir -p "$out"
for mode in off 20; do
  st=$(mktemp -d)
  $SRV --backend cpu --no-demo --host 127.0.0.1 --grpc-port 0 --http-port 18777 --data-root data --state-dir $st --progressive-still-ms $mode > "$out/daemon-$mode.log" 2>&1 &
  pid=$!
  for i in $(seq 100); do curl -sf http://127.0.0.1:18777/healthz >/dev/null && break; sleep 0.1; done
  $LG --url ws://127.0.0.1:18777/ws --sessions 1 --seconds 4 --size ${SIZE:-1400x900} --rate 30 --volume mricron/ch2better.nii.gz --pause-ms 30000 --stall-ms 60000 --out "$out/$mode" > "$out/lg-$mode.txt" 2>&1
  echo "progressive-still-ms=$mode: loadgen exit $?"
  curl -s http://127.0.0.1:18777/metrics | grep -E "^surlens_(still_previews|stills_cancelled)_total"
  kill $pid; wait $pid 2>/dev/null; rm -rf "$st"
  /usr/bin/python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['total']; print({k: t.get(k) for k in ('frames', 'fps', 'still_ms', 'preview_ms', 'latency_ms')})" "$out/$mode/summary.json"
done
