// libFuzzer target for the NIfTI reader: every input is written to a file in /dev/shm (unique per
// process) named .nii and read with ReadNifti; surlens::Error is the expected way to refuse it.
// An input that starts with the gzip magic goes through the gzip path of ByteSource.
//
// Build by hand:
//   clang++ -std=c++20 -fsanitize=fuzzer,address -I. tests/fuzz/nifti_fuzz.cpp \
//       renderer/io/nifti.cpp renderer/io/source.cpp renderer/volume.cpp renderer/error.cpp -lz
// or link against surlens_renderer.

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"

namespace {

const std::filesystem::path& FuzzPath() {
    static const std::filesystem::path path = [] {
        const char* dir = std::getenv("NIFTI_FUZZ_DIR");
        const std::filesystem::path base = dir ? dir : "/dev/shm";
        return base / ("surlens_nifti_fuzz_" + std::to_string(getpid()) + ".nii");
    }();
    static const bool cleanup_registered = [] {
        std::atexit([] {
            std::error_code ec;
            std::filesystem::remove(FuzzPath(), ec);
        });
        return true;
    }();
    (void)cleanup_registered;
    return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::filesystem::path& path = FuzzPath();
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return 0;
    const bool written = std::fwrite(data, 1, size, f) == size;
    std::fclose(f);
    if (!written) return 0;

    surlens::io::ReadOptions options;
    // Small limits keep every run fast and bounded; the code paths are those of the defaults.
    options.limits.max_dim = 4096;
    options.limits.max_voxels = 1u << 24;
    options.limits.max_bytes = 1u << 26;
    // Frame 0 mostly; a set top bit in the last byte picks frame 0..3 to exercise frame selection.
    if (size > 0 && (data[size - 1] & 0x80)) options.frame = data[size - 1] & 0x03;
    try {
        const surlens::Volume volume = surlens::io::ReadNifti(path, options);
        // The result must be self-consistent.
        volume.Validate("fuzz");
        if (volume.data.size() != volume.ByteCount()) std::abort();
        (void)volume.ValueRange();
    } catch (const surlens::Error&) {
        // Refused with a message: fine.
    }
    return 0;
}
