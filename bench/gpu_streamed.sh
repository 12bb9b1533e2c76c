#!/usr/bin/env bash
# On a GPU machine, from build-gpu/bundle.tar.xz (bench/gpu_bundle.sh): the GPU tests, then the
# daemon on the CUDA backend (nvJPEG where present) with surlens-loadgen beside it on loopback:
# 1 and 32 sessions at 1080p on Colin27 and the dense 512^3 phantom, 8 sessions beside a client
# that stops reading, 8 sessions while another loads a 2 GiB volume (before and after, when the
# bundle carries a baseline daemon), 4 sessions at 30 Mbit/s. Everything lands under OUT.
# SURLENS_DAEMON_ARGS: more daemon options for every daemon it starts (e.g. --render-workers 8).
# Figures: docs/BENCHMARKS.md, "Streamed frames on the GPU".
set -uo pipefail
cd "$(dirname "$0")/.."
GPU_OUT_DEFAULT=/tmp/gpu-streamed
. bench/gpu_common.sh
export LD_LIBRARY_PATH=$b/lib
run_gpu_tests

timeout 120 "$b/bin/surlens-gpu-bench" --write-volumes "$b/data" > "$out/write-volumes.txt" 2>&1
echo "write-volumes: exit $?"

port=18080
pid=
start_daemon() {  # BIN NAME
  state=$(mktemp -d)
  "$1" --backend cuda --no-demo --host 127.0.0.1 --grpc-port 0 --http-port $port \
    --data-root "$b/data" --web-root "$b/web-client" --state-dir "$state" --max-update-rate 240 \
    --max-sessions 64 --max-sessions-per-address 64 ${SURLENS_DAEMON_ARGS:-} > "$out/daemon-$2.log" 2>&1 &
  pid=$!
  for _ in $(seq 300); do curl -sf http://127.0.0.1:$port/healthz > /dev/null && return 0; sleep 0.1; done
  echo "daemon $2 did not start"; cat "$out/daemon-$2.log"
}
stop_daemon() {
  curl -s http://127.0.0.1:$port/metrics > "$out/metrics-$1.txt"
  kill $pid; wait $pid; echo "daemon $1 exit $?"
}
lg() {  # NAME ARGS...
  name=$1; shift
  timeout 120 "$b/bin/surlens-loadgen" --url ws://127.0.0.1:$port/ws "$@" --out "$out/$name" \
    > "$out/$name.txt" 2>&1
  echo "$name: exit $?"
}
rss() { while kill -0 "$pid" 2> /dev/null; do
  echo "$(date +%s.%N) $(awk '/^VmRSS/ {print $2}' /proc/$pid/status)"; sleep 1; done; }
hd="--size 1920x1080"

start_daemon "$b/bin/surlens-server" main
head -3 "$out/daemon-main.log"
rss > "$out/rss.txt" &
lg s1-ch2better --sessions 1 --seconds 10 $hd --rate 240 --volume mricron/ch2better.nii.gz
lg s1-dense512 --sessions 1 --seconds 10 $hd --rate 240 --volume dense512.nii
lg s8-ch2better --sessions 8 --seconds 10 $hd --rate 60 --volume mricron/ch2better.nii.gz
lg s32-ch2better --sessions 32 --seconds 15 $hd --rate 60 --volume mricron/ch2better.nii.gz
lg s32-dense512 --sessions 32 --seconds 15 $hd --rate 60 --volume dense512.nii
# A client that stops reading (1.25 KB/s takes minutes per 1080p frame) beside 8 that read.
lg stuck-reader --sessions 1 --seconds 14 $hd --rate 60 --bandwidth-mbit 0.01 --stall-ms 60000 \
  --volume mricron/ch2better.nii.gz &
stuck=$!
sleep 2
lg s8-beside-stuck --sessions 8 --seconds 10 $hd --rate 60 --volume mricron/ch2better.nii.gz
kill $stuck 2> /dev/null; wait $stuck 2> /dev/null
lg s4-30mbit --sessions 4 --seconds 10 $hd --rate 60 --bandwidth-mbit 30 --volume mricron/ch2better.nii.gz

# 8 sessions stream while a ninth loads the 2 GiB volume 5 s into their drag.
load_during() {  # TAG
  date +%s.%N > "$out/load-$1.t0"
  lg s8-load-$1 --sessions 8 --seconds 15 $hd --rate 60 --volume mricron/ch2better.nii.gz &
  streamers=$!
  sleep 5
  date +%s.%N > "$out/load-$1.t1"
  lg loader-$1 --sessions 1 --seconds 2 $hd --rate 60 --volume dense1024.nii
  date +%s.%N > "$out/load-$1.t2"
  wait $streamers
}
load_during after
stop_daemon main
nvidia-smi --query-gpu=memory.used --format=csv,noheader >> "$out/gpu.txt"
if [ -x "$b/bin/surlens-server-baseline" ]; then
  start_daemon "$b/bin/surlens-server-baseline" baseline
  load_during before
  stop_daemon baseline
fi
for f in "$out"/*/summary.json; do
  python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['total']; print(sys.argv[1].split('/')[-2], {k: t.get(k) for k in ('frames','fps','still_ms','latency_ms','out_of_order','split_ms')})" "$f"
done

# Compact figures for the console (the GPU machine's caller sees the last lines only) and a small
# archive of the summaries.
python3 - "$out" <<'PY'
import csv, json, os, sys
out = sys.argv[1]
def summary(name):
    return json.load(open(os.path.join(out, name, 'summary.json')))
for name in ('s8-ch2better', 's32-ch2better', 's32-dense512', 's8-beside-stuck', 's4-30mbit'):
    try:
        per = summary(name)['per_session']
    except Exception as e:
        print(name, 'no summary', e); continue
    fps = [p['fps'] for p in per]
    p99 = [p['latency_ms']['p99'] for p in per]
    print(f"{name}: per-session fps min {min(fps)} max {max(fps)}; p99 worst {max(p99)}; "
          f"stalled {sum(1 for p in per if p['stalled'])}")
for tag in ('after', 'before'):
    try:
        t0 = float(open(f'{out}/load-{tag}.t0').read()); t1 = float(open(f'{out}/load-{tag}.t1').read())
        t2 = float(open(f'{out}/load-{tag}.t2').read())
        rows = list(csv.DictReader(open(f'{out}/s8-load-{tag}/frames.csv')))
    except Exception as e:
        print(tag, 'missing', e); continue
    # arrival_ms counts from the drag's start, about when the streamers connected (t0 + setup).
    lo, hi = (t1 - t0) * 1000 - 500, (t2 - t0) * 1000 + 500
    inside = [r for r in rows if r['latency_ms'] and lo <= float(r['arrival_ms']) <= hi]
    outside = [float(r['latency_ms']) for r in rows if r['latency_ms'] and not lo <= float(r['arrival_ms']) <= hi]
    outside.sort()
    lat = sorted(float(r['latency_ms']) for r in inside)
    gaps = []
    by = {}
    for r in rows:
        by.setdefault(r['session'], []).append(float(r['arrival_ms']))
    for s, a in by.items():
        a.sort()
        gaps += [b - x for x, b in zip(a, a[1:]) if lo <= b <= hi]
    med = outside[len(outside)//2] if outside else float('nan')
    print(f"load-{tag}: load window {lo:.0f}..{hi:.0f} ms, {len(inside)} frames in it; latency there "
          f"p50 {lat[len(lat)//2] if lat else 'n/a'} max {lat[-1] if lat else 'n/a'} ms; outside p50 {med} ms; "
          f"largest gap between one session's frames in the window {max(gaps) if gaps else 'n/a'} ms; "
          f"loader took {t2 - t1:.2f} s")
try:
    r = [l.split() for l in open(f'{out}/rss.txt') if len(l.split()) == 2]
    kb = [int(x[1]) for x in r]
    print(f"daemon RSS: first {kb[0]//1024} MiB, max {max(kb)//1024} MiB, last {kb[-1]//1024} MiB over {len(kb)} s")
except Exception as e:
    print('rss', e)
PY
grep -E 'surlens_gpu_memory_bytes|surlens_frames_total' "$out/metrics-main.txt" | head -6
tar -C "$out" -czf "$out/summaries.tgz" --exclude='frames.csv' --exclude='*.svg' $(cd "$out" && ls -d */ | tr -d /) gpu.txt rss.txt cuda_test.txt 2>/dev/null
