// surlens-bench: the command line.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace surlens::gridbench {

struct Args {
    std::vector<std::string> scenes;  // after ParseArgs: never empty ("all" expanded)
    std::string backend = "cpu";      // as given: "cpu" or "cuda"
    bool cuda = false;
    std::filesystem::path out;
    std::filesystem::path data = "data";
    bool quick = false, images = false;
    bool targets = false;      // --targets: the error targets instead of the grid
    int size = 0, frames = 0;  // after ParseArgs: the defaults applied where 0
    int threads = 0;           // 0: the renderer's default (the bench uses all cores)
    std::string command;       // the command line, for the summary
};

// Parses and checks argv. On error it prints the reason (or the usage) to stderr and returns
// false: the exit status is then 2.
bool ParseArgs(int argc, char** argv, Args* a);

}  // namespace surlens::gridbench
