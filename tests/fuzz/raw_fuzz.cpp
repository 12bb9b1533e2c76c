// libFuzzer target for the raw reader (headerless voxels described by a RawHeader). The input's
// first 8 bytes are the header: dims (3 bytes, 1..256 each), the scalar type (byte mod the number
// of types), byte order (low bit), the offset (2 bytes, little endian) and a spare byte; the rest
// is the file, written to a temp file of this process under /dev/shm and read with the default
// limits. Any crash, sanitizer report or allocation over libFuzzer's malloc limit is a bug;
// surlens::Error is the expected way to refuse an input.
//
//   scripts/fuzz.sh --seconds 60 raw_fuzz
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    if (size < 8) return 0;
    static constexpr surlens::ScalarType kTypes[] = {
        surlens::ScalarType::kU8,  surlens::ScalarType::kI8,  surlens::ScalarType::kU16,
        surlens::ScalarType::kI16, surlens::ScalarType::kU32, surlens::ScalarType::kI32,
        surlens::ScalarType::kF32, surlens::ScalarType::kF64};
    surlens::io::RawHeader h;
    h.dims = {data[0] + 1, data[1] + 1, data[2] + 1};
    h.type = kTypes[data[3] % (sizeof(kTypes) / sizeof(kTypes[0]))];
    h.big_endian = (data[4] & 1) != 0;
    h.offset = static_cast<std::uint64_t>(data[5]) | (static_cast<std::uint64_t>(data[6]) << 8);
    const std::filesystem::path path =
        std::filesystem::path("/dev/shm") /
        ("surlens-fuzz-raw-" + std::to_string(static_cast<long>(getpid())) + ".raw");
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size > 8 && std::fwrite(data + 8, 1, size - 8, f) != size - 8) std::abort();
    std::fclose(f);
    try {
        const surlens::Volume v = surlens::io::ReadRaw(path, h, surlens::io::ReadOptions{});
        if (v.data.size() != v.ByteCount()) std::abort();
    } catch (const surlens::Error&) {
    }
    std::error_code ec;
    std::filesystem::remove(path, ec);
    return 0;
}
