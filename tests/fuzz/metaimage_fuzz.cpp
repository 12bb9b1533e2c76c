// libFuzzer target for the MetaImage reader. Each input is written to input.mha in a temp folder
// of this process under /dev/shm (so ElementDataFile can only name files there) and read with the
// default limits: any crash, sanitizer report or allocation over libFuzzer's malloc limit is a bug;
// surlens::Error is the expected way to refuse an input.
//
//   clang++ -std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -I/work/main \
//       tests/fuzz/metaimage_fuzz.cpp renderer/io/metaimage.cpp renderer/io/source.cpp \
//       renderer/volume.cpp renderer/error.cpp -lz -lspng -lturbojpeg -ltiff -o metaimage_fuzz
//   ./metaimage_fuzz -max_total_time=60 CORPUS_DIR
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
           ("surlens-fuzz-mha-" + std::to_string(static_cast<long>(getpid())));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::filesystem::path dir = Folder();
    std::filesystem::create_directories(dir);
    const std::filesystem::path path = dir / "input.mha";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
    try {
        const surlens::Volume v = surlens::io::ReadMetaImage(path, surlens::io::ReadOptions{});
        if (v.data.size() != v.ByteCount()) std::abort();
    } catch (const surlens::Error&) {
    }
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    return 0;
}
