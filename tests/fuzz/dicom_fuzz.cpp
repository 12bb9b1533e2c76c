// libFuzzer target for the DICOM reader. DCMTK reads files, so each input is written to a
// per-process file in /dev/shm and read as a single DICOM object (header pass, geometry, decoding
// through DCMTK's JPEG / JPEG-LS / RLE codecs). Only surlens::Error may leave the reader.
//
//   scripts/fuzz.sh --seconds 60 dicom_fuzz   (builds every reader into build-fuzz, then runs)
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"

namespace {
// The per-process input file, removed at exit (the handler is registered after the string is
// constructed, so it runs before the string is destroyed).
const std::string& InputPath() {
    static const std::string path =
        "/dev/shm/surlens-dicom-fuzz-" + std::to_string(::getpid()) + ".dcm";
    static const bool registered = [] {
        return std::atexit([] { std::remove(InputPath().c_str()); }) == 0;
    }();
    (void)registered;
    return path;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string& path = InputPath();
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return 0;
    const bool written = std::fwrite(data, 1, size, f) == size;
    std::fclose(f);
    if (!written) return 0;
    try {
        const surlens::Volume v = surlens::io::ReadDicomSeries(path, {});
        // Touch the result so that a bad size or geometry shows up under the sanitizer.
        if (!v.data.empty()) {
            volatile std::uint8_t sink = v.data.front();
            sink = v.data.back();
            (void)sink;
        }
        v.Validate("fuzz");
    } catch (const surlens::Error&) {
        // Expected for malformed input.
    }
    return 0;
}
