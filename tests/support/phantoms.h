// Closed-form phantoms and transfer functions shared by the renderer's tests (render_test,
// pick_test): answers known on paper, so that a test can say how far a render is from the truth.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>

#include "renderer/scene.h"

namespace surlens::test {

// n x n x n floats with `spacing`, centred at the origin, identity axes: value R - |p| + 0.5
// clamped to [0, 1], so 0.5 lies on the sphere of radius R mm.
inline std::shared_ptr<Volume> SphereVolume(int n, double R, Vec3d spacing = {1, 1, 1}) {
    auto v = std::make_shared<Volume>();
    v->dims = {n, n, n};
    v->spacing = spacing;
    for (int a = 0; a < 3; ++a) v->origin[a] = -(n - 1) / 2.0 * spacing[a];
    v->type = ScalarType::kF32;
    v->data.assign(v->ByteCount(), 0);
    float* p = reinterpret_cast<float*>(v->data.data());
    for (int k = 0; k < n; ++k) {
        for (int j = 0; j < n; ++j) {
            for (int i = 0; i < n; ++i) {
                const double x = v->origin[0] + i * spacing[0], y = v->origin[1] + j * spacing[1],
                             z = v->origin[2] + k * spacing[2];
                const double r = std::sqrt(x * x + y * y + z * z);
                p[i + n * (j + n * k)] = static_cast<float>(std::clamp(R - r + 0.5, 0.0, 1.0));
            }
        }
    }
    return v;
}

// Unshaded white medium whose opacity per mm is `a` at and above `threshold`, 0 below.
inline TransferFunction StepTf(double threshold, double a) {
    TransferFunction tf;
    tf.name = "step";
    tf.colour = {{0, 1, 1, 1}, {1, 1, 1, 1}};
    tf.opacity = {{threshold - 1e-4, 0}, {threshold, a}, {1e6, a}};
    tf.shade = false;
    return tf;
}

}  // namespace surlens::test
