// Sparse motion signals (paper Eq. 1-7) and AvatarPoser's 54-value input. The AvatarPoser reference is
// avatarposer_input54.npy of the FK ground truth (fk_truth/*/male_beta0, tests/data/README.md), written by AvatarPoser's own
// prepare_data.py (AMASS Z-up frame, male SMPL+H at beta = 0, frames 1..N-1; its 6D carries ~5e-6 error
// from torchgeometry's angle-axis conversion, so 1e-5 is the tolerance). tests/data/fk_truth holds
// frames 100..115 (features of frames 101..115); the whole sequences are checked when the extra data exist.
// The paper-layout and normalization expectations are worked by hand.
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/data/sparse_signals.hpp>
#include <sparsepose/io/npy.hpp>
#include "test_util.hpp"

namespace test_data_sparse_signals {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
std::vector<double> npy(const fs::path& p) { return io::read_npy(p.string()).to_double(); }

// FK of a ground-truth case directory with the male body at beta = 0, in T.
template <class T>
body::FkTensors<T> fk_of_case(const fs::path& dir) {
    const std::vector<double> root = npy(dir / "root_orient.npy"), pose = npy(dir / "pose_body.npy"),
                              trans = npy(dir / "trans.npy");
    const int64_t n = static_cast<int64_t>(trans.size() / 3);
    std::vector<T> poses(static_cast<size_t>(n * 66)), tr(trans.begin(), trans.end());
    for (int64_t f = 0; f < n; ++f)
        for (int k = 0; k < 66; ++k)
            poses[static_cast<size_t>(f * 66 + k)] =
                static_cast<T>(k < 3 ? root[static_cast<size_t>(3 * f + k)] : pose[static_cast<size_t>(63 * f + k - 3)]);
    body::FkTensors<T> out{Tensor<T>(Shape{n, 22, 3, 3}), Tensor<T>(Shape{n, 22, 3})};
    Tensor<T> rest = body::Skeleton::make(body::BodyModel::male).tensor<T>();
    body::forward_kinematics_axis_angle<T>(poses.data(), 66, tr.data(), n, rest.data(), out.rotations.data(),
                                          out.positions.data());
    return out;
}

template <class T>
double avatarposer_error(const fs::path& dir) {
    body::FkTensors<T> fk = fk_of_case<T>(dir);
    Tensor<T> X = sparse_signals(fk.rotations, fk.positions, SignalLayout::avatarposer);
    const std::vector<double> truth = npy(dir / "avatarposer_input54.npy");
    REQUIRE(static_cast<size_t>(X.numel()) == truth.size());
    double worst = 0;
    for (int64_t i = 0; i < X.numel(); ++i) worst = std::max(worst, std::fabs(double(X[i]) - truth[static_cast<size_t>(i)]));
    return worst;
}

void check_avatarposer(const fs::path& root) {
    for (const char* seq : {"CMU_01_01", "amass_sample", "sup_walking"}) {
        const fs::path dir = root / seq / "male_beta0";
        REQUIRE_MESSAGE(fs::exists(dir / "avatarposer_input54.npy"), dir.string());
        const double ed = avatarposer_error<double>(dir), ef = avatarposer_error<float>(dir);
        MESSAGE(std::string(seq) << ": AvatarPoser input54 max |error| " << ed << " (double), " << ef << " (float)");
        CHECK(ed < 1e-5);
        CHECK(ef < 1e-5);
    }
}
}  // namespace

TEST_CASE("AvatarPoser 54-value input matches its authors' code (bundled frames)") {
    check_avatarposer(test_data_dir() / "fk_truth");
}

TEST_CASE("AvatarPoser 54-value input matches its authors' code (every frame, needs the extra data)") {
    const fs::path root = extra_data("fk_truth");
    if (root.empty() || !fs::exists(root)) {
        MESSAGE("the extra FK ground truth is not present: full check skipped");
        return;
    }
    check_avatarposer(root);
}

TEST_CASE("paper layout (Eq. 2): same quantities as AvatarPoser's, frame 0 zero / identity") {
    body::FkTensors<double> fk = fk_of_case<double>(test_data_dir() / "fk_truth" / "sup_walking" / "male_beta0");
    Tensor<double> P = sparse_signals(fk.rotations, fk.positions, SignalLayout::paper);
    Tensor<double> A = sparse_signals(fk.rotations, fk.positions, SignalLayout::avatarposer);
    const int64_t n = fk.positions.dim(0);
    REQUIRE(P.shape() == Shape{n, 54});
    REQUIRE(A.shape() == Shape{n - 1, 54});
    // Layout tables: contiguous, non-overlapping, covering 54.
    for (SignalLayout l : {SignalLayout::paper, SignalLayout::avatarposer}) {
        int covered[54] = {};
        for (int k = 0; k < 4; ++k)
            for (int i = 0; i < signal_fields(l)[k].width; ++i) covered[signal_fields(l)[k].offset + i]++;
        for (int i = 0; i < 54; ++i) CHECK(covered[i] == 1);
    }
    // Frame t >= 1: each field equals AvatarPoser's field of the same kind.
    for (int64_t t = 1; t < n; ++t)
        for (int k = 0; k < 4; ++k) {
            const SignalField& fp = kPaperLayout[k];
            const SignalField& fa = kAvatarPoserLayout[k];
            for (int i = 0; i < fp.width; ++i) CHECK(P.at({t, fp.offset + i}) == A.at({t - 1, fa.offset + i}));
        }
    // Frame 0: positions and rotations of the tracked joints, zero velocity, identity angular velocity.
    const double identity6[6] = {1, 0, 0, 0, 1, 0};
    for (int k = 0; k < 3; ++k) {
        const int j = body::kTrackedJoints[k];
        for (int a = 0; a < 3; ++a) {
            CHECK(P.at({0, 3 * k + a}) == fk.positions.at({0, j, a}));
            CHECK(P.at({0, 9 + 3 * k + a}) == 0.0);
        }
        CHECK(P.at({0, 18 + 6 * k + 1}) == fk.rotations.at({0, j, 1, 0}));  // 6D = columns: R10 second
        for (int i = 0; i < 6; ++i) CHECK(P.at({0, 36 + 6 * k + i}) == identity6[i]);
    }
    // Velocity is the per-frame difference of the head position.
    CHECK(P.at({5, 9}) == doctest::Approx(fk.positions.at({5, 15, 0}) - fk.positions.at({4, 15, 0})).epsilon(1e-15));
}

TEST_CASE("global position normalization (Eq. 4-7)") {
    // Head (1, 1.7, 2), left hand (0.5, 1.2, 2.5), right hand (1.5, 1.1, 0.5): mean x 1, mean z 5/3.
    Tensor<double> X(Shape{1, 54});
    const double g[9] = {1, 1.7, 2, 0.5, 1.2, 2.5, 1.5, 1.1, 0.5};
    for (int i = 0; i < 54; ++i) X[i] = 100 + i;
    for (int i = 0; i < 9; ++i) X[i] = g[i];
    normalize_global_positions(X, SignalLayout::paper);
    const double expected[9] = {0, 1.7, 2 - 5.0 / 3, -0.5, 1.2, 2.5 - 5.0 / 3, 0.5, 1.1, 0.5 - 5.0 / 3};
    for (int i = 0; i < 9; ++i) CHECK(X[i] == doctest::Approx(expected[i]).epsilon(1e-15));
    for (int i = 9; i < 54; ++i) CHECK(X[i] == 100 + i);  // the other fields are untouched
    // AvatarPoser layout: the positions are at 36.
    Tensor<double> Y(Shape{2, 54});
    for (int t = 0; t < 2; ++t)
        for (int i = 0; i < 9; ++i) Y.at({t, 36 + i}) = g[i] + t;
    normalize_global_positions(Y, SignalLayout::avatarposer);
    CHECK(Y.at({1, 36}) == doctest::Approx(0.0));
    CHECK(Y.at({1, 37}) == 2.7);
    CHECK(Y[0] == 0.0);
}

TEST_CASE("sparse signals: bad input is an error naming the function") {
    Tensor<double> R(Shape{1, 22, 3, 3}), p(Shape{1, 22, 3});
    CHECK(error_of([&] { sparse_signals(R, p, SignalLayout::avatarposer); }).find("at least 2") != std::string::npos);
    CHECK(sparse_signals(R, p, SignalLayout::paper).shape() == Shape{1, 54});
    Tensor<double> p2(Shape{2, 22, 3});
    std::string e = error_of([&] { sparse_signals(R, p2, SignalLayout::paper); });
    CHECK(e.find("sparse_signals") != std::string::npos);
    CHECK(e.find("[2, 22, 3]") != std::string::npos);
    Tensor<double> bad(Shape{3, 53});
    CHECK(error_of([&] { normalize_global_positions(bad, SignalLayout::paper); }).find("[3, 53]") != std::string::npos);
}
}  // namespace test_data_sparse_signals
