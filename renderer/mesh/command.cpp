#include "renderer/mesh/command.h"

#include <charconv>
#include <chrono>
#include <cstdio>
#include <new>
#include <optional>
#include <system_error>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/mesh/mesh.h"

namespace surlens::mesh {

namespace {

struct UsageError {
    std::string message;
};

struct CliOptions {
    std::string input;
    std::string output;
    std::optional<double> iso;
    int smooth = 0;
    double lambda = 0.5;
    double mu = -0.53;
    std::optional<std::int64_t> decimate;
    bool largest = false;
    std::optional<CropBox> crop;
    int threads = 2;
    std::uint64_t max_triangles = ExtractOptions{}.max_triangles;
    Backend backend = Backend::kAuto;
    bool backend_given = false;
};

bool ParseDouble(const std::string& s, double* v) {
    const char* end = s.data() + s.size();
    const auto r = std::from_chars(s.data(), end, *v);
    return r.ec == std::errc() && r.ptr == end && !s.empty();
}

bool ParseInt(const std::string& s, std::int64_t* v) {
    const char* end = s.data() + s.size();
    const auto r = std::from_chars(s.data(), end, *v);
    return r.ec == std::errc() && r.ptr == end && !s.empty();
}

// "i0:i1,j0:j1,k0:k1" (inclusive voxel indices).
CropBox ParseCrop(const std::string& s) {
    CropBox box;
    std::size_t pos = 0;
    for (int a = 0; a < 3; ++a) {
        const std::size_t comma = a < 2 ? s.find(',', pos) : s.size();
        if (comma == std::string::npos) break;
        const std::string part = s.substr(pos, comma - pos);
        const std::size_t colon = part.find(':');
        if (colon == std::string::npos || !ParseInt(part.substr(0, colon), &box.lo[a]) ||
            !ParseInt(part.substr(colon + 1), &box.hi[a])) {
            throw UsageError{"--crop wants i0:i1,j0:j1,k0:k1 (inclusive voxel indices), got '" + s +
                             "'."};
        }
        pos = comma + 1;
        if (a == 2) return box;
    }
    throw UsageError{"--crop wants i0:i1,j0:j1,k0:k1 (inclusive voxel indices), got '" + s + "'."};
}

CliOptions Parse(const std::vector<std::string>& args, bool* help) {
    CliOptions o;
    *help = false;
    for (std::size_t n = 1; n < args.size(); ++n) {
        std::string arg = args[n];
        std::optional<std::string> inline_value;
        if (arg.size() > 2 && arg.compare(0, 2, "--") == 0) {
            const std::size_t eq = arg.find('=');
            if (eq != std::string::npos) {
                inline_value = arg.substr(eq + 1);
                arg = arg.substr(0, eq);
            }
        }
        auto value = [&]() -> std::string {
            if (inline_value) return *inline_value;
            if (n + 1 >= args.size()) throw UsageError{arg + " needs a value."};
            return args[++n];
        };
        auto int_value = [&](const char* what) -> std::int64_t {
            const std::string v = value();
            std::int64_t x = 0;
            if (!ParseInt(v, &x)) throw UsageError{arg + " wants " + what + ", got '" + v + "'."};
            return x;
        };
        auto double_value = [&]() -> double {
            const std::string v = value();
            double x = 0;
            if (!ParseDouble(v, &x)) throw UsageError{arg + " wants a number, got '" + v + "'."};
            return x;
        };
        if (arg == "-h" || arg == "--help") {
            *help = true;
            return o;
        } else if (arg == "--iso-value" || arg == "--iso") {
            o.iso = double_value();
        } else if (arg == "-o" || arg == "--output") {
            o.output = value();
        } else if (arg == "--smooth") {
            const std::int64_t x = int_value("a number of passes");
            if (x < -1000000000 || x > 1000000000) {
                throw UsageError{"--smooth wants a number of passes, got " + std::to_string(x) +
                                 "."};
            }
            o.smooth = static_cast<int>(x);
        } else if (arg == "--lambda") {
            o.lambda = double_value();
        } else if (arg == "--mu") {
            o.mu = double_value();
        } else if (arg == "--decimate") {
            o.decimate = int_value("a triangle count");
        } else if (arg == "--largest-component") {
            if (inline_value) throw UsageError{"--largest-component takes no value."};
            o.largest = true;
        } else if (arg == "--crop") {
            o.crop = ParseCrop(value());
        } else if (arg == "--threads") {
            const std::int64_t x = int_value("a thread count");
            if (x < 1 || x > 256) throw UsageError{"--threads wants 1 to 256."};
            o.threads = static_cast<int>(x);
        } else if (arg == "--backend") {
            if (!ParseBackend(value(), &o.backend)) {
                throw UsageError{"--backend wants auto, cpu or cuda."};
            }
            o.backend_given = true;
        } else if (arg == "--max-triangles") {
            const std::int64_t x = int_value("a triangle count");
            if (x < 1) throw UsageError{"--max-triangles wants a positive count."};
            o.max_triangles = static_cast<std::uint64_t>(x);
        } else if (!arg.empty() && arg[0] == '-' && arg != "-") {
            throw UsageError{"unknown option '" + arg + "'."};
        } else {
            if (!o.input.empty()) throw UsageError{"more than one input path ('" + arg + "')."};
            o.input = arg;
        }
    }
    if (o.input.empty()) throw UsageError{"no input volume given."};
    if (!o.iso) throw UsageError{"--iso-value is required."};
    if (o.output.empty()) throw UsageError{"-o OUT.stl|.ply|.obj is required."};
    return o;
}

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

const char* MeshUsage() {
    return "usage: surlens-render mesh PATH --iso-value V -o OUT.stl|.ply|.obj [--smooth N] "
           "[--lambda L] [--mu M] [--decimate TRIANGLES] [--largest-component] "
           "[--crop i0:i1,j0:j1,k0:k1] [--threads N] [--max-triangles N] [--backend auto|cpu|cuda]";
}

int RunMeshCli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
               const BackendFactory& backends) {
    CliOptions o;
    try {
        bool help = false;
        o = Parse(args, &help);
        if (help) {
            out << MeshUsage() << "\n";
            return 0;
        }
    } catch (const UsageError& e) {
        err << "surlens-render mesh: " << e.message << "\n" << MeshUsage() << "\n";
        return 2;
    }
    try {
        // Check every option before the (slow) read.
        FormatForPath(o.output);
        SmoothOptions smooth;
        smooth.passes = o.smooth;
        smooth.lambda = o.lambda;
        smooth.mu = o.mu;
        smooth.threads = o.threads;
        ValidateSmoothOptions(smooth);
        DecimateOptions decimate;
        if (o.decimate) {
            if (*o.decimate < 4) {
                Fail(ErrorCode::kInvalidArgument,
                     "mesh decimation: the target must be at least 4 triangles (got " +
                         std::to_string(*o.decimate) + ").");
            }
            decimate.target_triangles = static_cast<std::uint64_t>(*o.decimate);
            decimate.threads = o.threads;
            ValidateDecimateOptions(decimate);
        }
        ExtractOptions extract;
        extract.iso_value = *o.iso;
        extract.crop = o.crop;
        extract.threads = o.threads;
        extract.max_triangles = o.max_triangles;

        std::unique_ptr<Renderer> backend;
        if (backends) {
            std::string why;
            backend = backends(o.backend, &why);
        } else if (o.backend == Backend::kCuda) {
            Fail(ErrorCode::kUnavailable, "--backend cuda: this program has no CUDA backend.");
        }

        using Clock = std::chrono::steady_clock;
        const auto t0 = Clock::now();
        const auto volume = std::make_shared<const Volume>(io::ReadVolume(o.input));
        const auto t1 = Clock::now();
        Mesh mesh = backend ? backend->ExtractIsosurface(volume, extract)
                            : ExtractIsosurface(*volume, extract);
        const auto t2 = Clock::now();
        if (o.largest) KeepLargestComponent(&mesh);
        const auto t3 = Clock::now();
        if (smooth.passes > 0) TaubinSmooth(&mesh, smooth);
        const auto t4 = Clock::now();
        if (o.decimate) Decimate(&mesh, decimate);
        const auto t5 = Clock::now();
        WriteMesh(mesh, o.output);
        const auto t6 = Clock::now();
        const MeshStats s = ComputeStats(mesh);

        char buf[768];
        std::snprintf(buf, sizeof(buf),
                      "{\"triangles\":%llu,\"vertices\":%llu,\"area_mm2\":%.3f,\"volume_mm3\":%.3f,"
                      "\"boundary_edges\":%llu,\"non_manifold_edges\":%llu,"
                      "\"read_ms\":%.1f,\"extract_ms\":%.1f,\"component_ms\":%.1f,"
                      "\"smooth_ms\":%.1f,\"decimate_ms\":%.1f,\"write_ms\":%.1f,"
                      "\"backend\":\"%s\"}",
                      static_cast<unsigned long long>(s.triangles),
                      static_cast<unsigned long long>(s.vertices), s.area_mm2, s.volume_mm3,
                      static_cast<unsigned long long>(s.boundary_edges),
                      static_cast<unsigned long long>(s.non_manifold_edges), Ms(t0, t1), Ms(t1, t2),
                      Ms(t2, t3), Ms(t3, t4), Ms(t4, t5), Ms(t5, t6),
                      backend ? backend->Name().c_str() : "cpu");
        out << buf << "\n";
        return 0;
    } catch (const Error& e) {
        err << "error: " << e.what() << "\n";
    } catch (const std::bad_alloc&) {
        err << "error: out of memory; crop the volume or lower --max-triangles.\n";
    } catch (const std::exception& e) {
        err << "error: " << e.what() << "\n";
    }
    return 1;
}

}  // namespace surlens::mesh
