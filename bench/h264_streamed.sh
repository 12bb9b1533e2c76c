#!/usr/bin/env bash
# H.264 against JPEG moving frames through the real daemon: one surlens-loadgen session dragging
# Colin27 ch2better for 10 s at 120 updates/s, at 1920x1080, with its reading unlimited and capped
# at 20 and 5 Mbit/s, asking for --format jpeg and then --format h264, against one daemon (link
# fitting on, its default), in one run. Prints each run's frames/s, latency, median frame bytes,
# encode time and the last interactive frame against the still; docs/BENCHMARKS.md ("H.264 frames
# through the daemon") has the figures.
# Usage: bench/h264_streamed.sh [OUT_DIR] [WxH (default 1920x1080)] [MBIT... (default 0 20 5; 0: no cap)]
# (On a 2-core CPU a 1080p render is the limit, not the link; `bench/h264_streamed.sh DIR 640x360
# 0 2 1 0.5` shows the link's side.)
# Environment: LG, SRV (the binaries), BACKEND (cpu), DATA (the data root, data).
set -u
cd "$(dirname "$0")/.."
LG=${LG:-build/bench/surlens-loadgen}
SRV=${SRV:-build/server/surlens-server}
out=${1:-/tmp/surlens-h264-streamed}
size=${2:-1920x1080}
shift 2 2> /dev/null || shift $#
links=${*:-0 20 5}
backend=${BACKEND:-cpu}
data=${DATA:-data}
rm -rf "$out"
mkdir -p "$out"
st=$(mktemp -d)
$SRV --backend "$backend" --no-demo --host 127.0.0.1 --grpc-port 0 --http-port 18781 --data-root "$data" \
  --state-dir "$st" > "$out/daemon.log" 2>&1 &
pid=$!
for _ in $(seq 100); do curl -sf http://127.0.0.1:18781/healthz > /dev/null && break; sleep 0.1; done
grep '^video:' "$out/daemon.log"
for mbit in $links; do
  for format in jpeg h264; do
    run="$out/$format-mbit-$mbit"
    cap=()
    [ "$mbit" != 0 ] && cap=(--bandwidth-mbit "$mbit")
    $LG --url ws://127.0.0.1:18781/ws --sessions 1 --seconds 10 --size "$size" "${cap[@]}" --format "$format" \
      --volume mricron/ch2better.nii.gz --stall-ms 60000 --out "$run" > "$run.txt" 2>&1
    rc=$?
    if [ "$mbit" = 0 ]; then link="no cap"; else link="$mbit Mbit/s"; fi
    echo "$format, $link: loadgen exit $rc"
    /usr/bin/python3 - "$run" <<'PY'
import csv, json, statistics, sys
run = sys.argv[1]
s = json.load(open(run + '/summary.json'))
t = s['total']
rows = [r for r in csv.DictReader(open(run + '/frames.csv'))
        if r['quality'] == 'QUALITY_INTERACTIVE' and r['preview'] == '0']
med = lambda k, f=float: statistics.median([f(r[k]) for r in rows]) if rows else None
p = s['per_session'][0]
print({'fps': t['fps'], 'latency_ms': t['latency_ms'], 'still_ms': t['still_ms'],
       'interactive_vs_still': t.get('interactive_vs_still'), 'bytes_median': med('bytes', int),
       'encode_ms_median': med('encode_ms'), 'render_ms_median': med('render_ms'),
       'width_median': med('render_width', int), 'bytes_per_s': t['bytes_per_s'],
       'h264_frames': p.get('h264_frames'), 'key_frames': p.get('key_frames')})
PY
  done
done
kill $pid; wait $pid 2>/dev/null; rm -rf "$st"
# Memory: 8 sessions at once on a fresh daemon per format (each H.264 view holds an encoder while
# it lives), the daemon's peak resident set after the run.
for format in jpeg h264; do
  st=$(mktemp -d)
  $SRV --backend "$backend" --no-demo --host 127.0.0.1 --grpc-port 0 --http-port 18782 --data-root "$data" \
    --state-dir "$st" > "$out/daemon-8-$format.log" 2>&1 &
  pid=$!
  for _ in $(seq 100); do curl -sf http://127.0.0.1:18782/healthz > /dev/null && break; sleep 0.1; done
  run="$out/$format-8-sessions"
  $LG --url ws://127.0.0.1:18782/ws --sessions 8 --seconds 10 --size 960x540 --format "$format" \
    --volume mricron/ch2better.nii.gz --stall-ms 60000 --out "$run" > "$run.txt" 2>&1
  echo "$format, 8 sessions at 960x540: loadgen exit $?, daemon $(grep VmHWM /proc/$pid/status)," \
    "$(/usr/bin/python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['total']; print('fps', t['fps'], 'p50', t['latency_ms']['p50'], 'bytes/s', t['bytes_per_s'])" "$run/summary.json")"
  kill $pid; wait $pid 2>/dev/null; rm -rf "$st"
done
