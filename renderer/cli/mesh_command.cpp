#include "renderer/cli/mesh_command.h"

#include <iostream>
#include <string>
#include <vector>

#include "renderer/mesh/command.h"

namespace surlens::cli {

int RunMeshCommand(int argc, char** argv) {
    std::vector<std::string> args;
    args.reserve(static_cast<std::size_t>(argc));
    for (int n = 0; n < argc; ++n) args.emplace_back(argv[n] ? argv[n] : "");
    return mesh::RunMeshCli(args, std::cout, std::cerr,
                            [](Backend b, std::string* why) { return CreateRenderer(b, why); });
}

}  // namespace surlens::cli
