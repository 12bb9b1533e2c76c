// Shared helpers for the unit tests.
#pragma once

#include <filesystem>
#include <string>

namespace surlens::test {

// Path of a file under the data folder that scripts/setup.sh fills (mricron/, pydicom/).
inline std::filesystem::path DataPath(const std::string& relative) {
    return std::filesystem::path(SURLENS_DATA_DIR) / relative;
}

// A fresh, empty scratch folder for one test, under the build tree.
inline std::filesystem::path ScratchDir(const std::string& name) {
    auto dir = std::filesystem::path(SURLENS_BINARY_DIR) / "test-scratch" / name;
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

}  // namespace surlens::test
