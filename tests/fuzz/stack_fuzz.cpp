// libFuzzer target for the 2-D slice stack reader (PNG through libspng, JPEG through TurboJPEG,
// TIFF through libtiff). The input's first byte picks the format (0: PNG, 1: JPEG, 2: TIFF, by
// value mod 3); the rest is written as two slices of that format (the same bytes twice, so that
// the stack's checks between slices run) in a temp folder of this process under /dev/shm, and the
// folder is read with the default limits. Any crash, sanitizer report or allocation over
// libFuzzer's malloc limit is a bug; surlens::Error is the expected way to refuse an input.
//
//   scripts/fuzz.sh --seconds 60 stack_fuzz
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"

namespace {

std::filesystem::path Folder() {
    return std::filesystem::path("/dev/shm") /
           ("surlens-fuzz-stack-" + std::to_string(static_cast<long>(getpid())));
}

void Write(const std::filesystem::path& path, const std::uint8_t* data, std::size_t size) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    if (size < 1) return 0;
    static const char* const kExt[] = {"png", "jpg", "tif"};
    const char* ext = kExt[data[0] % 3];
    const std::filesystem::path dir = Folder();
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    std::filesystem::create_directories(dir);
    Write(dir / (std::string("slice1.") + ext), data + 1, size - 1);
    Write(dir / (std::string("slice2.") + ext), data + 1, size - 1);
    try {
        const surlens::Volume v = surlens::io::ReadImageStack(dir, surlens::io::StackOptions{},
                                                              surlens::io::ReadOptions{});
        if (v.data.size() != v.ByteCount()) std::abort();
    } catch (const surlens::Error&) {
    }
    std::filesystem::remove_all(dir, ec);
    return 0;
}
