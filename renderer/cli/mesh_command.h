// `surlens-render mesh PATH --iso-value V -o OUT.stl|.ply|.obj [options]`: extracts an
// isosurface mesh from a volume file, optionally keeps the largest component, smooths and
// decimates it, writes it and prints its statistics as one JSON object. See docs/MESH.md.
#pragma once

namespace surlens::cli {

// argv[0] is "mesh". Returns the process exit status (0 ok, 1 error, 2 usage error).
int RunMeshCommand(int argc, char** argv);

}  // namespace surlens::cli

// Callable unqualified from main.cpp.
using surlens::cli::RunMeshCommand;
