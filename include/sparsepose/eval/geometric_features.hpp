#pragma once
// The geometric features of FID_g / Div_g (docs/metrics.md, "FID_g and Div_g"): 32 boolean relations
// between body parts per frame (Müller, Röder and Clausen 2005, "Efficient content-based retrieval of
// motion capture data"), as AIST++ (Li et al. 2021) and Bailando (Siyao et al. 2022) compute them for
// dance, averaged over the frames of a 60-frame window: each feature is the fraction of frames in which
// the relation holds. No network, so every user gets the same numbers.
//
//   positions: [W, 22, 3] world joint positions of one window (meters, +Y up), SMPL joint order
//   for every frame i = 1 .. W-1 (each relation may use frame i-1 for a velocity, dt = 1 / fps):
//     plane(a, b, c, p, t)    (p - a) . n / |n| > t,  n = (c - a) x (b - a)   p in front of the plane a b c
//     nplane(a, b, q, p, t)   (p - q) . n / |n| > t,  n = b - a               p beyond q along a -> b
//     angle(a, b, c, d, lo, hi)  lo < angle(b - a, d - c) < hi (degrees)
//     move(a, b, p, t)        ((p - a) - (p' - a')) / dt . n / |n| > t,  n = b - a
//                             (the velocity of p relative to a along a -> b; ' = frame i-1)
//     nmove(a, b, c, p, t)    ((p - a) - (p' - a')) / dt . n / |n| > t,  n = (c - a) x (b - a)
//     fast(p, t)              |p - p'| / dt > t
//   with thresholds in multiples of the SMPL rest body's humerus length hl = 0.2568 m (shoulder to
//   elbow), shoulder width sw = 0.3908 m and hip width hw = 0.1192 m (the lengths AIST++ uses), and
//   the points zero = (0, 0, 0), up = (0, 1, 0), down = (0, -1, 0), floor = (0, lowest joint's y, 0).
//   A relation whose direction is degenerate (a zero-length normal) is false.
// Two differences from AIST++'s code, which otherwise this follows relation for relation: its velocities
// divide by a fixed 1/120 s whatever the frame rate (we use the data's dt; at 120 fps the two agree,
// which tests/test_eval_geometric.cpp checks against features that code computed), and its F_move
// passes the third joint as the moving one and never uses the fourth; we keep that behaviour (move()
// above has three joints) so that the features are theirs.
//
//   FID_g, Div_g = FID and diversity of these 32-dimensional window features (kinetic_features.hpp
//   feature_distribution: normalized by the true windows' mean and standard deviation, as Bailando).
#include <Eigen/Core>
#include <cmath>
#include <cstdint>

#include "../core/error.hpp"

namespace sparsepose::eval {

inline constexpr int kGeometricDim = 32;

namespace geometric_detail {

using V3 = Eigen::Vector3d;

// SMPL joints by the names the relations use.
enum J : int {
    root = 0, lhip = 1, rhip = 2, belly = 3, lknee = 4, rknee = 5, lankle = 7, rankle = 8, chest = 9,
    ltoes = 10, rtoes = 11, neck = 12, lshoulder = 16, rshoulder = 17, lelbow = 18, relbow = 19,
    lwrist = 20, rwrist = 21
};

// Body lengths of the thresholds (m): distances between SMPL rest-pose joints, as AIST++ defines them.
inline constexpr double kHumerus = 0.2568381;
inline constexpr double kShoulderWidth = 0.3908484;
inline constexpr double kHipWidth = 0.1192471;

inline bool plane(const V3& a, const V3& b, const V3& c, const V3& p, double t) {
    const V3 n = (c - a).cross(b - a);
    const double len = n.norm();
    return len > 0 && (p - a).dot(n) / len > t;
}
inline bool nplane(const V3& a, const V3& b, const V3& q, const V3& p, double t) {
    const V3 n = b - a;
    const double len = n.norm();
    return len > 0 && (p - q).dot(n) / len > t;
}
inline bool angle(const V3& a, const V3& b, const V3& c, const V3& d, double lo, double hi) {
    const V3 u = b - a, v = d - c;
    const double den = u.norm() * v.norm();
    if (!(den > 0)) return false;
    const double deg = std::acos(std::max(-1.0, std::min(1.0, u.dot(v) / den))) * 180.0 / 3.14159265358979323846;
    return deg > lo && deg < hi;
}
inline bool move(const V3& a, const V3& a0, const V3& b, const V3& p, const V3& p0, double dt, double t) {
    const V3 n = b - a;
    const double len = n.norm();
    return len > 0 && ((p - a) - (p0 - a0)).dot(n) / len / dt > t;
}
inline bool nmove(const V3& a, const V3& a0, const V3& b, const V3& c, const V3& p, const V3& p0, double dt, double t) {
    const V3 n = (c - a).cross(b - a);
    const double len = n.norm();
    return len > 0 && ((p - a) - (p0 - a0)).dot(n) / len / dt > t;
}
inline bool fast(const V3& p, const V3& p0, double dt, double t) { return (p - p0).norm() / dt > t; }

}  // namespace geometric_detail

// The 32 relations of frame `cur` (with `prev` for velocities), in AIST++'s order. cur, prev: [22, 3].
inline Eigen::Matrix<double, kGeometricDim, 1> geometric_relations(const double* cur, const double* prev, double dt) {
    using namespace geometric_detail;
    auto p = [cur](int j) { return V3(cur[3 * j], cur[3 * j + 1], cur[3 * j + 2]); };
    auto q = [prev](int j) { return V3(prev[3 * j], prev[3 * j + 1], prev[3 * j + 2]); };
    double lowest = cur[1];
    for (int j = 1; j < 22; ++j) lowest = std::min(lowest, cur[3 * j + 1]);
    const V3 zero(0, 0, 0), up(0, 1, 0), down(0, -1, 0), floor(0, lowest, 0);
    const double hl = kHumerus, sw = kShoulderWidth, hw = kHipWidth;
    const bool f[kGeometricDim] = {
        // hands: moving forward (normal of neck-hip plane), above the neck, moving up, elbows bent
        nmove(p(neck), q(neck), p(rhip), p(lhip), p(rwrist), q(rwrist), dt, 1.8 * hl),
        nmove(p(neck), q(neck), p(lhip), p(rhip), p(lwrist), q(lwrist), dt, 1.8 * hl),
        nplane(p(chest), p(neck), p(neck), p(rwrist), 0.2 * hl),
        nplane(p(chest), p(neck), p(neck), p(lwrist), 0.2 * hl),
        move(p(belly), q(belly), p(chest), p(chest), q(chest), dt, 1.8 * hl),
        move(p(belly), q(belly), p(chest), p(chest), q(chest), dt, 1.8 * hl),
        angle(p(relbow), p(rshoulder), p(relbow), p(rwrist), 0, 110),
        angle(p(lelbow), p(lshoulder), p(lelbow), p(lwrist), 0, 110),
        // hands apart, hands moving toward each other / relative to the root, hands fast
        nplane(p(lshoulder), p(rshoulder), p(lwrist), p(rwrist), 2.5 * sw),
        move(p(lwrist), q(lwrist), p(rwrist), p(rwrist), q(rwrist), dt, 1.4 * hl),
        move(p(rwrist), q(rwrist), p(root), p(lwrist), q(lwrist), dt, 1.4 * hl),
        move(p(lwrist), q(lwrist), p(root), p(rwrist), q(rwrist), dt, 1.4 * hl),
        fast(p(rwrist), q(rwrist), dt, 2.5 * hl),
        fast(p(lwrist), q(lwrist), dt, 2.5 * hl),
        // feet: in front of the other leg's plane, raised, apart, knees bent, fast
        plane(p(root), p(lhip), p(ltoes), p(rankle), 0.38 * hl),
        plane(p(root), p(rhip), p(rtoes), p(lankle), 0.38 * hl),
        nplane(zero, up, floor, p(rankle), 1.2 * hl),
        nplane(zero, up, floor, p(lankle), 1.2 * hl),
        nplane(p(lhip), p(rhip), p(lankle), p(rankle), 2.1 * hw),
        angle(p(rknee), p(rhip), p(rknee), p(rankle), 0, 110),
        angle(p(lknee), p(lhip), p(lknee), p(lankle), 0, 110),
        fast(p(rankle), q(rankle), dt, 2.5 * hl),
        fast(p(lankle), q(lankle), dt, 2.5 * hl),
        // arms raised, legs raised (against the trunk's down direction), bent over, lying
        angle(p(neck), p(root), p(rshoulder), p(relbow), 25, 180),
        angle(p(neck), p(root), p(lshoulder), p(lelbow), 25, 180),
        angle(p(neck), p(root), p(rhip), p(rknee), 50, 180),
        angle(p(neck), p(root), p(lhip), p(lknee), 50, 180),
        plane(p(rankle), p(neck), p(lankle), p(root), 0.5 * hl),
        angle(p(neck), p(root), zero, up, 70, 110),
        // hands low (near the floor), the root fast
        nplane(zero, down, floor, p(rwrist), -1.2 * hl),
        nplane(zero, down, floor, p(lwrist), -1.2 * hl),
        fast(p(root), q(root), dt, 2.3 * hl),
    };
    Eigen::Matrix<double, kGeometricDim, 1> out;
    for (int k = 0; k < kGeometricDim; ++k) out[k] = f[k] ? 1.0 : 0.0;
    return out;
}

// positions: W frames of 22 joints, xyz, row-major ([W, 22, 3]); W >= 2. The fraction of frames
// 1 .. W-1 in which each relation holds.
inline Eigen::VectorXd geometric_features(const double* positions, int64_t W, double fps) {
    if (W < 2) fail("geometric_features: a window needs at least 2 frames, got ", W);
    if (!(fps > 0) || !std::isfinite(fps)) fail("geometric_features: fps must be positive, got ", fps);
    const double dt = 1.0 / fps;
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(kGeometricDim);
    for (int64_t i = 1; i < W; ++i) sum += geometric_relations(positions + i * 66, positions + (i - 1) * 66, dt);
    return sum / static_cast<double>(W - 1);
}

}  // namespace sparsepose::eval
