// `surlens-render mesh`: volume file -> isosurface mesh file, as a function over argument strings
// and streams so that it can be tested in-process. renderer/cli/mesh_command.cpp wraps it.
#pragma once

#include <ostream>
#include <string>
#include <vector>

namespace surlens::mesh {

// args[0] is "mesh". Returns the exit status: 0 on success (one JSON object on `out`), 2 for a
// usage error (the problem and a usage line on `err`), 1 for any other error (one line on `err`
// beginning "error: ").
int RunMeshCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// The usage line.
const char* MeshUsage();

}  // namespace surlens::mesh
