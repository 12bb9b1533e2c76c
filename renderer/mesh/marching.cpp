// Isosurface extraction: marching tetrahedra over the Freudenthal (Kuhn) split of each cell.
//
// Every cell of the (padded) sample lattice is cut into the 6 tetrahedra around its main diagonal
// (0,0,0)-(1,1,1). The split is the same in every cell, so the two triangles of every cell face
// match those of the neighbouring cell and the surface has no cracks; a tetrahedron has no
// ambiguous case. Surface vertices lie on lattice edges between a sample and one of its 7
// "forward" neighbours (+x, +y, +z, +x+y, +x+z, +y+z, +x+y+z), so (sample, direction) is a unique
// edge id: each slab of layers welds its vertices through a per-plane table indexed by edge id,
// and slabs are stitched on their shared planes. The result is a closed, oriented 2-manifold.
//
// Work is split into slabs of kSlabLayers cell layers that worker threads take in turn; results
// are merged in slab order, so the output does not depend on the thread count.
#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <new>
#include <sstream>
#include <thread>
#include <type_traits>
#include <utility>

#include "renderer/error.h"
#include "renderer/mesh/marching_tables.h"
#include "renderer/mesh/mesh.h"

namespace surlens::mesh {

namespace {

constexpr std::int64_t kSlabLayers = 8;
constexpr double kMinT = kMinEdgeFraction;
constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

using Tables = MarchingTables;

int TetEdgeIndex(int p, int q) {
    if (p > q) std::swap(p, q);
    for (int e = 0; e < 6; ++e) {
        if (kTetEdges[e][0] == p && kTetEdges[e][1] == q) return e;
    }
    return -1;
}

// Builds the case tables once from the reference geometry (edge midpoints), where the orientation
// test is exact; the orientation of a triangle on the edges of a tetrahedron does not change as
// its vertices slide along those edges.
Tables BuildTables() {
    Tables t{};
    const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    for (int n = 0; n < 6; ++n) {
        t.corners[n][0] = 0;
        t.corners[n][1] = 1 << perms[n][0];
        t.corners[n][2] = (1 << perms[n][0]) | (1 << perms[n][1]);
        t.corners[n][3] = 7;
        double pos[4][3];
        for (int v = 0; v < 4; ++v) {
            for (int a = 0; a < 3; ++a) pos[v][a] = (t.corners[n][v] >> a) & 1;
        }
        auto mid = [&](int e, double* out) {
            for (int a = 0; a < 3; ++a) {
                out[a] = 0.5 * (pos[kTetEdges[e][0]][a] + pos[kTetEdges[e][1]][a]);
            }
        };
        for (int m = 1; m < 15; ++m) {
            int in[4], out[4], nin = 0, nout = 0;
            for (int v = 0; v < 4; ++v) {
                if ((m >> v) & 1) {
                    in[nin++] = v;
                } else {
                    out[nout++] = v;
                }
            }
            double dir[3] = {0, 0, 0};  // from the inside vertices towards the outside ones
            for (int a = 0; a < 3; ++a) {
                for (int k = 0; k < nout; ++k) dir[a] += pos[out[k]][a] / nout;
                for (int k = 0; k < nin; ++k) dir[a] -= pos[in[k]][a] / nin;
            }
            TetCase& c = t.cases[n][m];
            if (nin == 1 || nin == 3) {
                const int lone = nin == 1 ? in[0] : out[0];
                int k = 0;
                for (int v = 0; v < 4; ++v) {
                    if (v != lone) c.edges[k++] = TetEdgeIndex(lone, v);
                }
                c.count = 3;
            } else {
                c.edges[0] = TetEdgeIndex(in[0], out[0]);
                c.edges[1] = TetEdgeIndex(in[1], out[0]);
                c.edges[2] = TetEdgeIndex(in[1], out[1]);
                c.edges[3] = TetEdgeIndex(in[0], out[1]);
                c.count = 4;
            }
            double q[4][3];
            for (int k = 0; k < c.count; ++k) mid(c.edges[k], q[k]);
            // Normal of the polygon: (q2 - q0) x (q_last - q1) works for the triangle and the
            // (planar, midpoint) quad alike.
            const int last = c.count - 1;
            double u[3], w[3];
            for (int a = 0; a < 3; ++a) {
                u[a] = q[2][a] - q[0][a];
                w[a] = q[last][a] - q[1][a];
            }
            if (c.count == 3) {
                for (int a = 0; a < 3; ++a) w[a] = q[2][a] - q[1][a];
                for (int a = 0; a < 3; ++a) u[a] = q[1][a] - q[0][a];
            }
            const double nrm[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                                   u[0] * w[1] - u[1] * w[0]};
            const double dot = nrm[0] * dir[0] + nrm[1] * dir[1] + nrm[2] * dir[2];
            if (dot < 0) std::reverse(c.edges, c.edges + c.count);
        }
    }
    return t;
}

const Tables& GetTables() { return GetMarchingTables(); }

// Inside flags (real value >= iso) of `count` samples from voxel `first`. 8- and 16-bit data go
// through a table of every stored value, built with the same arithmetic.
template <typename T>
void FlagRow(const std::uint8_t* data, std::uint64_t first, std::int64_t count, double slope,
             double intercept, double iso, const std::uint8_t* table, std::uint8_t* out) {
    const std::uint8_t* p = data + first * sizeof(T);
    for (std::int64_t n = 0; n < count; ++n) {
        T v;
        std::memcpy(&v, p + static_cast<std::size_t>(n) * sizeof(T), sizeof(T));
        if constexpr (sizeof(T) <= 2 && std::is_integral_v<T>) {
            using U = std::make_unsigned_t<T>;
            out[n] = table[static_cast<U>(v)];
        } else {
            // NaN >= iso is false: non-finite samples are outside (+inf is inside).
            out[n] = static_cast<double>(v) * slope + intercept >= iso ? 1 : 0;
        }
    }
}

struct SlabResult {
    std::vector<Vec3f> positions;
    std::vector<Triangle> triangles;  // local indices
    // Vertices on in-plane edges of the slab's bottom plane (shared with the previous slab),
    // as (local index, plane key), and of its top plane as (plane key, local index) sorted.
    std::vector<std::pair<std::uint32_t, std::uint64_t>> bottom;
    std::vector<std::pair<std::uint64_t, std::uint32_t>> top;
};

class Extractor {
  public:
    Extractor(const Volume& volume, const ExtractOptions& options, const CropBox& box)
        : vol_(volume), opt_(options), box_(box), tables_(GetTables()) {
        for (int a = 0; a < 3; ++a) {
            const std::int64_t n = box.hi[a] - box.lo[a] + 1;
            p_[a] = n + 2;  // one padding sample on each side
        }
        // Columns of the index -> LPS linear map.
        for (int a = 0; a < 3; ++a) {
            for (int c = 0; c < 3; ++c) m_[c][a] = volume.axes[a][c] * volume.spacing[a];
        }
        const double det = m_[0][0] * (m_[1][1] * m_[2][2] - m_[1][2] * m_[2][1]) -
                           m_[0][1] * (m_[1][0] * m_[2][2] - m_[1][2] * m_[2][0]) +
                           m_[0][2] * (m_[1][0] * m_[2][1] - m_[1][1] * m_[2][0]);
        flip_ = det < 0;
        std::size_t entries = 0;
        if (volume.type == ScalarType::kU8 || volume.type == ScalarType::kI8) entries = 256;
        if (volume.type == ScalarType::kU16 || volume.type == ScalarType::kI16) entries = 65536;
        table_.resize(entries);
        for (std::size_t u = 0; u < entries; ++u) {
            double stored = static_cast<double>(u);
            if (volume.type == ScalarType::kI8) stored = static_cast<std::int8_t>(u);
            if (volume.type == ScalarType::kI16) stored = static_cast<std::int16_t>(u);
            table_[u] = stored * volume.slope + volume.intercept >= options.iso_value ? 1 : 0;
        }
    }

    Mesh Run() {
        const std::int64_t layers = p_[2] - 1;
        const std::int64_t slabs = (layers + kSlabLayers - 1) / kSlabLayers;
        results_.resize(static_cast<std::size_t>(slabs));
        const int threads = std::max(1, std::min<int>(opt_.threads, static_cast<int>(slabs)));
        errors_.resize(static_cast<std::size_t>(threads));
        std::vector<std::thread> pool;
        for (int n = 1; n < threads; ++n) pool.emplace_back([this, n] { Work(n); });
        Work(0);
        for (auto& th : pool) th.join();
        for (auto& e : errors_) {
            if (e) std::rethrow_exception(e);
        }
        return Merge();
    }

  private:
    void Work(int worker) {
        try {
            PlaneBuffers buf;
            buf.Allocate(p_[0] * p_[1], p_[1]);
            for (;;) {
                const std::int64_t s = next_slab_.fetch_add(1);
                if (s >= static_cast<std::int64_t>(results_.size()) || failed_.load()) break;
                DoSlab(s, &buf, &results_[static_cast<std::size_t>(s)]);
            }
        } catch (const Error&) {
            errors_[static_cast<std::size_t>(worker)] = std::current_exception();
            failed_.store(true);
        } catch (const std::bad_alloc&) {
            errors_[static_cast<std::size_t>(worker)] = std::make_exception_ptr(
                Error(ErrorCode::kResourceExhausted,
                      "mesh extraction: out of memory; crop the volume or lower the triangle "
                      "limit."));
            failed_.store(true);
        }
    }

    struct PlaneBuffers {
        std::vector<std::uint8_t> inside[2];
        std::vector<std::uint32_t> cache[2];  // 7 slots per lattice sample
        std::vector<std::uint32_t> touched[2];
        // Per sample row: first and last x with inside[x] != inside[x + 1], or -1.
        std::vector<std::int64_t> first[2], last[2];
        void Allocate(std::int64_t samples, std::int64_t rows) {
            for (int z = 0; z < 2; ++z) {
                first[z].assign(static_cast<std::size_t>(rows), -1);
                last[z].assign(static_cast<std::size_t>(rows), -1);
                inside[z].assign(static_cast<std::size_t>(samples), 0);
                cache[z].assign(static_cast<std::size_t>(samples) * 7, kNone);
                touched[z].clear();
            }
        }
        void Clear(int z) {
            for (std::uint32_t slot : touched[z]) cache[z][slot] = kNone;
            touched[z].clear();
        }
    };

    // Inside flags and sign-change spans of lattice plane gz (padding is outside).
    void LoadPlane(std::int64_t gz, PlaneBuffers* buf, int z) const {
        const std::int64_t n0 = p_[0], n1 = p_[1];
        std::uint8_t* inside = buf->inside[z].data();
        std::int64_t* first = buf->first[z].data();
        std::int64_t* last = buf->last[z].data();
        std::fill(first, first + n1, std::int64_t{-1});
        std::fill(last, last + n1, std::int64_t{-1});
        if (gz < 1 || gz > p_[2] - 2) {
            std::fill(inside, inside + n0 * n1, std::uint8_t{0});
            return;
        }
        std::fill(inside, inside + n0, std::uint8_t{0});
        std::fill(inside + (n1 - 1) * n0, inside + n1 * n0, std::uint8_t{0});
        const std::int64_t k = box_.lo[2] + gz - 1;
        const std::int64_t row = box_.hi[0] - box_.lo[0] + 1;
        const std::uint8_t* d = vol_.data.data();
        const double sl = vol_.slope, ic = vol_.intercept, iso = opt_.iso_value;
        const std::uint8_t* table = table_.data();
        for (std::int64_t gy = 1; gy <= n1 - 2; ++gy) {
            const std::int64_t j = box_.lo[1] + gy - 1;
            const std::uint64_t first_voxel =
                static_cast<std::uint64_t>(box_.lo[0] + vol_.dims[0] * (j + vol_.dims[1] * k));
            std::uint8_t* in = inside + gy * n0;
            in[0] = 0;
            in[row + 1] = 0;
            std::uint8_t* out = in + 1;
            switch (vol_.type) {
                case ScalarType::kU8:
                    FlagRow<std::uint8_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kI8:
                    FlagRow<std::int8_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kU16:
                    FlagRow<std::uint16_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kI16:
                    FlagRow<std::int16_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kU32:
                    FlagRow<std::uint32_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kI32:
                    FlagRow<std::int32_t>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kF32:
                    FlagRow<float>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
                case ScalarType::kF64:
                    FlagRow<double>(d, first_voxel, row, sl, ic, iso, table, out);
                    break;
            }
            first[gy] = FirstChange(in, n0);
            if (first[gy] >= 0) last[gy] = LastChange(in, n0);
        }
    }

    // First / last x in [0, n - 2] with in[x] != in[x + 1], or -1; eight flags at a time.
    static std::int64_t FirstChange(const std::uint8_t* in, std::int64_t n) {
        std::int64_t x = 0;
        for (; x + 9 <= n; x += 8) {
            const std::uint64_t w = Load8(in + x) ^ Load8(in + x + 1);
            if (w != 0) return x + std::countr_zero(w) / 8;
        }
        for (; x + 1 < n; ++x) {
            if (in[x] != in[x + 1]) return x;
        }
        return -1;
    }
    static std::int64_t LastChange(const std::uint8_t* in, std::int64_t n) {
        std::int64_t x = n - 2;  // the last pair starting at x
        for (; x - 7 >= 0; x -= 8) {
            // Pairs x - 7 .. x: bytes x - 7 .. x against x - 6 .. x + 1.
            const std::uint64_t w = Load8(in + x - 7) ^ Load8(in + x - 6);
            if (w != 0) return x - std::countl_zero(w) / 8;
        }
        for (; x >= 0; --x) {
            if (in[x] != in[x + 1]) return x;
        }
        return -1;
    }

    // Real value of lattice sample (gx, gy, gz); NaN for padding and non-finite data.
    double Sample(std::int64_t gx, std::int64_t gy, std::int64_t gz) const {
        if (gx < 1 || gy < 1 || gz < 1 || gx > p_[0] - 2 || gy > p_[1] - 2 || gz > p_[2] - 2) {
            return std::numeric_limits<double>::quiet_NaN();
        }
        const std::int64_t i = box_.lo[0] + gx - 1, j = box_.lo[1] + gy - 1,
                           k = box_.lo[2] + gz - 1;
        const double v =
            vol_.StoredAt(static_cast<std::uint64_t>(i + vol_.dims[0] * (j + vol_.dims[1] * k))) *
                vol_.slope +
            vol_.intercept;
        return std::isfinite(v) ? v : std::numeric_limits<double>::quiet_NaN();
    }

    static std::uint64_t Load8(const std::uint8_t* p) {
        std::uint64_t v;
        std::memcpy(&v, p, 8);
        return v;
    }

    void DoSlab(std::int64_t s, PlaneBuffers* buf, SlabResult* res) {
        const std::int64_t layers = p_[2] - 1;
        const std::int64_t z0 = s * kSlabLayers;
        const std::int64_t z1 = std::min(layers, z0 + kSlabLayers);
        const std::int64_t n0 = p_[0], c0 = p_[0] - 1, c1 = p_[1] - 1;
        buf->Clear(0);
        buf->Clear(1);
        LoadPlane(z0, buf, 0);
        int bot = 0;  // which buffer holds the bottom plane of the current layer
        for (std::int64_t gz = z0; gz < z1; ++gz) {
            const int top = 1 - bot;
            LoadPlane(gz + 1, buf, top);
            const std::uint8_t* fin[2] = {buf->inside[bot].data(), buf->inside[top].data()};
            std::uint32_t* cache[2] = {buf->cache[bot].data(), buf->cache[top].data()};
            std::vector<std::uint32_t>* touched[2] = {&buf->touched[bot], &buf->touched[top]};
            const std::size_t tris_before = res->triangles.size();

            const std::int64_t* first[2] = {buf->first[bot].data(), buf->first[top].data()};
            const std::int64_t* last[2] = {buf->last[bot].data(), buf->last[top].data()};
            for (std::int64_t gy = 0; gy < c1; ++gy) {
                // Cells outside the span of sign changes of the four sample rows are all
                // outside (the rows start and end in padding): skip them.
                std::int64_t xa = c0, xb = -1;
                for (int z = 0; z < 2; ++z) {
                    for (std::int64_t y = gy; y <= gy + 1; ++y) {
                        if (first[z][y] < 0) continue;
                        xa = std::min(xa, first[z][y]);
                        xb = std::max(xb, last[z][y]);
                    }
                }
                if (xb < 0) continue;
                const std::uint8_t* b0 = fin[0] + gy * n0;
                const std::uint8_t* b1 = b0 + n0;
                const std::uint8_t* t0 = fin[1] + gy * n0;
                const std::uint8_t* t1 = t0 + n0;
                for (std::int64_t gx = xa; gx <= xb; ++gx) {
                    // Eight cells at a time while they are all outside or all inside.
                    if (((gx - xa) & 7) == 0 && gx + 8 <= c0) {
                        const std::uint64_t r0 = Load8(b0 + gx), r1 = Load8(b1 + gx),
                                            r2 = Load8(t0 + gx), r3 = Load8(t1 + gx);
                        const std::uint64_t s0 = Load8(b0 + gx + 1), s1 = Load8(b1 + gx + 1),
                                            s2 = Load8(t0 + gx + 1), s3 = Load8(t1 + gx + 1);
                        const std::uint64_t any = r0 | r1 | r2 | r3 | s0 | s1 | s2 | s3;
                        const std::uint64_t all = r0 & r1 & r2 & r3 & s0 & s1 & s2 & s3;
                        if (any == 0 || all == 0x0101010101010101ull) {
                            gx += 7;
                            continue;
                        }
                    }
                    const int mask = b0[gx] | (b0[gx + 1] << 1) | (b1[gx] << 2) |
                                     (b1[gx + 1] << 3) | (t0[gx] << 4) | (t0[gx + 1] << 5) |
                                     (t1[gx] << 6) | (t1[gx + 1] << 7);
                    if (mask == 0 || mask == 255) continue;
                    for (int tet = 0; tet < 6; ++tet) {
                        const int* corners = tables_.corners[tet];
                        int tcase = 0;
                        for (int v = 0; v < 4; ++v) tcase |= ((mask >> corners[v]) & 1) << v;
                        const TetCase& tc = tables_.cases[tet][tcase];
                        if (tc.count == 0) continue;
                        std::uint32_t ids[4];
                        for (int k = 0; k < tc.count; ++k) {
                            const int e = tc.edges[k];
                            const int cp = corners[kTetEdges[e][0]];
                            const int cq = corners[kTetEdges[e][1]];
                            ids[k] = Vertex(gx, gy, gz, z0, z1, cp, cq ^ cp, cache, touched, res);
                        }
                        if (tc.count == 3) {
                            Emit(ids[0], ids[1], ids[2], res);
                        } else {
                            const Vec3f& q0 = res->positions[ids[0]];
                            const Vec3f& q1 = res->positions[ids[1]];
                            const Vec3f& q2 = res->positions[ids[2]];
                            const Vec3f& q3 = res->positions[ids[3]];
                            if (Dist2(q0, q2) <= Dist2(q1, q3)) {
                                Emit(ids[0], ids[1], ids[2], res);
                                Emit(ids[0], ids[2], ids[3], res);
                            } else {
                                Emit(ids[1], ids[2], ids[3], res);
                                Emit(ids[1], ids[3], ids[0], res);
                            }
                        }
                    }
                }
            }
            const std::uint64_t added = res->triangles.size() - tris_before;
            const std::uint64_t total = total_triangles_.fetch_add(added) + added;
            if (total > opt_.max_triangles) {
                Fail(ErrorCode::kResourceExhausted,
                     "mesh extraction: the surface has more than " +
                         std::to_string(opt_.max_triangles) +
                         " triangles, over the limit; crop the volume, pick another iso-value "
                         "or raise the limit.");
            }
            if (failed_.load()) return;
            buf->Clear(bot);
            bot = top;
        }
        std::sort(res->top.begin(), res->top.end());
    }

    static double Dist2(const Vec3f& a, const Vec3f& b) {
        const double dx = static_cast<double>(a[0]) - b[0];
        const double dy = static_cast<double>(a[1]) - b[1];
        const double dz = static_cast<double>(a[2]) - b[2];
        return dx * dx + dy * dy + dz * dz;
    }

    void Emit(std::uint32_t a, std::uint32_t b, std::uint32_t c, SlabResult* res) const {
        if (flip_) {
            res->triangles.push_back({a, c, b});
        } else {
            res->triangles.push_back({a, b, c});
        }
    }

    // The vertex on the lattice edge from cube corner `cp` of cell (gx, gy, gz) in direction `d`
    // (bit 0 x, bit 1 y, bit 2 z), created on first use.
    std::uint32_t Vertex(std::int64_t gx, std::int64_t gy, std::int64_t gz, std::int64_t z0,
                         std::int64_t z1, int cp, int d, std::uint32_t* const* cache,
                         std::vector<std::uint32_t>* const* touched, SlabResult* res) const {
        const int bx = cp & 1, by = (cp >> 1) & 1, bz = (cp >> 2) & 1;
        const int dx = d & 1, dy = (d >> 1) & 1, dz = (d >> 2) & 1;
        const std::int64_t sample = (gy + by) * p_[0] + (gx + bx);
        const std::uint32_t slot = static_cast<std::uint32_t>(sample * 7 + (d - 1));
        std::uint32_t& entry = cache[bz][slot];
        if (entry != kNone) return entry;

        const double va = Sample(gx + bx, gy + by, gz + bz);
        const double vb = Sample(gx + bx + dx, gy + by + dy, gz + bz + dz);
        double t = 0.5;  // padding or non-finite samples: half way
        if (std::isfinite(va) && std::isfinite(vb)) {
            t = (opt_.iso_value - va) / (vb - va);
            t = std::clamp(t, kMinT, 1.0 - kMinT);
        }
        const double ijk[3] = {
            static_cast<double>(box_.lo[0] + gx + bx - 1) + t * dx,
            static_cast<double>(box_.lo[1] + gy + by - 1) + t * dy,
            static_cast<double>(box_.lo[2] + gz + bz - 1) + t * dz,
        };
        Vec3f p;
        for (int c = 0; c < 3; ++c) {
            p[c] = static_cast<float>(vol_.origin[c] + m_[c][0] * ijk[0] + m_[c][1] * ijk[1] +
                                      m_[c][2] * ijk[2]);
        }
        if (res->positions.size() >= kNone - 1) {
            Fail(ErrorCode::kResourceExhausted, "mesh extraction: too many vertices.");
        }
        const auto id = static_cast<std::uint32_t>(res->positions.size());
        res->positions.push_back(p);
        entry = id;
        touched[bz]->push_back(slot);
        const bool in_plane = dz == 0;
        if (in_plane && bz == 0 && gz == z0) {
            res->bottom.emplace_back(id, static_cast<std::uint64_t>(sample) * 3 + (d - 1));
        }
        if (in_plane && bz == 1 && gz == z1 - 1) {
            res->top.emplace_back(static_cast<std::uint64_t>(sample) * 3 + (d - 1), id);
        }
        return id;
    }

    Mesh Merge() {
        Mesh mesh;
        std::uint64_t nv = 0, nt = 0;
        for (const auto& r : results_) {
            nv += r.positions.size() - r.bottom.size();
            nt += r.triangles.size();
        }
        if (nv >= kNone) Fail(ErrorCode::kResourceExhausted, "mesh extraction: too many vertices.");
        mesh.positions.reserve(nv);
        mesh.triangles.reserve(nt);
        std::vector<std::uint32_t> prev_map, map;
        for (std::size_t s = 0; s < results_.size(); ++s) {
            SlabResult& r = results_[s];
            map.assign(r.positions.size(), kNone);
            for (const auto& [local, key] : r.bottom) {
                if (s == 0) Fail(ErrorCode::kInternal, "mesh extraction: a vertex on the padding.");
                const auto& top = results_[s - 1].top;
                auto it =
                    std::lower_bound(top.begin(), top.end(), std::make_pair(key, std::uint32_t{0}));
                if (it == top.end() || it->first != key) {
                    Fail(ErrorCode::kInternal, "mesh extraction: slabs do not match.");
                }
                map[local] = prev_map[it->second];
            }
            for (std::size_t v = 0; v < r.positions.size(); ++v) {
                if (map[v] != kNone) continue;
                map[v] = static_cast<std::uint32_t>(mesh.positions.size());
                mesh.positions.push_back(r.positions[v]);
            }
            for (const Triangle& t : r.triangles) {
                mesh.triangles.push_back({map[t[0]], map[t[1]], map[t[2]]});
            }
            if (s > 0) {
                // The previous slab is no longer needed.
                std::vector<std::pair<std::uint64_t, std::uint32_t>>().swap(results_[s - 1].top);
            }
            std::vector<Vec3f>().swap(r.positions);
            std::vector<Triangle>().swap(r.triangles);
            std::swap(prev_map, map);
        }
        return mesh;
    }

    const Volume& vol_;
    const ExtractOptions& opt_;
    CropBox box_;
    const Tables& tables_;
    std::int64_t p_[3] = {0, 0, 0};
    double m_[3][3] = {};
    bool flip_ = false;
    std::vector<std::uint8_t> table_;  // inside flag of every 8/16-bit stored value
    std::vector<SlabResult> results_;
    std::vector<std::exception_ptr> errors_;
    std::atomic<std::int64_t> next_slab_{0};
    std::atomic<std::uint64_t> total_triangles_{0};
    std::atomic<bool> failed_{false};
};

std::string Num(double v) {
    std::ostringstream s;
    s.precision(10);
    s << v;
    return s.str();
}

}  // namespace

CropBox ResolveExtraction(const Volume& volume, const ExtractOptions& options) {
    const std::string what = "mesh extraction";
    volume.Validate(volume.description.empty() ? "volume" : volume.description);
    if (!std::isfinite(options.iso_value)) {
        Fail(ErrorCode::kInvalidArgument, what + ": the iso-value must be a finite number.");
    }
    if (options.threads < 1 || options.threads > 256) {
        Fail(ErrorCode::kInvalidArgument, what + ": threads must be between 1 and 256 (got " +
                                              std::to_string(options.threads) + ").");
    }
    const auto range = volume.ValueRange();
    if (options.iso_value < range[0] || options.iso_value > range[1]) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": the iso-value " + Num(options.iso_value) + " is outside the data range [" +
                 Num(range[0]) + ", " + Num(range[1]) + "] (real units, after rescale).");
    }
    CropBox box;
    for (int a = 0; a < 3; ++a) box.hi[a] = volume.dims[a] - 1;
    if (options.crop) {
        const char axis[3] = {'i', 'j', 'k'};
        for (int a = 0; a < 3; ++a) {
            const std::int64_t lo = options.crop->lo[a], hi = options.crop->hi[a];
            if (hi < lo) {
                Fail(ErrorCode::kInvalidArgument,
                     what + ": the crop box is empty along " + axis[a] + " (" + std::to_string(lo) +
                         ":" + std::to_string(hi) +
                         "); give first:last voxel indices with first <= last.");
            }
            if (lo < 0 || hi > volume.dims[a] - 1) {
                Fail(ErrorCode::kInvalidArgument,
                     what + ": the crop box " + std::to_string(lo) + ":" + std::to_string(hi) +
                         " along " + axis[a] +
                         " is outside the volume (0:" + std::to_string(volume.dims[a] - 1) + ").");
            }
        }
        box = *options.crop;
    }
    // Each worker holds two slices of flags and edge slots.
    std::uint64_t slice = 1;
    for (int a = 0; a < 2; ++a) slice *= static_cast<std::uint64_t>(box.hi[a] - box.lo[a] + 3);
    const std::uint64_t per_worker = slice * 2 * (1 + 7 * sizeof(std::uint32_t));
    if (slice * 7 >= std::numeric_limits<std::uint32_t>::max() ||
        per_worker * static_cast<std::uint64_t>(options.threads) > (8ull << 30)) {
        Fail(ErrorCode::kResourceExhausted, what + ": the slices are too large to mesh (" +
                                                std::to_string(slice) +
                                                " samples each); crop the volume.");
    }
    return box;
}

void FinishExtraction(const ExtractOptions& options, Mesh* mesh) {
    const std::string what = "mesh extraction";
    if (mesh->triangles.empty()) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": no voxel in the " + (options.crop ? "crop box" : "volume") +
                 " reaches the iso-value " + Num(options.iso_value) + "; the surface is empty.");
    }
    ComputeNormals(mesh);
}

const MarchingTables& GetMarchingTables() {
    static const MarchingTables tables = BuildTables();
    return tables;
}

Mesh ExtractIsosurface(const Volume& volume, const ExtractOptions& options) {
    const CropBox box = ResolveExtraction(volume, options);
    Extractor extractor(volume, options, box);
    Mesh mesh = extractor.Run();
    FinishExtraction(options, &mesh);
    return mesh;
}

}  // namespace surlens::mesh
