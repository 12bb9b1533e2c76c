// `surlens-render mesh`: volume file -> isosurface mesh file, as a function over argument strings
// and streams so that it can be tested in-process. renderer/cli/mesh_command.cpp wraps it.
#pragma once

#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "renderer/renderer.h"

namespace surlens::mesh {

// Makes the backend that extracts (--backend auto|cpu|cuda); the CLI passes CreateRenderer.
using BackendFactory = std::function<std::unique_ptr<Renderer>(Backend, std::string* why)>;

// args[0] is "mesh". Returns the exit status: 0 on success (one JSON object on `out`), 2 for a
// usage error (the problem and a usage line on `err`), 1 for any other error (one line on `err`
// beginning "error: "). Without a factory the CPU extractor runs (and --backend cuda is an error).
int RunMeshCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
               const BackendFactory& backends = {});

// The usage line.
const char* MeshUsage();

}  // namespace surlens::mesh
