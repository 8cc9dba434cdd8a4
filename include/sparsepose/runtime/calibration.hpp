#pragma once
// Device-to-joint offsets and the user calibration (floor height, user height) of the tracker.
// All of it works in the internal frame (runtime/coordinates.hpp), after the caller's frame is mapped.
//
// Device-to-joint offsets. A headset reports the pose of the eyes' centre and a controller the pose of its
// grip, not the SMPL joints 15 (head), 20 and 21 (wrists) the model was trained on. One rigid offset per
// device, expressed in the device's local frame with body axes (x = the wearer's left, y = up,
// z = forward, for the device worn / held in its neutral orientation: the internal convention, which is
// what every frame's local axes become after the frame map):
//   R_joint = R_device R_offset
//   p_joint = p_device + R_device t_offset        (t_offset: where the joint is, seen from the device)
// Presets:
//   DeviceOffsets::none()           identity: the inputs already are the joints (AMASS / FK recordings)
//   DeviceOffsets::vr_estimates()   ESTIMATES, not measured on a device (calibrate for real hardware):
//     head   t = (0, -0.07, -0.09): the eyes' centre is about 0.09 m in front of and 0.07 m above the head
//            joint (adult head anthropometry: the SMPL head joint sits near the skull base); R = identity.
//     hands  t = (0, 0, -0.09): the wrist joint is about 0.08-0.10 m behind the grip centre, along the
//            controller's forward axis; R maps the controller held neutrally (pointing forward, thumb up,
//            palm facing inwards) to the SMPL wrist: left Ry(-90 deg) Rx(-90 deg), right
//            Ry(+90 deg) Rx(-90 deg) (the rest pose has the hands pointing sideways, palms down).
//
// Floor. floor_height is the up-coordinate of the user's floor in the caller's frame (e.g. about -1.6 m
// in OpenXR's LOCAL space, 0 in STAGE space); it is subtracted from every input's internal y (so the floor
// is y = 0 for the model) and added back to every output.
//
// User height. scale s = user_height / model_height (user_height = 0: s = 1), with
//   model_height = J15.y - min(J10.y, J11.y) + kFootJointToFloor + kHeadJointToTop
// of the rest skeleton standing (neutral SMPL-H at beta 0: 1.4963 + 0.03 + 0.17 = 1.696 m). The rest joints
// are scaled by s for forward kinematics, and the joint positions fed to the model are divided by s first, so
// a tall user looks like the mean body to the model; its output positions (FK of the scaled skeleton) are
// in the user's own size. Rotations are not scaled.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "../body/forward_kinematics.hpp"
#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"

namespace sparsepose::runtime {

// ESTIMATES (documented in docs/tracker.md): from the SMPL foot joints (10, 11) down to the sole, and from the
// head joint (15) up to the top of the head, for the neutral body.
inline constexpr double kFootJointToFloor = 0.03;
inline constexpr double kHeadJointToTop = 0.17;
// Eyes above the head joint (the head offset of vr_estimates).
inline constexpr double kEyesAboveHeadJoint = 0.07;
inline constexpr double kEyesInFrontOfHeadJoint = 0.09;
inline constexpr double kWristBehindGrip = 0.09;

// One device's rigid offset (see the header comment). rotation_xyzw: [x, y, z, w].
struct DeviceOffset {
    double translation[3] = {0, 0, 0};
    double rotation_xyzw[4] = {0, 0, 0, 1};
};

struct DeviceOffsets {
    DeviceOffset head, left, right;  // the order of every tracked-input array: head, left hand, right hand

    static DeviceOffsets none() { return DeviceOffsets{}; }
    static DeviceOffsets vr_estimates() {
        DeviceOffsets o;
        o.head.translation[1] = -kEyesAboveHeadJoint;
        o.head.translation[2] = -kEyesInFrontOfHeadJoint;
        o.left.translation[2] = -kWristBehindGrip;
        o.right.translation[2] = -kWristBehindGrip;
        // Ry(-90) Rx(-90) and Ry(90) Rx(-90) as quaternions [x, y, z, w]: products of
        // (0, sin(a/2), 0, cos(a/2)) and (sin(b/2), 0, 0, cos(b/2)).
        const double h = std::sqrt(0.5);
        const double ly[4] = {0, -h, 0, h}, ry[4] = {0, h, 0, h}, rx[4] = {-h, 0, 0, h};
        quaternion_product(ly, rx, o.left.rotation_xyzw);
        quaternion_product(ry, rx, o.right.rotation_xyzw);
        return o;
    }
    const DeviceOffset& operator[](int k) const { return k == 0 ? head : k == 1 ? left : right; }
    DeviceOffset& operator[](int k) { return k == 0 ? head : k == 1 ? left : right; }

    // a * b for [x, y, z, w] quaternions.
    static void quaternion_product(const double* a, const double* b, double* out) {
        const double ax = a[0], ay = a[1], az = a[2], aw = a[3], bx = b[0], by = b[1], bz = b[2], bw = b[3];
        out[0] = aw * bx + ax * bw + ay * bz - az * by;
        out[1] = aw * by - ax * bz + ay * bw + az * bx;
        out[2] = aw * bz + ax * by - ay * bx + az * bw;
        out[3] = aw * bw - ax * bx - ay * by - az * bz;
    }
};

// The presets by name: "none" or "vr" (`sparsepose track / devices --offsets`).
inline DeviceOffsets parse_device_offsets(const std::string& name) {
    if (name == "none") return DeviceOffsets::none();
    if (name == "vr") return DeviceOffsets::vr_estimates();
    fail("offsets: unknown preset '", name, "' (expected none or vr)");
}

// A joint (or device) pose in the internal frame.
struct RigidPose {
    body::Vec3<double> p = body::Vec3<double>::Zero();
    body::Mat3<double> R = body::Mat3<double>::Identity();
};

// Device pose -> joint pose with an offset (both internal frame).
inline RigidPose apply_device_offset(const RigidPose& device, const DeviceOffset& o) {
    RigidPose j;
    const body::Vec3<double> t(o.translation[0], o.translation[1], o.translation[2]);
    j.p = device.p + device.R * t;
    j.R = device.R * body::quaternion_to_matrix<double>(body::quaternion_from_xyzw<double>(o.rotation_xyzw));
    return j;
}

// Standing height of a skeleton's rest pose (the model_height of the header comment).
inline double model_height(const body::Skeleton& s) {
    const double foot = std::min(s.joint(body::kLeftFoot, 1), s.joint(body::kRightFoot, 1));
    return s.joint(body::kHead, 1) - foot + kFootJointToFloor + kHeadJointToTop;
}

struct Calibration {
    double floor_height = 0.0;  // up-coordinate of the floor in the caller's frame
    double user_height = 0.0;   // meters; 0 = the model's own body (scale 1)

    // s = user_height / model_height (1 when user_height is 0). Errors on a non-finite or implausible height.
    double scale(const body::Skeleton& s) const {
        if (!std::isfinite(floor_height)) fail("calibration: floor_height is not finite (", floor_height, ")");
        if (user_height == 0.0) return 1.0;
        if (!std::isfinite(user_height) || user_height < 0.5 || user_height > 2.6)
            fail("calibration: user_height ", user_height, " m is outside the plausible range [0.5, 2.6] (0 = model body)");
        return user_height / model_height(s);
    }
};

// Helpers for a calibration pose (standing upright, looking ahead), from the headset's up-coordinate (the
// eyes' centre) in the caller's frame:
//   user height from the headset and a known floor;  floor from the headset and a known user height.
inline double user_height_from_standing(double headset_up, double floor_height) {
    return headset_up - floor_height - kEyesAboveHeadJoint + kHeadJointToTop;
}
inline double floor_from_standing(double headset_up, double user_height) {
    return headset_up - (user_height - kHeadJointToTop + kEyesAboveHeadJoint);
}

// ---- The calibration pose (Tracker::calibrate, docs/tracker.md) ----
// Standing upright, looking straight ahead, arms hanging straight down at the sides, palms facing the thighs,
// each controller held in the fist as in use. As a body pose: the rest pose (every local rotation identity)
// with the shoulders (joints 16, 17) turned 90 degrees about the body's forward axis, so the left arm points
// down instead of to the left: left Rz(-90 deg), right Rz(+90 deg). The wrists' world rotations are then
// Rz(-90) and Rz(+90) in the body's heading frame.
inline constexpr int kLeftShoulder = 16, kRightShoulder = 17;

inline body::Mat3<double> rot_z_deg(double deg) {
    const double a = deg * 3.14159265358979323846 / 180.0;
    body::Mat3<double> R;
    R << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
    return R;
}

// Wrist world rotation in the calibration pose (heading frame), k = 1 left, 2 right.
inline body::Mat3<double> calibration_wrist_rotation(int k) { return rot_z_deg(k == 1 ? -90.0 : 90.0); }

// Joint positions [22 * 3] of skeleton `s` (unscaled) in the calibration pose, heading +Z, with the floor at
// y = 0 (the feet kFootJointToFloor above it).
inline std::array<double, 3 * body::kNumJoints> calibration_pose_joints(const body::Skeleton& s) {
    double local[9 * body::kNumJoints], joints[3 * body::kNumJoints];
    for (int j = 0; j < body::kNumJoints; ++j) Eigen::Map<body::Mat3<double>>(local + 9 * j).setIdentity();
    Eigen::Map<body::Mat3<double>>(local + 9 * kLeftShoulder) = rot_z_deg(-90.0);
    Eigen::Map<body::Mat3<double>>(local + 9 * kRightShoulder) = rot_z_deg(90.0);
    const std::array<double, 3 * body::kNumJoints> rest = s.rest_joints();
    body::forward_kinematics_frame<double>(local, nullptr, rest.data(), nullptr, joints);
    const double floor = std::min(s.joint(body::kLeftFoot, 1), s.joint(body::kRightFoot, 1)) - kFootJointToFloor;
    std::array<double, 3 * body::kNumJoints> out{};
    for (int j = 0; j < body::kNumJoints; ++j)
        for (int a = 0; a < 3; ++a) out[static_cast<size_t>(3 * j + a)] = joints[3 * j + a] - (a == 1 ? floor : 0.0);
    return out;
}

// What Tracker::calibrate estimates and how strict it is about the user standing still.
struct CalibrationOptions {
    bool floor_known = false;       // true: floor_height is the floor (e.g. OpenXR STAGE space): only the height is
                                    // estimated (from the head). false: floor and height both (head and wrists).
    double floor_height = 0.0;      // the floor's up-coordinate in the caller's frame, when floor_known
    double min_seconds = 1.0;       // the samples must span at least this long
    double max_position_spread_m = 0.04;     // any device farther than this from its mean position: the user moved
    double max_rotation_spread_deg = 8.0;    // any device rotated more than this from its mean rotation: moved
};

// The estimate (already applied to the tracker by Tracker::calibrate).
struct CalibrationResult {
    Calibration calibration;  // floor_height (caller's up-coordinate) and user_height (m)
    DeviceOffsets offsets;    // head: as configured; hands: configured translation, estimated rotation
    double seconds = 0;       // the span of the samples used
    double position_spread_m = 0, rotation_spread_deg = 0;  // the largest over the three devices
};

// Rest joints scaled by s: [22 * 3].
inline std::array<double, 3 * body::kNumJoints> scaled_rest_joints(const body::Skeleton& s, double scale) {
    std::array<double, 3 * body::kNumJoints> r = s.rest_joints();
    for (double& v : r) v *= scale;
    return r;
}

}  // namespace sparsepose::runtime
