#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan) into ./build-fuzz and runs each for a while on
# its seed corpus. Usage: scripts/fuzz.sh [--seconds N] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=15
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DSURLENS_BUILD_FUZZERS=ON -DSURLENS_BUILD_TESTS=ON -DSURLENS_BUILD_SERVER=OFF \
  -DSURLENS_ENABLE_CUDA=OFF >/dev/null
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(ls tests/fuzz/*_fuzz.cpp | xargs -n1 basename | sed 's/\.cpp$//')
fi
cmake --build build-fuzz -j "${SURLENS_JOBS:-$(nproc)}" --target "${targets[@]}"
# Seed corpora made from the real data (scripts/setup.sh fetched it).
seeds_root=build-fuzz/seeds
mkdir -p "$seeds_root"
[ -d "$seeds_root/nifti" ] || /usr/bin/python3 tests/fixtures/make_nifti_fuzz_seeds.py data/mricron/ch2.nii.gz "$seeds_root/nifti" >/dev/null
if [ ! -d "$seeds_root/dicom" ]; then
  mkdir -p "$seeds_root/dicom"
  cp data/pydicom/{CT_small,MR_small,MR_small_RLE,MR_small_jpeg_ls_lossless,JPEG-lossy,rtdose,no_meta}.dcm "$seeds_root/dicom/" 2>/dev/null || true
fi
if [ ! -d "$seeds_root/metaimage" ]; then
  mkdir -p "$seeds_root/metaimage"
  printf 'ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 1 2\nOffset = 0 0 0\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n' > "$seeds_root/metaimage/u8.mha"
  printf '\001\002\003\004\005\006\007\010' >> "$seeds_root/metaimage/u8.mha"
  printf 'NDims = 2\nDimSize = 2 1\nElementType = MET_SHORT\nBinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n\000\001\000\002' > "$seeds_root/metaimage/i16.mha"
fi
if [ ! -d "$seeds_root/vti" ]; then
  mkdir -p "$seeds_root/vti"
  cat > "$seeds_root/vti/ascii.vti" <<'VTI'
<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt32">
  <ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 1 1" Direction="1 0 0 0 1 0 0 0 1">
    <Piece Extent="0 1 0 1 0 1">
      <PointData Scalars="s"><DataArray type="UInt8" Name="s" format="ascii">1 2 3 4 5 6 7 8</DataArray></PointData>
    </Piece>
  </ImageData>
</VTKFile>
VTI
  cat > "$seeds_root/vti/binary.vti" <<'VTI'
<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt32">
  <ImageData WholeExtent="0 1 0 0 0 0" Origin="0 0 0" Spacing="1 1 1">
    <Piece Extent="0 1 0 0 0 0">
      <PointData Scalars="s"><DataArray type="Int16" Name="s" format="binary">BAAAAAEAAgA=</DataArray></PointData>
    </Piece>
  </ImageData>
</VTKFile>
VTI
fi
# 2-D stacks: the first byte picks the format (0 PNG, 1 JPEG, 2 TIFF), small real encodings of a
# Colin27 slice follow (Pillow writes them).
if [ ! -d "$seeds_root/stack" ]; then
  mkdir -p "$seeds_root/stack"
  /usr/bin/python3 - "$seeds_root/stack" data/mricron/ch2.nii.gz <<'PY'
import gzip, io, struct, sys
from PIL import Image
out, nii = sys.argv[1], sys.argv[2]
raw = gzip.open(nii).read()
off = int(struct.unpack('<f', raw[108:112])[0])
nx, ny = struct.unpack('<hh', raw[42:46])
z = 90
plane = raw[off + z * nx * ny: off + (z + 1) * nx * ny]
img = Image.frombytes('L', (nx, ny), plane).crop((60, 60, 92, 84))
for code, fmt, opts in ((0, 'PNG', {}), (1, 'JPEG', {'quality': 80}), (2, 'TIFF', {}),
                        (2, 'TIFF', {'compression': 'tiff_deflate'})):
    b = io.BytesIO()
    img.save(b, fmt, **opts)
    name = f'{out}/{fmt.lower()}-{len(b.getvalue())}.bin'
    open(name, 'wb').write(bytes([code]) + b.getvalue())
rgb = Image.merge('RGB', (img, img, img))
b = io.BytesIO(); rgb.save(b, 'PNG')
open(f'{out}/png-rgb.bin', 'wb').write(bytes([0]) + b.getvalue())
PY
fi
# Raw: 8 header bytes (dims - 1, type, byte order, offset u16 LE, spare), then the voxels.
if [ ! -d "$seeds_root/raw" ]; then
  mkdir -p "$seeds_root/raw"
  printf '\001\001\001\000\000\000\000\000\001\002\003\004\005\006\007\010' > "$seeds_root/raw/u8.bin"
  printf '\001\000\000\003\001\004\000\000HEAD\000\001\000\002' > "$seeds_root/raw/i16be.bin"
fi
# A crashing input is written to build-fuzz/artifacts/ (not the repository root), named after its
# target; the run then fails (pipefail) and the last lines name the file.
mkdir -p build-fuzz/artifacts
for t in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$t
  mkdir -p "$corpus"
  seeds=$seeds_root/${t%_fuzz}
  echo "fuzz: $t for ${seconds}s"
  build-fuzz/tests/fuzz/$t -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -max_len=1048576 -print_final_stats=1 -artifact_prefix="build-fuzz/artifacts/$t-" \
    "$corpus" $( [ -d "$seeds" ] && echo "$seeds" ) 2>&1 | tail -n 12
done
