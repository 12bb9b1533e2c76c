#!/usr/bin/env bash
# The bundle for bench/gpu_h264.sh: the daemon and surlens-loadgen, ch2better, the web client, the
# libraries they link, and Debian's FFmpeg (libavcodec59 ... and every library it needs), all but
# those the GPU machine already has. That machine's `ldconfig -p` output is the second argument
# (a first device run gets it: `ldconfig -p > $OUT/ldconfig.txt`); leaving them out keeps the
# bundle under the device tool's 64 MiB carry limit (49 MB for the 2026-12-22 run).
# Usage: bench/gpu_h264_bundle.sh OUT.tar.xz DEVICE_LDCONFIG.txt
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1
device=$2
work=$(mktemp -d)
b=$work/bundle
mkdir -p "$b/bin" "$b/lib" "$b/data/mricron"
cp build/server/surlens-server build/bench/surlens-loadgen "$b/bin/"
cp -r web-client "$b/"
cp data/mricron/ch2better.nii.gz "$b/data/mricron/"
av=(libavcodec.so.59 libavformat.so.59 libswscale.so.6 libavutil.so.57)
ldconfig -p > "$work/ldconfig.txt"
paths() {
  for bin in "$b"/bin/*; do ldd "$bin" | awk '$3 ~ /^\// {print $3}'; done
  for so in "${av[@]}"; do
    p=$(awk -v s="$so" '$1 == s {print $NF; exit}' "$work/ldconfig.txt")
    echo "$p"
    ldd "$p" | awk '$3 ~ /^\// {print $3}'
  done
}
paths | sort -u | while read -r lib; do
  name=$(basename "$lib")
  grep -q "^	$name " "$device" || cp -L "$lib" "$b/lib/"
done
# Only Debian's libxml2 (which the device has in its own build) wanted ICU 72.
rm -f "$b"/lib/libicu*.so.72
tar -C "$work" -cJf "$out" bundle
rm -rf "$work"
du -h "$out"
