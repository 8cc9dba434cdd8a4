// eval/kinetic_features.hpp against closed forms of simple motions (constant velocity: the velocity
// terms are the squared speed components, no acceleration; constant acceleration g: energy expenditure
// g), the distribution metrics on sets with known answers (identical sets: FID 0; two points: the
// diversity is their normalized distance; too few windows: FID not available), bad input errors.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/eval/kinetic_features.hpp>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace test_eval_kinetic {
using namespace sparsepose_test;
// [W, 22, 3] positions with every joint j at p_j(t) = base_j + v t + a t^2 / 2.
inline std::vector<double> moving(int64_t W, double fps, const double v[3], const double a[3]) {
    std::vector<double> p(static_cast<size_t>(W * 22 * 3));
    for (int64_t t = 0; t < W; ++t)
        for (int j = 0; j < 22; ++j)
            for (int k = 0; k < 3; ++k) {
                const double s = static_cast<double>(t) / fps;
                p[static_cast<size_t>((t * 22 + j) * 3 + k)] = 0.1 * j + v[k] * s + 0.5 * a[k] * s * s;
            }
    return p;
}
}  // namespace test_eval_kinetic

TEST_CASE("kinetic features: constant velocity and constant acceleration") {
    namespace tk = test_eval_kinetic;
    const double v[3] = {1.0, 0.5, -2.0}, zero[3] = {0, 0, 0};
    const auto p = tk::moving(60, 30.0, v, zero);
    const Eigen::VectorXd f = sparsepose::eval::kinetic_features(p.data(), 60, 30.0);
    REQUIRE(f.size() == 66);
    for (int j = 0; j < 22; ++j) {
        CHECK(f[3 * j] == doctest::Approx(1.0 + 4.0));  // |(vx, vz)|^2
        CHECK(f[3 * j + 1] == doctest::Approx(0.25));   // vy^2
        CHECK(std::abs(f[3 * j + 2]) < 1e-6);           // no acceleration
    }
    // Free fall with g = 9.81 along -y: every second difference is exactly g dt^2, so the mean |a| is g.
    const double g[3] = {0.0, -9.81, 0.0};
    const auto q = tk::moving(60, 30.0, zero, g);
    const Eigen::VectorXd h = sparsepose::eval::kinetic_features(q.data(), 60, 30.0);
    for (int j = 0; j < 22; ++j) {
        CHECK(h[3 * j] == doctest::Approx(0.0));
        CHECK(h[3 * j + 2] == doctest::Approx(9.81).epsilon(1e-9));
    }
    CHECK(tk::error_of([&] { sparsepose::eval::kinetic_features(p.data(), 3, 30.0); }).find("at least 4 frames") != std::string::npos);
    CHECK(tk::error_of([&] { sparsepose::eval::kinetic_features(p.data(), 60, 0.0); }).find("fps must be positive") != std::string::npos);
}

TEST_CASE("FID_k and Div_k: identical sets, two points, too few windows") {
    using sparsepose::eval::feature_distribution;
    sparsepose::Rng rng(5);
    std::vector<Eigen::VectorXd> a;
    for (int i = 0; i < 200; ++i) {
        Eigen::VectorXd r(66);
        for (int k = 0; k < 66; ++k) r[k] = rng.normal() * (1 + k % 3) + k;
        a.push_back(r);
    }
    const auto same = feature_distribution(a, a);
    REQUIRE(same.fid);
    CHECK(*same.fid < 1e-6);
    CHECK(*same.diversity == doctest::Approx(*same.diversity_true));
    // Shifted predictions: normalized by the true std (1, 2, 3 per dimension), a shift of s per dimension
    // moves the mean by s / std: the FID's mean term is sum (s / std)^2 (the covariances are equal).
    std::vector<Eigen::VectorXd> b = a;
    for (auto& r : b) r.array() += 0.5;
    const auto shifted = feature_distribution(b, a);
    REQUIRE(shifted.fid);
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(66), var = Eigen::VectorXd::Zero(66);
    for (const auto& r : a) mean += r;
    mean /= 200.0;
    for (const auto& r : a) var += (r - mean).cwiseAbs2();
    var /= 200.0;
    double want = 0;
    for (int k = 0; k < 66; ++k) want += 0.25 / (var[k] + 2e-10 * std::sqrt(var[k]));
    CHECK(*shifted.fid == doctest::Approx(want).epsilon(1e-6));
    // Too few windows for a 66-dim covariance: FID not available; diversity still defined.
    std::vector<Eigen::VectorXd> few(a.begin(), a.begin() + 10);
    const auto small = feature_distribution(few, few);
    CHECK_FALSE(small.fid);
    CHECK(small.diversity);
    CHECK(sparsepose::eval::to_json(small).find("\"fid_k\": null") != std::string::npos);
    // Two points: the mean pairwise distance is their distance.
    std::vector<Eigen::VectorXd> two = {Eigen::VectorXd::Zero(3), Eigen::VectorXd::Constant(3, 2.0)};
    CHECK(*sparsepose::eval::mean_pairwise_distance(two) == doctest::Approx(std::sqrt(12.0)));
}

TEST_CASE("FID_g normalization: a dimension constant over the true windows is centred, not divided by 1e-10") {
    // Expected numbers by hand: with dimension 0 constant (0) in every true window and 0.5 in every
    // predicted one, and dimension 1 equal in both sets, the two normalized sets differ only by a shift
    // of 0.5 in dimension 0 (scale 1, not 1e10): FID = 0.25 (equal covariances), Div unchanged.
    using sparsepose::eval::feature_distribution;
    sparsepose::Rng rng(11);
    std::vector<Eigen::VectorXd> truth, pred;
    for (int i = 0; i < 100; ++i) {
        Eigen::VectorXd t(2);
        t << 0.0, rng.uniform();
        truth.push_back(t);
        Eigen::VectorXd p = t;
        p[0] = 0.5;
        pred.push_back(p);
    }
    const auto d = feature_distribution(pred, truth);
    CHECK(d.constant_features == 1);
    REQUIRE(d.fid);
    CHECK(*d.fid == doctest::Approx(0.25).epsilon(1e-9));
    REQUIRE(d.diversity);
    CHECK(*d.diversity == doctest::Approx(*d.diversity_true).epsilon(1e-12));
    // A constant 1/3 (not exactly representable: its computed spread is rounding, not 0) is constant too.
    for (auto& t : truth) t[0] = 1.0 / 3.0;
    CHECK(feature_distribution(pred, truth).constant_features == 1);
    // A small but real spread is normalized as before.
    for (int i = 0; i < 100; ++i) truth[static_cast<size_t>(i)][0] = 1e-4 * (i % 2);
    const auto real = feature_distribution(pred, truth);
    CHECK(real.constant_features == 0);
    REQUIRE(real.fid);
    CHECK(*real.fid > 1e6);  // (0.5 / 5e-5)^2 = 1e8 in that dimension's mean term alone
}
