// Isosurface meshes: extraction accuracy on analytic phantoms, watertightness through every step,
// component filtering, smoothing, decimation, the three writers (read back here), admesh as a
// third-party check, real MRI data (Colin27) and the command line.
#include "renderer/mesh/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/reader.h"
#include "renderer/mesh/command.h"
#include "tests/prerequisites.h"
#include "tests/test_util.h"

namespace surlens::mesh {
namespace {

constexpr double kPi = std::numbers::pi;

struct Ball {
    Vec3d centre;  // LPS mm
    double radius;
};

// A partial-volume phantom, as a scanner would see balls: stored u8 = 200 x the fraction of the
// voxel inside any ball (supersampled near the surface), real value = stored * 0.5 - 1000, so
// empty voxels are -1000, full ones -900 and the surface is at the iso-value -950.
constexpr double kIso = -950.0;
Volume Phantom(Dims3 dims, Vec3d spacing, Vec3d origin, std::array<Vec3d, 3> axes,
               const std::vector<Ball>& balls) {
    Volume v;
    v.dims = dims;
    v.spacing = spacing;
    v.origin = origin;
    v.axes = axes;
    v.type = ScalarType::kU8;
    v.slope = 0.5;
    v.intercept = -1000.0;
    v.description = "phantom";
    v.data.assign(v.VoxelCount(), 0);
    const double half_diag = 0.5 * std::sqrt(spacing[0] * spacing[0] + spacing[1] * spacing[1] +
                                             spacing[2] * spacing[2]);
    auto depth = [&](const Vec3d& p) {  // > 0 inside some ball
        double best = -1e300;
        for (const Ball& b : balls) {
            const double dx = p[0] - b.centre[0], dy = p[1] - b.centre[1], dz = p[2] - b.centre[2];
            best = std::max(best, b.radius - std::sqrt(dx * dx + dy * dy + dz * dz));
        }
        return best;
    };
    constexpr int kSub = 6;
    std::size_t n = 0;
    for (std::int64_t k = 0; k < dims[2]; ++k) {
        for (std::int64_t j = 0; j < dims[1]; ++j) {
            for (std::int64_t i = 0; i < dims[0]; ++i, ++n) {
                const double d = depth(v.IndexToLps(static_cast<double>(i), static_cast<double>(j),
                                                    static_cast<double>(k)));
                if (d >= half_diag) {
                    v.data[n] = 200;
                } else if (d > -half_diag) {
                    int inside = 0;
                    for (int c = 0; c < kSub; ++c) {
                        for (int b = 0; b < kSub; ++b) {
                            for (int a = 0; a < kSub; ++a) {
                                const Vec3d q =
                                    v.IndexToLps(static_cast<double>(i) + (a + 0.5) / kSub - 0.5,
                                                 static_cast<double>(j) + (b + 0.5) / kSub - 0.5,
                                                 static_cast<double>(k) + (c + 0.5) / kSub - 0.5);
                                inside += depth(q) >= 0 ? 1 : 0;
                            }
                        }
                    }
                    v.data[n] = static_cast<std::uint8_t>(
                        std::lround(200.0 * inside / (kSub * kSub * kSub)));
                }
            }
        }
    }
    return v;
}

constexpr std::array<Vec3d, 3> kIdentity{Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};
// Left-handed index frame (x flipped): the extractor must flip its winding to stay outward.
constexpr std::array<Vec3d, 3> kFlippedX{Vec3d{-1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};

double SphereArea(double r) { return 4 * kPi * r * r; }
double SphereVolume(double r) { return 4.0 / 3.0 * kPi * r * r * r; }
double RelErr(double got, double want) { return got / want - 1.0; }

void ExpectWatertight(const MeshStats& s, const std::string& what) {
    EXPECT_GT(s.triangles, 0u) << what;
    EXPECT_EQ(s.boundary_edges, 0u) << what;
    EXPECT_EQ(s.non_manifold_edges, 0u) << what;
    EXPECT_EQ(s.misoriented_edges, 0u) << what;
    EXPECT_EQ(s.degenerate_triangles, 0u) << what;
    // Closed 2-manifold: every edge has two triangles, so 3T = 2E.
    EXPECT_EQ(3 * s.triangles, 2 * s.edges) << what;
    EXPECT_GT(s.volume_mm3, 0.0) << what << ": orientation must be outward";
    EXPECT_TRUE(s.Watertight()) << what;
}

// Largest |distance to centre - r| over the vertices, and whether every normal points outward
// (within max_angle_deg of the radial direction).
void ExpectOnSphere(const Mesh& m, const Ball& ball, double tolerance_mm,
                    double max_angle_deg = 60) {
    ASSERT_EQ(m.normals.size(), m.positions.size());
    double worst = 0;
    std::size_t inward = 0;
    double worst_cos = 1;
    const double min_cos = std::cos(max_angle_deg * kPi / 180);
    for (std::size_t v = 0; v < m.positions.size(); ++v) {
        double d[3], len = 0, dot = 0;
        for (int a = 0; a < 3; ++a) {
            d[a] = m.positions[v][a] - ball.centre[a];
            len += d[a] * d[a];
            dot += d[a] * m.normals[v][a];
        }
        len = std::sqrt(len);
        worst = std::max(worst, std::abs(len - ball.radius));
        worst_cos = std::min(worst_cos, dot / len);
        if (!(dot > min_cos * len)) ++inward;
    }
    EXPECT_LT(worst, tolerance_mm);
    EXPECT_EQ(inward, 0u) << "vertex normals must point outward; worst angle "
                          << std::acos(worst_cos) * 180 / kPi << " degrees";
}

struct SphereCase {
    Volume volume;
    Ball ball;
};

SphereCase IsotropicSphere() {
    const Vec3d origin{-40.0, 12.5, 100.0};
    Volume probe;
    probe.origin = origin;
    const Ball ball{probe.IndexToLps(47.5, 47.5, 47.5), 30.0};
    return {Phantom({96, 96, 96}, {1, 1, 1}, origin, kIdentity, {ball}), ball};
}

SphereCase AnisotropicSphere() {
    Volume probe;
    probe.origin = {50.0, -20.0, -30.0};
    probe.spacing = {1, 1, 2};
    probe.axes = kFlippedX;
    const Ball ball{probe.IndexToLps(47.5, 47.5, 23.5), 30.0};
    return {Phantom({96, 96, 48}, {1, 1, 2}, probe.origin, kFlippedX, {ball}), ball};
}

Mesh Extract(const Volume& v, double iso, int threads = 2) {
    ExtractOptions o;
    o.iso_value = iso;
    o.threads = threads;
    return ExtractIsosurface(v, o);
}

void Smooth(Mesh* m, int passes) {
    SmoothOptions o;
    o.passes = passes;
    TaubinSmooth(m, o);
}

// Accuracy before and after Taubin smoothing, for one phantom. Marching methods overestimate
// the area of a curved surface (the facets follow the voxel staircase); smoothing removes it.
void CheckSphereAccuracy(const SphereCase& c, const std::string& name) {
    Mesh m = Extract(c.volume, kIso);
    const MeshStats raw = ComputeStats(m);
    ExpectWatertight(raw, name + " raw");
    const double area0 = RelErr(raw.area_mm2, SphereArea(c.ball.radius));
    const double vol0 = RelErr(raw.volume_mm3, SphereVolume(c.ball.radius));
    std::printf("[ %s ] raw: %llu triangles, area %+.2f %%, volume %+.3f %%\n", name.c_str(),
                static_cast<unsigned long long>(raw.triangles), 100 * area0, 100 * vol0);
    EXPECT_GT(area0, 0.02) << "marching tetrahedra overestimates the area of a sphere";
    EXPECT_LT(area0, 0.10);
    EXPECT_LT(std::abs(vol0), 0.01);
    const double voxel = *std::max_element(c.volume.spacing.begin(), c.volume.spacing.end());
    ExpectOnSphere(m, c.ball, 0.25 + 0.3 * voxel, 70);

    Smooth(&m, 20);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, name + " smoothed");
    const double area1 = RelErr(s.area_mm2, SphereArea(c.ball.radius));
    const double vol1 = RelErr(s.volume_mm3, SphereVolume(c.ball.radius));
    std::printf("[ %s ] Taubin x20: area %+.2f %%, volume %+.3f %%\n", name.c_str(), 100 * area1,
                100 * vol1);
    EXPECT_LT(std::abs(area1), 0.01);
    EXPECT_LT(std::abs(vol1), 0.01);
    EXPECT_LT(std::abs(area1), std::abs(area0) / 4) << "smoothing must remove the staircase";
    EXPECT_EQ(s.triangles, raw.triangles);
    ExpectOnSphere(m, c.ball, 0.3, 30);
}

TEST(MeshExtract, IsotropicSphereAccuracy) { CheckSphereAccuracy(IsotropicSphere(), "96^3 1 mm"); }

TEST(MeshExtract, AnisotropicLeftHandedSphereAccuracy) {
    CheckSphereAccuracy(AnisotropicSphere(), "96x96x48 1x1x2 mm, x flipped");
}

TEST(MeshExtract, ExactDistanceFieldIsOnTheSphere) {
    // A signed-distance volume: linear interpolation along edges lands on the sphere itself.
    Volume v;
    v.dims = {64, 64, 64};
    v.spacing = {0.75, 0.75, 0.75};
    v.origin = {10, 20, 30};
    v.type = ScalarType::kF32;
    v.data.resize(v.VoxelCount() * 4);
    const Ball ball{v.IndexToLps(31.5, 31.5, 31.5), 20.0};
    float* p = reinterpret_cast<float*>(v.data.data());
    for (std::int64_t k = 0; k < 64; ++k) {
        for (std::int64_t j = 0; j < 64; ++j) {
            for (std::int64_t i = 0; i < 64; ++i) {
                const Vec3d q = v.IndexToLps(static_cast<double>(i), static_cast<double>(j),
                                             static_cast<double>(k));
                const double dx = q[0] - ball.centre[0], dy = q[1] - ball.centre[1],
                             dz = q[2] - ball.centre[2];
                *p++ = static_cast<float>(ball.radius - std::sqrt(dx * dx + dy * dy + dz * dz));
            }
        }
    }
    const Mesh m = Extract(v, 0.0);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, "distance field");
    ExpectOnSphere(m, ball, 0.02);
    EXPECT_LT(std::abs(RelErr(s.volume_mm3, SphereVolume(ball.radius))), 0.005);
    EXPECT_LT(std::abs(RelErr(s.area_mm2, SphereArea(ball.radius))), 0.005);
}

TEST(MeshExtract, SameResultForAnyThreadCount) {
    const SphereCase c = IsotropicSphere();
    const Mesh a = Extract(c.volume, kIso, 1);
    const Mesh b = Extract(c.volume, kIso, 2);
    const Mesh d = Extract(c.volume, kIso, 5);
    EXPECT_EQ(a.positions, b.positions);
    EXPECT_EQ(a.triangles, b.triangles);
    EXPECT_EQ(a.positions, d.positions);
    EXPECT_EQ(a.triangles, d.triangles);
    EXPECT_EQ(a.normals, d.normals);
}

// Every vertex of `m` lies on the surface of the axis-aligned box [lo, hi] (mm) and none outside.
void ExpectOnBox(const Mesh& m, const Vec3d& lo, const Vec3d& hi) {
    std::size_t off = 0;
    for (const Vec3f& p : m.positions) {
        bool on_face = false;
        for (int a = 0; a < 3; ++a) {
            EXPECT_GE(p[a], lo[a] - 1e-4);
            EXPECT_LE(p[a], hi[a] + 1e-4);
            on_face = on_face || std::abs(p[a] - lo[a]) < 1e-4 || std::abs(p[a] - hi[a]) < 1e-4;
        }
        if (!on_face) ++off;
    }
    EXPECT_EQ(off, 0u) << "vertices off the box faces";
}

TEST(MeshExtract, SurfaceTouchingTheBorderIsClosedHalfAVoxelOut) {
    // Every voxel is inside: the surface closes half a voxel beyond the outer voxel centres, on
    // the faces of the voxels' extent. Six of the twelve box edges run across the fixed
    // diagonals of the tetrahedral split and come out chamfered (legs of half a voxel), so the
    // volume lies between the box of the voxel centres and the box of the extent.
    Volume v;
    v.dims = {7, 5, 4};
    v.spacing = {1.5, 1.0, 2.0};
    v.origin = {3, -4, 5};
    v.type = ScalarType::kI16;
    v.data.assign(v.ByteCount(), 0);
    const Mesh m = Extract(v, 0.0);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, "box");
    const double a = 7 * 1.5, b = 5 * 1.0, c = 4 * 2.0;
    EXPECT_LT(s.volume_mm3, a * b * c);
    EXPECT_GT(s.volume_mm3, (a - 1.5) * (b - 1.0) * (c - 2.0));
    // The chamfers cost at most 1/8 voxel face per unit length along six edges.
    const double chamfer = 2 * 0.125 * (1.5 * 1.0 * c + 1.0 * 2.0 * a + 2.0 * 1.5 * b);
    EXPECT_GT(s.volume_mm3, a * b * c - chamfer);
    ExpectOnBox(m, {3 - 0.75, -4 - 0.5, 5 - 1.0}, {3 + 6 * 1.5 + 0.75, -4 + 4.5, 5 + 7.0});

    // A single slice (a 2-D image) gives a closed slab one voxel thick.
    Volume slice;
    slice.dims = {6, 5, 1};
    slice.type = ScalarType::kU8;
    slice.data.assign(30, 7);
    const Mesh flat = Extract(slice, 7.0);
    const MeshStats fs = ComputeStats(flat);
    ExpectWatertight(fs, "single slice");
    EXPECT_LT(fs.volume_mm3, 6.0 * 5.0 * 1.0);
    EXPECT_GT(fs.volume_mm3, 0.5 * 6.0 * 5.0 * 1.0);
    ExpectOnBox(flat, {-0.5, -0.5, -0.5}, {5.5, 4.5, 0.5});
}

TEST(MeshExtract, ValuesEqualToTheIsoValueGiveNoDegenerateTriangles) {
    // Integer data with many samples exactly at the iso-value.
    Volume v;
    v.dims = {20, 20, 20};
    v.type = ScalarType::kU8;
    v.data.resize(v.VoxelCount());
    std::size_t n = 0;
    for (int k = 0; k < 20; ++k) {
        for (int j = 0; j < 20; ++j) {
            for (int i = 0; i < 20; ++i) {
                const int r2 = (i - 10) * (i - 10) + (j - 9) * (j - 9) + (k - 10) * (k - 10);
                v.data[n++] = static_cast<std::uint8_t>(r2 < 30 ? 40 : (r2 < 50 ? 30 : 0));
            }
        }
    }
    const Mesh m = Extract(v, 30.0);
    ExpectWatertight(ComputeStats(m), "plateaus at the iso-value");
}

TEST(MeshExtract, NonFiniteSamplesAreOutsideAndNegativeSlopesWork) {
    // f32 with NaN and infinite samples scattered through a ball: they count as outside.
    Volume v;
    v.dims = {24, 24, 24};
    v.type = ScalarType::kF32;
    v.data.resize(v.VoxelCount() * 4);
    float* p = reinterpret_cast<float*>(v.data.data());
    std::size_t n = 0;
    for (int k = 0; k < 24; ++k) {
        for (int j = 0; j < 24; ++j) {
            for (int i = 0; i < 24; ++i, ++n) {
                const double d = std::sqrt((i - 11.5) * (i - 11.5) + (j - 11.5) * (j - 11.5) +
                                           (k - 11.5) * (k - 11.5));
                p[n] = static_cast<float>(8.0 - d);
                if (n % 97 == 0) p[n] = std::numeric_limits<float>::quiet_NaN();
                if (n % 101 == 0) p[n] = -std::numeric_limits<float>::infinity();
            }
        }
    }
    const MeshStats s = ComputeStats(Extract(v, 0.0));
    ExpectWatertight(s, "with NaN and -inf samples");
    EXPECT_LT(s.volume_mm3, SphereVolume(8.0));
    EXPECT_GT(s.volume_mm3, 0.8 * SphereVolume(8.0));

    // A negative slope turns stored values upside down: the iso-value is in real units.
    SphereCase c = IsotropicSphere();
    c.volume.slope = -0.5;
    c.volume.intercept = -900.0;  // real = -900 - stored / 2: inside -1000, outside -900
    Mesh inverted = Extract(c.volume, -950.0);
    // Now the solid (real >= iso) is everything but the ball: a box with a ball-shaped hole.
    const MeshStats si = ComputeStats(inverted);
    ExpectWatertight(si, "inverted");
    EXPECT_EQ(CountComponents(inverted), 2u);
    EXPECT_LT(si.volume_mm3, 96.0 * 96.0 * 96.0 - 0.99 * SphereVolume(30));
}

TEST(MeshExtract, CropBoxCutsAClosedHalfSphere) {
    const SphereCase c = IsotropicSphere();
    ExtractOptions o;
    o.iso_value = kIso;
    o.crop = CropBox{{0, 0, 0}, {47, 95, 95}};  // the cut lies half a voxel out: at i = 47.5
    Mesh m = ExtractIsosurface(c.volume, o);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, "half sphere");
    EXPECT_LT(std::abs(RelErr(s.volume_mm3, SphereVolume(30.0) / 2)), 0.01);
    for (const Vec3f& p : m.positions) EXPECT_LE(p[0], c.ball.centre[0] + 1e-3);
    // A box strictly inside the ball: everything inside, a closed box.
    o.crop = CropBox{{40, 41, 42}, {50, 52, 54}};
    const MeshStats inner = ComputeStats(ExtractIsosurface(c.volume, o));
    ExpectWatertight(inner, "inner box");
    EXPECT_LT(inner.volume_mm3, 11.0 * 12.0 * 13.0);
    EXPECT_GT(inner.volume_mm3, 10.0 * 11.0 * 12.0);
}

TEST(MeshComponents, LargestComponentKeepsTheBigBall) {
    Volume probe;
    const Ball big{probe.IndexToLps(30, 31, 32), 20.0};
    const Ball small{probe.IndexToLps(64, 60, 58), 8.0};
    const Volume v = Phantom({80, 80, 80}, {1, 1, 1}, {0, 0, 0}, kIdentity, {big, small});
    Mesh m = Extract(v, kIso);
    EXPECT_EQ(CountComponents(m), 2u);
    const MeshStats both = ComputeStats(m);
    ExpectWatertight(both, "two balls");
    EXPECT_LT(std::abs(RelErr(both.volume_mm3, SphereVolume(20) + SphereVolume(8))), 0.01);
    KeepLargestComponent(&m);
    EXPECT_EQ(CountComponents(m), 1u);
    const MeshStats one = ComputeStats(m);
    ExpectWatertight(one, "largest");
    EXPECT_LT(std::abs(RelErr(one.volume_mm3, SphereVolume(20))), 0.01);
    EXPECT_EQ(one.vertices, m.positions.size()) << "unused vertices are dropped";
    EXPECT_EQ(m.normals.size(), m.positions.size());
    for (const Vec3f& p : m.positions) {
        const double d =
            std::hypot(p[0] - big.centre[0], p[1] - big.centre[1], p[2] - big.centre[2]);
        ASSERT_NEAR(d, 20.0, 1.0);
    }
}

TEST(MeshSmooth, ZeroPassesChangeNothingAndManyPassesDoNotShrink) {
    const SphereCase c = IsotropicSphere();
    const Mesh raw = Extract(c.volume, kIso);
    Mesh same = raw;
    Smooth(&same, 0);
    EXPECT_EQ(same.positions, raw.positions);
    Mesh m = raw;
    Smooth(&m, 60);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, "60 passes");
    EXPECT_LT(std::abs(RelErr(s.volume_mm3, SphereVolume(30))), 0.005);
    ExpectOnSphere(m, c.ball, 0.3, 30);
}

// An open mesh: the ball without its top cap.
Mesh OpenBowl(const SphereCase& c) {
    Mesh m = Extract(c.volume, kIso);
    std::vector<Triangle> kept;
    for (const Triangle& t : m.triangles) {
        bool low = true;
        for (std::uint32_t v : t) low = low && m.positions[v][2] < c.ball.centre[2] + 20;
        if (low) kept.push_back(t);
    }
    m.triangles = kept;
    return m;
}

std::vector<Vec3f> BoundaryPositions(const Mesh& m) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> uses;
    for (const Triangle& t : m.triangles) {
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[e], b = t[(e + 1) % 3];
            ++uses[{std::min(a, b), std::max(a, b)}];
        }
    }
    std::vector<Vec3f> out;
    for (const auto& [edge, n] : uses) {
        if (n == 1) {
            out.push_back(m.positions[edge.first]);
            out.push_back(m.positions[edge.second]);
        }
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

TEST(MeshSmooth, OpenMeshKeepsItsBoundary) {
    Mesh m = OpenBowl(IsotropicSphere());
    const MeshStats before = ComputeStats(m);
    ASSERT_GT(before.boundary_edges, 100u);
    const std::vector<Vec3f> rim = BoundaryPositions(m);
    Smooth(&m, 10);
    EXPECT_EQ(BoundaryPositions(m), rim);
    DecimateOptions o;
    o.target_triangles = 5000;
    Decimate(&m, o);
    const MeshStats after = ComputeStats(m);
    EXPECT_EQ(after.boundary_edges, before.boundary_edges);
    EXPECT_EQ(after.non_manifold_edges, 0u);
    EXPECT_EQ(after.misoriented_edges, 0u);
    EXPECT_EQ(BoundaryPositions(m), rim);
}

TEST(MeshDecimate, ReachesTheTargetAndStaysWatertight) {
    const SphereCase c = IsotropicSphere();
    Mesh m = Extract(c.volume, kIso);
    Smooth(&m, 10);
    const MeshStats before = ComputeStats(m);
    for (std::uint64_t target : {20000u, 5000u, 1500u}) {
        Mesh d = m;
        DecimateOptions o;
        o.target_triangles = target;
        Decimate(&d, o);
        const MeshStats s = ComputeStats(d);
        ExpectWatertight(s, "decimated to " + std::to_string(target));
        EXPECT_LE(s.triangles, target);
        EXPECT_GE(s.triangles, target - 2) << "each collapse removes two triangles";
        EXPECT_EQ(s.vertices, d.positions.size());
        // Euler characteristic of a sphere: V - E + F = 2.
        EXPECT_EQ(static_cast<std::int64_t>(s.vertices) - static_cast<std::int64_t>(s.edges) +
                      static_cast<std::int64_t>(s.triangles),
                  2);
        const double dv = RelErr(s.volume_mm3, before.volume_mm3);
        std::printf("[ decimate ] %llu -> %llu triangles: volume %+.3f %%, area %+.3f %%\n",
                    static_cast<unsigned long long>(before.triangles),
                    static_cast<unsigned long long>(s.triangles), 100 * dv,
                    100 * RelErr(s.area_mm2, before.area_mm2));
        EXPECT_LT(std::abs(dv), 0.01);
        ExpectOnSphere(d, c.ball, 0.4, 30);
    }
    // Decimating is deterministic.
    Mesh a = m, b = m;
    DecimateOptions o;
    o.target_triangles = 3000;
    Decimate(&a, o);
    Decimate(&b, o);
    EXPECT_EQ(a.positions, b.positions);
    EXPECT_EQ(a.triangles, b.triangles);
}

TEST(MeshDecimate, AggressiveTargetKeepsAManifold) {
    const SphereCase c = IsotropicSphere();
    Mesh m = Extract(c.volume, kIso);
    DecimateOptions o;
    o.target_triangles = 4;
    Decimate(&m, o);
    const MeshStats s = ComputeStats(m);
    ExpectWatertight(s, "decimated to 4");
    EXPECT_GE(s.triangles, 4u);
    EXPECT_LT(s.triangles, 200u);
}

// ---- Writers, read back here -------------------------------------------------------------------

std::vector<char> ReadFile(const std::filesystem::path& path) {
    std::ifstream f(path, std::ios::binary);
    return std::vector<char>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// Binary STL back into an indexed mesh, welding vertices with identical coordinates.
Mesh ReadStlBack(const std::filesystem::path& path, std::uint32_t* declared) {
    const std::vector<char> bytes = ReadFile(path);
    Mesh m;
    if (bytes.size() < 84) {
        ADD_FAILURE() << "STL too short";
        return m;
    }
    EXPECT_NE(std::string(bytes.data(), 5), "solid");
    std::memcpy(declared, bytes.data() + 80, 4);
    EXPECT_EQ(bytes.size(), 84 + 50 * static_cast<std::size_t>(*declared));
    std::map<std::array<float, 3>, std::uint32_t> index;
    for (std::uint32_t t = 0; t < *declared && 84 + 50 * (t + 1) <= bytes.size(); ++t) {
        const char* rec = bytes.data() + 84 + 50 * static_cast<std::size_t>(t);
        Triangle tri{};
        for (int k = 0; k < 3; ++k) {
            Vec3f p;
            std::memcpy(p.data(), rec + 12 + 12 * k, 12);
            auto [it, added] = index.emplace(p, static_cast<std::uint32_t>(m.positions.size()));
            if (added) m.positions.push_back(p);
            tri[k] = it->second;
        }
        m.triangles.push_back(tri);
        // The facet normal agrees with the winding.
        Vec3f n;
        std::memcpy(n.data(), rec, 12);
        const Vec3f& a = m.positions[tri[0]];
        const Vec3f& b = m.positions[tri[1]];
        const Vec3f& c = m.positions[tri[2]];
        const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        const double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        const double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                              u[0] * w[1] - u[1] * w[0]};
        EXPECT_GT(cr[0] * n[0] + cr[1] * n[1] + cr[2] * n[2], 0.0);
    }
    return m;
}

Mesh ReadPlyBack(const std::filesystem::path& path) {
    const std::vector<char> bytes = ReadFile(path);
    const std::string text(bytes.begin(), bytes.end());
    const std::size_t end = text.find("end_header\n");
    Mesh m;
    if (end == std::string::npos) {
        ADD_FAILURE() << "no PLY header end";
        return m;
    }
    const std::string header = text.substr(0, end);
    EXPECT_EQ(header.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
    std::smatch match;
    std::size_t nv = 0, nf = 0;
    if (std::regex_search(header, match, std::regex("element vertex (\\d+)"))) {
        nv = std::stoull(match[1]);
    }
    if (std::regex_search(header, match, std::regex("element face (\\d+)"))) {
        nf = std::stoull(match[1]);
    }
    EXPECT_NE(header.find("property float x\nproperty float y\nproperty float z\n"
                          "property float nx\nproperty float ny\nproperty float nz\n"),
              std::string::npos);
    EXPECT_NE(header.find("property list uchar int vertex_indices"), std::string::npos);
    std::size_t pos = end + 11;
    EXPECT_EQ(bytes.size(), pos + nv * 24 + nf * 13);
    if (bytes.size() != pos + nv * 24 + nf * 13) return m;
    for (std::size_t v = 0; v < nv; ++v, pos += 24) {
        Vec3f p, n;
        std::memcpy(p.data(), bytes.data() + pos, 12);
        std::memcpy(n.data(), bytes.data() + pos + 12, 12);
        m.positions.push_back(p);
        m.normals.push_back(n);
    }
    for (std::size_t f = 0; f < nf; ++f, pos += 13) {
        EXPECT_EQ(bytes[pos], 3);
        std::int32_t idx[3];
        std::memcpy(idx, bytes.data() + pos + 1, 12);
        m.triangles.push_back({static_cast<std::uint32_t>(idx[0]),
                               static_cast<std::uint32_t>(idx[1]),
                               static_cast<std::uint32_t>(idx[2])});
    }
    return m;
}

Mesh ReadObjBack(const std::filesystem::path& path) {
    std::ifstream f(path);
    Mesh m;
    std::string line;
    auto parse3 = [](const std::string& rest, Vec3f* out) {
        const char* p = rest.data();
        const char* end = rest.data() + rest.size();
        for (int a = 0; a < 3; ++a) {
            while (p < end && *p == ' ') ++p;
            const auto r = std::from_chars(p, end, (*out)[a]);
            if (r.ec != std::errc()) return false;
            p = r.ptr;
        }
        return p == end;
    };
    while (std::getline(f, line)) {
        if (line.rfind("v ", 0) == 0) {
            Vec3f p;
            EXPECT_TRUE(parse3(line.substr(2), &p)) << line;
            m.positions.push_back(p);
        } else if (line.rfind("vn ", 0) == 0) {
            Vec3f n;
            EXPECT_TRUE(parse3(line.substr(3), &n)) << line;
            m.normals.push_back(n);
        } else if (line.rfind("f ", 0) == 0) {
            unsigned a, a2, b, b2, c, c2;
            EXPECT_EQ(
                std::sscanf(line.c_str(), "f %u//%u %u//%u %u//%u", &a, &a2, &b, &b2, &c, &c2), 6);
            EXPECT_EQ(a, a2);
            EXPECT_EQ(b, b2);
            EXPECT_EQ(c, c2);
            m.triangles.push_back({a - 1, b - 1, c - 1});
        } else {
            EXPECT_EQ(line.rfind("#", 0), 0u) << line;
        }
    }
    return m;
}

TEST(MeshWriters, StlPlyObjRoundTrip) {
    const SphereCase c = IsotropicSphere();
    Mesh m = Extract(c.volume, kIso);
    Smooth(&m, 5);
    const MeshStats s = ComputeStats(m);
    const auto dir = test::ScratchDir("mesh_writers");

    WriteMesh(m, dir / "sphere.stl");
    std::uint32_t declared = 0;
    const Mesh stl = ReadStlBack(dir / "sphere.stl", &declared);
    EXPECT_EQ(declared, s.triangles);
    EXPECT_EQ(stl.triangles.size(), s.triangles);
    EXPECT_EQ(stl.positions.size(), s.vertices) << "no two vertices share coordinates";
    const MeshStats ss = ComputeStats(stl);
    ExpectWatertight(ss, "STL read back");
    EXPECT_NEAR(ss.volume_mm3, s.volume_mm3, 1e-6 * s.volume_mm3);

    WriteMesh(m, dir / "sphere.PLY");  // extension case does not matter
    const Mesh ply = ReadPlyBack(dir / "sphere.PLY");
    EXPECT_EQ(ply.positions, m.positions);
    EXPECT_EQ(ply.normals, m.normals);
    EXPECT_EQ(ply.triangles, m.triangles);

    WriteMesh(m, dir / "sphere.obj");
    const Mesh obj = ReadObjBack(dir / "sphere.obj");
    EXPECT_EQ(obj.positions, m.positions) << "shortest round-trip floats";
    EXPECT_EQ(obj.normals, m.normals);
    EXPECT_EQ(obj.triangles, m.triangles);

    try {
        WriteMesh(m, dir / "sphere.vtk");
        ADD_FAILURE() << "an unknown extension must be refused";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("use .stl, .ply or .obj"), std::string::npos);
    }
    try {
        WriteMesh(m, dir / "no-such-folder" / "sphere.stl");
        ADD_FAILURE() << "an unwritable path must be refused";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("cannot open"), std::string::npos);
    }
}

// ---- admesh, a third-party STL checker (Debian package admesh) ---------------------------------

struct AdmeshReport {
    std::string text;
    long facets = -1, parts = -1, disconnected_exact = -1, disconnected = -1, degenerate = -1,
         edges_fixed = -1, removed = -1, added = -1, reversed = -1, backwards = -1,
         normals_fixed = -1;
    double volume = 0;
};

AdmeshReport RunAdmesh(const std::filesystem::path& stl) {
    AdmeshReport r;
    if (auto have = test::Have({test::kAdmesh}); !have) {
        ADD_FAILURE() << have.message();
        return r;
    }
    const std::string cmd = "admesh '" + stl.string() + "' 2>&1";
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) {
        ADD_FAILURE() << "cannot run admesh";
        return r;
    }
    char buf[4096];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof(buf), pipe)) > 0) r.text.append(buf, n);
    EXPECT_EQ(pclose(pipe), 0) << r.text;
    auto field = [&](const char* label, bool last_column) -> long {
        std::smatch m;
        const std::string re =
            std::string(label) + (last_column ? "\\s*:\\s*\\d+\\s+(\\d+)" : "\\s*:\\s*(\\d+)");
        if (!std::regex_search(r.text, m, std::regex(re))) {
            ADD_FAILURE() << "admesh report lacks '" << label << "':\n" << r.text;
            return -1;
        }
        return std::stol(m[1]);
    };
    r.facets = field("Number of facets", true);
    r.disconnected_exact = field("Total disconnected facets", false);
    r.disconnected = field("Total disconnected facets", true);
    r.parts = field("Number of parts", false);
    r.degenerate = field("Degenerate facets", false);
    r.edges_fixed = field("Edges fixed", false);
    r.removed = field("Facets removed", false);
    r.added = field("Facets added", false);
    r.reversed = field("Facets reversed", false);
    r.backwards = field("Backwards edges", false);
    r.normals_fixed = field("Normals fixed", false);
    std::smatch m;
    if (std::regex_search(r.text, m, std::regex("Volume\\s*:\\s*([-0-9.eE+]+)"))) {
        r.volume = std::stod(m[1]);
    } else {
        ADD_FAILURE() << "admesh report lacks the volume:\n" << r.text;
    }
    return r;
}

void ExpectAdmeshClean(const Mesh& m, const std::filesystem::path& stl, long parts) {
    WriteStl(m, stl);
    const MeshStats s = ComputeStats(m);
    const AdmeshReport r = RunAdmesh(stl);
    EXPECT_EQ(r.facets, static_cast<long>(s.triangles)) << r.text;
    EXPECT_EQ(r.disconnected_exact, 0) << r.text;
    EXPECT_EQ(r.disconnected, 0) << r.text;
    EXPECT_EQ(r.parts, parts) << r.text;
    EXPECT_EQ(r.degenerate, 0) << r.text;
    EXPECT_EQ(r.edges_fixed, 0) << r.text;
    EXPECT_EQ(r.removed, 0) << r.text;
    EXPECT_EQ(r.added, 0) << r.text;
    EXPECT_EQ(r.reversed, 0) << r.text;
    EXPECT_EQ(r.backwards, 0) << r.text;
    EXPECT_EQ(r.normals_fixed, 0) << r.text;
    EXPECT_LT(std::abs(RelErr(r.volume, s.volume_mm3)), 0.005) << r.text;
}

TEST(MeshAdmesh, SphereAfterEveryStepIsClean) {
    const SphereCase c = AnisotropicSphere();
    const auto dir = test::ScratchDir("mesh_admesh");
    Mesh m = Extract(c.volume, kIso);
    ExpectAdmeshClean(m, dir / "raw.stl", 1);
    Smooth(&m, 10);
    ExpectAdmeshClean(m, dir / "smooth.stl", 1);
    DecimateOptions o;
    o.target_triangles = 4000;
    Decimate(&m, o);
    ExpectAdmeshClean(m, dir / "decimated.stl", 1);
}

// ---- Bad options
// ---------------------------------------------------------------------------------

template <typename F>
void ExpectError(F&& fn, ErrorCode code, const std::string& needle) {
    try {
        fn();
        ADD_FAILURE() << "expected an error containing '" << needle << "'";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), code) << e.what();
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
}

TEST(MeshOptions, BadOptionsAreRefusedWithTheirMessages) {
    const SphereCase c = IsotropicSphere();
    ExtractOptions o;
    o.iso_value = -850;  // data span [-1000, -900]
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument,
                "outside the data range [-1000, -900]");
    o.iso_value = std::nan("");
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument, "finite");
    o.iso_value = kIso;
    o.crop = CropBox{{0, 0, 0}, {96, 10, 10}};
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument,
                "outside the volume (0:95)");
    o.crop = CropBox{{-1, 0, 0}, {5, 10, 10}};
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument,
                "outside the volume");
    o.crop = CropBox{{0, 20, 0}, {5, 10, 10}};
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument,
                "crop box is empty along j");
    o.crop = CropBox{{0, 0, 0}, {5, 5, 5}};  // a corner far from the ball
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument,
                "surface is empty");
    o.crop.reset();
    o.max_triangles = 1000;
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kResourceExhausted,
                "more than 1000 triangles");
    o.max_triangles = 200'000'000;
    o.threads = 0;
    ExpectError([&] { ExtractIsosurface(c.volume, o); }, ErrorCode::kInvalidArgument, "threads");

    Mesh m = Extract(c.volume, kIso);
    SmoothOptions so;
    so.passes = -1;
    ExpectError([&] { TaubinSmooth(&m, so); }, ErrorCode::kInvalidArgument,
                "passes must be between 0");
    so.passes = 3;
    so.mu = -0.4;  // |mu| < lambda shrinks
    ExpectError([&] { TaubinSmooth(&m, so); }, ErrorCode::kInvalidArgument, "mu must be in");
    so.mu = -0.53;
    so.lambda = 0;
    ExpectError([&] { TaubinSmooth(&m, so); }, ErrorCode::kInvalidArgument, "lambda");
    DecimateOptions d;
    d.target_triangles = 3;
    ExpectError([&] { Decimate(&m, d); }, ErrorCode::kInvalidArgument, "at least 4 triangles");
    ExpectError([&] { FormatForPath("out.stlx"); }, ErrorCode::kInvalidArgument,
                "unknown mesh format '.stlx'");
    ExpectError([&] { FormatForPath("out"); }, ErrorCode::kInvalidArgument, "unknown mesh format");
    EXPECT_EQ(FormatForPath("a/b.Obj"), MeshFormat::kObj);
    EXPECT_EQ(FormatForPath("b.v2.stl"), MeshFormat::kStl);

    Mesh broken = m;
    broken.triangles.push_back({0, 1, static_cast<std::uint32_t>(broken.positions.size())});
    ExpectError([&] { ComputeStats(broken); }, ErrorCode::kInvalidArgument, "missing vertex");
}

// ---- Real data: Colin27 ----------------------------------------------------------------------

TEST(MeshColin27, SkinAndBrainAreWatertight) {
    const auto dir = test::ScratchDir("mesh_colin27");
    const Volume head = io::ReadVolume(test::DataPath("mricron/ch2.nii.gz"));
    Mesh skin = Extract(head, 30.0);
    const MeshStats raw = ComputeStats(skin);
    ExpectWatertight(raw, "Colin27 skin, all components");
    std::printf(
        "[ Colin27 skin iso 30 ] %llu triangles, %zu components, area %.0f mm2, "
        "volume %.0f mm3\n",
        static_cast<unsigned long long>(raw.triangles), CountComponents(skin), raw.area_mm2,
        raw.volume_mm3);
    KeepLargestComponent(&skin);
    Smooth(&skin, 10);
    const MeshStats s = ComputeStats(skin);
    ExpectWatertight(s, "Colin27 skin, largest component, smoothed");
    // An adult head down to the neck: 2.5 to 5 litres inside the skin.
    EXPECT_GT(s.volume_mm3, 2.5e6);
    EXPECT_LT(s.volume_mm3, 5.0e6);
    ExpectAdmeshClean(skin, dir / "skin.stl", 1);

    const Volume bet = io::ReadVolume(test::DataPath("mricron/ch2bet.nii.gz"));
    Mesh brain = Extract(bet, 40.0);
    ExpectWatertight(ComputeStats(brain), "Colin27 brain, all components");
    KeepLargestComponent(&brain);
    Smooth(&brain, 10);
    DecimateOptions o;
    o.target_triangles = 100000;
    Decimate(&brain, o);
    const MeshStats b = ComputeStats(brain);
    ExpectWatertight(b, "Colin27 brain, decimated");
    EXPECT_LE(b.triangles, 100000u);
    EXPECT_GE(b.triangles, 99000u);
    std::printf("[ Colin27 brain iso 40 ] %llu triangles, area %.0f mm2, volume %.0f mm3\n",
                static_cast<unsigned long long>(b.triangles), b.area_mm2, b.volume_mm3);
    // A brain (skull-stripped, with cerebellum; MNI space is larger than most heads): 1 to 2 l.
    EXPECT_GT(b.volume_mm3, 1.0e6);
    EXPECT_LT(b.volume_mm3, 2.0e6);
    ExpectAdmeshClean(brain, dir / "brain.stl", 1);
}

// ---- Command line
// --------------------------------------------------------------------------------

struct CliResult {
    int code;
    std::string out, err;
};

CliResult Cli(std::vector<std::string> args) {
    args.insert(args.begin(), "mesh");
    std::ostringstream out, err;
    const int code = RunMeshCli(args, out, err);
    return {code, out.str(), err.str()};
}

double JsonNumber(const std::string& json, const std::string& key) {
    std::smatch m;
    if (!std::regex_search(json, m, std::regex("\"" + key + "\":([-0-9.eE+]+)"))) {
        ADD_FAILURE() << "no " << key << " in " << json;
        return std::nan("");
    }
    return std::stod(m[1]);
}

TEST(MeshCli, WritesTheMeshAndPrintsItsStatistics) {
    const auto dir = test::ScratchDir("mesh_cli");
    const std::string input = test::DataPath("mricron/ch2bet.nii.gz").string();
    const CliResult r = Cli({input, "--iso-value", "40", "-o", (dir / "brain.ply").string(),
                             "--largest-component", "--smooth", "5", "--decimate", "20000"});
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(r.err, "");
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << "one JSON object, one line";
    EXPECT_EQ(r.out.front(), '{');
    for (const char* key : {"triangles", "vertices", "area_mm2", "volume_mm3", "boundary_edges",
                            "extract_ms", "smooth_ms", "decimate_ms", "write_ms"}) {
        EXPECT_TRUE(std::isfinite(JsonNumber(r.out, key))) << key;
    }
    EXPECT_LE(JsonNumber(r.out, "triangles"), 20000);
    EXPECT_GE(JsonNumber(r.out, "triangles"), 19900);
    EXPECT_EQ(JsonNumber(r.out, "boundary_edges"), 0);
    const Mesh back = ReadPlyBack(dir / "brain.ply");
    EXPECT_EQ(static_cast<double>(back.triangles.size()), JsonNumber(r.out, "triangles"));
    EXPECT_EQ(static_cast<double>(back.positions.size()), JsonNumber(r.out, "vertices"));
    const MeshStats s = ComputeStats(back);
    ExpectWatertight(s, "CLI brain");
    EXPECT_NEAR(s.volume_mm3, JsonNumber(r.out, "volume_mm3"), 1.0);
    EXPECT_NEAR(s.area_mm2, JsonNumber(r.out, "area_mm2"), 1.0);

    // A crop box.
    const CliResult crop = Cli({input, "--iso-value=40", "-o", (dir / "crop.stl").string(),
                                "--crop", "20:90,30:150,40:120"});
    ASSERT_EQ(crop.code, 0) << crop.err;
    EXPECT_EQ(JsonNumber(crop.out, "boundary_edges"), 0);
    EXPECT_LT(JsonNumber(crop.out, "volume_mm3"), JsonNumber(r.out, "volume_mm3"));
}

TEST(MeshCli, UsageErrorsExitTwoOtherErrorsExitOne) {
    const auto dir = test::ScratchDir("mesh_cli_errors");
    const std::string input = test::DataPath("mricron/ch2bet.nii.gz").string();
    const std::string out = (dir / "o.stl").string();
    auto usage = [&](std::vector<std::string> args, const std::string& needle) {
        const CliResult r = Cli(args);
        EXPECT_EQ(r.code, 2) << r.err;
        EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
        EXPECT_NE(r.err.find("usage: surlens-render mesh PATH --iso-value V"), std::string::npos)
            << r.err;
        EXPECT_EQ(r.out, "");
    };
    usage({input, "-o", out}, "--iso-value is required");
    usage({input, "--iso-value", "40"}, "-o OUT.stl|.ply|.obj is required");
    usage({"--iso-value", "40", "-o", out}, "no input volume");
    usage({input, "--iso-value", "forty", "-o", out}, "--iso-value wants a number, got 'forty'");
    usage({input, "--iso-value", "40", "-o", out, "--smooth", "2.5"}, "--smooth wants");
    usage({input, "--iso-value", "40", "-o", out, "--crop", "1:2,3:4"}, "--crop wants");
    usage({input, "--iso-value", "40", "-o", out, "--frobnicate"}, "unknown option '--frobnicate'");
    usage({input, "--iso-value", "40", "-o"}, "-o needs a value");

    auto error = [&](std::vector<std::string> args, const std::string& needle) {
        const CliResult r = Cli(args);
        EXPECT_EQ(r.code, 1) << r.err;
        EXPECT_EQ(r.err.rfind("error: ", 0), 0u) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
        EXPECT_EQ(r.out, "");
    };
    error({input, "--iso-value", "300", "-o", out}, "outside the data range [0, ");
    error({input, "--iso-value", "40", "-o", (dir / "o.xyz").string()}, "unknown mesh format");
    error({input, "--iso-value", "40", "-o", out, "--smooth", "-3"}, "passes must be between 0");
    error({input, "--iso-value", "40", "-o", out, "--decimate", "2"}, "at least 4 triangles");
    error({input, "--iso-value", "40", "-o", out, "--crop", "0:500,0:10,0:10"},
          "outside the volume (0:180)");
    error({input, "--iso-value", "40", "-o", out, "--crop", "10:5,0:10,0:10"}, "empty along i");
    error({input, "--iso-value", "40", "-o", out, "--max-triangles", "1000"},
          "more than 1000 triangles");
    error({(dir / "missing.nii.gz").string(), "--iso-value", "40", "-o", out}, "no such file");
    EXPECT_FALSE(std::filesystem::exists(out)) << "nothing is written on error";

    const CliResult help = Cli({"--help"});
    EXPECT_EQ(help.code, 0);
    EXPECT_NE(help.out.find("usage:"), std::string::npos);
}

}  // namespace
}  // namespace surlens::mesh
