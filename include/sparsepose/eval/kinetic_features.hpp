#pragma once
// Network-free motion features and their distribution metrics (docs/metrics.md, "FID_k and Div_k"):
// the kinetic features of AIST++ (Li et al. 2021, "AI Choreographer") and Bailando (Siyao et al. 2022),
// after Onuma et al. 2008, per 60-frame window of joint positions, and the FID and diversity over them.
//
//   positions: [W, 22, 3] world joint positions of one window (meters, +Y up), dt = 1 / fps
//   for every frame i = 1 .. W-1 (a sliding window of w = 2 frame steps on either side):
//     v_i = (1 / (n_i dt)) sum_{j = -w..w, 0 <= i+j-1, i+j < W} (p_{i+j} - p_{i+j-1})        (velocity)
//     a_i = (1 / m_i) sum_{j = -w..w, 0 <= i+j-1, i+j+1 < W} (p_{i+j+1} - 2 p_{i+j} + p_{i+j-1}) / dt^2
//   per joint (3 values, joint-major: 66 for 22 joints):
//     horizontal kinetic energy  mean_i |(v_i.x, v_i.z)|^2        (m^2 / s^2)
//     vertical kinetic energy    mean_i  v_i.y^2                  (m^2 / s^2)
//     energy expenditure         mean_i |a_i|                     (m / s^2)
//   (means over the W - 1 frames; no 1/2 or mass factor, as in the papers' code.) The published code
//   computes the first velocity of a_i as p_{i+j} - p_{i+j-1} / dt (a precedence slip); we use the
//   intended finite difference, so our values are not bit-comparable with theirs.
//
//   FID_k    = Frechet distance (fid.hpp) of the predicted and true windows' features, both normalized
//              per dimension by the TRUE features' mean and (population) standard deviation + 1e-10, as
//              Bailando does; not available when either set has <= 66 windows
//   Div_k    = mean Euclidean distance over all pairs of the normalized predicted windows (Bailando's
//              "diversity"), and the same over the true windows for reference
#include <Eigen/Core>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "fid.hpp"
#include "report.hpp"

namespace sparsepose::eval {

inline constexpr int kKineticJoints = 22;
inline constexpr int kKineticDim = 3 * kKineticJoints;  // 66
inline constexpr int kKineticSlide = 2;                 // frame steps on either side

// positions: W frames of 22 joints, xyz, row-major ([W, 22, 3]); W >= 4.
inline Eigen::VectorXd kinetic_features(const double* positions, int64_t W, double fps) {
    if (W < 4) fail("kinetic_features: a window needs at least 4 frames, got ", W);
    if (!(fps > 0) || !std::isfinite(fps)) fail("kinetic_features: fps must be positive, got ", fps);
    const double dt = 1.0 / fps;
    auto p = [positions](int64_t t, int j, int k) { return positions[(t * kKineticJoints + j) * 3 + k]; };
    Eigen::VectorXd f = Eigen::VectorXd::Zero(kKineticDim);
    for (int j = 0; j < kKineticJoints; ++j) {
        double eh = 0, ev = 0, ee = 0;
        for (int64_t i = 1; i < W; ++i) {
            double v[3] = {0, 0, 0}, a[3] = {0, 0, 0};
            int n = 0, m = 0;
            for (int64_t s = -kKineticSlide; s <= kKineticSlide; ++s) {
                const int64_t c = i + s;
                if (c - 1 >= 0 && c < W) {
                    for (int k = 0; k < 3; ++k) v[k] += p(c, j, k) - p(c - 1, j, k);
                    ++n;
                }
                if (c - 1 >= 0 && c + 1 < W) {
                    for (int k = 0; k < 3; ++k) a[k] += (p(c + 1, j, k) - 2 * p(c, j, k) + p(c - 1, j, k)) / (dt * dt);
                    ++m;
                }
            }
            for (int k = 0; k < 3; ++k) v[k] /= n * dt;
            eh += v[0] * v[0] + v[2] * v[2];
            ev += v[1] * v[1];
            if (m > 0) ee += std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / m;
        }
        f[3 * j] = eh / static_cast<double>(W - 1);
        f[3 * j + 1] = ev / static_cast<double>(W - 1);
        f[3 * j + 2] = ee / static_cast<double>(W - 1);
    }
    return f;
}

struct FeatureDistribution {
    int64_t windows = 0;
    int64_t constant_features = 0;         // dimensions constant over the true windows: centred, not scaled
    std::optional<double> fid;             // FID_k (normalized features)
    std::optional<double> diversity;       // Div_k of the predicted windows
    std::optional<double> diversity_true;  // the same of the true windows
};

// Mean pairwise Euclidean distance of the rows (nullopt with fewer than 2 rows).
inline std::optional<double> mean_pairwise_distance(const std::vector<Eigen::VectorXd>& rows) {
    const size_t n = rows.size();
    if (n < 2) return std::nullopt;
    double s = 0;
    for (size_t a = 0; a < n; ++a)
        for (size_t b = a + 1; b < n; ++b) s += (rows[a] - rows[b]).norm();
    return s / (static_cast<double>(n) * static_cast<double>(n - 1) / 2.0);
}

// FID and diversity of predicted vs true feature rows (one row per window, same count and order).
// Every dimension is centred on the true windows' mean and divided by their population standard
// deviation (Bailando's normalization), except a dimension that is constant over the true windows (its
// spread at the level of rounding: below 1e-12 + 1e-9 |mean|): it has no spread to divide by, and
// Bailando's (std + 1e-10) would multiply any predicted difference in it by 1e10 (on the bundled test
// split some geometric relations never hold in the true motion, and FID_g came out at 6e15). Such a
// dimension is centred and kept in its own units (scale 1; the geometric features are fractions in
// [0, 1]), so a prediction that shows a relation the truth never has still counts, in proportion.
inline FeatureDistribution feature_distribution(const std::vector<Eigen::VectorXd>& pred, const std::vector<Eigen::VectorXd>& truth) {
    if (pred.size() != truth.size()) fail("feature_distribution: ", pred.size(), " predicted and ", truth.size(), " true windows");
    FeatureDistribution d;
    d.windows = static_cast<int64_t>(pred.size());
    if (pred.empty()) return d;
    const Eigen::Index D = truth[0].size();
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(D), sq = Eigen::VectorXd::Zero(D);
    for (const auto& r : truth) {
        if (r.size() != D || !r.allFinite()) fail("feature_distribution: a true feature row is not finite or of size ", D);
        mean += r;
    }
    mean /= static_cast<double>(truth.size());
    for (const auto& r : truth) sq += (r - mean).cwiseAbs2();
    const Eigen::VectorXd spread = (sq / static_cast<double>(truth.size())).cwiseSqrt();
    Eigen::VectorXd scale(D);
    for (Eigen::Index k = 0; k < D; ++k) {
        const bool constant = spread[k] <= 1e-12 + 1e-9 * std::abs(mean[k]);
        d.constant_features += constant ? 1 : 0;
        scale[k] = constant ? 1.0 : 1.0 / (spread[k] + 1e-10);
    }
    std::vector<Eigen::VectorXd> np, nt;
    GaussianStats sp(D), st(D);
    for (size_t i = 0; i < pred.size(); ++i) {
        if (pred[i].size() != D || !pred[i].allFinite()) fail("feature_distribution: predicted window ", i, " is not finite");
        np.push_back((pred[i] - mean).cwiseProduct(scale));
        nt.push_back((truth[i] - mean).cwiseProduct(scale));
        sp.add(np.back());
        st.add(nt.back());
    }
    d.fid = fid(sp, st);
    d.diversity = mean_pairwise_distance(np);
    d.diversity_true = mean_pairwise_distance(nt);
    return d;
}

// {"windows": N, "fid_k": x | null, "div_k": x | null, "div_k_true": x | null}
// {"windows", "fid_<s>", "div_<s>", "div_<s>_true"}; suffix "k" (kinetic) or "g" (geometric_features.hpp).
inline std::string to_json(const FeatureDistribution& d, const std::string& suffix = "k") {
    auto num = [](const std::optional<double>& v) { return v ? format_json_number(*v) : std::string("null"); };
    return "{\"windows\": " + std::to_string(d.windows) + ", \"fid_" + suffix + "\": " + num(d.fid) + ", \"div_" + suffix +
           "\": " + num(d.diversity) + ", \"div_" + suffix + "_true\": " + num(d.diversity_true) + "}";
}

}  // namespace sparsepose::eval
