#!/bin/sh
# C-STORE receive rate: SurLens's DICOM node (--dicom-port) against DCMTK's storescp, the same
# series sent by the same storescu, on loopback, in the same run.
#
# usage: bench/dicom_receive.sh [BUILD_DIR] [REPEATS]
#
# Series (written at run time from Colin27 by tests/fixtures/make_dicom_series.py):
#   axial  40 MR slices, 112x96 u16 (~22 KB each): the per-instance cost
#   large  200 CT slices, 512x512 i16 (~512 KB each): the byte rate
# Both receivers write every instance to disk; SurLens also checks each one and renames it into
# its archive. TCP_NODELAY=1 for storescu and storescp (DCMTK leaves Nagle's algorithm on; SurLens
# sets it itself). storescp binds every interface, so everything runs in a private network
# namespace with only loopback up (unshare -n, as root).
# Prints one Markdown table row per receiver and series: best of REPEATS (default 3).
set -eu

BUILD=${1:-build}
REPEATS=${2:-3}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SERVER=$(cd "$BUILD" 2>/dev/null && pwd)/server/surlens-server

need() { command -v "$1" >/dev/null 2>&1 || { echo "dicom_receive.sh: $1 is missing: install the Debian package $2" >&2; exit 1; }; }
need storescu dcmtk
need storescp dcmtk
need unshare util-linux
need ip iproute2
need /usr/bin/python3 python3
[ -x "$SERVER" ] || { echo "dicom_receive.sh: no $SERVER: build the surlens-server target" >&2; exit 1; }
/usr/bin/python3 -c 'import numpy, pydicom' 2>/dev/null ||
    { echo "dicom_receive.sh: install python3-numpy and python3-pydicom" >&2; exit 1; }

if [ "${SURLENS_BENCH_NETNS:-}" != 1 ]; then
    exec env SURLENS_BENCH_NETNS=1 unshare -n sh -c 'ip link set lo up && exec sh "$0" "$@"' \
        "$0" "$BUILD" "$REPEATS"
fi

WORK=$(mktemp -d /tmp/surlens-dicom-bench.XXXXXX)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$WORK"' EXIT
/usr/bin/python3 "$ROOT/tests/fixtures/make_dicom_series.py" "$ROOT/data" "$WORK/series" axial large >/dev/null

now() { date +%s.%N; }

# send SERIES PORT AE -> seconds
send() {
    t0=$(now)
    TCP_NODELAY=1 storescu -aec "$3" +sd +r 127.0.0.1 "$2" "$WORK/series/$1" >"$WORK/storescu.log" 2>&1 ||
        { cat "$WORK/storescu.log" >&2; exit 1; }
    t1=$(now)
    echo "$t1 - $t0" | bc -l
}

row() {  # receiver series seconds
    n=$(ls "$WORK/series/$2" | wc -l)
    bytes=$(du -cb "$WORK/series/$2"/* | tail -1 | cut -f1)
    printf '| %s | %s (%d instances, %.1f MB) | %.3f s | %.0f | %.1f |\n' "$1" "$2" "$n" \
        "$(echo "$bytes / 1000000" | bc -l)" "$3" "$(echo "$n / $3" | bc -l)" \
        "$(echo "$bytes / 1000000 / $3" | bc -l)"
}

best() {  # receiver series: REPEATS fresh receives, the fastest
    b=""
    for _ in $(seq "$REPEATS"); do
        rm -rf "$WORK/recv" && mkdir -p "$WORK/recv"
        if [ "$1" = storescp ]; then
            TCP_NODELAY=1 storescp -aet STORESCP -od "$WORK/recv" --max-pdu 131072 11113 &
            pid=$!
            sleep 0.3
            s=$(send "$2" 11113 STORESCP)
        else
            "$SERVER" --no-demo --grpc-port 0 --http-port 0 --state-dir "$WORK/recv" \
                --dicom-port 11112 --dicom-accept-any --ports-file "$WORK/ports.json" \
                >"$WORK/server.log" 2>&1 &
            pid=$!
            while [ ! -s "$WORK/ports.json" ]; do sleep 0.05; done
            s=$(send "$2" 11112 SURLENS)
            rm -f "$WORK/ports.json"
        fi
        kill "$pid"
        wait "$pid" 2>/dev/null || true
        if [ -z "$b" ] || [ "$(echo "$s < $b" | bc -l)" = 1 ]; then b=$s; fi
    done
    row "$1" "$2" "$b"
}

echo "CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores"
echo "| receiver | series | storescu wall | instances/s | MB/s |"
echo "|---|---|---|---|---|"
for series in axial large; do
    best storescp "$series"
    best surlens "$series"
done
