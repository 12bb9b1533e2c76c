#!/usr/bin/env bash
# What an inter-frame codec would gain over the per-frame JPEG that interactive frames use today:
# a rotation of Colin27 ch2better (FRAMES frames, STEP degrees apart, at the 960x540 that a 1080p
# view's interactive frame is rendered and sent at), rendered losslessly by surlens-render (CPU,
# 1-voxel step as the interactive level), then
#   - each frame as JPEG 85 (libjpeg-turbo through surlens-render, 4:2:0: what the daemon sends),
#   - the sequence as H.264 (libx264 through Debian's ffmpeg, -tune zerolatency: no B-frames, no
#     look-ahead, so no frame waits for a later one), at several CRF values, one encoder thread.
# For each: mean PSNR against the lossless frames (ffmpeg's psnr filter, Y/U/V weighted as ffmpeg
# reports "average"), bytes per frame, and encode time per frame. docs/BENCHMARKS.md has the figures.
# Usage: bench/h264_study.sh [OUT_DIR (default /tmp/surlens-h264)] [FRAMES (60)] [STEP (2)]
set -euo pipefail
cd "$(dirname "$0")/.."
CLI=${CLI:-build/renderer/cli/surlens-render}
out=${1:-/tmp/surlens-h264}
frames=${2:-60}
step=${3:-2}
vol=data/mricron/ch2better.nii.gz
rm -rf "$out" && mkdir -p "$out/png" "$out/jpg"
for i in $(seq 0 $((frames - 1))); do
  az=$((i * step))
  n=$(printf %03d "$i")
  for fmt in png jpeg; do
    ext=$([ $fmt = png ] && echo png || echo jpg)
    "$CLI" render "$vol" -o "$out/$ext/$n.$ext" --size 960x540 --quality still --step 0.5 \
      --azimuth "$az" --elevation 10 --format $fmt --jpeg-quality 85 --backend cpu \
      > "$out/$ext/$n.json" 2> /dev/null
  done
done
psnr() {  # DISTORTED_INPUT_ARGS... -> mean PSNR (dB) against the PNG frames
  ffmpeg -hide_banner -nostats "$@" -framerate 30 -i "$out/png/%03d.png" \
    -lavfi "[0:v]format=yuv444p[a];[1:v]format=yuv444p[b];[a][b]psnr" -f null - 2>&1 |
    sed -n 's/.*PSNR.* average:\([0-9.inf]*\).*/\1/p' | tail -1
}
jpeg_bytes=$(cat "$out"/jpg/*.jpg | wc -c)
jpeg_ms=$(/usr/bin/python3 -c "import json,glob,statistics;print(round(statistics.median(json.load(open(f))['encode_ms'] for f in glob.glob('$out/jpg/*.json')),2))")
echo "| codec | setting | mean PSNR dB | bytes/frame | encode ms/frame |"
echo "|---|---|---|---|---|"
echo "| JPEG (libjpeg-turbo) | q85 4:2:0, every frame | $(psnr -framerate 30 -i "$out/jpg/%03d.jpg") | $((jpeg_bytes / frames)) | $jpeg_ms (median) |"
for crf in 18 23 28 33; do
  for preset in ultrafast veryfast; do
    mp4="$out/crf$crf-$preset.mp4"
    t0=$(date +%s%N)
    ffmpeg -hide_banner -loglevel error -y -framerate 30 -i "$out/png/%03d.png" -c:v libx264 \
      -preset $preset -tune zerolatency -crf $crf -pix_fmt yuv420p -threads 1 -g 600 "$mp4"
    t1=$(date +%s%N)
    bytes=$(stat -c %s "$mp4")
    # The PNG decode is part of t1 - t0; it is measured alone below and taken off.
    echo "| H.264 (libx264) | CRF $crf, $preset, zerolatency | $(psnr -i "$mp4") | $((bytes / frames)) | $(( (t1 - t0) / frames / 1000 ))us |"
  done
done
t0=$(date +%s%N)
ffmpeg -hide_banner -loglevel error -y -framerate 30 -i "$out/png/%03d.png" -f null - 
t1=$(date +%s%N)
echo "(PNG decode alone: $(( (t1 - t0) / frames / 1000 ))us per frame, included in the H.264 times above)"
