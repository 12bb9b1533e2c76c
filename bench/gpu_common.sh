# Sourced by the bench/gpu_*.sh scripts that run on a GPU machine from build-gpu/bundle.tar.xz
# (bench/gpu_bundle.sh). Usage: GPU_OUT_DEFAULT=/tmp/x; . bench/gpu_common.sh
# Sets out (OUT, else GPU_OUT_DEFAULT; created), work (a temp folder) and b (the unpacked bundle),
# writes the card, driver and core count to $out/gpu.txt, and defines run_gpu_tests.
out=${OUT:-$GPU_OUT_DEFAULT}
mkdir -p "$out"
work=$(mktemp -d)
tar -C "$work" -xJf build-gpu/bundle.tar.xz
b=$work/bundle
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$out/gpu.txt" 2>&1
nproc >> "$out/gpu.txt"
cat "$out/gpu.txt"

# The bundle's GPU tests (cuda_test) into $out/cuda_test.txt, with a summary on the console.
run_gpu_tests() {
  echo "== GPU tests"
  LD_LIBRARY_PATH=$b/lib SURLENS_DATA_DIR=$b/data timeout 300 "$b/bin/cuda_test" \
    > "$out/cuda_test.txt" 2>&1
  echo "cuda_test: exit $?"
  grep -E '^\[  (PASSED|FAILED) |GPU TEST SKIPPED|frames of another|FAILED' "$out/cuda_test.txt" |
    head -20
}
