#!/usr/bin/env bash
# Frames fitted to the link: one surlens-loadgen session (Colin27 ch2better, 10 s drag at 120
# updates/s) whose reading is capped at 20, 5 and 1 Mbit/s, against the daemon with
# --link-target-fps 24 (the default) and 0 (off, the baseline), in one run. Prints each run's
# frames/s, latency and the JPEG quality and frame width its interactive frames had;
# docs/BENCHMARKS.md ("Frames fitted to the link") has the figures.
# Usage: bench/link_fit.sh [OUT_DIR] [WxH (default 640x360)] [MBIT... (default 20 5 1)]
# Environment: LG, SRV (the binaries), BACKEND (cpu), DATA (the data root, data).
set -u
cd "$(dirname "$0")/.."
LG=${LG:-build/bench/surlens-loadgen}
SRV=${SRV:-build/server/surlens-server}
out=${1:-/tmp/surlens-link-fit}
size=${2:-640x360}
shift 2 2> /dev/null || shift $#
links=${*:-20 5 1}
backend=${BACKEND:-cpu}
data=${DATA:-data}
rm -rf "$out"
mkdir -p "$out"
for fps in 24 0; do
  st=$(mktemp -d)
  $SRV --backend "$backend" --no-demo --host 127.0.0.1 --grpc-port 0 --http-port 18779 --data-root "$data" \
    --state-dir "$st" --link-target-fps $fps > "$out/daemon-$fps.log" 2>&1 &
  pid=$!
  for _ in $(seq 100); do curl -sf http://127.0.0.1:18779/healthz > /dev/null && break; sleep 0.1; done
  for mbit in $links; do
    run="$out/target-$fps-mbit-$mbit"
    $LG --url ws://127.0.0.1:18779/ws --sessions 1 --seconds 10 --size "$size" --bandwidth-mbit "$mbit" \
      --volume mricron/ch2better.nii.gz --stall-ms 60000 --out "$run" > "$run.txt" 2>&1
    echo "link-target-fps $fps, $mbit Mbit/s: loadgen exit $?"
    /usr/bin/python3 - "$run" <<'PY'
import csv, json, statistics, sys
run = sys.argv[1]
t = json.load(open(run + '/summary.json'))['total']
rows = [r for r in csv.DictReader(open(run + '/frames.csv'))
        if r['quality'] == 'QUALITY_INTERACTIVE' and r['preview'] == '0']
q = [int(r['jpeg_quality']) for r in rows]
w = [int(r['render_width']) for r in rows]
b = [int(r['bytes']) for r in rows]
print({'fps': t['fps'], 'latency_ms': t['latency_ms'], 'still_ms': t['still_ms'],
       'interactive_vs_still': t.get('interactive_vs_still'),
       'jpeg_quality_median': statistics.median(q) if q else None,
       'width_median': statistics.median(w) if w else None,
       'bytes_median': statistics.median(b) if b else None})
PY
  done
  kill $pid; wait $pid 2>/dev/null; rm -rf "$st"
done
