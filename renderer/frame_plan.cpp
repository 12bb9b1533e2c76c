#include "renderer/frame_plan.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <system_error>
#include <thread>
#include <type_traits>

#include "renderer/calibration.h"
#include "renderer/cores.h"
#include "renderer/error.h"

namespace surlens {

namespace {

// Each row segment updates the blocks whose support holds it (block b covers voxels [b*B,
// (b+1)*B] on each axis, so a boundary voxel belongs to two blocks). The layers of blocks along z
// are independent (a boundary slice is read once for each of its two layers) and run on all
// cores: a 2 GiB volume's grid took a second on one. Non-finite voxels are left out (they are
// transparent).
template <typename S>
void BlockMinMax(const Volume& v, BlockGrid* g) {
    const S* p = v.As<S>();
    const std::int64_t nx = v.dims[0], ny = v.dims[1], nz = v.dims[2];
    const int B = g->block;
    const std::size_t layer = static_cast<std::size_t>(g->bx) * g->by;
    std::vector<float> lo(layer * g->bz, std::numeric_limits<float>::infinity());
    std::vector<float> hi(lo.size(), -std::numeric_limits<float>::infinity());
    const auto one_layer = [&](int bk, std::vector<float>& row_lo, std::vector<float>& row_hi) {
        const std::int64_t k0 = static_cast<std::int64_t>(bk) * B;
        const std::int64_t k1 = std::min<std::int64_t>(k0 + B, nz - 1);
        for (std::int64_t k = k0; k <= k1; ++k) {
            for (std::int64_t j = 0; j < ny; ++j) {
                const S* row = p + nx * (j + ny * k);
                for (int bx = 0; bx < g->bx; ++bx) {
                    const std::int64_t i0 = static_cast<std::int64_t>(bx) * B;
                    const std::int64_t i1 = std::min<std::int64_t>(i0 + B, nx - 1);
                    float mn = std::numeric_limits<float>::infinity(), mx = -mn;
                    for (std::int64_t i = i0; i <= i1; ++i) {
                        const float x = static_cast<float>(row[i]);
                        if constexpr (std::is_floating_point_v<S>) {
                            if (!std::isfinite(x)) continue;
                        }
                        mn = x < mn ? x : mn;
                        mx = x > mx ? x : mx;
                    }
                    row_lo[static_cast<std::size_t>(bx)] = mn;
                    row_hi[static_cast<std::size_t>(bx)] = mx;
                }
                // Blocks along j whose support holds this row.
                const int bj1 = std::min(static_cast<int>(j / B), g->by - 1);
                const int bj0 = (j % B == 0 && j > 0) ? bj1 - 1 : bj1;
                for (int bj = std::max(bj0, 0); bj <= bj1; ++bj) {
                    float* l = lo.data() + layer * bk + static_cast<std::size_t>(g->bx) * bj;
                    float* h = hi.data() + layer * bk + static_cast<std::size_t>(g->bx) * bj;
                    for (int bx = 0; bx < g->bx; ++bx) {
                        l[bx] = std::min(l[bx], row_lo[static_cast<std::size_t>(bx)]);
                        h[bx] = std::max(h[bx], row_hi[static_cast<std::size_t>(bx)]);
                    }
                }
            }
        }
    };
    std::atomic<int> next{0};
    const auto worker = [&] {
        std::vector<float> row_lo(static_cast<std::size_t>(g->bx)),
            row_hi(static_cast<std::size_t>(g->bx));
        for (int bk = next++; bk < g->bz; bk = next++) one_layer(bk, row_lo, row_hi);
    };
    // Small volumes on this thread; otherwise every core, at least a few layers each.
    const int threads = static_cast<int>(std::min<std::int64_t>(
        {static_cast<std::int64_t>(UsableCoreCount()), std::max<std::int64_t>(1, g->bz / 4),
         static_cast<std::int64_t>(v.VoxelCount() >> 22) + 1}));
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) {
        try {
            pool.emplace_back(worker);
        } catch (const std::system_error&) {
            break;  // no thread to be had: the ones started (and this one) do all the layers
        }
    }
    worker();
    for (std::thread& t : pool) t.join();
    g->finite_min = std::numeric_limits<double>::infinity();
    g->finite_max = -std::numeric_limits<double>::infinity();
    for (std::size_t b = 0; b < lo.size(); ++b) {
        if (lo[b] > hi[b]) lo[b] = hi[b] = 0;  // all non-finite: transparent anyway
        g->minmax[2 * b] = lo[b];
        g->minmax[2 * b + 1] = hi[b];
        g->finite_min = std::min(g->finite_min, static_cast<double>(lo[b]));
        g->finite_max = std::max(g->finite_max, static_cast<double>(hi[b]));
    }
}

// Inverse of a 3x3 matrix (row-major); the volume's axes are validated non-degenerate.
std::array<double, 9> Inverse(const std::array<double, 9>& m) {
    const double a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5], g = m[6], h = m[7],
                 i = m[8];
    const double A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    const double det = a * A + b * B + c * C;
    const double s = 1.0 / det;
    return {A * s, -(b * i - c * h) * s, (b * f - c * e) * s,
            B * s, (a * i - c * g) * s,  -(a * f - c * d) * s,
            C * s, -(a * h - b * g) * s, (a * e - b * d) * s};
}

// Pre-integration table (core::PreintView) for a TF table: per entry the prefix integral of
// g = (tau, tau r, tau g, tau b), tau = -ln(1 - a), from entry 0, as a float pair, and each
// cell's integral. Between entries the TF is what LookupTf interpolates (rgba linear); each
// cell is integrated by 4-point Gauss-Legendre in double, the prefix summed in double.
void BuildPreintTable(const std::vector<core::V4<float>>& tf, std::vector<core::V4<float>>* out,
                      core::V4<float>* below, core::V4<float>* above) {
    const std::size_t n = tf.size();
    auto integrand = [&](std::size_t e, double f, double* g) {
        const core::V4<float>& a = tf[e];
        const core::V4<float>& b = tf[std::min(e + 1, n - 1)];
        const double op = std::clamp(a.w + (static_cast<double>(b.w) - a.w) * f, 0.0, 0.999999);
        const double tau = -std::log1p(-op);
        g[0] = tau;
        g[1] = tau * (a.x + (static_cast<double>(b.x) - a.x) * f);
        g[2] = tau * (a.y + (static_cast<double>(b.y) - a.y) * f);
        g[3] = tau * (a.z + (static_cast<double>(b.z) - a.z) * f);
    };
    auto v4 = [](const double* g) {
        return core::V4<float>{static_cast<float>(g[0]), static_cast<float>(g[1]),
                               static_cast<float>(g[2]), static_cast<float>(g[3])};
    };
    constexpr double kNode[4] = {0.5 - 0.5 * 0.8611363115940526, 0.5 - 0.5 * 0.3399810435848563,
                                 0.5 + 0.5 * 0.3399810435848563, 0.5 + 0.5 * 0.8611363115940526};
    constexpr double kWeight[4] = {0.5 * 0.3478548451374538, 0.5 * 0.6521451548625461,
                                   0.5 * 0.6521451548625461, 0.5 * 0.3478548451374538};
    out->resize(3 * n);
    double G[4] = {0, 0, 0, 0}, g[4], cell[4];
    for (std::size_t e = 0; e < n; ++e) {
        double hi[4], lo[4];
        for (int c = 0; c < 4; ++c) {
            hi[c] = static_cast<float>(G[c]);
            lo[c] = G[c] - hi[c];
        }
        (*out)[3 * e] = v4(hi);
        (*out)[3 * e + 1] = v4(lo);
        if (e + 1 < n) {
            cell[0] = cell[1] = cell[2] = cell[3] = 0;
            for (int q = 0; q < 4; ++q) {
                integrand(e, kNode[q], g);
                for (int c = 0; c < 4; ++c) cell[c] += kWeight[q] * g[c];
            }
            for (int c = 0; c < 4; ++c) G[c] += cell[c];
        } else {
            integrand(e, 0, cell);
        }
        (*out)[3 * e + 2] = v4(cell);
    }
    integrand(0, 0, g);
    *below = v4(g);
    integrand(n - 1, 0, g);
    *above = v4(g);
}

}  // namespace

BlockGrid BlockGrid::Build(const Volume& v, int block) {
    BlockGrid g;
    g.block = block;
    auto blocks = [block](std::int64_t n) {
        return static_cast<int>(std::max<std::int64_t>(1, (n - 1 + block - 1) / block));
    };
    g.bx = blocks(v.dims[0]);
    g.by = blocks(v.dims[1]);
    g.bz = blocks(v.dims[2]);
    g.minmax.assign(static_cast<std::size_t>(g.bx) * g.by * g.bz * 2, 0.f);
    VisitScalarType(v.type, [&](auto zero) { BlockMinMax<decltype(zero)>(v, &g); });
    return g;
}

QualityParams ResolveQuality(const Scene& scene) {
    const Volume& v = *scene.volume;
    const double min_spacing = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
    QualityParams q{};
    switch (scene.settings.quality) {
        case Quality::kInteractive:
            q = {min_spacing * 1.0, 0.5, 0.99, false, 4096};
            break;
        case Quality::kStill:
            q = {min_spacing * 0.25, 1.0, 0.999, false, 4096};
            break;
        case Quality::kReference:
            q = {min_spacing * 0.05, 1.0, 0.9999, true, 65536};
            break;
    }
    if (scene.settings.step_mm > 0) q.step_mm = scene.settings.step_mm;
    if (scene.settings.resolution_scale > 0) q.resolution_scale = scene.settings.resolution_scale;
    if (scene.settings.early_termination > 0)
        q.early_termination = scene.settings.early_termination;
    return q;
}

std::array<double, 2> BlockGrid::ValueRange(const Volume& v) const {
    if (!(finite_min <= finite_max)) return {0, 0};
    double a = finite_min * v.slope + v.intercept, b = finite_max * v.slope + v.intercept;
    if (a > b) std::swap(a, b);
    return {a, b};
}

bool ResolvePreintegration(const Scene& scene, const std::array<double, 2>& value_range) {
    const RenderSettings& st = scene.settings;
    if (st.mode != BlendMode::kComposite || scene.labels_only) return false;
    switch (st.preintegration) {
        case Preintegration::kOn:
            return true;
        case Preintegration::kOff:
            return false;
        case Preintegration::kAuto:
            // The reference level stays post-classified: its converged integral checks both.
            return st.quality != Quality::kReference &&
                   ClassifyTransferFunction(scene.tf, value_range[1] - value_range[0]) ==
                       TfClass::kSharp;
    }
    return false;
}

double ResolveIsoValue(const Scene& scene, const std::array<double, 2>& range) {
    if (std::isfinite(scene.settings.iso_value)) return scene.settings.iso_value;
    const auto vis = scene.tf.VisibleRange();
    const double lo = std::max(vis[0], range[0]);
    const double hi = std::min(vis[1], range[1]);
    return lo <= hi ? lo + 0.25 * (hi - lo) : 0.5 * (range[0] + range[1]);
}

template <typename T>
void BuildFramePlan(const Scene& scene, const Camera& camera, const BlockGrid* grid,
                    FramePlan<T>* plan, bool host_visibility) {
    const Volume& v = *scene.volume;
    const RenderSettings& st = scene.settings;
    core::FrameParams<T>& P = plan->params;
    P = {};
    plan->quality = ResolveQuality(scene);
    const QualityParams& q = plan->quality;
    plan->render_width =
        std::max(1, static_cast<int>(std::lround(scene.width * q.resolution_scale)));
    plan->render_height =
        std::max(1, static_cast<int>(std::lround(scene.height * q.resolution_scale)));
    P.width = plan->render_width;
    P.height = plan->render_height;

    // Camera.
    Vec3d f, r, u;
    ViewBasis(camera, &f, &r, &u);
    auto v3 = [](const Vec3d& a) {
        return core::V3<T>{static_cast<T>(a[0]), static_cast<T>(a[1]), static_cast<T>(a[2])};
    };
    P.camera.eye = v3(camera.position);
    P.camera.forward = v3(f);
    P.camera.right = v3(r);
    P.camera.up = v3(u);
    const double aspect = static_cast<double>(scene.width) / static_cast<double>(scene.height);
    if (camera.orthographic) {
        P.camera.ortho = 1;
        P.camera.half_h = static_cast<T>(camera.parallel_scale);
        P.camera.half_w = static_cast<T>(camera.parallel_scale * aspect);
    } else {
        const double th = std::tan(camera.view_angle_deg * 3.14159265358979323846 / 360.0);
        P.camera.half_h = static_cast<T>(th);
        P.camera.half_w = static_cast<T>(th * aspect);
    }
    P.camera.near_mm = static_cast<T>(camera.near_mm);
    P.camera.far_mm = static_cast<T>(std::min(camera.far_mm, 1e30));

    // Geometry: world = origin + M * ijk with M = axes * diag(spacing).
    std::array<double, 9> M{};
    for (int row = 0; row < 3; ++row) {
        for (int col = 0; col < 3; ++col) M[row * 3 + col] = v.axes[col][row] * v.spacing[col];
    }
    const auto Minv = Inverse(M);
    for (int n = 0; n < 9; ++n) P.geom.world_to_index.m[n] = static_cast<T>(Minv[n]);
    P.geom.origin = v3(v.origin);
    P.geom.nx = static_cast<int>(v.dims[0]);
    P.geom.ny = static_cast<int>(v.dims[1]);
    P.geom.nz = static_cast<int>(v.dims[2]);

    // Crop box (fractions -> index space) and clip planes (world -> index space).
    const double n1[3] = {static_cast<double>(v.dims[0] - 1), static_cast<double>(v.dims[1] - 1),
                          static_cast<double>(v.dims[2] - 1)};
    P.crop_lo = {static_cast<T>(st.crop[0] * n1[0]), static_cast<T>(st.crop[1] * n1[1]),
                 static_cast<T>(st.crop[2] * n1[2])};
    P.crop_hi = {static_cast<T>(st.crop[3] * n1[0]), static_cast<T>(st.crop[4] * n1[1]),
                 static_cast<T>(st.crop[5] * n1[2])};
    // A one-voxel axis has zero extent: give it a sliver so rays through it are not empty.
    if (v.dims[0] == 1) {
        P.crop_lo.x = T(-0.5);
        P.crop_hi.x = T(0.5);
    }
    if (v.dims[1] == 1) {
        P.crop_lo.y = T(-0.5);
        P.crop_hi.y = T(0.5);
    }
    if (v.dims[2] == 1) {
        P.crop_lo.z = T(-0.5);
        P.crop_hi.z = T(0.5);
    }
    P.plane_count = static_cast<int>(std::min<std::size_t>(st.clip_planes.size(), 6));
    for (int n = 0; n < P.plane_count; ++n) {
        const ClipPlane& cp = st.clip_planes[static_cast<std::size_t>(n)];
        // Plane n.(x - p) >= 0 with x = origin + M ijk  ->  (M^T n).ijk + n.(origin - p) >= 0.
        double ni[3] = {0, 0, 0};
        for (int col = 0; col < 3; ++col) {
            for (int row = 0; row < 3; ++row) ni[col] += M[row * 3 + col] * cp.normal[row];
        }
        double w = 0;
        for (int c = 0; c < 3; ++c) w += cp.normal[c] * (v.origin[c] - cp.point[c]);
        P.planes[n] = {static_cast<T>(ni[0]), static_cast<T>(ni[1]), static_cast<T>(ni[2]),
                       static_cast<T>(w)};
    }

    // Transfer function table (real units) over the TF's own point range (and the highlight's)
    // within the volume's value range: the TF is constant beyond its first and last points, so
    // values outside the table clamp to end entries that hold exactly the TF's value there, and
    // one outlier voxel (1e30) cannot stretch the table over values that never occur.
    const auto range = grid ? grid->ValueRange(v) : v.ValueRange();
    double lo = range[0], hi = range[1];
    if (!scene.labels_only) {
        double tlo = std::numeric_limits<double>::infinity(), thi = -tlo;
        for (const auto& p : scene.tf.opacity) {
            tlo = std::min(tlo, p.x);
            thi = std::max(thi, p.x);
        }
        for (const auto& p : scene.tf.colour) {
            tlo = std::min(tlo, p.x);
            thi = std::max(thi, p.x);
        }
        if (st.highlight) {
            tlo = std::min(tlo, st.highlight->lo);
            thi = std::max(thi, st.highlight->hi);
        }
        // Without overlap the TF is constant over the volume's values: any range will do.
        if (std::max(lo, tlo) < std::min(hi, thi)) {
            lo = std::max(lo, tlo);
            hi = std::min(hi, thi);
        }
    }
    if (!(hi > lo)) hi = lo + 1.0;
    const int N = scene.labels_only ? 0 : q.tf_table_size;
    if (scene.labels_only) {
        // Label map alone: entry = label value, nearest sampling.
        const auto& lc = scene.label_colours.rgba;
        const int count = static_cast<int>(std::max<std::size_t>(lc.size(), 2));
        plan->tf_table.assign(static_cast<std::size_t>(count), core::V4<float>{0, 0, 0, 0});
        for (std::size_t n = 1; n < lc.size(); ++n) {
            plan->tf_table[n] = {lc[n][0], lc[n][1], lc[n][2], lc[n][3]};
        }
        P.tf = {plan->tf_table.data(), nullptr, count, static_cast<float>(v.slope),
                static_cast<float>(v.intercept)};
    } else {
        plan->tf_table.resize(static_cast<std::size_t>(N));
        const Highlight* hl = st.highlight ? &*st.highlight : nullptr;
        for (int e = 0; e < N; ++e) {
            const double x = lo + (hi - lo) * e / (N - 1);
            const auto c = scene.tf.Colour(x);
            double a = scene.tf.Opacity(x);
            double cr = c[0], cg = c[1], cb = c[2];
            if (hl && x >= hl->lo && x <= hl->hi) {
                cr = hl->r;
                cg = hl->g;
                cb = hl->b;
                a = hl->opacity;
            }
            plan->tf_table[static_cast<std::size_t>(e)] = {
                static_cast<float>(cr), static_cast<float>(cg), static_cast<float>(cb),
                static_cast<float>(a)};
        }
        const double scale = (N - 1) / (hi - lo);
        P.tf = {plan->tf_table.data(), nullptr, N, static_cast<float>(v.slope * scale),
                static_cast<float>((v.intercept - lo) * scale)};
    }

    // Gradient opacity table over magnitudes in real units per mm.
    const bool labels_only = scene.labels_only;
    if (st.gradient_opacity && !labels_only && st.mode == BlendMode::kComposite) {
        const auto& g = scene.tf.gradient_opacity;
        const double gmax = g.empty() ? 1.0 : std::max(g.back().x * 1.25, 1e-9);
        const int G = 1024;
        plan->grad_table.resize(G);
        for (int e = 0; e < G; ++e)
            plan->grad_table[static_cast<std::size_t>(e)] =
                static_cast<float>(scene.tf.GradientOpacity(gmax * e / (G - 1)));
        P.grad_opacity = {plan->grad_table.data(), G, static_cast<float>((G - 1) / gmax)};
    }

    // Label overlay.
    if (scene.labels && !labels_only) {
        const auto& lc = scene.label_colours.rgba;
        plan->label_table.assign(std::max<std::size_t>(lc.size(), 1), core::V4<float>{0, 0, 0, 0});
        for (std::size_t n = 1; n < lc.size(); ++n)
            plan->label_table[n] = {lc[n][0], lc[n][1], lc[n][2], lc[n][3]};
        P.labels = {plan->label_table.data(), static_cast<int>(plan->label_table.size())};
        P.label_mode = core::kLabelsOverlay;
    }

    // Shading and compositing.
    P.shade = (st.shade ? *st.shade : scene.tf.shade) && !labels_only ? 1 : 0;
    P.material = {static_cast<T>(scene.tf.ambient), static_cast<T>(scene.tf.diffuse),
                  static_cast<T>(scene.tf.specular), static_cast<T>(scene.tf.specular_power)};
    switch (st.mode) {
        case BlendMode::kComposite:
            P.blend = core::kBlendComposite;
            break;
        case BlendMode::kMip:
            P.blend = core::kBlendMip;
            break;
        case BlendMode::kMinip:
            P.blend = core::kBlendMinip;
            break;
        case BlendMode::kAverage:
            P.blend = core::kBlendAverage;
            break;
        case BlendMode::kIsosurface:
            P.blend = core::kBlendIso;
            break;
    }
    P.step_mm = static_cast<T>(q.step_mm);
    P.step_ratio = static_cast<T>(q.step_mm / scene.tf.unit_distance_mm);
    // Opacity per full step for every table entry (interior samples without gradient opacity).
    plan->alpha_step.resize(plan->tf_table.size());
    for (std::size_t e = 0; e < plan->tf_table.size(); ++e) {
        const double a = std::clamp(static_cast<double>(plan->tf_table[e].w), 0.0, 0.999999);
        plan->alpha_step[e] =
            static_cast<float>(1.0 - std::exp(static_cast<double>(P.step_ratio) * std::log1p(-a)));
    }
    P.tf.alpha_step = plan->alpha_step.data();
    P.early_termination = static_cast<T>(q.early_termination);
    const double iso_real = ResolveIsoValue(scene, range);
    P.iso_value = static_cast<T>((iso_real - v.intercept) / v.slope);
    P.slope = static_cast<T>(v.slope);
    // A gradient below 1e-4 of the table's value range per (smallest) voxel has no direction
    // worth shading: near-flat noise must not turn the normals at random.
    const double min_spacing = std::min({v.spacing[0], v.spacing[1], v.spacing[2]});
    P.flat_gradient = static_cast<T>(1e-4 * (hi - lo) / std::abs(v.slope) / min_spacing);

    // Pre-integrated classification (composite).
    plan->preint_table.clear();
    if (N >= 2 && ResolvePreintegration(scene, range)) {
        BuildPreintTable(plan->tf_table, &plan->preint_table, &P.preint.below, &P.preint.above);
        P.preint.table = plan->preint_table.data();
    }
    P.jitter = st.jitter && scene.settings.quality != Quality::kReference ? 1 : 0;

    // Empty-space skipping: a block is visible when the TF is non-zero anywhere in its range.
    plan->visible.clear();
    plan->next_visible.clear();
    plan->needs_visibility = false;
    if (grid && st.empty_space_skipping && !(st.mode == BlendMode::kAverage)) {
        P.skip = {nullptr, grid->minmax.data(), grid->bx, grid->by, grid->bz, grid->block};
        if (st.mode == BlendMode::kComposite || st.mode == BlendMode::kIsosurface) {
            plan->needs_visibility = true;
            const int n = P.tf.size;
            plan->next_visible.assign(static_cast<std::size_t>(n) + 1, n);
            for (int e = n - 1; e >= 0; --e) {
                plan->next_visible[static_cast<std::size_t>(e)] =
                    plan->tf_table[static_cast<std::size_t>(e)].w > 0
                        ? e
                        : plan->next_visible[static_cast<std::size_t>(e) + 1];
            }
            if (host_visibility) {
                const int nb = grid->bx * grid->by * grid->bz;
                plan->visible.resize(static_cast<std::size_t>(nb));
                for (int b = 0; b < nb; ++b) {
                    plan->visible[static_cast<std::size_t>(b)] = core::BlockVisible(
                        grid->minmax.data(), b, P.blend, P.tf, plan->next_visible.data(),
                        static_cast<float>(P.iso_value));
                }
                P.skip.visible = plan->visible.data();
            }
        }
    }
}

template void BuildFramePlan<float>(const Scene&, const Camera&, const BlockGrid*,
                                    FramePlan<float>*, bool);
template void BuildFramePlan<double>(const Scene&, const Camera&, const BlockGrid*,
                                     FramePlan<double>*, bool);

}  // namespace surlens
