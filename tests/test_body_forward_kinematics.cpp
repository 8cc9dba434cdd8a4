// SMPL skeleton tables and forward kinematics against the ground truth of the public SMPL reference code
// (vchoutas/smplx lbs.py batch_rodrigues + batch_rigid_transform, world joints = FK + trans), stored in
// the extra data (fk_truth/, see its fk_truth_summary.json). tests/data/fk_truth holds 16 frames of every
// case (tests/data/make_fk_truth_subset.py); when the extra data are present every frame of every case is
// checked as well. Tolerances from the issue: 1e-7 m / 1e-7 in double, 1e-5 in float (the reference adds
// 1e-8 to the rotation vector and its rest joints differ from our tables by ~5e-9 m).
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/io/npy.hpp>
#include "test_util.hpp"

namespace test_body_forward_kinematics {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::body;
namespace fs = std::filesystem;

namespace {
fs::path shared_data() { return extra_data_dir().value_or(fs::path("no-extra-data")); }

std::vector<double> npy(const fs::path& p) { return io::read_npy(p.string()).to_double(); }

// The file gender of each ground-truth sequence (fk_truth_summary.json, "body" of the gender_betas case).
BodyModel sequence_gender(const std::string& seq) { return seq == "sup_walking" ? BodyModel::female : BodyModel::male; }

Skeleton case_skeleton(const fs::path& dir, const std::string& seq, const std::string& c) {
    if (c == "neutral_beta0") return Skeleton::make(BodyModel::neutral);
    if (c == "male_beta0") return Skeleton::make(BodyModel::male);
    std::vector<double> betas = npy(dir / "betas.npy");
    return Skeleton::make(sequence_gender(seq), betas.data(), static_cast<int>(betas.size()));
}

struct CaseError {
    double joints = 0, rotations = 0, rest = 0;
    int64_t frames = 0;
};

// Runs FK in T on one case directory and returns the largest deviations from the stored truth.
template <class T>
CaseError check_case(const fs::path& dir, const std::string& seq, const std::string& c) {
    const std::vector<double> root = npy(dir / "root_orient.npy"), body = npy(dir / "pose_body.npy"),
                              trans = npy(dir / "trans.npy"), joints = npy(dir / "joints_22.npy"),
                              rots = npy(dir / "global_rotmats_22.npy"), rest_truth = npy(dir / "rest_joints_22.npy");
    const int64_t n = static_cast<int64_t>(trans.size() / 3);
    REQUIRE(n > 0);
    REQUIRE(body.size() == static_cast<size_t>(n * 63));
    const Skeleton s = case_skeleton(dir, seq, c);
    CaseError err;
    err.frames = n;
    for (int i = 0; i < 3 * kNumJoints; ++i) err.rest = std::max(err.rest, std::fabs(s.data()[i] - rest_truth[static_cast<size_t>(i)]));
    // AMASS layout: poses row = [root_orient (3) | pose_body (63)].
    std::vector<T> poses(static_cast<size_t>(n * 66)), tr(trans.begin(), trans.end());
    for (int64_t f = 0; f < n; ++f)
        for (int k = 0; k < 66; ++k)
            poses[static_cast<size_t>(f * 66 + k)] =
                static_cast<T>(k < 3 ? root[static_cast<size_t>(f * 3 + k)] : body[static_cast<size_t>(f * 63 + k - 3)]);
    Tensor<T> rest = s.tensor<T>();
    std::vector<T> G(static_cast<size_t>(n * 198)), p(static_cast<size_t>(n * 66));
    forward_kinematics_axis_angle<T>(poses.data(), 66, tr.data(), n, rest.data(), G.data(), p.data());
    for (size_t i = 0; i < p.size(); ++i) err.joints = std::max(err.joints, std::fabs(double(p[i]) - joints[i]));
    for (size_t i = 0; i < G.size(); ++i) err.rotations = std::max(err.rotations, std::fabs(double(G[i]) - rots[i]));
    return err;
}

template <class T>
void check_all_cases(const fs::path& root, double tol) {
    int cases = 0;
    for (const char* seq : {"CMU_01_01", "amass_sample", "sup_walking"})
        for (const char* c : {"neutral_beta0", "male_beta0", "gender_betas"}) {
            const fs::path dir = root / seq / c;
            REQUIRE_MESSAGE(fs::exists(dir), dir.string());
            CaseError e = check_case<T>(dir, seq, c);
            MESSAGE(std::string(seq) << "/" << std::string(c) << " (" << e.frames << " frames, "
                                      << std::string(sizeof(T) == 8 ? "double" : "float")
                        << "): max |joint error| " << e.joints << " m, max |rotation error| " << e.rotations
                        << ", rest joints vs the reference's " << e.rest << " m");
            CHECK(e.joints < tol);
            CHECK(e.rotations < tol);
            CHECK(e.rest < 1e-8);
            ++cases;
        }
    CHECK(cases == 9);
}

Tensor<double> random_local(Rng& rng, int64_t frames) {
    Tensor<double> L(Shape{frames, kNumJoints, 3, 3});
    for (int64_t i = 0; i < frames * kNumJoints; ++i) {
        Vec3<double> r(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5));
        axis_angle_to_matrix<double>(r.data(), L.data() + 9 * i);
    }
    return L;
}
}  // namespace

TEST_CASE("skeleton: tree, names, rest joints and J(beta)") {
    for (int j = 1; j < kNumJoints; ++j) CHECK(joint_parent(j) < j);  // parents precede children
    CHECK(joint_parent(0) == -1);
    CHECK(joint_parent(15) == 12);
    CHECK(std::string(joint_name(kHead)) == "head");
    CHECK(joint_index("right_wrist") == kRightWrist);
    CHECK(error_of([] { joint_index("tail"); }).find("tail") != std::string::npos);
    CHECK(error_of([] { joint_parent(22); }).find("22") != std::string::npos);
    CHECK(parse_body_model(" Female\0") == BodyModel::female);
    CHECK(error_of([] { parse_body_model("robot"); }).find("robot") != std::string::npos);

    // data.md table: neutral pelvis (-0.00179506, -0.22333343, 0.02821913), male head y 0.37817605.
    Skeleton n = Skeleton::make(BodyModel::neutral);
    CHECK(n.joint(0, 1) == -0.22333343);
    CHECK(Skeleton::make(BodyModel::male).joint(kHead, 1) == 0.37817605);
    CHECK(n.tensor<float>().shape() == Shape{22, 3});

    // J(beta) against the reference rest joints of the file's own body (CMU 01_01, male, 16 betas).
    const fs::path dir = test_data_dir() / "fk_truth" / "CMU_01_01" / "gender_betas";
    std::vector<double> betas = npy(dir / "betas.npy"), truth = npy(dir / "rest_joints_22.npy");
    REQUIRE(betas.size() == 16);
    Skeleton m = Skeleton::make(BodyModel::male, betas.data(), 16);
    CHECK(m.has_shape());
    double worst = 0;
    for (int i = 0; i < 66; ++i) worst = std::max(worst, std::fabs(m.data()[i] - truth[static_cast<size_t>(i)]));
    CHECK(worst < 1e-8);
    // The shape actually moves the joints (a test that could not fail otherwise).
    CHECK(std::fabs(m.joint(kHead, 1) - Skeleton::make(BodyModel::male).joint(kHead, 1)) > 1e-3);
    // Ten betas (MoSh SMPL) use the first ten regressor columns.
    Skeleton m10 = Skeleton::make(BodyModel::male, betas.data(), 10);
    CHECK(m10.joint(kHead, 1) != m.joint(kHead, 1));

    CHECK(error_of([&] { Skeleton::make(BodyModel::neutral, betas.data(), 16); }).find("neutral") != std::string::npos);
    CHECK(error_of([&] { Skeleton::make(BodyModel::male, betas.data(), 17); }).find("17") != std::string::npos);
    const double nan_beta[1] = {NAN};
    CHECK(error_of([&] { Skeleton::make(BodyModel::female, nan_beta, 1); }).find("beta 0") != std::string::npos);
    const double zeros[16] = {};
    CHECK_FALSE(Skeleton::make(BodyModel::neutral, zeros, 16).has_shape());
}

TEST_CASE("FK: the fast path equals the 4x4 reference; float is close; the Tensor API and op agree") {
    Rng rng(21);
    const int64_t frames = 70;  // above the threading threshold
    Tensor<double> L = random_local(rng, frames);
    Tensor<double> t(Shape{frames, 3});
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = rng.uniform(-2, 2);
    const Skeleton s = Skeleton::make(BodyModel::female);
    Tensor<double> rest = s.tensor<double>();
    std::vector<double> G(static_cast<size_t>(frames * 198)), p(static_cast<size_t>(frames * 66));
    forward_kinematics<double>(L.data(), t.data(), frames, rest.data(), G.data(), p.data());
    double worst = 0;
    for (int64_t f = 0; f < frames; ++f) {
        double Gr[198], pr[66];
        forward_kinematics_ref(L.data() + 198 * f, t.data() + 3 * f, rest.data(), Gr, pr);
        for (int i = 0; i < 198; ++i) worst = std::max(worst, std::fabs(Gr[i] - G[static_cast<size_t>(198 * f + i)]));
        for (int i = 0; i < 66; ++i) worst = std::max(worst, std::fabs(pr[i] - p[static_cast<size_t>(66 * f + i)]));
    }
    CHECK(worst < 1e-14);
    // Pelvis at J[0] + trans (docs/design.md): whatever the root orientation.
    CHECK(p[0] == doctest::Approx(rest[0] + t[0]).epsilon(1e-15));

    FkTensors<double> ft = forward_kinematics(L, t, s);
    CHECK(ft.positions.shape() == Shape{frames, 22, 3});
    for (size_t i = 0; i < p.size(); ++i) CHECK(ft.positions[static_cast<int64_t>(i)] == p[i]);

    // The op at 1 and 2 threads gives bitwise the same values as the plain path.
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        FkResult<double> r = forward_kinematics(Var<double>::constant(L.reshape(Shape{7, 10, 22, 3, 3})),
                                                Var<double>::constant(t.reshape(Shape{7, 10, 3})), s);
        CHECK(r.positions.shape() == Shape{7, 10, 22, 3});
        CHECK(r.rotations.shape() == Shape{7, 10, 22, 3, 3});
        bool same = true;
        for (size_t i = 0; i < p.size(); ++i) same = same && r.positions.value()[static_cast<int64_t>(i)] == p[i];
        for (size_t i = 0; i < G.size(); ++i) same = same && r.rotations.value()[static_cast<int64_t>(i)] == G[i];
        CHECK(same);
    }
    set_num_threads(2);

    // Without translation: root-relative FK, pelvis at J[0].
    FkResult<double> nt = forward_kinematics(Var<double>::constant(L), Var<double>(), s);
    CHECK(nt.positions.value()[0] == rest[0]);

    // Float against double.
    Tensor<float> Lf = L.cast<float>(), tf = t.cast<float>();
    FkTensors<float> ff = forward_kinematics(Lf, tf, s);
    double fworst = 0;
    for (size_t i = 0; i < p.size(); ++i) fworst = std::max(fworst, std::fabs(double(ff.positions[static_cast<int64_t>(i)]) - p[i]));
    CHECK(fworst < 1e-5);
}

TEST_CASE("FK: the two outputs backpropagate together or separately (tape entries)") {
    Rng rng(22);
    const Skeleton s = Skeleton::make(BodyModel::neutral);
    Tensor<double> L = random_local(rng, 3), wr(Shape{3, 22, 3, 3}), wp(Shape{3, 22, 3});
    for (int64_t i = 0; i < wr.numel(); ++i) wr[i] = rng.uniform(-1, 1);
    for (int64_t i = 0; i < wp.numel(); ++i) wp[i] = rng.uniform(-1, 1);
    auto grad_of = [&](bool use_rot, bool use_pos) {
        Var<double> l = Var<double>::leaf(L.clone());
        Var<double> t = Var<double>::leaf(Tensor<double>(Shape{3, 3}));
        FkResult<double> r = forward_kinematics(l, t, s);
        Var<double> loss;
        if (use_rot) loss = sum_all(mul(r.rotations, Var<double>::constant(wr)));
        if (use_pos) {
            Var<double> lp = sum_all(mul(r.positions, Var<double>::constant(wp)));
            loss = loss.defined() ? add(loss, lp) : lp;
        }
        backward(loss);
        return std::make_pair(l.grad().clone(), t.grad().defined() ? t.grad().clone() : Tensor<double>(Shape{3, 3}));
    };
    auto both = grad_of(true, true), rot = grad_of(true, false), pos = grad_of(false, true);
    double worst = 0;
    for (int64_t i = 0; i < L.numel(); ++i)
        worst = std::max(worst, std::fabs(both.first[i] - rot.first[i] - pos.first[i]));
    CHECK(worst < 1e-13);
    for (int64_t i = 0; i < 9; ++i) CHECK(rot.second[i] == 0.0);  // rotations do not depend on trans
    // d(sum_j w_j . p_j)/dt = sum_j w_j (every joint moves with the translation).
    for (int k = 0; k < 3; ++k) {
        double expected = 0;
        for (int j = 0; j < 22; ++j) expected += wp[3 * j + k];
        CHECK(pos.second[k] == doctest::Approx(expected).epsilon(1e-13));
    }
}

TEST_CASE("FK: shape errors name the op and the shapes") {
    const Skeleton s = Skeleton::make(BodyModel::neutral);
    auto L = Var<double>::constant(Tensor<double>(Shape{2, 21, 3, 3}));
    std::string e = error_of([&] { forward_kinematics(L, Var<double>(), s); });
    CHECK(e.find("forward_kinematics") != std::string::npos);
    CHECK(e.find("[2, 21, 3, 3]") != std::string::npos);
    auto L2 = Var<double>::constant(Tensor<double>(Shape{2, 22, 3, 3}));
    e = error_of([&] { forward_kinematics(L2, Var<double>::constant(Tensor<double>(Shape{3, 3})), s); });
    CHECK(e.find("translation") != std::string::npos);
    CHECK(e.find("[3, 3]") != std::string::npos);
    e = error_of([&] { forward_kinematics_6d(Var<double>::constant(Tensor<double>(Shape{2, 22, 9})), Var<double>(), s); });
    CHECK(e.find("[2, 22, 9]") != std::string::npos);
    std::vector<double> poses(66, 0.0), G(198), p(66);
    poses[40] = NAN;
    Tensor<double> rest = s.tensor<double>();
    e = error_of([&] { forward_kinematics_axis_angle<double>(poses.data(), 66, nullptr, 1, rest.data(), G.data(), p.data()); });
    CHECK(e.find("joint 13") != std::string::npos);
    e = error_of([&] { forward_kinematics_axis_angle<double>(poses.data(), 63, nullptr, 1, rest.data(), G.data(), p.data()); });
    CHECK(e.find("63") != std::string::npos);
}

TEST_CASE("FK matches the SMPL reference code: bundled subset (16 frames of all 9 cases)") {
    check_all_cases<double>(test_data_dir() / "fk_truth", 1e-7);
    check_all_cases<float>(test_data_dir() / "fk_truth", 1e-5);
}

TEST_CASE("FK matches the SMPL reference code: every frame of every case (needs the extra data)") {
    const fs::path root = shared_data() / "fk_truth";
    if (!fs::exists(root / "fk_truth_summary.json")) {
        MESSAGE("the extra FK ground truth is not present: full check skipped");
        return;
    }
    // The summary says which body each gender_betas case uses; our sequence_gender() must agree.
    std::ifstream in(root / "fk_truth_summary.json");
    nlohmann::json summary = nlohmann::json::parse(in);
    for (const auto& c : summary["cases"]) {
        if (c["case"] != "gender_betas") continue;
        CHECK(body_model_name(sequence_gender(c["sequence"].get<std::string>())) == c["body"].get<std::string>());
    }
    check_all_cases<double>(root, 1e-7);
    check_all_cases<float>(root, 1e-5);
}
}  // namespace test_body_forward_kinematics
