#pragma once
// Rotation representations and conversions (plain functions, no autograd; the differentiable ops are in
// body/rotation_ops.hpp). Everything is templated on the scalar (float or double).
//
// Conventions (docs/design.md, Conventions):
//  - A rotation matrix R is stored row-major, 9 values: R[3 * r + c] = R_rc. It maps vectors from the
//    child (local) frame to the parent / world frame: v_world = R v_local.
//  - Axis-angle r (3 values): axis r / |r|, angle |r| radians, right-handed (AMASS `poses`, SMPL).
//  - Quaternion q (4 values): [w, x, y, z], unit norm; matrix_to_quaternion returns w >= 0.
//    (scipy and the MoSh JSON store [x, y, z, w]: see quaternion_from_xyzw.)
//  - 6D: the canonical layout is the first two COLUMNS, [R00, R10, R20, R01, R11, R21] (Zhou et al.,
//    AvatarPoser). The two other layouts in use are converted here, in one place (Rot6dLayout):
//      rows        [R00, R01, R02, R10, R11, R12]   MotionCLIP / PyTorch3D matrix_to_rotation_6d
//      interleaved [R00, R01, R10, R11, R20, R21]   the paper code (MP-SSPE): the two columns, row-major
//    Decoding is Gram-Schmidt (b1 = a1/|a1|, b2 = normalize(a2 - (b1.a2) b1), b3 = b1 x b2); for `rows`
//    b1, b2, b3 are the rows of the result, otherwise its columns. Fixtures:
//    tests/data/fixtures/torch/rot6d_{columns,rows,interleaved}.safetensors.
//
// Numerical contract: axis-angle <-> matrix is exact Rodrigues (no epsilon added to the angle, unlike
// the SMPL reference code's `|r + 1e-8|`), with a Taylor branch below 1e-3 rad and a quaternion-based
// inverse that stays accurate at 0 and at pi. Bad input (zero-length 6D columns, non-finite values,
// a zero quaternion) raises sparsepose::Error naming the function.
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <cmath>
#include <limits>
#include <string>

#include "../core/error.hpp"

namespace sparsepose::body {

template <class T>
using Mat3 = Eigen::Matrix<T, 3, 3, Eigen::RowMajor>;  // row-major: matches the storage of our tensors
template <class T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <class T>
using Quat = Eigen::Matrix<T, 4, 1>;  // [w, x, y, z]

enum class Rot6dLayout { columns, rows, interleaved };

inline const char* rot6d_layout_name(Rot6dLayout layout) {
    switch (layout) {
        case Rot6dLayout::columns: return "columns";
        case Rot6dLayout::rows: return "rows";
        case Rot6dLayout::interleaved: return "interleaved";
    }
    return "?";
}

// Parses "columns" | "rows" | "interleaved" (also the aliases "avatarposer", "motionclip", "mpsspe").
inline Rot6dLayout parse_rot6d_layout(const std::string& s) {
    if (s == "columns" || s == "avatarposer") return Rot6dLayout::columns;
    if (s == "rows" || s == "motionclip") return Rot6dLayout::rows;
    if (s == "interleaved" || s == "mpsspe") return Rot6dLayout::interleaved;
    fail("rot6d layout: unknown name '", s, "' (expected columns, rows or interleaved)");
}

namespace detail {
// Where component k of a 6D vector of each layout sits in the 3x3 matrix: x[k] = R[index[k]] with
// R row-major. This table is the whole definition of the three layouts for encoding.
inline constexpr int kRot6dColumnsIndex[6] = {0, 3, 6, 1, 4, 7};      // R00 R10 R20 R01 R11 R21
inline constexpr int kRot6dRowsIndex[6] = {0, 1, 2, 3, 4, 5};         // R00 R01 R02 R10 R11 R12
inline constexpr int kRot6dInterleavedIndex[6] = {0, 1, 3, 4, 6, 7};  // R00 R01 R10 R11 R20 R21

inline const int* rot6d_index(Rot6dLayout layout) {
    switch (layout) {
        case Rot6dLayout::columns: return kRot6dColumnsIndex;
        case Rot6dLayout::rows: return kRot6dRowsIndex;
        case Rot6dLayout::interleaved: return kRot6dInterleavedIndex;
    }
    return kRot6dColumnsIndex;
}

// (1 - cos t) / t^2 = 2 sin^2(t/2) / t^2 and sin t / t without cancellation; Taylor below 1e-3 rad
// (truncation error < t^6 / 5040 < 2e-22).
template <class T>
void rodrigues_coefficients(T theta, T& a, T& b) {
    if (theta < T(1e-3)) {
        const T t2 = theta * theta;
        a = T(1) - t2 / T(6) + t2 * t2 / T(120);
        b = T(0.5) - t2 / T(24) + t2 * t2 / T(720);
    } else {
        const T s = std::sin(theta / 2);
        a = std::sin(theta) / theta;
        b = T(2) * s * s / (theta * theta);
    }
}
}  // namespace detail

// ---- axis-angle <-> matrix ---------------------------------------------------------------------------

// R = I + a [r]x + b [r]x^2 with a = sin t / t, b = (1 - cos t) / t^2, t = |r| (Rodrigues).
template <class T>
Mat3<T> axis_angle_to_matrix(const Vec3<T>& r) {
    const T theta = r.norm();
    if (!std::isfinite(theta)) fail("axis_angle_to_matrix: non-finite rotation vector (", r[0], ", ", r[1], ", ", r[2], ")");
    T a, b;
    detail::rodrigues_coefficients(theta, a, b);
    Mat3<T> K;
    K << T(0), -r[2], r[1], r[2], T(0), -r[0], -r[1], r[0], T(0);
    return Mat3<T>::Identity() + a * K + b * (K * K);
}

// Raw-array form: r [3] -> R [9] row-major.
template <class T>
void axis_angle_to_matrix(const T* r, T* R) {
    Eigen::Map<Mat3<T>> out(R);
    out = axis_angle_to_matrix<T>(Vec3<T>(r[0], r[1], r[2]));
}

// ---- quaternion <-> matrix ---------------------------------------------------------------------------

// q = [w, x, y, z]; normalized first (a zero or non-finite quaternion is an error).
template <class T>
Mat3<T> quaternion_to_matrix(const Quat<T>& q_in) {
    const T n = q_in.norm();
    if (!(n > T(0)) || !std::isfinite(n))
        fail("quaternion_to_matrix: quaternion [", q_in[0], ", ", q_in[1], ", ", q_in[2], ", ", q_in[3],
             "] has no direction (norm ", n, ")");
    const Quat<T> q = q_in / n;
    const T w = q[0], x = q[1], y = q[2], z = q[3];
    Mat3<T> R;
    R << T(1) - T(2) * (y * y + z * z), T(2) * (x * y - w * z), T(2) * (x * z + w * y),  //
        T(2) * (x * y + w * z), T(1) - T(2) * (x * x + z * z), T(2) * (y * z - w * x),   //
        T(2) * (x * z - w * y), T(2) * (y * z + w * x), T(1) - T(2) * (x * x + y * y);
    return R;
}

// Shepperd's method: picks the largest of (w, x, y, z) to divide by, so it is accurate for every
// rotation, including angles near pi. Returns w >= 0.
template <class T>
Quat<T> matrix_to_quaternion(const Mat3<T>& R) {
    const T tr = R(0, 0) + R(1, 1) + R(2, 2);
    Quat<T> q;
    if (tr >= R(0, 0) && tr >= R(1, 1) && tr >= R(2, 2)) {
        const T s = std::sqrt(T(1) + tr) * T(2);  // 4w
        q << s / T(4), (R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s;
    } else if (R(0, 0) >= R(1, 1) && R(0, 0) >= R(2, 2)) {
        const T s = std::sqrt(T(1) + R(0, 0) - R(1, 1) - R(2, 2)) * T(2);  // 4x
        q << (R(2, 1) - R(1, 2)) / s, s / T(4), (R(0, 1) + R(1, 0)) / s, (R(0, 2) + R(2, 0)) / s;
    } else if (R(1, 1) >= R(2, 2)) {
        const T s = std::sqrt(T(1) + R(1, 1) - R(0, 0) - R(2, 2)) * T(2);  // 4y
        q << (R(0, 2) - R(2, 0)) / s, (R(0, 1) + R(1, 0)) / s, s / T(4), (R(1, 2) + R(2, 1)) / s;
    } else {
        const T s = std::sqrt(T(1) + R(2, 2) - R(0, 0) - R(1, 1)) * T(2);  // 4z
        q << (R(1, 0) - R(0, 1)) / s, (R(0, 2) + R(2, 0)) / s, (R(1, 2) + R(2, 1)) / s, s / T(4);
    }
    if (q[0] < T(0)) q = -q;
    return q / q.norm();
}

// [x, y, z, w] (scipy as_quat, the MoSh JSON) -> [w, x, y, z].
template <class T>
Quat<T> quaternion_from_xyzw(const T* xyzw) {
    return Quat<T>(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
}

// Axis-angle from a unit quaternion [w, x, y, z]: angle 2 atan2(|v|, |w|) in [0, pi].
template <class T>
Vec3<T> quaternion_to_axis_angle(Quat<T> q) {
    const T n = q.norm();
    if (!(n > T(0)) || !std::isfinite(n)) fail("quaternion_to_axis_angle: quaternion has no direction (norm ", n, ")");
    q /= n;
    if (q[0] < T(0)) q = -q;
    const Vec3<T> v(q[1], q[2], q[3]);
    const T s = v.norm();
    // angle / s = 2 atan2(s, w) / s; for tiny s the ratio is 2 / w (1 - s^2 / (3 w^2) + ...).
    const T factor = s < T(1e-6) ? T(2) / q[0] * (T(1) - s * s / (T(3) * q[0] * q[0])) : T(2) * std::atan2(s, q[0]) / s;
    return v * factor;
}

template <class T>
Quat<T> axis_angle_to_quaternion(const Vec3<T>& r) {
    const T theta = r.norm();
    // sin(t/2) / t, Taylor for small t.
    const T k = theta < T(1e-3) ? T(0.5) - theta * theta / T(48) : std::sin(theta / 2) / theta;
    return Quat<T>(std::cos(theta / 2), r[0] * k, r[1] * k, r[2] * k);
}

// Inverse Rodrigues through the quaternion (accurate near 0 and near pi). Angle in [0, pi].
template <class T>
Vec3<T> matrix_to_axis_angle(const Mat3<T>& R) {
    return quaternion_to_axis_angle<T>(matrix_to_quaternion<T>(R));
}

// ---- 6D <-> matrix -------------------------------------------------------------------------------

// Gram-Schmidt on two 3-vectors: b1 = a1/|a1|, b2 = normalize(a2 - (b1.a2) b1), b3 = b1 x b2.
// Writes b1, b2, b3 as the COLUMNS of R (row-major). Errors on a zero-length a1 or a2 parallel to a1
// (up to rounding), and on non-finite values.
template <class T>
void gram_schmidt_columns(const Vec3<T>& a1, const Vec3<T>& a2, Mat3<T>& R) {
    const T n1 = a1.norm();
    if (!(n1 > T(0)) || !std::isfinite(n1) || !a2.allFinite())
        fail("rot6d_to_matrix: degenerate 6D rotation (first vector [", a1[0], ", ", a1[1], ", ", a1[2],
             "], second [", a2[0], ", ", a2[1], ", ", a2[2], "])");
    const Vec3<T> b1 = a1 / n1;
    const Vec3<T> u = a2 - b1.dot(a2) * b1;
    const T n2 = u.norm();
    // Parallel up to rounding: the direction of u would be noise.
    if (!(n2 > T(16) * std::numeric_limits<T>::epsilon() * a2.norm()))
        fail("rot6d_to_matrix: the two 6D vectors are parallel ([", a1[0], ", ", a1[1], ", ", a1[2], "] and [",
             a2[0], ", ", a2[1], ", ", a2[2], "])");
    const Vec3<T> b2 = u / n2;
    R.col(0) = b1;
    R.col(1) = b2;
    R.col(2) = b1.cross(b2);
}

// 6D (of `layout`) -> rotation matrix R [9] row-major.
template <class T>
void rot6d_to_matrix(const T* x, T* R, Rot6dLayout layout = Rot6dLayout::columns) {
    Vec3<T> a1, a2;
    switch (layout) {
        case Rot6dLayout::columns: a1 << x[0], x[1], x[2]; a2 << x[3], x[4], x[5]; break;
        case Rot6dLayout::rows: a1 << x[0], x[1], x[2]; a2 << x[3], x[4], x[5]; break;
        case Rot6dLayout::interleaved: a1 << x[0], x[2], x[4]; a2 << x[1], x[3], x[5]; break;
    }
    Mat3<T> M;
    gram_schmidt_columns<T>(a1, a2, M);
    if (layout == Rot6dLayout::rows) M.transposeInPlace();  // b1, b2, b3 are the rows
    Eigen::Map<Mat3<T>> out(R);
    out = M;
}

template <class T>
Mat3<T> rot6d_to_matrix(const T* x, Rot6dLayout layout = Rot6dLayout::columns) {
    Mat3<T> M;
    rot6d_to_matrix<T>(x, M.data(), layout);
    return M;
}

// Rotation matrix R [9] row-major -> 6D x [6] of `layout` (a selection of entries).
template <class T>
void matrix_to_rot6d(const T* R, T* x, Rot6dLayout layout = Rot6dLayout::columns) {
    const int* idx = detail::rot6d_index(layout);
    for (int k = 0; k < 6; ++k) x[k] = R[idx[k]];
}

// Converts one 6D vector between layouts. interleaved <-> columns is a permutation; anything involving
// `rows` goes through the decoded matrix (rows and columns hold different entries of R).
template <class T>
void convert_rot6d(const T* in, Rot6dLayout from, T* out, Rot6dLayout to) {
    const bool permutation = from != Rot6dLayout::rows && to != Rot6dLayout::rows;
    if (permutation) {
        // Position in R of each component, for both layouts; map through R without Gram-Schmidt.
        T R[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        const int* fi = detail::rot6d_index(from);
        for (int k = 0; k < 6; ++k) R[fi[k]] = in[k];
        T tmp[6];
        matrix_to_rot6d<T>(R, tmp, to);
        for (int k = 0; k < 6; ++k) out[k] = tmp[k];
        return;
    }
    T R[9];
    rot6d_to_matrix<T>(in, R, from);
    matrix_to_rot6d<T>(R, out, to);
}

// ---- distances and interpolation -------------------------------------------------------------------

// Geodesic angle (radians, in [0, pi]) of R1^T R2, computed as atan2(|axis part|, cos part): accurate
// for small angles (where acos((tr - 1) / 2) loses half the digits) and near pi.
template <class T>
T geodesic_angle(const Mat3<T>& R1, const Mat3<T>& R2) {
    const Mat3<T> M = R1.transpose() * R2;
    const T s = T(0.5) * Vec3<T>(M(2, 1) - M(1, 2), M(0, 2) - M(2, 0), M(1, 0) - M(0, 1)).norm();  // sin t
    const T c = T(0.5) * (M.trace() - T(1));                                                        // cos t
    return std::atan2(s, c);
}

namespace detail {
// sin(x) / x with a Taylor branch near 0.
template <class T>
T sinc(T x) {
    if (std::fabs(x) < T(1e-4)) return T(1) - x * x / T(6);
    return std::sin(x) / x;
}
}  // namespace detail

// Spherical linear interpolation of unit quaternions [w, x, y, z] along the shorter arc; t in [0, 1].
// The arc angle phi = 2 atan2(|q1 - q0|, |q1 + q0|) is exact for nearly equal inputs, and the weights
// sin((1 - t) phi) / sin(phi) are evaluated as sinc ratios, so no branch to lerp is needed.
template <class T>
Quat<T> slerp(const Quat<T>& q0_in, Quat<T> q1, T t) {
    const T n0 = q0_in.norm(), n1 = q1.norm();
    if (!(n0 > T(0)) || !(n1 > T(0)) || !std::isfinite(n0) || !std::isfinite(n1))
        fail("slerp: quaternion has no direction (norms ", n0, " and ", n1, ")");
    const Quat<T> q0 = q0_in / n0;
    q1 /= n1;
    if (q0.dot(q1) < T(0)) q1 = -q1;  // shorter arc
    const T phi = T(2) * std::atan2((q1 - q0).norm(), (q1 + q0).norm());
    const T s = detail::sinc(phi);
    const T w0 = (T(1) - t) * detail::sinc((T(1) - t) * phi) / s;
    const T w1 = t * detail::sinc(t * phi) / s;
    Quat<T> q = w0 * q0 + w1 * q1;
    return q / q.norm();
}

// Slerp between two rotation matrices (through quaternions).
template <class T>
Mat3<T> slerp(const Mat3<T>& R0, const Mat3<T>& R1, T t) {
    return quaternion_to_matrix<T>(slerp<T>(matrix_to_quaternion<T>(R0), matrix_to_quaternion<T>(R1), t));
}

}  // namespace sparsepose::body
