#pragma once
// Coordinate frames of the callers of the tracker, and the maps into and out of the internal frame.
//
//   frame     handedness  up   forward (where a person with identity orientation looks)  right
//   internal  right       +Y   +Z   (the SMPL rest pose faces +Z; +X is the body's left)    -X
//   amass     right       +Z   +X   (internal = M amass, M: (x, y, z) -> (y, z, x))          -Y
//   openxr    right       +Y   -Z                                                           +X
//   unity     left        +Y   +Z                                                           +X
//
// Every frame is tied to the internal one by a fixed orthogonal 3x3 matrix C (p_internal = C p_caller):
//   internal  I
//   amass     M = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]          rotation (data/y_up.hpp's kZupToYup)
//   openxr    diag(-1, 1, -1)                                rotation by 180 degrees about Y
//   unity     diag(-1, 1, 1)                                 reflection (det -1): handedness flip
// Rotations map by conjugation, R_internal = C R_caller C^T, for rotations and reflections alike (for a
// reflection C^T = C, so R' = C R C: the angle is not just negated, the axis is mirrored too). The same
// C changes the device's local axes, so a device whose local frame follows its frame's convention
// (OpenXR views look along local -Z, Unity cameras along local +Z) and a body joint (which looks along
// local +Z internally) line up: identity orientation = looking forward in every frame.
// Inverse: p_caller = C^T p_internal, R_caller = C^T R_internal C.
//
// Quaternions here are [x, y, z, w] (OpenXR's XrQuaternionf, Unity's Quaternion, scipy), unlike
// body/rotations.hpp's Quat [w, x, y, z]. Matrices are row-major 3x3, v_world = R v_local.
#include <cmath>
#include <string>

#include "../body/rotations.hpp"
#include "../core/error.hpp"

namespace sparsepose::runtime {

enum class Frame { internal = 0, amass = 1, openxr = 2, unity = 3 };

inline const char* frame_name(Frame f) {
    switch (f) {
        case Frame::internal: return "internal";
        case Frame::amass: return "amass";
        case Frame::openxr: return "openxr";
        case Frame::unity: return "unity";
    }
    return "?";
}

inline Frame parse_frame(const std::string& s) {
    if (s == "internal") return Frame::internal;
    if (s == "amass") return Frame::amass;
    if (s == "openxr") return Frame::openxr;
    if (s == "unity") return Frame::unity;
    fail("frame: unknown coordinate frame '", s, "' (expected openxr, unity, amass or internal)");
}

// C of the table above (p_internal = C p_caller), row-major.
inline body::Mat3<double> frame_to_internal_matrix(Frame f) {
    body::Mat3<double> C;
    switch (f) {
        case Frame::internal: C.setIdentity(); break;
        case Frame::amass: C << 0, 1, 0, 0, 0, 1, 1, 0, 0; break;
        case Frame::openxr: C << -1, 0, 0, 0, 1, 0, 0, 0, -1; break;
        case Frame::unity: C << -1, 0, 0, 0, 1, 0, 0, 0, 1; break;
        default: fail("frame_to_internal_matrix: invalid frame value ", static_cast<int>(f));
    }
    return C;
}

// A caller-frame <-> internal-frame map (holds C).
class FrameMap {
public:
    explicit FrameMap(Frame f = Frame::internal) : frame_(f), C_(frame_to_internal_matrix(f)) {}
    Frame frame() const { return frame_; }
    const body::Mat3<double>& matrix() const { return C_; }

    // Positions (or any vector): p_internal = C p.
    body::Vec3<double> position_to_internal(const body::Vec3<double>& p) const { return C_ * p; }
    body::Vec3<double> position_from_internal(const body::Vec3<double>& p) const { return C_.transpose() * p; }
    void position_to_internal(const double* p, double* out) const {
        Eigen::Map<body::Vec3<double>> o(out);
        o = C_ * Eigen::Map<const body::Vec3<double>>(p);
    }
    void position_from_internal(const double* p, double* out) const {
        Eigen::Map<body::Vec3<double>> o(out);
        o = C_.transpose() * Eigen::Map<const body::Vec3<double>>(p);
    }
    // Rotation matrices: R_internal = C R C^T.
    body::Mat3<double> rotation_to_internal(const body::Mat3<double>& R) const { return C_ * R * C_.transpose(); }
    body::Mat3<double> rotation_from_internal(const body::Mat3<double>& R) const { return C_.transpose() * R * C_; }
    // Quaternions [x, y, z, w] (unit; normalized here, a zero quaternion is an error).
    void quaternion_to_internal(const double* xyzw, double* out_xyzw) const { map_quaternion(xyzw, out_xyzw, true); }
    void quaternion_from_internal(const double* xyzw, double* out_xyzw) const { map_quaternion(xyzw, out_xyzw, false); }

private:
    void map_quaternion(const double* xyzw, double* out, bool to_internal) const {
        const body::Mat3<double> R = body::quaternion_to_matrix<double>(body::quaternion_from_xyzw<double>(xyzw));
        const body::Mat3<double> R2 = to_internal ? rotation_to_internal(R) : rotation_from_internal(R);
        const body::Quat<double> q = body::matrix_to_quaternion<double>(R2);  // [w, x, y, z], w >= 0
        out[0] = q[1];
        out[1] = q[2];
        out[2] = q[3];
        out[3] = q[0];
    }
    Frame frame_;
    body::Mat3<double> C_;
};

// [x, y, z, w] <-> row-major matrix helpers (normalizing; a zero / non-finite quaternion is an error).
inline body::Mat3<double> xyzw_to_matrix(const double* xyzw) {
    return body::quaternion_to_matrix<double>(body::quaternion_from_xyzw<double>(xyzw));
}
inline void matrix_to_xyzw(const body::Mat3<double>& R, double* xyzw) {
    const body::Quat<double> q = body::matrix_to_quaternion<double>(R);
    xyzw[0] = q[1];
    xyzw[1] = q[2];
    xyzw[2] = q[3];
    xyzw[3] = q[0];
}

}  // namespace sparsepose::runtime
