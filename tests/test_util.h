// Shared helpers for the unit tests.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace surlens::test {

// Path of a file under the data folder that scripts/setup.sh fills (mricron/, pydicom/). The
// environment variable SURLENS_DATA_DIR overrides the folder baked in at build time (test binaries
// carried to another machine).
inline std::filesystem::path DataPath(const std::string& relative) {
    const char* env = std::getenv("SURLENS_DATA_DIR");
    return std::filesystem::path(env && *env ? env : SURLENS_DATA_DIR) / relative;
}

// A fresh, empty scratch folder for one test, under the build tree.
inline std::filesystem::path ScratchDir(const std::string& name) {
    auto dir = std::filesystem::path(SURLENS_BINARY_DIR) / "test-scratch" / name;
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

}  // namespace surlens::test
