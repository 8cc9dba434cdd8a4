// runtime::Tracker::calibrate (floor height, user height, controller rotation offsets from a few seconds in the
// calibration pose; runtime/calibration.hpp, docs/tracker.md).
// Where the expected numbers come from: values we hide ourselves. A synthetic OpenXR stream of a user of known
// height standing on a floor at a known height in the documented calibration pose, holding controllers with known
// rotation offsets, swaying with the pelvis trajectory (heading and horizontal position) of a real standing
// recording (data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz, bundled), plus independent tracking noise per
// device (up to 3 mm and 0.5 degrees); calibrate must recover them within
// 1 cm and 2 degrees. Then a real motion (CMU 01_01) with the same hidden offsets / height / floor tracked
// by the calibrated tracker equals the plain tracker on the unoffset motion within a stated tolerance.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/runtime/device_recording.hpp>

#include "runtime_test_support.hpp"

namespace test_runtime_calibrate {

using namespace sparsepose;
using namespace sparsepose::runtime;

inline body::Mat3<double> rot_y(double a) {
    body::Mat3<double> R;
    R << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
    return R;
}
inline double angle_deg(const body::Mat3<double>& A, const body::Mat3<double>& B) {
    const double c = std::clamp(((A.transpose() * B).trace() - 1) / 2, -1.0, 1.0);
    return std::acos(c) * 180.0 / M_PI;
}

struct Hidden {
    double user_height = 1.83, floor = -1.35;  // OpenXR LOCAL space: the floor below the start pose
    body::Mat3<double> R_offset[3];            // controllers' true rotation offsets (device -> wrist)
    DeviceOffsets offsets;                     // the offsets as the truth: vr translations, hidden rotations
    Hidden() {
        offsets = DeviceOffsets::vr_estimates();
        R_offset[0].setIdentity();
        R_offset[1] = body::axis_angle_to_matrix<double>(body::Vec3<double>(0.3, -0.5, 0.2));
        R_offset[2] = body::axis_angle_to_matrix<double>(body::Vec3<double>(-0.4, 0.6, 0.1));
        for (int k = 1; k < 3; ++k) matrix_to_xyzw(R_offset[k], offsets[k].rotation_xyzw);
    }
    double scale(const body::Skeleton& sk) const { return user_height / model_height(sk); }
};

// Joint poses (internal, floor at 0, the model's size) -> devices in `frame` with the hidden offsets, height, floor.
inline DevicePose hide(const RigidPose& joint, int k, const Hidden& h, const body::Skeleton& sk, const FrameMap& map) {
    RigidPose j = joint;
    j.p *= h.scale(sk);
    j.p.y() += h.floor;
    const DeviceOffset& o = h.offsets[k];
    const body::Mat3<double> Ro = xyzw_to_matrix(o.rotation_xyzw);
    const body::Mat3<double> Rd = j.R * Ro.transpose();
    const body::Vec3<double> pd = j.p - Rd * body::Vec3<double>(o.translation[0], o.translation[1], o.translation[2]);
    const body::Mat3<double> R = map.rotation_from_internal(Rd);
    return DevicePose::from_matrix(map.position_from_internal(pd).data(), R.data());
}

// `seconds` at 90 Hz of the calibration pose, swaying with the real standing recording's pelvis.
inline std::vector<DeviceSample> calibration_stream(const Hidden& h, const body::Skeleton& sk, Frame frame, double seconds,
                                                    double extra_walk_m_s = 0) {
    data::Motion m = data::load_amass(rt_test::source_dir() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz");
    const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
    data::to_y_up(m, J0);
    m = data::resample_interpolate(m, 90);
    const auto cal = calibration_pose_joints(sk);
    const FrameMap map(frame);
    Rng rng(17);
    std::vector<DeviceSample> out;
    for (int64_t f = 0; f < m.frames() && f / 90.0 <= seconds; ++f) {
        // heading: the root's forward axis projected on the floor; position: the root's horizontal position
        const body::Mat3<double> Rr = body::axis_angle_to_matrix<double>(body::Vec3<double>(m.pose(f)[0], m.pose(f)[1], m.pose(f)[2]));
        const double yaw = std::atan2(Rr(0, 2), Rr(2, 2));
        const body::Mat3<double> H = rot_y(yaw + 0.7);  // + an arbitrary room heading
        const body::Vec3<double> at(m.trans[3 * f] + extra_walk_m_s * f / 90.0, 0, m.trans[3 * f + 2]);
        DeviceSample s;
        s.t = 10.0 + f / 90.0;
        for (int k = 0; k < 3; ++k) {
            const int j = body::kTrackedJoints[k];
            RigidPose joint;
            joint.p = at + H * body::Vec3<double>(cal[3 * j], cal[3 * j + 1], cal[3 * j + 2]);
            joint.R = k == 0 ? H : body::Mat3<double>(H * calibration_wrist_rotation(k));
            // independent tracking noise per device: up to 3 mm and 0.5 degrees
            joint.p += 0.003 * body::Vec3<double>(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * 2.0;
            joint.R = joint.R * body::axis_angle_to_matrix<double>(
                                    body::Vec3<double>(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * (M_PI / 180.0));
            s.device[k] = hide(joint, k, h, sk, map);
        }
        out.push_back(s);
    }
    return out;
}

}  // namespace test_runtime_calibrate

TEST_CASE("calibrate: recovers hidden floor, user height and controller rotation offsets (every frame)") {
    namespace t = test_runtime_calibrate;
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(6);
    const body::Skeleton& sk = tm.bundle.skeleton;
    const t::Hidden h;
    for (Frame f : {Frame::openxr, Frame::unity, Frame::amass, Frame::internal}) {
        for (bool floor_known : {false, true}) {
            CAPTURE(frame_name(f));
            CAPTURE(floor_known);
            TrackerOptions o;
            o.frame = f;
            o.offsets = DeviceOffsets::vr_estimates();  // the configured offsets: the rotations are to be estimated
            Tracker tr(tm.bundle, o);
            CalibrationOptions co;
            co.floor_known = floor_known;
            co.floor_height = h.floor;
            const CalibrationResult r = tr.calibrate(t::calibration_stream(h, sk, f, 3.0), co);
            double rot_err = 0;
            for (int k = 1; k < 3; ++k) rot_err = std::max(rot_err, t::angle_deg(xyzw_to_matrix(r.offsets[k].rotation_xyzw), h.R_offset[k]));
            MESSAGE(std::string(frame_name(f)) << std::string(floor_known ? " floor known" : " floor estimated") << ": floor " << r.calibration.floor_height
                                  << " (true " << h.floor << "), height " << r.calibration.user_height << " (true " << h.user_height
                                  << "), controller rotation error " << rot_err << " deg, sway " << r.position_spread_m << " m / "
                                  << r.rotation_spread_deg << " deg");
            CHECK(std::fabs(r.calibration.floor_height - h.floor) < 0.01);
            CHECK(std::fabs(r.calibration.user_height - h.user_height) < 0.01);
            CHECK(rot_err < 2.0);
            CHECK(r.seconds >= 3.0 - 0.02);
            // Applied to the tracker.
            CHECK(tr.options().calibration.user_height == r.calibration.user_height);
            CHECK(tr.scale() == doctest::Approx(r.calibration.user_height / model_height(sk)));
            CHECK(tr.options().offsets.left.rotation_xyzw[3] == r.offsets.left.rotation_xyzw[3]);
        }
    }
}

TEST_CASE("calibrate: after calibration a motion with the hidden offsets tracks like the unoffset motion") {
    namespace t = test_runtime_calibrate;
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(6);
    const body::Skeleton& sk = tm.bundle.skeleton;
    const t::Hidden h;
    TrackerOptions o;
    o.frame = Frame::openxr;
    o.offsets = DeviceOffsets::vr_estimates();
    Tracker calibrated(tm.bundle, o);
    calibrated.calibrate(t::calibration_stream(h, sk, Frame::openxr, 3.0));
    Tracker plain(tm.bundle);
    const rt_test::Recording rec = rt_test::amass_recording(90);
    const FrameMap xr(Frame::openxr);
    const double s = h.scale(sk);
    double pos = 0, rot = 0;
    for (int64_t i = 0; i < rec.n; ++i) {
        DevicePose d[3];
        for (int k = 0; k < 3; ++k) {
            RigidPose j;
            j.p = Eigen::Map<const body::Vec3<double>>(rec.pos(i, body::kTrackedJoints[k]));
            j.R = Eigen::Map<const body::Mat3<double>>(rec.rot(i, body::kTrackedJoints[k]));
            d[k] = t::hide(j, k, h, sk, xr);
        }
        const BodyPose& a = calibrated.push(i / 30.0, d[0], d[1], d[2]);
        const BodyPose& b = plain.push(i / 30.0, rec.device(i, 0), rec.device(i, 1), rec.device(i, 2));
        for (int j = 0; j < 22; ++j) {
            body::Vec3<double> pa = xr.position_to_internal(Eigen::Map<const body::Vec3<double>>(a.global_positions[j]));
            pa.y() -= h.floor;
            pos = std::max(pos, (pa / s - Eigen::Map<const body::Vec3<double>>(b.global_positions[j])).norm());
            const body::Mat3<double> La = xr.rotation_to_internal(Eigen::Map<const body::Mat3<double>>(a.local_rotations[j]));
            rot = std::max(rot, (La - Eigen::Map<const body::Mat3<double>>(b.local_rotations[j])).cwiseAbs().maxCoeff());
        }
    }
    MESSAGE("calibrated vs unoffset: max joint diff " << pos * 1e3 << " mm (model size), local rotation " << rot);
    // Stated tolerance (docs/tracker.md): 5 mm and 0.01, from the calibration's residual errors.
    CHECK(pos < 5e-3);
    CHECK(rot < 1e-2);
}

TEST_CASE("calibrate: a moving user, a wrong pose, too short or untracked samples are errors that say so") {
    namespace t = test_runtime_calibrate;
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(6);
    const body::Skeleton& sk = tm.bundle.skeleton;
    const t::Hidden h;
    TrackerOptions o;
    o.frame = Frame::openxr;
    o.offsets = DeviceOffsets::vr_estimates();
    Tracker tr(tm.bundle, o);
    auto err = [&](const std::vector<DeviceSample>& s) {
        try {
            tr.calibrate(s);
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    // Walking at 0.5 m/s through the "calibration".
    CHECK(err(t::calibration_stream(h, sk, Frame::openxr, 3.0, 0.5)).find("calibrate: the user is moving: the headset moved") == 0);
    // A real walking motion as devices.
    MotionDeviceOptions mo;
    mo.frame = Frame::openxr;
    mo.offsets = DeviceOffsets::vr_estimates();
    const std::vector<DeviceSample> walk =
        motion_device_samples(load_motion_input(rt_test::source_dir() + "/data/amass_smplh/sup__walking_01_poses__d60eda83.npz"), sk, mo);
    CHECK(err(walk).find("calibrate: the user is moving") == 0);
    CHECK(err(t::calibration_stream(h, sk, Frame::openxr, 0.5)).find("span 0.5") != std::string::npos);
    std::vector<DeviceSample> lost = t::calibration_stream(h, sk, Frame::openxr, 2.0);
    lost[40].device[2].tracked = false;
    CHECK(err(lost).find("sample 40 (t = ") == 0 + std::string("calibrate: ").size());
    CHECK(err(lost).find("the right controller is not tracked") != std::string::npos);
    // Arms raised (the hands at the head's height): not the calibration pose.
    std::vector<DeviceSample> raised = t::calibration_stream(h, sk, Frame::openxr, 2.0);
    for (auto& s : raised)
        for (int k = 1; k < 3; ++k) s.device[k].position[1] = s.device[0].position[1];
    CHECK(err(raised).find("calibrate: not the calibration pose: the left controller wrist") == 0);
    // The calibration pose recorded in the amass frame (Z up) given to an openxr tracker (Y up): the head
    // looks tilted by the user's heading in the Z-up room (here about 40 degrees).
    CHECK(err(t::calibration_stream(h, sk, Frame::amass, 2.0)).find("calibrate: the head is tilted") == 0);
    // Nothing was applied by the failed calls.
    CHECK(tr.options().calibration.user_height == 0.0);
    CHECK(tr.scale() == 1.0);
}
