#pragma once
// Training augmentation (docs/design.md, "Tensors and windows"): a rotation about the vertical axis (+Y, through the world
// origin) by a yaw angle and a horizontal offset (dx, 0, dz), applied consistently to one window of a
// batch (data/windows.hpp), because the sparse encoder sees un-normalized global positions.
//
// With Ry(yaw) = [[c, 0, s], [0, 1, 0], [-s, 0, c]] and o = (dx, 0, dz), per frame of the window:
//   sparse [L, 54] (paper layout, data/sparse_signals.hpp):
//     positions g' = Ry g + o;  velocities g'_t - g'_{t-1} = Ry (g_t - g_{t-1});
//     rotations r' = Ry r (6D: both stored columns rotated);
//     angular velocities r'_{t-1}^T r'_t = r_{t-1}^T r_t: unchanged.
//   rot6d  [L, 132]: the root's global rotation R_0' = Ry R_0 (its two columns rotated); the other joints
//     are local to their parent: unchanged. (So root-relative FK positions rotate by Ry, as they must.)
//   joints [L, 66]: p' = Ry p + o.
//   trans  [L, 3]:  the world pelvis J0 + trans moves like a joint: trans' = Ry (J0 + trans) + o - J0.
//   real: unchanged.
// The draw: yaw uniform in [0, 2 pi) when enabled (or one of K fixed angles k 2 pi / K, see
// draw_yaw_copy); offset uniform over the disc of radius offset_m (r = R sqrt(u1), phi = 2 pi u2).
// Draw order per window: yaw, then the offset's two numbers (only the enabled parts draw).
#include <cmath>
#include <cstdint>

#include "../core/error.hpp"
#include "../core/rng.hpp"
#include "../data/sparse_signals.hpp"
#include "../data/windows.hpp"
#include "train_config.hpp"

namespace sparsepose::train {

inline constexpr double kTwoPi = 6.283185307179586476925286766559;

struct WindowAugment {
    double yaw = 0.0;  // radians
    double dx = 0.0, dz = 0.0;  // meters
    bool identity() const { return yaw == 0.0 && dx == 0.0 && dz == 0.0; }
};

inline WindowAugment draw_augment(Rng& rng, const AugmentConfig& cfg) {
    WindowAugment a;
    if (cfg.yaw) a.yaw = kTwoPi * rng.uniform();
    if (cfg.offset_m > 0) {
        const double r = cfg.offset_m * std::sqrt(rng.uniform());
        const double phi = kTwoPi * rng.uniform();
        a.dx = r * std::cos(phi);
        a.dz = r * std::sin(phi);
    }
    return a;
}

// The fixed yaw of copy k of K (k 2 pi / K).
inline double yaw_of_copy(int64_t k, int64_t copies) {
    if (copies < 1 || k < 0 || k >= copies) fail("yaw_of_copy: copy ", k, " of ", copies, " is out of range");
    return kTwoPi * static_cast<double>(k) / static_cast<double>(copies);
}

namespace detail {

struct Yaw {
    double c, s;
    explicit Yaw(double yaw) : c(std::cos(yaw)), s(std::sin(yaw)) {}
    // v' = Ry v on a float 3-vector (computed in double).
    void rotate(float* v) const {
        const double x = v[0], z = v[2];
        v[0] = static_cast<float>(c * x + s * z);
        v[2] = static_cast<float>(-s * x + c * z);
    }
    void rotate_6d(float* r6) const {  // columns layout [R00, R10, R20, R01, R11, R21]
        rotate(r6);
        rotate(r6 + 3);
    }
};

}  // namespace detail

// Rotates / offsets `frames` frames of paper-layout sparse signals in place (x: [frames, 54]).
inline void augment_sparse(float* x, int64_t frames, const WindowAugment& a) {
    if (a.identity()) return;
    const detail::Yaw R(a.yaw);
    const int op = data::kPaperLayout[0].offset, ov = data::kPaperLayout[1].offset, orot = data::kPaperLayout[2].offset;
    for (int64_t t = 0; t < frames; ++t) {
        float* f = x + t * data::kSparseSignalSize;
        for (int k = 0; k < body::kNumTracked; ++k) {
            float* g = f + op + 3 * k;
            R.rotate(g);
            g[0] = static_cast<float>(g[0] + a.dx);
            g[2] = static_cast<float>(g[2] + a.dz);
            R.rotate(f + ov + 3 * k);
            R.rotate_6d(f + orot + 6 * k);
        }
    }
}

// Window i of a batch (all of its arrays), in place. `rest_pelvis`: J0 of the dataset body (for trans).
inline void augment_window(data::Batch& b, int64_t i, const WindowAugment& a, const double rest_pelvis[3]) {
    if (a.identity()) return;
    const int64_t B = b.sparse.dim(0), L = b.sparse.dim(1);
    if (i < 0 || i >= B) fail("augment_window: window ", i, " is outside the batch of ", B);
    const detail::Yaw R(a.yaw);
    augment_sparse(b.sparse.data() + i * L * data::kSparseSignalSize, L, a);
    for (int64_t t = 0; t < L; ++t) {
        R.rotate_6d(b.rot6d.data() + (i * L + t) * 132);  // joint 0 = the root's global rotation
        float* p = b.joints.data() + (i * L + t) * 66;
        for (int j = 0; j < body::kNumJoints; ++j) {
            R.rotate(p + 3 * j);
            p[3 * j] = static_cast<float>(p[3 * j] + a.dx);
            p[3 * j + 2] = static_cast<float>(p[3 * j + 2] + a.dz);
        }
        float* tr = b.trans.data() + (i * L + t) * 3;
        double w[3] = {rest_pelvis[0] + tr[0], rest_pelvis[1] + tr[1], rest_pelvis[2] + tr[2]};
        const double wx = R.c * w[0] + R.s * w[2], wz = -R.s * w[0] + R.c * w[2];
        tr[0] = static_cast<float>(wx + a.dx - rest_pelvis[0]);
        tr[2] = static_cast<float>(wz + a.dz - rest_pelvis[2]);
    }
}

}  // namespace sparsepose::train
