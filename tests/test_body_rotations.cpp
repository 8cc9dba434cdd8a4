// Rotations (body/rotations.hpp) and the differentiable rotation ops (body/rotation_ops.hpp).
// Expected values: closed forms worked by hand (rotations about coordinate axes, Rodrigues' series),
// long-double evaluations of the same formulas, and round trips. The PyTorch fixtures for the three
// 6D layouts are checked in test_body_rot6d_fixtures.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/body/rotation_ops.hpp>
#include <sparsepose/body/rotations.hpp>
#include <sparsepose/core/rng.hpp>
#include "test_util.hpp"

namespace test_body_rotations {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::body;

namespace {
const double kPi = 3.14159265358979323846;

Mat3<double> rot_z(double a) {
    Mat3<double> R;
    R << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
    return R;
}
Mat3<double> rot_x(double a) {
    Mat3<double> R;
    R << 1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a);
    return R;
}

// Rodrigues in long double from the unsimplified formula (no Taylor branch): the reference for the
// double implementation away from theta = 0.
Mat3<double> rodrigues_long_double(const Vec3<double>& r) {
    long double x = r[0], y = r[1], z = r[2];
    long double t = std::sqrt(x * x + y * y + z * z);
    long double a = std::sin(t) / t, b = (1.0L - std::cos(t)) / (t * t);
    long double K[3][3] = {{0, -z, y}, {z, 0, -x}, {-y, x, 0}};
    Mat3<double> R;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            long double k2 = 0;
            for (int m = 0; m < 3; ++m) k2 += K[i][m] * K[m][j];
            R(i, j) = static_cast<double>((i == j ? 1.0L : 0.0L) + a * K[i][j] + b * k2);
        }
    return R;
}

Vec3<double> random_axis_angle(Rng& rng, double max_angle) {
    Vec3<double> axis(rng.normal(), rng.normal(), rng.normal());
    return axis.normalized() * rng.uniform(0, max_angle);
}
}  // namespace

TEST_CASE("axis-angle -> matrix: closed forms, orthonormality, the Taylor branch") {
    // A quarter turn about z maps x to y (hand derivation).
    Mat3<double> R = axis_angle_to_matrix<double>(Vec3<double>(0, 0, kPi / 2));
    CHECK((R - rot_z(kPi / 2)).cwiseAbs().maxCoeff() < 1e-15);
    R = axis_angle_to_matrix<double>(Vec3<double>(0.3, 0, 0));
    CHECK((R - rot_x(0.3)).cwiseAbs().maxCoeff() < 1e-15);
    CHECK(axis_angle_to_matrix<double>(Vec3<double>(0, 0, 0)) == Mat3<double>::Identity());

    Rng rng(11);
    for (int i = 0; i < 200; ++i) {
        Vec3<double> r = random_axis_angle(rng, 3.1);
        Mat3<double> M = axis_angle_to_matrix<double>(r);
        CHECK((M * M.transpose() - Mat3<double>::Identity()).cwiseAbs().maxCoeff() < 4e-15);
        CHECK(M.determinant() == doctest::Approx(1.0).epsilon(1e-14));
        if (r.norm() > 1e-2) CHECK((M - rodrigues_long_double(r)).cwiseAbs().maxCoeff() < 2e-16 * 8);
    }
    // Both sides of the Taylor threshold (1e-3 rad) against the long-double formula, which is still
    // accurate there in extended precision; and a tiny angle against the first-order expansion.
    for (double t : {0.999e-3, 1.001e-3, 1e-5}) {
        Vec3<double> r = Vec3<double>(0.48, -0.6, 0.64) * t;  // unit axis
        CHECK((axis_angle_to_matrix<double>(r) - rodrigues_long_double(r)).cwiseAbs().maxCoeff() < 1e-16 * 4);
    }
    Vec3<double> tiny(1e-12, -2e-12, 3e-12);
    Mat3<double> Rt = axis_angle_to_matrix<double>(tiny);
    CHECK(Rt(2, 1) == doctest::Approx(1e-12).epsilon(1e-9));
    CHECK(Rt(0, 2) == doctest::Approx(-2e-12).epsilon(1e-9));

    CHECK(error_of([] { axis_angle_to_matrix<double>(Vec3<double>(NAN, 0, 0)); }).find("axis_angle_to_matrix") !=
          std::string::npos);
}

TEST_CASE("matrix -> axis-angle is accurate at 0, in the middle and near pi") {
    Rng rng(12);
    for (double angle : {0.0, 1e-12, 1e-7, 1e-3, 0.5, 2.0, kPi - 1e-3, kPi - 1e-7, kPi - 1e-10}) {
        for (int k = 0; k < 20; ++k) {
            Vec3<double> axis(rng.normal(), rng.normal(), rng.normal());
            axis.normalize();
            Vec3<double> r = axis * angle;
            Vec3<double> back = matrix_to_axis_angle<double>(axis_angle_to_matrix<double>(r));
            // Absolute error of the rotation vector: the matrix entries carry ~1e-16, and near pi the axis
            // is recovered from sqrt(1 + R_kk - ...) which keeps ~1e-8 relative of the residual term.
            CHECK((back - r).norm() < 1e-14 + 1e-15 * angle);
        }
    }
    // Exactly pi: r and -r are the same rotation; the matrix round trip must hold.
    Vec3<double> r(0, kPi, 0);
    Mat3<double> R = axis_angle_to_matrix<double>(r);
    Vec3<double> back = matrix_to_axis_angle<double>(R);
    CHECK(back.norm() == doctest::Approx(kPi).epsilon(1e-15));
    CHECK((axis_angle_to_matrix<double>(back) - R).cwiseAbs().maxCoeff() < 1e-15);
}

TEST_CASE("quaternions: [w, x, y, z], canonical w >= 0, round trips, scipy order") {
    const double a = 0.7;
    Quat<double> qz(std::cos(a / 2), 0, 0, std::sin(a / 2));
    CHECK((quaternion_to_matrix<double>(qz) - rot_z(a)).cwiseAbs().maxCoeff() < 1e-15);
    // Non-unit input is normalized.
    CHECK((quaternion_to_matrix<double>(Quat<double>(qz * 3.0)) - rot_z(a)).cwiseAbs().maxCoeff() < 1e-15);
    Rng rng(13);
    for (int i = 0; i < 200; ++i) {
        Vec3<double> r = random_axis_angle(rng, kPi);
        Mat3<double> R = axis_angle_to_matrix<double>(r);
        Quat<double> q = matrix_to_quaternion<double>(R);
        CHECK(q[0] >= 0);
        CHECK(q.norm() == doctest::Approx(1.0).epsilon(1e-15));
        CHECK((quaternion_to_matrix<double>(q) - R).cwiseAbs().maxCoeff() < 1e-15);
        Quat<double> q2 = axis_angle_to_quaternion<double>(r);
        if (q2[0] < 0) q2 = -q2;
        CHECK((q2 - q).norm() < 1e-15);
        CHECK((quaternion_to_axis_angle<double>(q) - r).norm() < 1e-14);
    }
    const double xyzw[4] = {0.1, 0.2, 0.3, 0.9};
    Quat<double> q = quaternion_from_xyzw<double>(xyzw);
    CHECK(q[0] == 0.9);
    CHECK(q[3] == 0.3);
    CHECK(error_of([] { quaternion_to_matrix<double>(Quat<double>(0, 0, 0, 0)); }).find("quaternion_to_matrix") !=
          std::string::npos);
}

TEST_CASE("6D: the three layouts, Gram-Schmidt, conversions in one place") {
    Rng rng(14);
    for (int i = 0; i < 50; ++i) {
        Mat3<double> R = axis_angle_to_matrix<double>(random_axis_angle(rng, 3.0));
        double x[6];
        // Canonical layout = first two columns [R00, R10, R20, R01, R11, R21] (docs/design.md).
        matrix_to_rot6d<double>(R.data(), x, Rot6dLayout::columns);
        CHECK(x[1] == R(1, 0));
        CHECK(x[3] == R(0, 1));
        double y[9];
        for (Rot6dLayout layout : {Rot6dLayout::columns, Rot6dLayout::rows, Rot6dLayout::interleaved}) {
            double z[6];
            matrix_to_rot6d<double>(R.data(), z, layout);
            rot6d_to_matrix<double>(z, y, layout);
            CHECK((Eigen::Map<Mat3<double>>(y) - R).cwiseAbs().maxCoeff() < 1e-15);
            // Layout conversion: equal to encoding R directly.
            double c[6];
            convert_rot6d<double>(z, layout, c, Rot6dLayout::columns);
            for (int k = 0; k < 6; ++k) CHECK(c[k] == doctest::Approx(x[k]).epsilon(1e-15));
        }
        double m[6];
        matrix_to_rot6d<double>(R.data(), m, Rot6dLayout::rows);
        CHECK(m[1] == R(0, 1));  // MotionCLIP: rows
        matrix_to_rot6d<double>(R.data(), m, Rot6dLayout::interleaved);
        CHECK(m[1] == R(0, 1));  // MP-SSPE: [R00, R01, R10, R11, R20, R21]
        CHECK(m[2] == R(1, 0));
    }
    // Gram-Schmidt of a non-orthogonal pair (hand derivation): a1 = (2, 0, 0), a2 = (1, 1, 0)
    // -> b1 = x, b2 = y, b3 = z.
    const double x[6] = {2, 0, 0, 1, 1, 0};
    double R[9];
    rot6d_to_matrix<double>(x, R);
    const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    for (int k = 0; k < 9; ++k) CHECK(R[k] == doctest::Approx(I[k]));
    // Degenerate input: an error naming the function, never NaN.
    const double zero[6] = {0, 0, 0, 1, 0, 0};
    CHECK(error_of([&] { rot6d_to_matrix<double>(zero, R); }).find("rot6d_to_matrix") != std::string::npos);
    const double parallel[6] = {1, 2, 3, 2, 4, 6};
    CHECK(error_of([&] { rot6d_to_matrix<double>(parallel, R); }).find("parallel") != std::string::npos);
    CHECK(parse_rot6d_layout("motionclip") == Rot6dLayout::rows);
    CHECK(error_of([] { parse_rot6d_layout("diagonal"); }).find("diagonal") != std::string::npos);
}

TEST_CASE("geodesic angle and slerp") {
    CHECK(geodesic_angle<double>(rot_z(0.2), rot_z(0.9)) == doctest::Approx(0.7).epsilon(1e-14));
    // Small angles keep full relative precision (acos((tr - 1) / 2) would give ~1e-8 absolute error).
    CHECK(geodesic_angle<double>(rot_x(0.4), rot_x(0.4 + 1e-9)) == doctest::Approx(1e-9).epsilon(1e-6));
    CHECK(geodesic_angle<double>(Mat3<double>::Identity(), rot_x(kPi - 1e-6)) ==
          doctest::Approx(kPi - 1e-6).epsilon(1e-12));
    CHECK(geodesic_angle<double>(rot_x(1.0), rot_x(1.0)) == 0.0);

    // slerp between rotations about one axis is the rotation by the interpolated angle.
    for (double t : {0.0, 0.25, 0.5, 1.0}) {
        Mat3<double> S = slerp<double>(rot_z(0.2), rot_z(1.8), t);
        CHECK((S - rot_z(0.2 + 1.6 * t)).cwiseAbs().maxCoeff() < 1e-14);
    }
    // Shorter arc: from +170 to -170 degrees goes through 180, not through 0.
    Mat3<double> mid = slerp<double>(rot_z(kPi * 170 / 180), rot_z(-kPi * 170 / 180), 0.5);
    CHECK((mid - rot_z(kPi)).cwiseAbs().maxCoeff() < 1e-14);
    // Nearly equal inputs: no 0/0.
    Mat3<double> near = slerp<double>(rot_z(0.3), rot_z(0.3 + 1e-12), 0.5);
    CHECK((near - rot_z(0.3 + 0.5e-12)).cwiseAbs().maxCoeff() < 1e-15);
    CHECK(near.allFinite());
}

TEST_CASE("rotation ops: forward equals the plain functions (double and float), errors name the op") {
    Rng rng(15);
    Tensor<double> x(Shape{4, 5, 6});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = rng.uniform(-1, 1);
    for (Rot6dLayout layout : {Rot6dLayout::columns, Rot6dLayout::rows, Rot6dLayout::interleaved}) {
        Var<double> R = rot6d_to_matrix(Var<double>::constant(x), layout);
        CHECK(R.shape() == Shape{4, 5, 3, 3});
        for (int64_t i = 0; i < 20; ++i) {
            double ref[9];
            rot6d_to_matrix<double>(x.data() + 6 * i, ref, layout);
            for (int k = 0; k < 9; ++k) CHECK(R.value()[9 * i + k] == ref[k]);
        }
        Var<double> back = matrix_to_rot6d(R, layout);
        // Encoding the decoded matrix gives the Gram-Schmidt-normalized 6D: decoding it again is R.
        Var<double> again = rot6d_to_matrix(back, layout);
        CHECK((again.value().array() - R.value().array()).abs().maxCoeff() < 1e-15);
        Tensor<float> xf = x.cast<float>();
        Var<float> Rf = rot6d_to_matrix(Var<float>::constant(xf), layout);
        CHECK((Rf.value().cast<double>().array() - R.value().array()).abs().maxCoeff() < 1e-6);
    }
    Tensor<double> bad = x.clone();
    for (int k = 0; k < 3; ++k) bad[6 * 7 + k] = 0;
    std::string e = error_of([&] { rot6d_to_matrix(Var<double>::constant(bad)); });
    CHECK(e.find("rot6d_to_matrix") != std::string::npos);
    CHECK(e.find("6D vector 7") != std::string::npos);
    CHECK(error_of([] { rot6d_to_matrix(Var<double>::constant(Tensor<double>(Shape{2, 5}))); }).find("[2, 5]") !=
          std::string::npos);

    // rotmat_mul against Eigen, with transposes and a broadcast operand.
    Tensor<double> a(Shape{3, 3, 3}), b(Shape{3, 3, 3}), m(Shape{3, 3});
    for (int64_t i = 0; i < a.numel(); ++i) {
        a[i] = rng.uniform(-1, 1);
        b[i] = rng.uniform(-1, 1);
    }
    for (int64_t i = 0; i < 9; ++i) m[i] = rng.uniform(-1, 1);
    Var<double> va = Var<double>::constant(a), vb = Var<double>::constant(b), vm = Var<double>::constant(m);
    Var<double> c = rotmat_mul(va, vb, true, false);
    Var<double> d = rotmat_mul(vm, vb, false, true);
    Var<double> t = rotation_transpose(va);
    Eigen::Map<const Mat3<double>> M(m.data());
    for (int i = 0; i < 3; ++i) {
        Eigen::Map<const Mat3<double>> A(a.data() + 9 * i), B(b.data() + 9 * i);
        CHECK((Eigen::Map<const Mat3<double>>(c.value().data() + 9 * i) - A.transpose() * B).cwiseAbs().maxCoeff() < 1e-15);
        CHECK((Eigen::Map<const Mat3<double>>(d.value().data() + 9 * i) - M * B.transpose()).cwiseAbs().maxCoeff() < 1e-15);
        CHECK(Eigen::Map<const Mat3<double>>(t.value().data() + 9 * i) == A.transpose());
    }
    e = error_of([&] { rotmat_mul(va, Var<double>::constant(Tensor<double>(Shape{2, 3, 3}))); });
    CHECK(e.find("rotmat_mul") != std::string::npos);
    CHECK(e.find("[2, 3, 3]") != std::string::npos);
    CHECK(error_of([&] { rotation_transpose(Var<double>::constant(Tensor<double>(Shape{3, 4}))); })
              .find("rotation_transpose") != std::string::npos);
}
}  // namespace test_body_rotations
