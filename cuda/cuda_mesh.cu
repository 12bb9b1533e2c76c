// Marching tetrahedra on the GPU, the same method as renderer/mesh/marching.cpp in four passes
// over the padded sample lattice of the crop box (one padding sample on each side, outside):
//   1. classify: per sample, the inside mask of the cell it is corner 0 of (8 texel reads); from
//      it the number of surface vertices on the sample's 7 forward lattice edges and the cell's
//      triangle count;
//   2. scan: exclusive prefix sums of both counts (CUB) give every vertex and triangle its slot,
//      so a vertex is identified by (sample, direction) and welded by construction;
//   3. vertices: the CPU's placement rule (linear interpolation, clamped to [0.01, 0.99] of the
//      edge, half way at padding or non-finite samples), in double, in patient space;
//   4. triangles: the CPU's oriented case tables and its quad split (shorter diagonal); then
//      area-weighted vertex normals, summed in a fixed order.
// This file is compiled without FMA contraction (cuda/CMakeLists.txt), so the arithmetic is the
// CPU's operation for operation.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <cub/device/device_scan.cuh>
#include <mutex>
#include <string>

#include "cuda/cuda_check.h"
#include "cuda/cuda_mesh.h"
#include "cuda/device_memory.h"
#include "cuda/launch.cuh"
#include "renderer/error.h"
#include "renderer/mesh/marching_tables.h"

namespace surlens::cuda {

namespace {

struct DeviceTables {
    int corners[6][4];
    int count[6][16];
    int edges[6][16][4];
    int tet_edges[6][2];
};

__constant__ DeviceTables c_tables;

struct Lattice {
    int p0, p1, p2;     // padded lattice size
    int lo0, lo1, lo2;  // crop box origin (voxel index of lattice sample 1)
    double slope, intercept, iso;
    double origin[3];
    double m[3][3];  // index -> LPS: column a is axis a times spacing a
    int flip;        // the map's determinant is negative: reverse the winding
};

constexpr const char* kContext = "CUDA mesh extraction";

void Check(cudaError_t e, const char* what) { CheckCuda(e, kContext, what); }

// Real value of lattice sample (gx, gy, gz); NaN for padding and non-finite data.
template <typename Texel>
__device__ double SampleReal(cudaTextureObject_t tex, const Lattice& L, int gx, int gy, int gz) {
    if (gx < 1 || gy < 1 || gz < 1 || gx > L.p0 - 2 || gy > L.p1 - 2 || gz > L.p2 - 2) return NAN;
    const Texel v = tex3D<Texel>(tex, static_cast<float>(L.lo0 + gx - 1) + 0.5f,
                                 static_cast<float>(L.lo1 + gy - 1) + 0.5f,
                                 static_cast<float>(L.lo2 + gz - 1) + 0.5f);
    const double r = static_cast<double>(v) * L.slope + L.intercept;
    return isfinite(r) ? r : NAN;
}

// Inside: real value >= iso, as on the CPU (padding and NaN are outside, +inf is inside).
template <typename Texel>
__device__ int Inside(cudaTextureObject_t tex, const Lattice& L, int gx, int gy, int gz) {
    if (gx < 1 || gy < 1 || gz < 1 || gx > L.p0 - 2 || gy > L.p1 - 2 || gz > L.p2 - 2) return 0;
    const Texel v = tex3D<Texel>(tex, static_cast<float>(L.lo0 + gx - 1) + 0.5f,
                                 static_cast<float>(L.lo1 + gy - 1) + 0.5f,
                                 static_cast<float>(L.lo2 + gz - 1) + 0.5f);
    return static_cast<double>(v) * L.slope + L.intercept >= L.iso ? 1 : 0;
}

// Bits d-1 (d = 1..7) of the edges from corner 0 to corner d that the surface crosses.
__device__ __forceinline__ unsigned EdgeBits(unsigned mask) {
    return ((mask >> 1) ^ ((mask & 1u) ? 0x7Fu : 0u)) & 0x7Fu;
}

__device__ __forceinline__ void Coords(std::uint64_t n, const Lattice& L, int* gx, int* gy,
                                       int* gz) {
    *gx = static_cast<int>(n % static_cast<std::uint64_t>(L.p0));
    const std::uint64_t r = n / static_cast<std::uint64_t>(L.p0);
    *gy = static_cast<int>(r % static_cast<std::uint64_t>(L.p1));
    *gz = static_cast<int>(r / static_cast<std::uint64_t>(L.p1));
}

template <typename Texel>
__global__ void ClassifyKernel(cudaTextureObject_t tex, Lattice L, std::uint64_t samples,
                               std::uint8_t* masks, std::uint32_t* vcount, std::uint32_t* tcount) {
    const std::uint64_t n = blockIdx.x * static_cast<std::uint64_t>(blockDim.x) + threadIdx.x;
    if (n >= samples) return;
    int gx, gy, gz;
    Coords(n, L, &gx, &gy, &gz);
    unsigned mask = 0;
    for (int c = 0; c < 8; ++c) {
        mask |= static_cast<unsigned>(
                    Inside<Texel>(tex, L, gx + (c & 1), gy + ((c >> 1) & 1), gz + ((c >> 2) & 1)))
                << c;
    }
    masks[n] = static_cast<std::uint8_t>(mask);
    vcount[n] = static_cast<std::uint32_t>(__popc(EdgeBits(mask)));
    std::uint32_t t = 0;
    if (gx < L.p0 - 1 && gy < L.p1 - 1 && gz < L.p2 - 1 && mask != 0 && mask != 255) {
        for (int tet = 0; tet < 6; ++tet) {
            int tcase = 0;
            for (int v = 0; v < 4; ++v) tcase |= ((mask >> c_tables.corners[tet][v]) & 1) << v;
            const int k = c_tables.count[tet][tcase];
            t += k == 3 ? 1u : (k == 4 ? 2u : 0u);
        }
    }
    tcount[n] = t;
}

template <typename Texel>
__global__ void VertexKernel(cudaTextureObject_t tex, Lattice L, std::uint64_t samples,
                             const std::uint8_t* masks, const std::uint32_t* voff, float3* out) {
    const std::uint64_t n = blockIdx.x * static_cast<std::uint64_t>(blockDim.x) + threadIdx.x;
    if (n >= samples) return;
    const unsigned bits = EdgeBits(masks[n]);
    if (!bits) return;
    int gx, gy, gz;
    Coords(n, L, &gx, &gy, &gz);
    const double va = SampleReal<Texel>(tex, L, gx, gy, gz);
    std::uint32_t slot = voff[n];
    for (int d = 1; d < 8; ++d) {
        if (!((bits >> (d - 1)) & 1u)) continue;
        const int dx = d & 1, dy = (d >> 1) & 1, dz = (d >> 2) & 1;
        const double vb = SampleReal<Texel>(tex, L, gx + dx, gy + dy, gz + dz);
        double t = 0.5;
        if (isfinite(va) && isfinite(vb)) {
            t = (L.iso - va) / (vb - va);
            t = fmin(fmax(t, mesh::kMinEdgeFraction), 1.0 - mesh::kMinEdgeFraction);
        }
        const double ijk[3] = {static_cast<double>(L.lo0 + gx - 1) + t * dx,
                               static_cast<double>(L.lo1 + gy - 1) + t * dy,
                               static_cast<double>(L.lo2 + gz - 1) + t * dz};
        float p[3];
        for (int c = 0; c < 3; ++c) {
            p[c] = static_cast<float>(L.origin[c] + L.m[c][0] * ijk[0] + L.m[c][1] * ijk[1] +
                                      L.m[c][2] * ijk[2]);
        }
        out[slot++] = make_float3(p[0], p[1], p[2]);
    }
}

__device__ __forceinline__ double Dist2(float3 a, float3 b) {
    const double dx = static_cast<double>(a.x) - b.x;
    const double dy = static_cast<double>(a.y) - b.y;
    const double dz = static_cast<double>(a.z) - b.z;
    return dx * dx + dy * dy + dz * dz;
}

__global__ void TriangleKernel(Lattice L, std::uint64_t samples, const std::uint8_t* masks,
                               const std::uint32_t* voff, const std::uint32_t* toff,
                               const float3* positions, uint3* out) {
    const std::uint64_t n = blockIdx.x * static_cast<std::uint64_t>(blockDim.x) + threadIdx.x;
    if (n >= samples) return;
    std::uint32_t slot = toff[n];
    if (toff[n + 1] == slot) return;
    const unsigned mask = masks[n];
    const std::uint64_t sx = 1, sy = static_cast<std::uint64_t>(L.p0),
                        sz = static_cast<std::uint64_t>(L.p0) * L.p1;
    auto emit = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
        out[slot++] = L.flip ? make_uint3(a, c, b) : make_uint3(a, b, c);
    };
    for (int tet = 0; tet < 6; ++tet) {
        int tcase = 0;
        for (int v = 0; v < 4; ++v) tcase |= ((mask >> c_tables.corners[tet][v]) & 1) << v;
        const int count = c_tables.count[tet][tcase];
        if (count == 0) continue;
        std::uint32_t ids[4];
        for (int k = 0; k < count; ++k) {
            const int e = c_tables.edges[tet][tcase][k];
            const int cp = c_tables.corners[tet][c_tables.tet_edges[e][0]];
            const int cq = c_tables.corners[tet][c_tables.tet_edges[e][1]];
            const int d = cp ^ cq;
            const std::uint64_t s = n + (cp & 1) * sx + ((cp >> 1) & 1) * sy + ((cp >> 2) & 1) * sz;
            const unsigned below = EdgeBits(masks[s]) & ((1u << (d - 1)) - 1u);
            ids[k] = voff[s] + static_cast<std::uint32_t>(__popc(below));
        }
        if (count == 3) {
            emit(ids[0], ids[1], ids[2]);
        } else if (Dist2(positions[ids[0]], positions[ids[2]]) <=
                   Dist2(positions[ids[1]], positions[ids[3]])) {
            emit(ids[0], ids[1], ids[2]);
            emit(ids[0], ids[2], ids[3]);
        } else {
            emit(ids[1], ids[2], ids[3]);
            emit(ids[1], ids[3], ids[0]);
        }
    }
}

// Area-weighted vertex normals, deterministic: the triangles holding the vertex on edge
// (sample, d) all lie in the cells sample - o with o & d == 0 (the edge's corner in that cell), so
// each vertex sums its faces in a fixed order (cells by o, then triangle slot), with the CPU's
// ComputeNormals arithmetic per face (double cross product, float accumulation, double length).
__global__ void NormalKernel(Lattice L, std::uint64_t samples, const std::uint8_t* masks,
                             const std::uint32_t* voff, const std::uint32_t* toff,
                             const float3* positions, const uint3* triangles, float3* normals) {
    const std::uint64_t n = blockIdx.x * static_cast<std::uint64_t>(blockDim.x) + threadIdx.x;
    if (n >= samples) return;
    const unsigned bits = EdgeBits(masks[n]);
    if (!bits) return;
    int gx, gy, gz;
    Coords(n, L, &gx, &gy, &gz);
    std::uint32_t id = voff[n];
    for (int d = 1; d < 8; ++d) {
        if (!((bits >> (d - 1)) & 1u)) continue;
        float acc[3] = {0.f, 0.f, 0.f};
        for (int o = 0; o < 8; ++o) {
            if (o & d) continue;
            const int cx = gx - (o & 1), cy = gy - ((o >> 1) & 1), cz = gz - ((o >> 2) & 1);
            if (cx < 0 || cy < 0 || cz < 0 || cx > L.p0 - 2 || cy > L.p1 - 2 || cz > L.p2 - 2) {
                continue;
            }
            const std::uint64_t c =
                static_cast<std::uint64_t>(cx) +
                static_cast<std::uint64_t>(L.p0) *
                    (static_cast<std::uint64_t>(cy) + static_cast<std::uint64_t>(L.p1) * cz);
            for (std::uint32_t t = toff[c]; t < toff[c + 1]; ++t) {
                const uint3 tri = triangles[t];
                if (tri.x != id && tri.y != id && tri.z != id) continue;
                const float3 p0 = positions[tri.x], p1 = positions[tri.y], p2 = positions[tri.z];
                const double ux = static_cast<double>(p1.x) - p0.x,
                             uy = static_cast<double>(p1.y) - p0.y,
                             uz = static_cast<double>(p1.z) - p0.z;
                const double vx = static_cast<double>(p2.x) - p0.x,
                             vy = static_cast<double>(p2.y) - p0.y,
                             vz = static_cast<double>(p2.z) - p0.z;
                acc[0] += static_cast<float>(uy * vz - uz * vy);
                acc[1] += static_cast<float>(uz * vx - ux * vz);
                acc[2] += static_cast<float>(ux * vy - uy * vx);
            }
        }
        const double x = acc[0], y = acc[1], z = acc[2];
        const double len = sqrt(x * x + y * y + z * z);
        normals[id] = len > 0 && isfinite(len)
                          ? make_float3(static_cast<float>(x / len), static_cast<float>(y / len),
                                        static_cast<float>(z / len))
                          : make_float3(0.f, 0.f, 0.f);
        ++id;
    }
}

// Device to pageable host memory through two pinned staging buffers (one transfers while the
// other is copied out): several times the bandwidth of a direct copy to pageable memory.
class Staging {
  public:
    static Staging& Get() {
        static Staging* s =
            new Staging;  // never destroyed: no CUDA calls after the runtime unloads
        return *s;
    }
    void Download(void* dst, const void* src, std::size_t bytes, cudaStream_t stream) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!buf_[0].get()) {
            for (int b = 0; b < 2; ++b) {
                buf_[b].Reserve(kChunk, "allocate pinned staging", kContext);
                done_[b] = MakeEvent(kContext, cudaEventDisableTiming);
            }
        }
        auto* out = static_cast<std::uint8_t*>(dst);
        const auto* in = static_cast<const std::uint8_t*>(src);
        std::size_t pending[2] = {0, 0};
        std::size_t pending_at[2] = {0, 0};
        int b = 0;
        for (std::size_t at = 0; at < bytes; at += kChunk, b ^= 1) {
            const std::size_t n = std::min(kChunk, bytes - at);
            if (pending[b]) {  // this buffer's previous chunk: wait, copy out
                Check(cudaEventSynchronize(done_[b].get()), "download mesh");
                std::memcpy(out + pending_at[b], buf_[b].get(), pending[b]);
            }
            Check(cudaMemcpyAsync(buf_[b].get(), in + at, n, cudaMemcpyDeviceToHost, stream),
                  "download mesh");
            Check(cudaEventRecord(done_[b].get(), stream), "download mesh");
            pending[b] = n;
            pending_at[b] = at;
        }
        for (int k = 0; k < 2; ++k, b ^= 1) {
            if (!pending[b]) continue;
            Check(cudaEventSynchronize(done_[b].get()), "download mesh");
            std::memcpy(out + pending_at[b], buf_[b].get(), pending[b]);
            pending[b] = 0;
        }
    }

  private:
    static constexpr std::size_t kChunk = 16u << 20;
    std::mutex mutex_;
    PinnedBuffer<std::uint8_t> buf_[2];
    EventHandle done_[2];
};

void UploadTables() {
    static const bool done = [] {
        const mesh::MarchingTables& t = mesh::GetMarchingTables();
        DeviceTables d{};
        std::memcpy(d.corners, t.corners, sizeof(d.corners));
        for (int tet = 0; tet < 6; ++tet) {
            for (int m = 0; m < 16; ++m) {
                d.count[tet][m] = t.cases[tet][m].count;
                for (int k = 0; k < 4; ++k) d.edges[tet][m][k] = t.cases[tet][m].edges[k];
            }
        }
        std::memcpy(d.tet_edges, mesh::kTetEdges, sizeof(d.tet_edges));
        Check(cudaMemcpyToSymbol(c_tables, &d, sizeof(d)), "upload case tables");
        return true;
    }();
    (void)done;
}

// Device buffers of one extraction, freed on every path out (after its stream is idle).
struct Scratch {
    StreamHandle stream = MakeStream(kContext);
    EventHandle ev[5] = {MakeEvent(kContext), MakeEvent(kContext), MakeEvent(kContext),
                         MakeEvent(kContext), MakeEvent(kContext)};
    TextureHandle tex;
    DeviceBuffer<std::uint8_t> masks;
    DeviceBuffer<std::uint32_t> voff;
    DeviceBuffer<std::uint32_t> toff;
    DeviceBuffer<std::uint8_t> temp;
    DeviceBuffer<float3> positions;
    DeviceBuffer<uint3> triangles;
    DeviceBuffer<float3> normals;
    Scratch() = default;
    Scratch(const Scratch&) = delete;
    Scratch& operator=(const Scratch&) = delete;
    ~Scratch() { cudaStreamSynchronize(stream.get()); }
};

template <typename T>
void Alloc(DeviceBuffer<T>* b, std::uint64_t count, std::uint64_t* bytes, const char* what) {
    b->Reserve(count, what, kContext);
    *bytes += count * sizeof(T);
}

// Texel type of an element-type (exact) read of each channel ChannelFor uses.
template <class F>
void VisitTexel(ScalarType t, F&& f) {
    switch (t) {
        case ScalarType::kU8:
            return f(static_cast<unsigned char>(0));
        case ScalarType::kI8:
            return f(static_cast<signed char>(0));
        case ScalarType::kU16:
            return f(static_cast<unsigned short>(0));
        case ScalarType::kI16:
            return f(static_cast<short>(0));
        case ScalarType::kU32:
            return f(0u);
        case ScalarType::kI32:
            return f(0);
        case ScalarType::kF32:
        case ScalarType::kF64:
            return f(0.f);
    }
}

double Ms(cudaEvent_t a, cudaEvent_t b) {
    float ms = 0;
    cudaEventElapsedTime(&ms, a, b);
    return ms;
}

}  // namespace

mesh::Mesh ExtractOnDevice(cudaArray_t array, const Volume& v, const mesh::ExtractOptions& o,
                           const mesh::CropBox& box, GpuMeshTimings* timings) {
    const auto start = std::chrono::steady_clock::now();
    UploadTables();
    Lattice L{};
    L.p0 = static_cast<int>(box.hi[0] - box.lo[0] + 3);
    L.p1 = static_cast<int>(box.hi[1] - box.lo[1] + 3);
    L.p2 = static_cast<int>(box.hi[2] - box.lo[2] + 3);
    L.lo0 = static_cast<int>(box.lo[0]);
    L.lo1 = static_cast<int>(box.lo[1]);
    L.lo2 = static_cast<int>(box.lo[2]);
    L.slope = v.slope;
    L.intercept = v.intercept;
    L.iso = o.iso_value;
    for (int c = 0; c < 3; ++c) {
        L.origin[c] = v.origin[c];
        for (int a = 0; a < 3; ++a) L.m[c][a] = v.axes[a][c] * v.spacing[a];
    }
    const double det = L.m[0][0] * (L.m[1][1] * L.m[2][2] - L.m[1][2] * L.m[2][1]) -
                       L.m[0][1] * (L.m[1][0] * L.m[2][2] - L.m[1][2] * L.m[2][0]) +
                       L.m[0][2] * (L.m[1][0] * L.m[2][1] - L.m[1][1] * L.m[2][0]);
    L.flip = det < 0 ? 1 : 0;
    const std::uint64_t samples = static_cast<std::uint64_t>(L.p0) * L.p1 * L.p2;

    Scratch s;
    s.tex = MakeTexture(array, /*linear=*/false, /*normalized=*/false, kContext);
    // Scratch: a mask byte and two 32-bit counts per sample, then the mesh itself.
    std::size_t free = 0, total = 0;
    Check(cudaMemGetInfo(&free, &total), "memory info");
    const std::uint64_t scratch = samples * 9 + 64;
    if (scratch > free) {
        Fail(ErrorCode::kResourceExhausted,
             "mesh extraction on the GPU needs " + std::to_string(scratch >> 20) +
                 " MiB of scratch memory and " + std::to_string(free >> 20) +
                 " MiB are free; crop the volume.");
    }
    std::uint64_t bytes = 0;
    Alloc(&s.masks, samples, &bytes, "allocate masks");
    Alloc(&s.voff, samples + 1, &bytes, "allocate vertex offsets");
    Alloc(&s.toff, samples + 1, &bytes, "allocate triangle offsets");
    Check(cudaMemsetAsync(s.voff.get() + samples, 0, sizeof(std::uint32_t), s.stream.get()),
          "clear");
    Check(cudaMemsetAsync(s.toff.get() + samples, 0, sizeof(std::uint32_t), s.stream.get()),
          "clear");

    const LaunchShape shape = Linear(samples);
    cudaEventRecord(s.ev[0].get(), s.stream.get());
    VisitTexel(v.type, [&](auto texel) {
        using Texel = decltype(texel);
        Launch(ClassifyKernel<Texel>, shape, s.stream.get(), kContext, "classification",
               s.tex.get(), L, samples, s.masks.get(), s.voff.get(), s.toff.get());
    });
    cudaEventRecord(s.ev[1].get(), s.stream.get());

    // In-place exclusive sums over samples + 1 entries: entry `samples` becomes the total.
    const int items = static_cast<int>(samples + 1);
    std::size_t temp_v = 0, temp_t = 0;
    Check(cub::DeviceScan::ExclusiveSum(nullptr, temp_v, s.voff.get(), s.voff.get(), items,
                                        s.stream.get()),
          "size scan");
    Check(cub::DeviceScan::ExclusiveSum(nullptr, temp_t, s.toff.get(), s.toff.get(), items,
                                        s.stream.get()),
          "size scan");
    const std::size_t temp_bytes = std::max(temp_v, temp_t);
    s.temp.Reserve(temp_bytes, "allocate scan scratch", kContext);
    bytes += temp_bytes;
    std::size_t tb = temp_bytes;
    Check(cub::DeviceScan::ExclusiveSum(s.temp.get(), tb, s.voff.get(), s.voff.get(), items,
                                        s.stream.get()),
          "scan");
    tb = temp_bytes;
    Check(cub::DeviceScan::ExclusiveSum(s.temp.get(), tb, s.toff.get(), s.toff.get(), items,
                                        s.stream.get()),
          "scan");
    std::uint32_t totals[2] = {0, 0};
    Check(cudaMemcpyAsync(&totals[0], s.voff.get() + samples, 4, cudaMemcpyDeviceToHost,
                          s.stream.get()),
          "read vertex count");
    Check(cudaMemcpyAsync(&totals[1], s.toff.get() + samples, 4, cudaMemcpyDeviceToHost,
                          s.stream.get()),
          "read triangle count");
    cudaEventRecord(s.ev[2].get(), s.stream.get());
    Check(cudaStreamSynchronize(s.stream.get()), "classification");
    const std::uint64_t nv = totals[0], nt = totals[1];
    if (nt > o.max_triangles) {
        Fail(ErrorCode::kResourceExhausted,
             "mesh extraction: the surface has more than " + std::to_string(o.max_triangles) +
                 " triangles, over the limit; crop the volume, pick another iso-value or raise "
                 "the limit.");
    }
    mesh::Mesh m;
    if (nt > 0) {
        Alloc(&s.positions, nv, &bytes, "allocate vertices");
        Alloc(&s.triangles, nt, &bytes, "allocate triangles");
        VisitTexel(v.type, [&](auto texel) {
            using Texel = decltype(texel);
            Launch(VertexKernel<Texel>, shape, s.stream.get(), kContext, "vertices", s.tex.get(), L,
                   samples, s.masks.get(), s.voff.get(), s.positions.get());
        });
        Launch(TriangleKernel, shape, s.stream.get(), kContext, "triangles", L, samples,
               s.masks.get(), s.voff.get(), s.toff.get(), s.positions.get(), s.triangles.get());
        Alloc(&s.normals, nv, &bytes, "allocate normals");
        Launch(NormalKernel, shape, s.stream.get(), kContext, "normals", L, samples, s.masks.get(),
               s.voff.get(), s.toff.get(), s.positions.get(), s.triangles.get(), s.normals.get());
        cudaEventRecord(s.ev[3].get(), s.stream.get());
        static_assert(sizeof(mesh::Vec3f) == sizeof(float3) &&
                      sizeof(mesh::Triangle) == sizeof(uint3));
        m.positions.resize(nv);
        m.normals.resize(nv);
        m.triangles.resize(nt);
        Staging& st = Staging::Get();
        st.Download(m.positions.data(), s.positions.get(), nv * sizeof(float3), s.stream.get());
        st.Download(m.normals.data(), s.normals.get(), nv * sizeof(float3), s.stream.get());
        st.Download(m.triangles.data(), s.triangles.get(), nt * sizeof(uint3), s.stream.get());
        cudaEventRecord(s.ev[4].get(), s.stream.get());
        Check(cudaStreamSynchronize(s.stream.get()), "extraction");
    }
    const auto before_normals = std::chrono::steady_clock::now();
    if (m.triangles.empty()) mesh::FinishExtraction(o, &m);  // the empty surface's error
    if (timings) {
        timings->on_gpu = true;
        timings->classify_ms = Ms(s.ev[0].get(), s.ev[1].get());
        timings->scan_ms = Ms(s.ev[1].get(), s.ev[2].get());
        if (nt > 0) {
            timings->emit_ms = Ms(s.ev[2].get(), s.ev[3].get());
            timings->download_ms = Ms(s.ev[3].get(), s.ev[4].get());
        }
        const auto end = std::chrono::steady_clock::now();
        timings->normals_ms =
            std::chrono::duration<double, std::milli>(end - before_normals).count();
        timings->total_ms = std::chrono::duration<double, std::milli>(end - start).count();
        timings->device_bytes = bytes;
    }
    return m;
}

}  // namespace surlens::cuda
