// Evaluation metrics (include/sparsepose/eval, docs/metrics.md).
// Where the expected numbers come from:
//  - hand derivations: identical motion gives 0; a constant offset of a known joint set gives that
//    offset times the fraction of the set's joints that moved; a rotation by a known angle gives that
//    angle; the third difference of a cubic a t^3 is exactly 6 a h^3; a foot moving 1 cm per frame;
//    FID of Gaussians with equal covariances is |mu1 - mu2|^2, and of diagonal ones adds sum (s1 - s2)^2;
//  - a reference implementation written plainly in this file (loops over the definitions in
//    docs/metrics.md, acos instead of atan2 for angles, two-pass covariances, and tr sqrt(S1 S2) from
//    the eigenvalues of the non-symmetric product S1 S2 instead of the symmetric form).
#include <doctest/doctest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/eval/metrics.hpp>
#include <string>
#include <vector>
#include "test_util.hpp"

namespace test_eval {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::eval;

namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3d random_rotation(Rng& rng) {
    Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    q.normalize();
    return q.toRotationMatrix();
}

void set_rot(Tensor<double>& r, int64_t t, int j, const Eigen::Matrix3d& m) {
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) r[((t * kNumJoints + j) * 3 + a) * 3 + b] = m(a, b);
}
Eigen::Matrix3d get_rot(const Tensor<double>& r, int64_t t, int j) {
    Eigen::Matrix3d m;
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) m(a, b) = r[((t * kNumJoints + j) * 3 + a) * 3 + b];
    return m;
}
double& pos(Tensor<double>& p, int64_t t, int j, int k) { return p[(t * kNumJoints + j) * 3 + k]; }
double pos(const Tensor<double>& p, int64_t t, int j, int k) { return p[(t * kNumJoints + j) * 3 + k]; }
Eigen::Vector3d vpos(const Tensor<double>& p, int64_t t, int j) {
    return Eigen::Vector3d(pos(p, t, j, 0), pos(p, t, j, 1), pos(p, t, j, 2));
}

// A random but body-like motion: joints scattered around a standing body, feet near the floor (y = 0)
// so that some frames are in contact, random local rotations.
MotionSequence random_motion(Rng& rng, int64_t n) {
    MotionSequence m{Tensor<double>(Shape{n, kNumJoints, 3, 3}), Tensor<double>(Shape{n, kNumJoints, 3})};
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j) {
            set_rot(m.rotations, t, j, random_rotation(rng));
            for (int k = 0; k < 3; ++k) pos(m.positions, t, j, k) = 0.3 * rng.normal() + (k == 1 ? 0.9 : 0.0);
            if (j == 10 || j == 11) pos(m.positions, t, j, 1) = 0.04 * std::abs(rng.normal());
        }
    return m;
}

// The prediction: the truth perturbed (rotations by small random rotations, positions by noise, and
// a global translation that every metric must ignore).
MotionSequence perturbed(Rng& rng, const MotionSequence& truth, double pos_noise) {
    MotionSequence p{truth.rotations.clone(), truth.positions.clone()};
    const int64_t n = truth.frames();
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j) {
            Eigen::Vector3d axis(rng.normal(), rng.normal(), rng.normal());
            Eigen::Matrix3d d = Eigen::AngleAxisd(0.3 * rng.uniform(), axis.normalized()).toRotationMatrix();
            set_rot(p.rotations, t, j, get_rot(truth.rotations, t, j) * d);
            for (int k = 0; k < 3; ++k) pos(p.positions, t, j, k) += pos_noise * rng.normal() + (k == 0 ? 5.0 : 0.0);
        }
    return p;
}

// A 3-d "motion encoder" over a [W, 22, 3, 3] window: smooth, deterministic, full rank on random data.
Eigen::VectorXd toy_encoder(const Tensor<double>& w) {
    static const std::vector<double> coef = [] {
        std::vector<double> c(3 * 60 * 22 * 9);
        for (size_t i = 0; i < c.size(); ++i) c[i] = std::sin(0.37 * static_cast<double>(i + 1));
        return c;
    }();
    if (w.numel() != 60 * 22 * 9) FAIL("toy_encoder: window of shape " << w.shape().str());
    Eigen::VectorXd z(3);
    for (int k = 0; k < 3; ++k) {
        double s = 0.0;
        for (int64_t i = 0; i < w.numel(); ++i) s += coef[static_cast<size_t>(k * w.numel() + i)] * w[i];
        z[k] = std::tanh(0.05 * s) + 2.0 + k;
    }
    return z;
}

// ---- the plain reference implementation ------------------------------------------------------------

struct RefSeq {
    MotionSequence pred, truth;
    Tensor<double> head;
    std::vector<uint8_t> mask;  // empty = all
};

bool ref_on(const RefSeq& s, int64_t t) { return s.mask.empty() || s.mask[static_cast<size_t>(t)]; }

Eigen::Vector3d ref_glob(const RefSeq& s, int64_t t, int j) {  // head-aligned prediction
    return vpos(s.pred.positions, t, j) - vpos(s.pred.positions, t, 15) +
           Eigen::Vector3d(s.head[t * 3], s.head[t * 3 + 1], s.head[t * 3 + 2]);
}
Eigen::Vector3d ref_rel(const Tensor<double>& p, int64_t t, int j) { return vpos(p, t, j) - vpos(p, t, 0); }

// Frame-weighted mean over all sequences of one per-joint metric; kind selects the definition.
double ref_mean(const std::vector<RefSeq>& seqs, const std::string& kind, const std::vector<int>& joints, double fps = 30) {
    double sum = 0, count = 0;
    for (const RefSeq& s : seqs)
        for (int64_t t = 0; t < s.truth.frames(); ++t) {
            if (!ref_on(s, t)) continue;
            for (int j : joints) {
                if (kind == "rel") {
                    sum += 100 * (ref_rel(s.pred.positions, t, j) - ref_rel(s.truth.positions, t, j)).norm();
                } else if (kind == "glob") {
                    sum += 100 * (ref_glob(s, t, j) - vpos(s.truth.positions, t, j)).norm();
                } else if (kind == "vel") {
                    if (t < 1) continue;
                    Eigen::Vector3d vp = (ref_rel(s.pred.positions, t, j) - ref_rel(s.pred.positions, t - 1, j)) * fps;
                    Eigen::Vector3d vt = (ref_rel(s.truth.positions, t, j) - ref_rel(s.truth.positions, t - 1, j)) * fps;
                    sum += 100 * (vp - vt).norm();
                } else if (kind == "jerk") {
                    if (t < 3) continue;
                    Eigen::Vector3d d = ref_glob(s, t, j) - 3 * ref_glob(s, t - 1, j) + 3 * ref_glob(s, t - 2, j) - ref_glob(s, t - 3, j);
                    sum += d.norm() * fps * fps * fps / 100;
                } else if (kind == "rot") {
                    Eigen::Matrix3d r = get_rot(s.pred.rotations, t, j).transpose() * get_rot(s.truth.rotations, t, j);
                    sum += std::acos(std::max(-1.0, std::min(1.0, (r.trace() - 1) / 2))) * 180 / kPi;
                } else {
                    FAIL("unknown kind");
                }
                count += 1;
            }
        }
    return sum / count;
}

double ref_foot_sliding(const std::vector<RefSeq>& seqs) {
    double sum = 0, count = 0;
    for (const RefSeq& s : seqs) {
        double floor = 1e9;
        for (int64_t t = 0; t < s.truth.frames(); ++t)
            floor = std::min({floor, pos(s.truth.positions, t, 10, 1), pos(s.truth.positions, t, 11, 1)});
        for (int64_t t = 1; t < s.truth.frames(); ++t) {
            if (!ref_on(s, t)) continue;
            for (int j : {10, 11}) {
                Eigen::Vector3d a = ref_glob(s, t - 1, j), b = ref_glob(s, t, j);
                if (a.y() - floor < 0.025 && b.y() - floor < 0.025) {
                    sum += 100 * std::sqrt((b.x() - a.x()) * (b.x() - a.x()) + (b.z() - a.z()) * (b.z() - a.z()));
                    count += 1;
                }
            }
        }
    }
    return sum / count;
}

Tensor<double> ref_window(const Tensor<double>& rot, int64_t end) {
    Tensor<double> w(Shape{60, 22, 3, 3});
    for (int64_t i = 0; i < 60; ++i) {
        int64_t src = end - 59 + i < 0 ? 0 : end - 59 + i;
        for (int64_t e = 0; e < 22 * 9; ++e) w[i * 22 * 9 + e] = rot[src * 22 * 9 + e];
    }
    return w;
}

struct RefMotion {
    double md;
    std::vector<Eigen::VectorXd> zp, zt;
};
RefMotion ref_motion(const std::vector<RefSeq>& seqs) {
    RefMotion r{0, {}, {}};
    for (const RefSeq& s : seqs)
        for (int64_t t = 0; t < s.truth.frames(); ++t) {
            if (!ref_on(s, t)) continue;
            Eigen::VectorXd a = toy_encoder(ref_window(s.pred.rotations, t)), b = toy_encoder(ref_window(s.truth.rotations, t));
            r.md += 1 - a.dot(b) / (a.norm() * b.norm());
            r.zp.push_back(a);
            r.zt.push_back(b);
        }
    r.md /= static_cast<double>(r.zp.size());
    return r;
}

// FID by another route: two-pass mean and covariance; tr sqrt(S1 S2) = sum of sqrt of the eigenvalues
// of the non-symmetric product (real and >= 0 for PSD factors).
double ref_fid(const std::vector<Eigen::VectorXd>& a, const std::vector<Eigen::VectorXd>& b) {
    auto stats = [](const std::vector<Eigen::VectorXd>& x, Eigen::VectorXd& mu, Eigen::MatrixXd& cov) {
        const Eigen::Index d = x[0].size();
        mu = Eigen::VectorXd::Zero(d);
        for (const auto& v : x) mu += v;
        mu /= static_cast<double>(x.size());
        cov = Eigen::MatrixXd::Zero(d, d);
        for (const auto& v : x) cov += (v - mu) * (v - mu).transpose();
        cov /= static_cast<double>(x.size() - 1);
    };
    Eigen::VectorXd m1, m2;
    Eigen::MatrixXd s1, s2;
    stats(a, m1, s1);
    stats(b, m2, s2);
    Eigen::EigenSolver<Eigen::MatrixXd> es(s1 * s2);
    double tr = 0;
    for (Eigen::Index i = 0; i < es.eigenvalues().size(); ++i) tr += std::sqrt(std::max(0.0, es.eigenvalues()[i].real()));
    return (m1 - m2).squaredNorm() + s1.trace() + s2.trace() - 2 * tr;
}

Tensor<double> cubic_positions(int64_t n, double fps, const Eigen::Vector3d& a) {
    Tensor<double> p(Shape{n, kNumJoints, 3});
    for (int64_t t = 0; t < n; ++t) {
        double s = static_cast<double>(t) / fps;
        for (int j = 0; j < kNumJoints; ++j)
            for (int k = 0; k < 3; ++k) pos(p, t, j, k) = 0.1 * j + (k == 1 ? 0.5 : 0.0) + a[k] * s * s * s;
    }
    return p;
}

MotionSequence identity_motion(int64_t n) {
    MotionSequence m{Tensor<double>(Shape{n, kNumJoints, 3, 3}), Tensor<double>(Shape{n, kNumJoints, 3})};
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j) {
            set_rot(m.rotations, t, j, Eigen::Matrix3d::Identity());
            for (int k = 0; k < 3; ++k) pos(m.positions, t, j, k) = 0.05 * j * (k + 1);
        }
    return m;
}

MetricsReport evaluate_one(const MotionSequence& pred, const MotionSequence& truth, const Tensor<double>& head,
                           const MetricsOptions& o = {}, const std::vector<uint8_t>& mask = {}) {
    MetricsAccumulator acc;
    acc.add(compute_frame_metrics(pred, truth, head, o), mask);
    return acc.report();
}

}  // namespace

TEST_CASE("eval: identical motion gives 0 for every error metric") {
    Rng rng(11);
    MotionSequence truth = random_motion(rng, 70);
    MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
    MetricsOptions o;
    o.encoder = toy_encoder;
    for (MpjreDefinition def : {MpjreDefinition::geodesic, MpjreDefinition::geodesic_capped90, MpjreDefinition::agrol_axis_angle}) {
        o.mpjre = def;
        MetricsReport r = evaluate_one(pred, truth, head_track(truth.positions), o);
        CHECK(r.frames == 70);
        for (Metric m : {Metric::mpjpe, Metric::legs_mpjpe, Metric::global_mpjpe, Metric::mpjve, Metric::mpjre, Metric::hand_pe,
                         Metric::upper_pe, Metric::lower_pe, Metric::root_pe}) {
            REQUIRE(r[m].has_value());
            CHECK(std::abs(*r[m]) < 1e-9);
        }
        REQUIRE(r[Metric::motion_distance].has_value());
        CHECK(std::abs(*r[Metric::motion_distance]) < 1e-12);
        REQUIRE(r[Metric::fid].has_value());  // 70 windows > 3 latent dims
        CHECK(std::abs(*r[Metric::fid]) < 1e-9);
        // Jitter and foot sliding describe the prediction itself: equal to the truth's values, not 0.
        REQUIRE(r[Metric::jitter].has_value());
        CHECK(*r[Metric::jitter] > 0.0);
        CHECK(*r[Metric::jitter] == doctest::Approx(*r.jitter_gt));
        REQUIRE(r[Metric::foot_sliding].has_value());
        CHECK(*r[Metric::foot_sliding] == doctest::Approx(*r.foot_sliding_gt_cm));
    }
}

TEST_CASE("eval: a constant offset gives that offset") {
    const int64_t n = 12;
    MotionSequence truth = identity_motion(n);
    const Eigen::Vector3d c(0.03, 0.0, 0.04);  // |c| = 5 cm
    SUBCASE("offset of every joint but pelvis (0) and head (15)") {
        MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
        for (int64_t t = 0; t < n; ++t)
            for (int j = 0; j < kNumJoints; ++j)
                if (j != 0 && j != 15)
                    for (int k = 0; k < 3; ++k) pos(pred.positions, t, j, k) += c[k];
        MetricsReport r = evaluate_one(pred, truth, head_track(truth.positions));
        CHECK(*r[Metric::mpjpe] == doctest::Approx(5.0 * 20 / 22));        // pelvis-relative: 20 of 22 moved
        CHECK(*r[Metric::global_mpjpe] == doctest::Approx(5.0 * 20 / 22));  // head unchanged: no realignment
        CHECK(*r[Metric::legs_mpjpe] == doctest::Approx(5.0));
        CHECK(*r[Metric::hand_pe] == doctest::Approx(5.0));
        CHECK(*r[Metric::upper_pe] == doctest::Approx(5.0 * 12 / 13));  // AGRoL upper has the head (15)
        CHECK(*r[Metric::lower_pe] == doctest::Approx(5.0 * 8 / 9));    // AGRoL lower has the root (0)
        CHECK(*r[Metric::root_pe] == doctest::Approx(0.0));
        CHECK(*r[Metric::mpjve] == doctest::Approx(0.0));
        CHECK(*r[Metric::mpjre] == doctest::Approx(0.0));
        MetricsOptions jlm;
        jlm.body_split = BodySplit::avatar_jlm;  // root moves to the upper body
        MetricsReport rj = evaluate_one(pred, truth, head_track(truth.positions), jlm);
        CHECK(*rj[Metric::upper_pe] == doctest::Approx(5.0 * 12 / 14));
        CHECK(*rj[Metric::lower_pe] == doctest::Approx(5.0));
    }
    SUBCASE("head track offset: pelvis-relative error 0, head-aligned error |c| at every joint") {
        Tensor<double> head = head_track(truth.positions);
        for (int64_t t = 0; t < n; ++t)
            for (int k = 0; k < 3; ++k) head[t * 3 + k] += c[k];
        MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
        for (int64_t t = 0; t < n; ++t)  // a prediction translated far away: translation never counts
            for (int j = 0; j < kNumJoints; ++j) pos(pred.positions, t, j, 2) += 7.0;
        MetricsReport r = evaluate_one(pred, truth, head);
        CHECK(*r[Metric::mpjpe] == doctest::Approx(0.0).scale(1));
        CHECK(*r[Metric::global_mpjpe] == doctest::Approx(5.0));
        CHECK(*r[Metric::root_pe] == doctest::Approx(5.0));
        CHECK(*r[Metric::hand_pe] == doctest::Approx(5.0));
        CHECK(*r[Metric::lower_pe] == doctest::Approx(5.0));
    }
    SUBCASE("legs: the correct set and the paper code's set") {
        MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
        for (int64_t t = 0; t < n; ++t)
            for (int k = 0; k < 3; ++k) pos(pred.positions, t, 8, k) += c[k];  // R_Ankle only
        MetricsOptions paper;
        paper.legs = LegsJointSet::paper_code;
        CHECK(*evaluate_one(pred, truth, head_track(truth.positions))[Metric::legs_mpjpe] == doctest::Approx(5.0 / 4));
        CHECK(*evaluate_one(pred, truth, head_track(truth.positions), paper)[Metric::legs_mpjpe] == doctest::Approx(0.0));
        for (int64_t t = 0; t < n; ++t)
            for (int k = 0; k < 3; ++k) pos(pred.positions, t, 6, k) += c[k];  // and Spine2
        CHECK(*evaluate_one(pred, truth, head_track(truth.positions), paper)[Metric::legs_mpjpe] == doctest::Approx(5.0 / 4));
        CHECK(legs_joints(LegsJointSet::paper_code) == std::vector<int>{4, 5, 6, 7});
        CHECK(legs_joints(LegsJointSet::knees_ankles) == std::vector<int>{4, 5, 7, 8});
    }
    SUBCASE("a constant velocity difference of one joint gives that velocity in MPJVE") {
        MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
        for (int64_t t = 0; t < n; ++t) pos(pred.positions, t, 20, 0) += 0.3 * static_cast<double>(t) / 30.0;  // 0.3 m/s
        MetricsReport r = evaluate_one(pred, truth, head_track(truth.positions));
        CHECK(*r[Metric::mpjve] == doctest::Approx(30.0 / 22));  // 30 cm/s at 1 of 22 joints, frames 1..11
        MetricsOptions agrol;
        agrol.mpjve_frame = PositionFrame::head_aligned;
        CHECK(*evaluate_one(pred, truth, head_track(truth.positions), agrol)[Metric::mpjve] == doctest::Approx(30.0 / 22));
    }
}

TEST_CASE("eval: a rotation of a known angle gives that angle in MPJRE") {
    const int64_t n = 5;
    Rng rng(3);
    MotionSequence truth = random_motion(rng, n);
    auto rotated = [&](double deg, const Eigen::Vector3d& axis) {
        MotionSequence p{truth.rotations.clone(), truth.positions.clone()};
        Eigen::Matrix3d d = Eigen::AngleAxisd(deg * kPi / 180, axis.normalized()).toRotationMatrix();
        for (int64_t t = 0; t < n; ++t)
            for (int j = 0; j < kNumJoints; ++j) set_rot(p.rotations, t, j, get_rot(truth.rotations, t, j) * d);
        return p;
    };
    MetricsOptions capped;
    capped.mpjre = MpjreDefinition::geodesic_capped90;
    for (double deg : {0.001, 1.0, 37.0, 120.0, 179.9}) {
        CAPTURE(deg);
        MotionSequence p = rotated(deg, Eigen::Vector3d(1, -2, 0.5));
        CHECK(*evaluate_one(p, truth, head_track(truth.positions))[Metric::mpjre] == doctest::Approx(deg).epsilon(1e-9));
        CHECK(*evaluate_one(p, truth, head_track(truth.positions), capped)[Metric::mpjre] ==
              doctest::Approx(std::min(deg, 90.0)).epsilon(1e-6));
    }
    // AGRoL: component-wise |wrap(aa - aa_hat)| over joints 1..21 and 3 components. Truth identity and a
    // rotation of 30 deg about x: each joint contributes (30, 0, 0) -> mean 10 deg.
    MetricsOptions agrol;
    agrol.mpjre = MpjreDefinition::agrol_axis_angle;
    MotionSequence id = identity_motion(n);
    MotionSequence px{id.rotations.clone(), id.positions.clone()};
    MotionSequence t170{id.rotations.clone(), id.positions.clone()};
    MotionSequence p190{id.rotations.clone(), id.positions.clone()};
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j) {
            set_rot(px.rotations, t, j, Eigen::AngleAxisd(kPi / 6, Eigen::Vector3d::UnitX()).toRotationMatrix());
            set_rot(t170.rotations, t, j, Eigen::AngleAxisd(170 * kPi / 180, Eigen::Vector3d::UnitX()).toRotationMatrix());
            set_rot(p190.rotations, t, j, Eigen::AngleAxisd(190 * kPi / 180, Eigen::Vector3d::UnitX()).toRotationMatrix());
        }
    CHECK(*evaluate_one(px, id, head_track(id.positions), agrol)[Metric::mpjre] == doctest::Approx(10.0));
    // aa of 190 deg about +x is 170 deg about -x: the component difference 340 deg wraps to 20 deg.
    CHECK(*evaluate_one(p190, t170, head_track(id.positions), agrol)[Metric::mpjre] == doctest::Approx(20.0 / 3));
    CHECK(*evaluate_one(p190, t170, head_track(id.positions))[Metric::mpjre] == doctest::Approx(20.0));
}

TEST_CASE("eval: jitter of a cubic trajectory is 6 |a| in 10^2 m/s^3") {
    const int64_t n = 20;
    const double fps = 30;
    const Eigen::Vector3d a(30.0, -40.0, 0.0);  // |6 a| = 300 m/s^3 = 3 x 10^2 m/s^3
    MotionSequence m = identity_motion(n);
    m.positions = cubic_positions(n, fps, a);
    MotionSequence still = identity_motion(n);
    MetricsReport r = evaluate_one(m, m, head_track(m.positions));
    CHECK(*r[Metric::jitter] == doctest::Approx(3.0).epsilon(1e-8));
    CHECK(*r.jitter_gt == doctest::Approx(3.0).epsilon(1e-8));
    FrameSums js = jerk_sums(m.positions, all_joints(), fps);
    CHECK(js.count[2] == 0.0);
    CHECK(js.count[3] == 22.0);
    CHECK(js.sum[n - 1] / js.count[n - 1] == doctest::Approx(3.0).epsilon(1e-8));
    CHECK(*evaluate_one(still, still, head_track(still.positions))[Metric::jitter] == doctest::Approx(0.0));
    // At 60 fps the same curve sampled twice as densely has the same jerk.
    MotionSequence m60 = identity_motion(2 * n);
    m60.positions = cubic_positions(2 * n, 60, a);
    MetricsOptions o60;
    o60.fps = 60;
    CHECK(*evaluate_one(m60, m60, head_track(m60.positions), o60)[Metric::jitter] == doctest::Approx(3.0).epsilon(1e-7));
}

TEST_CASE("eval: foot sliding of a sliding foot vs a planted foot") {
    const int64_t n = 10;
    MotionSequence truth = identity_motion(n);
    for (int64_t t = 0; t < n; ++t) {
        pos(truth.positions, t, 10, 1) = 0.0;  // both feet planted on the floor y = 0
        pos(truth.positions, t, 11, 1) = 0.0;
    }
    MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
    for (int64_t t = 0; t < n; ++t) {
        pos(pred.positions, t, 10, 0) += 0.01 * static_cast<double>(t);  // left foot slides 1 cm / frame in x
        pos(pred.positions, t, 10, 1) = 0.01;                            // 1 cm above the floor: contact
    }
    MetricsReport r = evaluate_one(pred, truth, head_track(truth.positions));
    CHECK(*r[Metric::foot_sliding] == doctest::Approx(0.5));  // (1 cm + 0 cm) / 2 feet in contact
    CHECK(*r.foot_sliding_gt_cm == doctest::Approx(0.0));
    // Sliding along z counts the same; the vertical axis never counts.
    MotionSequence pz{truth.rotations.clone(), truth.positions.clone()};
    for (int64_t t = 0; t < n; ++t) {
        pos(pz.positions, t, 11, 2) += 0.02 * static_cast<double>(t);
        pos(pz.positions, t, 11, 1) = 0.001 * static_cast<double>(t);
    }
    CHECK(*evaluate_one(pz, truth, head_track(truth.positions))[Metric::foot_sliding] == doctest::Approx(1.0));
    // The same slide 10 cm above the floor is a swing, not a slide; with both feet lifted there is no contact.
    MotionSequence lifted = pred;
    lifted.positions = pred.positions.clone();
    for (int64_t t = 0; t < n; ++t) pos(lifted.positions, t, 10, 1) = 0.10;
    CHECK(*evaluate_one(lifted, truth, head_track(truth.positions))[Metric::foot_sliding] == doctest::Approx(0.0));
    for (int64_t t = 0; t < n; ++t) pos(lifted.positions, t, 11, 1) = 0.10;
    CHECK_FALSE(evaluate_one(lifted, truth, head_track(truth.positions))[Metric::foot_sliding].has_value());
    // The floor is the truth's lowest foot height: raising the whole scene by 1 m changes nothing.
    MotionSequence up_t{truth.rotations.clone(), truth.positions.clone()}, up_p{pred.rotations.clone(), pred.positions.clone()};
    for (int64_t i = 0; i < n * kNumJoints; ++i) {
        up_t.positions[i * 3 + 1] += 1.0;
        up_p.positions[i * 3 + 1] += 1.0;
    }
    CHECK(*evaluate_one(up_p, up_t, head_track(up_t.positions))[Metric::foot_sliding] == doctest::Approx(0.5));
    CHECK(floor_height(up_t.positions) == doctest::Approx(1.0));
    // A tighter threshold drops the left foot (1 cm high).
    MetricsOptions tight;
    tight.foot.contact_height_m = 0.005;
    CHECK(*evaluate_one(pred, truth, head_track(truth.positions), tight)[Metric::foot_sliding] == doctest::Approx(0.0));
}

TEST_CASE("eval: FID of identical sets ~0, of shifted Gaussians |mu1 - mu2|^2, n/a when N <= D") {
    Rng rng(5);
    const int d = 4;
    Eigen::MatrixXd mix = Eigen::MatrixXd::Random(d, d);  // correlated features
    std::vector<Eigen::VectorXd> xs;
    GaussianStats a, b, shifted;
    const Eigen::Vector4d shift(0.5, -1.0, 2.0, 0.25);  // |shift|^2 = 5.3125
    for (int i = 0; i < 300; ++i) {
        Eigen::VectorXd x(d);
        for (int k = 0; k < d; ++k) x[k] = rng.normal();
        x = mix * x;
        xs.push_back(x);
        a.add(x);
        b.add(x);
        shifted.add(x + Eigen::VectorXd(shift));
    }
    REQUIRE(fid(a, b).has_value());
    CHECK(std::abs(*fid(a, b)) < 1e-9);
    CHECK(*fid(a, shifted) == doctest::Approx(5.3125).epsilon(1e-9));
    std::vector<Eigen::VectorXd> ys;
    for (const auto& x : xs) ys.push_back(2.0 * x + Eigen::VectorXd(shift));  // different covariance too
    GaussianStats c;
    for (const auto& y : ys) c.add(y);
    CHECK(*fid(a, c) == doctest::Approx(ref_fid(xs, ys)).epsilon(1e-9));
    // Diagonal covariances: FID = |mu1 - mu2|^2 + sum_k (s1_k - s2_k)^2 (s = standard deviations).
    Eigen::VectorXd mu1(3), mu2(3);
    mu1 << 0, 1, 2;
    mu2 << 1, 1, 0;
    Eigen::MatrixXd s1 = Eigen::Vector3d(1, 4, 9).asDiagonal(), s2 = Eigen::Vector3d(4, 1, 9).asDiagonal();
    CHECK(frechet_distance(mu1, s1, mu2, s2) == doctest::Approx(5.0 + 1.0 + 1.0 + 0.0));
    // Welford statistics and merge equal the two-pass ones.
    GaussianStats h1, h2;
    for (size_t i = 0; i < xs.size(); ++i) (i < 100 ? h1 : h2).add(xs[i]);
    h1.merge(h2);
    CHECK(h1.count() == 300);
    CHECK((h1.mean() - a.mean()).norm() < 1e-12);
    CHECK((h1.covariance() - a.covariance()).norm() < 1e-10);
    // N <= D: no full-rank covariance, so not available.
    GaussianStats small_a, small_b;
    for (int i = 0; i < d; ++i) {
        small_a.add(xs[static_cast<size_t>(i)]);
        small_b.add(xs[static_cast<size_t>(i) + 10]);
    }
    CHECK_FALSE(fid(small_a, small_b).has_value());
    CHECK_FALSE(fid(small_a, a).has_value());
    small_a.add(xs[50]);
    small_b.add(xs[60]);
    CHECK(fid(small_a, small_b).has_value());  // N = D + 1
    CHECK_FALSE(fid(GaussianStats{}, a).has_value());
    CHECK(error_of([&] { small_a.add(Eigen::VectorXd::Zero(3)); }).find("size 3") != std::string::npos);
}

TEST_CASE("eval: motion distance, windows and the encoder") {
    const int64_t n = 64;
    MotionSequence truth = identity_motion(n);
    for (int64_t t = 0; t < n; ++t)
        set_rot(truth.rotations, t, 0, Eigen::AngleAxisd(0.01 * static_cast<double>(t), Eigen::Vector3d::UnitY()).toRotationMatrix());
    // An encoder that reads the root heading of the window's last frame: z = (cos phi, sin phi).
    MetricsOptions o;
    o.encoder = [](const Tensor<double>& w) {
        REQUIRE(w.shape() == Shape{60, 22, 3, 3});
        const double* r = w.data() + 59 * 22 * 9;  // last frame, joint 0
        Eigen::VectorXd z(2);
        z << r[0], r[2];  // R00 = cos phi, R02 = sin phi for a rotation about y
        return z;
    };
    MotionSequence pred{truth.rotations.clone(), truth.positions.clone()};
    const double delta = 0.4;
    for (int64_t t = 0; t < n; ++t)
        set_rot(pred.rotations, t, 0, get_rot(truth.rotations, t, 0) * Eigen::AngleAxisd(delta, Eigen::Vector3d::UnitY()).toRotationMatrix());
    MetricsReport r = evaluate_one(pred, truth, head_track(truth.positions), o);
    CHECK(*r[Metric::motion_distance] == doctest::Approx(1.0 - std::cos(delta)));
    REQUIRE(r[Metric::fid].has_value());  // 64 windows, 2 dims; pred = truth rotated: |mu shift|^2 + cov terms
    // Without an encoder: not available, and JSON null.
    MetricsReport none = evaluate_one(pred, truth, head_track(truth.positions));
    CHECK_FALSE(none[Metric::motion_distance].has_value());
    CHECK_FALSE(none[Metric::fid].has_value());
    // Window padding: the window of frame 0 is 60 copies of frame 0; of frame 59 it is frames 0..59.
    Tensor<double> w0 = motion_window(truth.rotations, 0);
    Tensor<double> w59 = motion_window(truth.rotations, 59);
    Tensor<double> w63 = motion_window(truth.rotations, 63);
    for (int i = 0; i < 60; ++i) {
        CHECK(get_rot(w0, i, 0).isApprox(get_rot(truth.rotations, 0, 0)));
        CHECK(get_rot(w59, i, 0).isApprox(get_rot(truth.rotations, i, 0)));
        CHECK(get_rot(w63, i, 0).isApprox(get_rot(truth.rotations, i + 4, 0)));
    }
    // A batch encoder gives the same numbers as the per-window one.
    MetricsOptions ob;
    ob.batch_encoder = [&](const Tensor<double>& ws) {
        REQUIRE(ws.rank() == 5);
        RowMatrix<double> z(ws.dim(0), 2);
        for (int64_t i = 0; i < ws.dim(0); ++i) {
            Tensor<double> one = Tensor<double>::view(const_cast<double*>(ws.data()) + i * 60 * 22 * 9, Shape{60, 22, 3, 3});
            z.row(i) = o.encoder(one).transpose();
        }
        return z;
    };
    MetricsReport rb = evaluate_one(pred, truth, head_track(truth.positions), ob);
    CHECK(*rb[Metric::motion_distance] == doctest::Approx(*r[Metric::motion_distance]).epsilon(1e-14));
    CHECK(*rb[Metric::fid] == doctest::Approx(*r[Metric::fid]).epsilon(1e-12));
    // 6D adapters: the encoder sees [60, 132] in the canonical columns layout [R00 R10 R20 R01 R11 R21].
    MetricsOptions o6;
    o6.encoder = rot6d_window_encoder([](const Tensor<double>& w6) {
        REQUIRE(w6.shape() == Shape{60, 132});
        Eigen::VectorXd z(2);
        z << w6[59 * 132 + 0], -w6[59 * 132 + 2];  // last frame, joint 0: R00 = cos phi, R20 = -sin phi
        return z;
    });
    CHECK(*evaluate_one(pred, truth, head_track(truth.positions), o6)[Metric::motion_distance] ==
          doctest::Approx(1.0 - std::cos(delta)));
    MetricsOptions ob6;
    ob6.batch_encoder = rot6d_batch_encoder([](const Tensor<double>& w6) {
        REQUIRE(w6.rank() == 3);
        REQUIRE(w6.dim(2) == 132);
        RowMatrix<double> z(w6.dim(0), 2);
        for (int64_t i = 0; i < w6.dim(0); ++i) z.row(i) << w6[(i * 60 + 59) * 132], -w6[(i * 60 + 59) * 132 + 2];
        return z;
    });
    CHECK(*evaluate_one(pred, truth, head_track(truth.positions), ob6)[Metric::motion_distance] ==
          doctest::Approx(1.0 - std::cos(delta)));
    Tensor<double> w6 = window_to_rot6d(w63, body::Rot6dLayout::rows);
    CHECK(w6.shape() == Shape{60, 132});
    CHECK(w6[5 * 132 + 6 + 1] == get_rot(w63, 5, 1)(0, 1));  // rows layout: [R00 R01 R02 R10 R11 R12]
    CHECK(error_of([&] { window_to_rot6d(Tensor<double>(Shape{60, 21, 3, 3})); }).find("[60, 21, 3, 3]") != std::string::npos);
    // Stride: only every 4th window; the rotation offset is constant so the value is unchanged.
    o.motion_stride = 4;
    FrameMetrics fs = compute_frame_metrics(pred, truth, head_track(truth.positions), o);
    CHECK(fs.window_ends.size() == 16);
    CHECK(fs[Metric::motion_distance].count[1] == 0.0);
    CHECK(fs[Metric::motion_distance].count[4] == 1.0);
    // Encoder errors are named: a zero latent, a size change.
    MetricsOptions bad;
    bad.encoder = [](const Tensor<double>&) { return Eigen::VectorXd::Zero(3).eval(); };
    CHECK(error_of([&] { compute_frame_metrics(pred, truth, head_track(truth.positions), bad); }).find("zero vector") !=
          std::string::npos);
    int calls = 0;
    bad.encoder = [&](const Tensor<double>&) { return Eigen::VectorXd::Ones(++calls == 5 ? 4 : 3).eval(); };
    CHECK(error_of([&] { compute_frame_metrics(pred, truth, head_track(truth.positions), bad); }).find("size 4") !=
          std::string::npos);
    bad.encoder = [](const Tensor<double>&) { return Eigen::VectorXd::Constant(3, NAN).eval(); };
    CHECK(error_of([&] { compute_frame_metrics(pred, truth, head_track(truth.positions), bad); }).find("non-finite") !=
          std::string::npos);
}

TEST_CASE("eval: the accumulator matches a plain reference implementation over several masked sequences") {
    Rng rng(2024);
    std::vector<RefSeq> seqs;
    for (int64_t n : {61, 75, 40}) {
        RefSeq s;
        s.truth = random_motion(rng, n);
        s.pred = perturbed(rng, s.truth, 0.05);
        s.head = head_track(s.truth.positions);
        for (int64_t i = 0; i < s.head.numel(); ++i) s.head[i] += 0.01 * rng.normal();  // tracker noise
        seqs.push_back(s);
    }
    MetricsOptions o;
    o.encoder = toy_encoder;
    for (int column = 0; column < 2; ++column) {
        CAPTURE(column);
        MetricsAccumulator acc, seq_acc(Averaging::sequences);
        std::vector<RefSeq> ref = seqs;
        int64_t frames = 0;
        for (RefSeq& s : ref) {
            s.mask = column == 0 ? std::vector<uint8_t>{} : full_history_mask(s.truth.frames());
            FrameMetrics fm = compute_frame_metrics(s.pred, s.truth, s.head, o);
            acc.add(fm, s.mask);
            seq_acc.add(fm, s.mask);
            for (int64_t t = 0; t < s.truth.frames(); ++t) frames += ref_on(s, t) ? 1 : 0;
        }
        MetricsReport r = acc.report();
        CHECK(r.frames == frames);
        CHECK(frames == (column == 0 ? 176 : 2 + 16 + 0));
        CHECK(*r[Metric::mpjpe] == doctest::Approx(ref_mean(ref, "rel", all_joints())).epsilon(1e-12));
        CHECK(*r[Metric::legs_mpjpe] == doctest::Approx(ref_mean(ref, "rel", {4, 5, 7, 8})).epsilon(1e-12));
        CHECK(*r[Metric::global_mpjpe] == doctest::Approx(ref_mean(ref, "glob", all_joints())).epsilon(1e-12));
        CHECK(*r[Metric::hand_pe] == doctest::Approx(ref_mean(ref, "glob", {20, 21})).epsilon(1e-12));
        CHECK(*r[Metric::upper_pe] == doctest::Approx(ref_mean(ref, "glob", {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21})).epsilon(1e-12));
        CHECK(*r[Metric::lower_pe] == doctest::Approx(ref_mean(ref, "glob", {0, 1, 2, 4, 5, 7, 8, 10, 11})).epsilon(1e-12));
        CHECK(*r[Metric::root_pe] == doctest::Approx(ref_mean(ref, "glob", {0})).epsilon(1e-12));
        CHECK(*r[Metric::mpjve] == doctest::Approx(ref_mean(ref, "vel", all_joints())).epsilon(1e-12));
        CHECK(*r[Metric::jitter] == doctest::Approx(ref_mean(ref, "jerk", all_joints())).epsilon(1e-12));
        CHECK(*r[Metric::mpjre] == doctest::Approx(ref_mean(ref, "rot", all_joints())).epsilon(1e-9));
        CHECK(*r[Metric::foot_sliding] == doctest::Approx(ref_foot_sliding(ref)).epsilon(1e-12));
        RefMotion rm = ref_motion(ref);
        CHECK(*r[Metric::motion_distance] == doctest::Approx(rm.md).epsilon(1e-12));
        CHECK(acc.fid_samples() == frames);
        if (column == 0) {
            REQUIRE(r[Metric::fid].has_value());
            CHECK(*r[Metric::fid] == doctest::Approx(ref_fid(rm.zp, rm.zt)).epsilon(1e-8));
        } else {
            REQUIRE(r[Metric::fid].has_value());  // 18 windows > 3 dims
            CHECK(*r[Metric::fid] == doctest::Approx(ref_fid(rm.zp, rm.zt)).epsilon(1e-8));
        }
        // Per-sequence averaging: the mean of each sequence's own mean (sequences without counted
        // frames are skipped).
        double seq_mean = 0;
        int used = 0;
        for (const RefSeq& s : ref) {
            bool any = false;
            for (int64_t t = 0; t < s.truth.frames(); ++t) any = any || ref_on(s, t);
            if (!any) continue;
            seq_mean += ref_mean({s}, "glob", all_joints());
            ++used;
        }
        CHECK(*seq_acc.report()[Metric::global_mpjpe] == doctest::Approx(seq_mean / used).epsilon(1e-12));
        // Merging two accumulators equals one accumulator over everything.
        MetricsAccumulator first, second;
        first.add(compute_frame_metrics(ref[0].pred, ref[0].truth, ref[0].head, o), ref[0].mask);
        for (size_t i = 1; i < ref.size(); ++i) second.add(compute_frame_metrics(ref[i].pred, ref[i].truth, ref[i].head, o), ref[i].mask);
        first.merge(second);
        MetricsReport m = first.report();
        for (int i = 0; i < kNumMetrics; ++i) {
            CAPTURE(metric_key(static_cast<Metric>(i)));
            REQUIRE(m.values[static_cast<size_t>(i)].has_value() == r.values[static_cast<size_t>(i)].has_value());
            if (m.values[static_cast<size_t>(i)])
                CHECK(*m.values[static_cast<size_t>(i)] == doctest::Approx(*r.values[static_cast<size_t>(i)]).epsilon(1e-9));
        }
    }
    // The legs compatibility option against the reference with the paper code's set.
    MetricsOptions paper = o;
    paper.legs = LegsJointSet::paper_code;
    MetricsAccumulator acc;
    for (const RefSeq& s : seqs) acc.add(compute_frame_metrics(s.pred, s.truth, s.head, paper));
    CHECK(*acc.report()[Metric::legs_mpjpe] == doctest::Approx(ref_mean(seqs, "rel", {4, 5, 6, 7})).epsilon(1e-12));
}

TEST_CASE("eval: full-history mask, empty columns and the JSON report") {
    std::vector<uint8_t> m = full_history_mask(62);
    CHECK(m.size() == 62);
    CHECK(m[58] == 0);
    CHECK(m[59] == 1);
    CHECK(m[61] == 1);
    // A sequence shorter than 60 frames has no full-history frame: every metric is n/a there.
    MotionSequence s = identity_motion(30);
    MetricsAccumulator acc;
    acc.add(compute_frame_metrics(s, s, head_track(s.positions)), full_history_mask(30));
    MetricsReport r = acc.report();
    CHECK(r.frames == 0);
    for (const auto& kv : r.entries()) CHECK_FALSE(kv.second.has_value());
    CHECK(r.to_json() ==
          "{\"mpjpe_cm\": null, \"legs_mpjpe_cm\": null, \"global_mpjpe_cm\": null, \"mpjve_cm_s\": null, \"mpjre_deg\": null, "
          "\"jitter\": null, \"hand_pe_cm\": null, \"upper_pe_cm\": null, \"lower_pe_cm\": null, \"root_pe_cm\": null, "
          "\"motion_distance\": null, \"fid\": null, \"foot_sliding_cm\": null}");
    MetricsReport v;
    v[Metric::mpjpe] = 7.25;
    v[Metric::motion_distance] = 0.1 + 0.2;  // needs 17 digits to read back
    v[Metric::fid] = 6.03e-2;
    std::string j = v.to_json();
    CHECK(j.find("\"mpjpe_cm\": 7.25,") != std::string::npos);
    CHECK(j.find("\"motion_distance\": 0.30000000000000004,") != std::string::npos);
    CHECK(j.find("\"fid\": 0.0603,") != std::string::npos);
    CHECK(j.find("\"foot_sliding_cm\": null}") != std::string::npos);
    CHECK(*v.at("mpjpe_cm") == 7.25);
    CHECK(error_of([&] { (void)v.at("mpjpe"); }).find("unknown metric key \"mpjpe\"") != std::string::npos);
    CHECK(format_metric(std::nullopt) == "n/a");
    CHECK(format_metric(7.254) == "7.25");
    CHECK(format_metric(5.12e-3) == "5.12e-03");
    CHECK(std::string(metric_key(Metric::foot_sliding)) == "foot_sliding_cm");
    CHECK(metric_from_key("mpjve_cm_s") == Metric::mpjve);
}

TEST_CASE("eval: bad input is an error that names the field, never a NaN") {
    Rng rng(9);
    MotionSequence truth = random_motion(rng, 8);
    Tensor<double> head = head_track(truth.positions);
    auto err = [&](const MotionSequence& p, const MotionSequence& t, const Tensor<double>& h) {
        return error_of([&] { compute_frame_metrics(p, t, h); });
    };
    MotionSequence short_pred{truth.rotations, Tensor<double>(Shape{7, 22, 3})};
    CHECK(err(short_pred, truth, head).find("predicted motion: rotations [8, 22, 3, 3] and positions [7, 22, 3]") != std::string::npos);
    MotionSequence wrong{Tensor<double>(Shape{8, 21, 3, 3}), truth.positions};
    CHECK(err(wrong, truth, head).find("rotations have shape [8, 21, 3, 3], need [N, 22, 3, 3]") != std::string::npos);
    MotionSequence fewer{Tensor<double>(Shape{6, 22, 3, 3}), Tensor<double>(Shape{6, 22, 3})};
    for (int64_t i = 0; i < 6 * 22; ++i) set_rot(fewer.rotations, 0, static_cast<int>(i), Eigen::Matrix3d::Identity());
    CHECK(err(fewer, truth, head).find("has 6 frames but the true motion has 8") != std::string::npos);
    MotionSequence nan_pos{truth.rotations, truth.positions.clone()};
    pos(nan_pos.positions, 3, 5, 1) = NAN;
    CHECK(err(nan_pos, truth, head).find("predicted motion positions: non-finite value nan at frame 3") != std::string::npos);
    MotionSequence scaled{truth.rotations.clone(), truth.positions};
    set_rot(scaled.rotations, 2, 7, 1.1 * get_rot(truth.rotations, 2, 7));
    CHECK(err(truth, scaled, head).find("true motion: rotation of frame 2 joint 7 is not a rotation matrix") != std::string::npos);
    MotionSequence mirrored{truth.rotations.clone(), truth.positions};
    set_rot(mirrored.rotations, 1, 0, -get_rot(truth.rotations, 1, 0));
    CHECK(err(mirrored, truth, head).find("frame 1 joint 0 is not a rotation matrix") != std::string::npos);
    CHECK(err(truth, truth, Tensor<double>(Shape{8, 2})).find("head positions have shape [8, 2], need [8, 3]") != std::string::npos);
    CHECK(err(truth, truth, Tensor<double>()).find("head positions are missing") != std::string::npos);
    CHECK(err(MotionSequence{}, truth, head).find("predicted motion: positions are missing") != std::string::npos);
    MetricsOptions o;
    o.fps = 0;
    CHECK(error_of([&] { compute_frame_metrics(truth, truth, head, o); }).find("fps must be positive") != std::string::npos);
    o = MetricsOptions{};
    o.foot.contact_height_m = -1;
    CHECK(error_of([&] { compute_frame_metrics(truth, truth, head, o); }).find("contact_height_m") != std::string::npos);
    MetricsAccumulator acc;
    FrameMetrics fm = compute_frame_metrics(truth, truth, head);
    CHECK(error_of([&] { acc.add(fm, std::vector<uint8_t>(5, 1)); }).find("mask has 5 entries for a sequence of 8 frames") !=
          std::string::npos);
    CHECK(error_of([&] { position_error_sums(truth.positions, truth.positions, {3, 22}); }).find("joint index 22") != std::string::npos);
    CHECK(error_of([&] { motion_window(truth.rotations, 8); }).find("end frame 8 is outside the sequence of 8 frames") !=
          std::string::npos);
    CHECK(error_of([] { cosine_distance(Eigen::VectorXd::Ones(2), Eigen::VectorXd::Ones(3)); }).find("sizes 2 and 3") !=
          std::string::npos);
    CHECK(error_of([] { frechet_distance(Eigen::VectorXd::Zero(2), Eigen::MatrixXd::Identity(2, 2), Eigen::VectorXd::Zero(2),
                                         Eigen::MatrixXd::Constant(2, 2, NAN)); })
              .find("non-finite") != std::string::npos);
    MetricsAccumulator seqwise(Averaging::sequences);
    CHECK(error_of([&] { acc.merge(seqwise); }).find("average differently") != std::string::npos);
}
}  // namespace test_eval
