// libFuzzer target for the VTK ImageData (.vti) reader. Each input is written to input.vti in a
// temp folder of this process under /dev/shm and read with the default limits: any crash,
// sanitizer report or allocation over libFuzzer's malloc limit is a bug; surlens::Error is the
// expected way to refuse an input.
//
//   scripts/fuzz.sh --seconds 60 vti_fuzz
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "renderer/error.h"
#include "renderer/io/reader.h"

namespace {

// This process's folder, created for each input and removed after it: libFuzzer may end the
// process without running exit handlers, so nothing is left behind between runs.
std::filesystem::path Folder() {
    return std::filesystem::path("/dev/shm") /
           ("surlens-fuzz-vti-" + std::to_string(static_cast<long>(getpid())));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::filesystem::path dir = Folder();
    std::filesystem::create_directories(dir);
    const std::filesystem::path path = dir / "input.vti";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
    try {
        const surlens::Volume v = surlens::io::ReadVti(path, surlens::io::ReadOptions{});
        if (v.data.size() != v.ByteCount()) std::abort();
    } catch (const surlens::Error&) {
    }
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    return 0;
}
