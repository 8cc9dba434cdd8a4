// runtime/coordinates.hpp, runtime/calibration.hpp, runtime/tracker.hpp.
// Where expected numbers come from:
//  - frame maps: hand-derived forward / left vectors of known head orientations in each frame (a head turned
//    90 degrees to its left looks along the body's left axis); round trips; the reflection property
//    (Unity: det C = -1 and the mapped matrix is still a proper rotation);
//  - calibration: the neutral rest joints (smpl_tables.hpp) and the documented estimates, by hand;
//  - tracker vs offline: eval::SequenceModelPredictor (the offline `sparsepose eval` path) over the sparse
//    signals of a real AMASS recording (CMU 01_01), random-weights tiny model: equal within 1e-5;
//  - tracking loss, resampling, frames, calibration: against runs of the same tracker on clean / exact /
//    internal-frame inputs (identities the design promises, docs/tracker.md).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <sparsepose/eval/evaluate.hpp>
#include <sparsepose/runtime/tracker_batch.hpp>

#include "runtime_test_support.hpp"
#include "test_util.hpp"

namespace test_runtime_tracker {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::runtime;
using rt_test::Recording;
using rt_test::TinyModel;

namespace {

body::Mat3<double> rot_y(double deg) {
    const double a = deg * M_PI / 180.0;
    body::Mat3<double> R;
    R << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
    return R;
}
body::Mat3<double> rot_z(double deg) {
    const double a = deg * M_PI / 180.0;
    body::Mat3<double> R;
    R << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
    return R;
}
// The shipped model's error bound on the test-split files below: eval's MPJPE of the demo's model on the
// whole test split is 11-14 cm (docs/tracker.md); twice that is still a body, a broken model is far above it.
inline constexpr double kShippedMpjpeCm = 25.0;

double max_diff(const double* a, const double* b, int n) {
    double m = 0;
    for (int i = 0; i < n; ++i) m = std::max(m, std::fabs(a[i] - b[i]));
    return m;
}
bool is_rotation(const double* R, double tol = 1e-9) {
    const Eigen::Map<const body::Mat3<double>> M(R);
    return (M.transpose() * M - body::Mat3<double>::Identity()).cwiseAbs().maxCoeff() < tol && std::fabs(M.determinant() - 1) < tol;
}

// A device pose in `frame` from a joint pose in the internal frame (the inverse of what the tracker does).
DevicePose to_frame(const DevicePose& internal, const FrameMap& map, bool as_quaternion) {
    const Eigen::Map<const body::Mat3<double>> R(internal.matrix);
    const body::Vec3<double> p = map.position_from_internal(Eigen::Map<const body::Vec3<double>>(internal.position));
    const body::Mat3<double> Rc = map.rotation_from_internal(R);
    if (as_quaternion) {
        double q[4];
        matrix_to_xyzw(Rc, q);
        return DevicePose::from_quaternion(p.data(), q, internal.tracked);
    }
    return DevicePose::from_matrix(p.data(), Rc.data(), internal.tracked);
}

// Runs a tracker over frames [0, n) of a recording at exactly 30 fps; returns the poses.
std::vector<BodyPose> run(Tracker& tr, const Recording& rec, int64_t n) {
    std::vector<BodyPose> out;
    for (int64_t t = 0; t < n; ++t) out.push_back(tr.push(static_cast<double>(t) / 30.0, rec.device(t, 0), rec.device(t, 1), rec.device(t, 2)));
    return out;
}

}  // namespace

TEST_CASE("coordinates: forward, left and up of every frame map to the internal axes") {
    // Internal: +Z forward, +X left, +Y up (the SMPL rest pose faces +Z with +X its left).
    struct Case {
        Frame f;
        body::Vec3<double> forward, left, up;
    };
    const Case cases[] = {
        {Frame::internal, {0, 0, 1}, {1, 0, 0}, {0, 1, 0}},
        {Frame::amass, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}},
        {Frame::openxr, {0, 0, -1}, {-1, 0, 0}, {0, 1, 0}},
        {Frame::unity, {0, 0, 1}, {-1, 0, 0}, {0, 1, 0}},
    };
    for (const Case& c : cases) {
        CAPTURE(frame_name(c.f));
        const FrameMap m(c.f);
        CHECK((m.position_to_internal(c.forward) - body::Vec3<double>(0, 0, 1)).norm() < 1e-15);
        CHECK((m.position_to_internal(c.left) - body::Vec3<double>(1, 0, 0)).norm() < 1e-15);
        CHECK((m.position_to_internal(c.up) - body::Vec3<double>(0, 1, 0)).norm() < 1e-15);
        CHECK(parse_frame(frame_name(c.f)) == c.f);
    }
    CHECK(FrameMap(Frame::unity).matrix().determinant() == doctest::Approx(-1.0));
    CHECK(FrameMap(Frame::openxr).matrix().determinant() == doctest::Approx(1.0));
    CHECK_THROWS_WITH_AS(parse_frame("opengl"), doctest::Contains("unknown coordinate frame 'opengl'"), Error);
}

TEST_CASE("coordinates: a head looking forward / to its left looks the same way internally") {
    // The head joint looks along its local +Z internally; a device looks along its frame's forward axis.
    const body::Vec3<double> ez(0, 0, 1);
    // OpenXR: identity = looking down -Z = forward. Turning left = +90 degrees about +Y (right-handed):
    // -Z -> -X, the user's left in OpenXR.
    const FrameMap xr(Frame::openxr);
    CHECK((xr.rotation_to_internal(body::Mat3<double>::Identity()) * ez - ez).norm() < 1e-15);
    CHECK((xr.rotation_to_internal(rot_y(90)) * ez - body::Vec3<double>(1, 0, 0)).norm() < 1e-12);  // internal left
    // Unity (left-handed): identity looks along +Z = forward. Unity's rotation "90 degrees about Y" turns
    // +Z to +X, the user's right in Unity; its matrix is the same numbers as rot_y(90).
    const FrameMap un(Frame::unity);
    CHECK((un.rotation_to_internal(body::Mat3<double>::Identity()) * ez - ez).norm() < 1e-15);
    const body::Mat3<double> Ru = un.rotation_to_internal(rot_y(90));
    CHECK((Ru * ez - body::Vec3<double>(-1, 0, 0)).norm() < 1e-12);  // internal right
    CHECK(is_rotation(Ru.data()));                                     // R' = F R F is proper
    // AMASS (Z up, X forward, Y left): turning left is +90 degrees about +Z.
    const FrameMap am(Frame::amass);
    CHECK((am.rotation_to_internal(rot_z(90)) * ez - body::Vec3<double>(1, 0, 0)).norm() < 1e-12);
    // The same turn given as a quaternion [x, y, z, w].
    const double q90y[4] = {0, std::sin(M_PI / 4), 0, std::cos(M_PI / 4)};
    double qi[4];
    xr.quaternion_to_internal(q90y, qi);
    CHECK((xyzw_to_matrix(qi) * ez - body::Vec3<double>(1, 0, 0)).norm() < 1e-12);
    un.quaternion_to_internal(q90y, qi);
    CHECK((xyzw_to_matrix(qi) * ez - body::Vec3<double>(-1, 0, 0)).norm() < 1e-12);
}

TEST_CASE("coordinates: round trips of positions, matrices and quaternions") {
    Rng rng(3);
    for (Frame f : {Frame::internal, Frame::amass, Frame::openxr, Frame::unity}) {
        CAPTURE(frame_name(f));
        const FrameMap m(f);
        for (int i = 0; i < 20; ++i) {
            const body::Vec3<double> p(rng.normal(), rng.normal(), rng.normal());
            CHECK((m.position_from_internal(m.position_to_internal(p)) - p).norm() < 1e-14);
            const body::Vec3<double> aa(rng.normal(), rng.normal(), rng.normal());
            const body::Mat3<double> R = body::axis_angle_to_matrix<double>(aa);
            const body::Mat3<double> Ri = m.rotation_to_internal(R);
            CHECK(is_rotation(Ri.data()));
            CHECK((m.rotation_from_internal(Ri) - R).cwiseAbs().maxCoeff() < 1e-14);
            // Conjugation keeps the action on vectors: R v in the caller's frame = R' (C v) internally.
            CHECK((Ri * m.position_to_internal(p) - m.position_to_internal(R * p)).norm() < 1e-13);
            double q[4], qi[4], qb[4];
            matrix_to_xyzw(R, q);
            m.quaternion_to_internal(q, qi);
            CHECK((xyzw_to_matrix(qi) - Ri).cwiseAbs().maxCoeff() < 1e-13);
            m.quaternion_from_internal(qi, qb);
            // q and -q are the same rotation; matrix_to_xyzw returns w >= 0 both times.
            CHECK(max_diff(q, qb, 4) < 1e-13);
        }
    }
}

TEST_CASE("calibration: offsets, model height, scale and floor helpers") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    // J15.y - J11.y (the lower foot joint) from smpl_tables.hpp: 0.35257241 + 1.14368963, plus the estimates.
    CHECK(model_height(sk) == doctest::Approx(0.35257241 + 1.14368963 + kFootJointToFloor + kHeadJointToTop).epsilon(1e-12));
    Calibration c;
    CHECK(c.scale(sk) == 1.0);
    c.user_height = 1.5 * model_height(sk);
    CHECK(c.scale(sk) == doctest::Approx(1.5));
    c.user_height = 3.5;
    CHECK_THROWS_WITH_AS(c.scale(sk), doctest::Contains("user_height 3.5 m is outside"), Error);
    c.user_height = 0;
    c.floor_height = NAN;
    CHECK_THROWS_WITH_AS(c.scale(sk), doctest::Contains("floor_height is not finite"), Error);
    // Floor <-> height helpers are inverses.
    CHECK(floor_from_standing(0.3, user_height_from_standing(0.3, -1.4)) == doctest::Approx(-1.4));
    // Head offset: the joint sits behind and below the eyes.
    const DeviceOffsets o = DeviceOffsets::vr_estimates();
    RigidPose eyes;
    eyes.p = body::Vec3<double>(0, 1.6, 0);
    const RigidPose head = apply_device_offset(eyes, o.head);
    CHECK((head.p - body::Vec3<double>(0, 1.6 - 0.07, -0.09)).norm() < 1e-15);
    // Hands: a controller held neutrally (identity: pointing forward, +Y up). The left wrist's hand axis is
    // its local +X in the rest pose (the right's -X), the palm normal -Y, the thumb +Z: afterwards the hand
    // points forward, the thumb up, the left palm faces right (-X), the right palm left (+X).
    const RigidPose l = apply_device_offset(RigidPose{}, o.left), r = apply_device_offset(RigidPose{}, o.right);
    CHECK((l.R * body::Vec3<double>(1, 0, 0) - body::Vec3<double>(0, 0, 1)).norm() < 1e-12);
    CHECK((l.R * body::Vec3<double>(0, 0, 1) - body::Vec3<double>(0, 1, 0)).norm() < 1e-12);
    CHECK((l.R * body::Vec3<double>(0, -1, 0) - body::Vec3<double>(-1, 0, 0)).norm() < 1e-12);
    CHECK((r.R * body::Vec3<double>(-1, 0, 0) - body::Vec3<double>(0, 0, 1)).norm() < 1e-12);
    CHECK((r.R * body::Vec3<double>(0, 0, 1) - body::Vec3<double>(0, 1, 0)).norm() < 1e-12);
    CHECK((r.R * body::Vec3<double>(0, -1, 0) - body::Vec3<double>(1, 0, 0)).norm() < 1e-12);
    CHECK((l.p - body::Vec3<double>(0, 0, -0.09)).norm() < 1e-15);
}

TEST_CASE("Tracker: over a real AMASS recording at 30 fps it equals eval's SequenceModelPredictor") {
    for (bool embedding : {true, false}) {
        CAPTURE(embedding);
        TinyModel m(8, embedding);
        const Recording rec = rt_test::amass_recording(40);
        eval::SequenceModelPredictor<float> pred(*m.seq, m.enc.get(), m.cfg.window, 16);
        const Tensor<double> ref = eval::rot6d_to_rotations(pred.predict_6d(rec.sparse()).data(), rec.n);
        Tracker tr(m.bundle);
        const std::vector<BodyPose> poses = run(tr, rec, rec.n);
        double worst = 0;
        for (int64_t t = 0; t < rec.n; ++t) {
            const BodyPose& p = poses[static_cast<size_t>(t)];
            REQUIRE(p.valid);
            CHECK(p.model_frames_run == 1);
            CHECK(p.frames_seen == t + 1);
            CHECK(p.cold_start == (t + 1 < 8));
            for (int j = 0; j < 22; ++j) worst = std::max(worst, max_diff(p.local_rotations[j], ref.data() + (t * 22 + j) * 9, 9));
            // Head alignment: joint 15 sits at the tracked head.
            CHECK(max_diff(p.global_positions[15], rec.pos(t, 15), 3) < 1e-12);
            for (int k = 0; k < 3; ++k) CHECK(p.inputs[k].status == InputStatus::used);
        }
        CHECK(worst < 1e-5);
        MESSAGE("max |R_tracker - R_eval| = " << worst);
        // reset() starts over: the same run again is bit-identical (deterministic).
        tr.reset();
        const std::vector<BodyPose> again = run(tr, rec, rec.n);
        for (int64_t t = 0; t < rec.n; ++t)
            for (int j = 0; j < 22; ++j) CHECK(max_diff(again[t].local_rotations[j], poses[t].local_rotations[j], 9) == 0.0);
    }
}

TEST_CASE("TrackerBatch: N streams in one step equal N single Trackers fed the same pushes") {
    // Expected values: each stream's own runtime::Tracker (the single-stream path, itself checked against
    // eval above), fed the same pushes. The streams differ on purpose: another part of the recording, a
    // stream that starts late (no head yet), one pushed at 60 Hz (1 tick every other push) and one at
    // 15 Hz (2 ticks per push: two rounds), a stream paused by repeated times, a lost hand, and a reset.
    TinyModel m(8);
    const int64_t N = 4, n = 80;
    const Recording rec = rt_test::amass_recording(n + 20);
    TrackerBatch batch(m.bundle, N);
    CHECK(batch.streams() == N);
    std::vector<std::unique_ptr<Tracker>> single;
    for (int64_t s = 0; s < N; ++s) single.emplace_back(new Tracker(m.bundle));
    double worst = 0;
    int64_t ticks_seen[4] = {0, 0, 0, 0};
    int most_per_push[4] = {0, 0, 0, 0};
    for (int64_t step = 0; step < n; ++step) {
        double times[4];
        DevicePose heads[4], lefts[4], rights[4];
        for (int64_t s = 0; s < N; ++s) {
            int64_t f = std::min<int64_t>(step, n - 1);  // frame of the recording this stream shows
            double t = step / 60.0;                      // the server ticks at 60 Hz
            if (s == 0) f = step / 2;                    // 30 Hz motion, pushed at 60 Hz (a tick every other push)
            if (s == 1) f = std::min<int64_t>(step / 2 + 20, n + 19);  // another part of the motion
            if (s == 3) {                                // 15 Hz pushes: repeated times in between, 2 ticks each
                t = (step / 4) * 4 / 60.0;
                f = step / 2;
            }
            times[s] = t;
            heads[s] = rec.device(f, 0);
            lefts[s] = rec.device(f, 1);
            rights[s] = rec.device(f, 2);
            if (s == 2 && step < 10) heads[s].tracked = false;  // starts late: no pose until the head is seen
            if (s == 2 && step >= 30 && step < 40) lefts[s].tracked = false;  // a lost hand, held
        }
        if (step == 50) {  // a reset of one stream only
            batch.stream(1).reset();
            single[1]->reset();
        }
        batch.push(times, heads, lefts, rights);
        for (int64_t s = 0; s < N; ++s) {
            const BodyPose& want = single[static_cast<size_t>(s)]->push(times[s], heads[s], lefts[s], rights[s]);
            const BodyPose& got = batch.pose(s);
            CAPTURE(s);
            CAPTURE(step);
            REQUIRE(got.valid == want.valid);
            CHECK(got.time_rejected == want.time_rejected);
            CHECK(got.model_frames_run == want.model_frames_run);
            CHECK(got.frames_seen == want.frames_seen);
            for (int k = 0; k < 3; ++k) CHECK(got.inputs[k].status == want.inputs[k].status);
            ticks_seen[s] += got.model_frames_run;
            most_per_push[s] = std::max(most_per_push[s], got.model_frames_run);
            if (!want.valid) continue;
            for (int j = 0; j < 22; ++j) {
                worst = std::max(worst, max_diff(got.local_rotations[j], want.local_rotations[j], 9));
                worst = std::max(worst, max_diff(got.global_positions[j], want.global_positions[j], 3));
            }
        }
    }
    MESSAGE("TrackerBatch vs single trackers: max |diff| " << worst);
    CHECK(worst < 1e-6);
    CHECK(ticks_seen[0] == 40);             // t = 0 .. 79/60 s at 30 fps
    CHECK(ticks_seen[3] == 39);             // t = 0 .. 76/60 s: the 15 Hz pushes ran two ticks each (two rounds)
    CHECK(most_per_push[3] == 2);
    CHECK(most_per_push[0] == 1);
    CHECK(ticks_seen[2] < ticks_seen[0]);   // the late stream ran fewer
    // A stream of a batch is pushed through the batch only; bad stream indices and null arrays are errors.
    CHECK_THROWS_WITH_AS(batch.stream(0).push(0.0, rec.device(0, 0), rec.device(0, 1), rec.device(0, 2)),
                         doctest::Contains("push through TrackerBatch::push"), Error);
    CHECK_THROWS_WITH_AS(batch.pose(4), doctest::Contains("stream 4 is not in 0 .. 3"), Error);
    CHECK_THROWS_WITH_AS(batch.push(nullptr, nullptr, nullptr, nullptr), doctest::Contains("null times"), Error);
}

TEST_CASE("Tracker: cold start returns finite, valid rotations from the first frame on") {
    TinyModel m(8);
    const Recording rec = rt_test::amass_recording(3);
    Tracker tr(m.bundle);
    CHECK_FALSE(tr.pose().valid);
    const BodyPose& p = tr.push(0.0, rec.device(0, 0), rec.device(0, 1), rec.device(0, 2));
    REQUIRE(p.valid);
    CHECK(p.cold_start);
    CHECK(p.frames_seen == 1);
    for (int j = 0; j < 22; ++j) {
        CHECK(is_rotation(p.local_rotations[j], 1e-9));
        CHECK(is_rotation(p.global_rotations[j], 1e-9));
        for (double v : p.global_positions[j]) CHECK(std::isfinite(v));
        const double n = std::sqrt(p.local_quaternions[j][0] * p.local_quaternions[j][0] + p.local_quaternions[j][1] * p.local_quaternions[j][1] +
                                   p.local_quaternions[j][2] * p.local_quaternions[j][2] + p.local_quaternions[j][3] * p.local_quaternions[j][3]);
        CHECK(n == doctest::Approx(1.0));
        CHECK((xyzw_to_matrix(p.local_quaternions[j]) - Eigen::Map<const body::Mat3<double>>(p.local_rotations[j])).cwiseAbs().maxCoeff() < 1e-12);
    }
    // Global = parent global * local, root translation = pelvis.
    for (int j = 1; j < 22; ++j) {
        const body::Mat3<double> G = Eigen::Map<const body::Mat3<double>>(p.global_rotations[body::joint_parent(j)]) *
                                     Eigen::Map<const body::Mat3<double>>(p.local_rotations[j]);
        CHECK((G - Eigen::Map<const body::Mat3<double>>(p.global_rotations[j])).cwiseAbs().maxCoeff() < 1e-12);
    }
    CHECK(max_diff(p.root_translation, p.global_positions[0], 3) == 0.0);
}

TEST_CASE("Tracker: tracking loss and bad input are held and do not corrupt later frames") {
    TinyModel m(6);
    const int64_t n = 70;
    const Recording rec = rt_test::amass_recording(n);
    TrackerOptions o;
    o.limits.hold_seconds = 0.51;  // 15.3 frames: no tie with the frame grid
    Tracker clean(m.bundle), noisy(m.bundle, o);
    const std::vector<BodyPose> ref = run(clean, rec, n);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    int64_t last_bad = 0;
    for (int64_t t = 0; t < n; ++t) {
        DevicePose d[3] = {rec.device(t, 0), rec.device(t, 1), rec.device(t, 2)};
        InputStatus expect[3] = {InputStatus::used, InputStatus::used, InputStatus::used};
        uint32_t reason[3] = {0, 0, 0};
        if (t >= 20 && t < 26) { d[1].position[1] = nan; expect[1] = InputStatus::held; reason[1] = kReasonNonFinite; }
        if (t == 22) { d[2].matrix[4] = std::numeric_limits<double>::infinity(); expect[2] = InputStatus::held; reason[2] = kReasonNonFinite; }
        if (t == 27) { d[2].position[0] += 3.0; expect[2] = InputStatus::held; reason[2] = kReasonJump; }
        if (t == 28) { for (double& v : d[2].matrix) v *= 1.5; expect[2] = InputStatus::held; reason[2] = kReasonBadRotation; }
        if (t == 29) { d[0].tracked = false; expect[0] = InputStatus::held; reason[0] = kReasonNotTracked; }
        if (t >= 30 && t < 50) { d[1].tracked = false; reason[1] = kReasonNotTracked;
            // held in the world for hold_seconds (15.3 frames after the last good sample at t = 29), then with the head
            expect[1] = t - 29 > 15 ? InputStatus::held_relative : InputStatus::held; }
        if (expect[0] != InputStatus::used || expect[1] != InputStatus::used || expect[2] != InputStatus::used) last_bad = t;
        const BodyPose& p = noisy.push(static_cast<double>(t) / 30.0, d[0], d[1], d[2]);
        REQUIRE(p.valid);
        for (int k = 0; k < 3; ++k) {
            CAPTURE(t);
            CAPTURE(k);
            CHECK(p.inputs[k].status == expect[k]);
            CHECK(p.inputs[k].reasons == reason[k]);
        }
        for (int j = 0; j < 22; ++j) {
            CHECK(is_rotation(p.local_rotations[j], 1e-9));
            for (double v : p.global_positions[j]) CHECK(std::isfinite(v));
        }
        // After both windows (encoder 6 + sequence 6 frames) past the last bad frame: equal to the clean run.
        if (t > last_bad + 12)
            for (int j = 0; j < 22; ++j) CHECK(max_diff(p.local_rotations[j], ref[t].local_rotations[j], 9) < 1e-12);
    }
    CHECK(last_bad == 49);
}

TEST_CASE("Tracker: the head is needed first; hands never seen start at the rest pose relative to the head") {
    TinyModel m(6);
    const Recording rec = rt_test::amass_recording(4);
    Tracker tr(m.bundle);
    DevicePose h = rec.device(0, 0);
    h.tracked = false;
    const BodyPose& p0 = tr.push(0.0, h, rec.device(0, 1), rec.device(0, 2));
    CHECK_FALSE(p0.valid);
    CHECK(p0.inputs[0].status == InputStatus::missing);
    CHECK(p0.model_frames_run == 0);
    DevicePose l = rec.device(1, 1);
    l.quaternion[3] = 2.0;  // a non-unit quaternion: rejected
    l.rotation = RotationInput::quaternion;
    const BodyPose& p1 = tr.push(1.0 / 30, rec.device(1, 0), l, rec.device(1, 2));
    CHECK(p1.valid);
    CHECK(p1.inputs[1].status == InputStatus::default_pose);
    CHECK(p1.inputs[1].reasons == kReasonBadRotation);
    CHECK(p1.model_frames_run == 1);
    CHECK(p1.frames_seen == 1);
}

TEST_CASE("Tracker: timestamps: early, repeated, backwards, NaN, gaps and irregular rates") {
    TinyModel m(6);
    const Recording rec = rt_test::amass_recording(4);
    Tracker tr(m.bundle);
    auto push = [&](double t, int f) -> const BodyPose& { return tr.push(t, rec.device(f, 0), rec.device(f, 1), rec.device(f, 2)); };
    CHECK(push(1.0, 0).model_frames_run == 1);
    CHECK(push(1.01, 1).model_frames_run == 0);  // before the next tick at 1 + 1/30
    CHECK(push(1.01, 1).time_rejected);           // repeated
    CHECK(push(0.5, 1).time_rejected);            // backwards
    CHECK(push(std::numeric_limits<double>::quiet_NaN(), 1).time_rejected);
    // Beyond kDeviceMaxTime (1e10 s) a double no longer resolves the ticks: rejected, not an endless push.
    CHECK(push(1e300, 1).time_rejected);
    CHECK(push(2e10, 1).time_rejected);
    CHECK(push(-1e11, 1).time_rejected);
    const BodyPose& p = push(1.0 + 3.0 / 30 + 1e-3, 2);  // ticks 1 + 1/30, 2/30, 3/30
    CHECK(p.model_frames_run == 3);
    CHECK(p.time == doctest::Approx(1.1));
    CHECK_FALSE(p.time_rejected);
    const BodyPose& g = push(5.0, 3);  // a 3.9 s gap: the clock restarts, one frame
    CHECK(g.gap_restart);
    CHECK(g.model_frames_run == 1);
    CHECK(g.time == 5.0);
    CHECK(g.frames_seen == 5);
}

TEST_CASE("Tracker: irregular pushes of a smooth motion equal 30 fps pushes of the exact samples") {
    // Devices move with constant velocity and constant angular velocity about a fixed axis, so linear
    // interpolation and slerp between any two samples give the exact pose at the tick.
    TinyModel m(6);
    auto device = [](double t, int k) {
        const body::Vec3<double> p0(0.2 * k - 0.2, 1.5 - 0.3 * (k > 0), 0.1 * k), v(0.3, -0.1 * k, 0.2);
        const body::Vec3<double> axis = body::Vec3<double>(0.3, 1.0, 0.2 * k).normalized();
        const body::Mat3<double> R = body::axis_angle_to_matrix<double>(body::Vec3<double>(axis * (0.2 * k + 1.5 * t)));
        const body::Vec3<double> p = p0 + v * t;
        return DevicePose::from_matrix(p.data(), R.data());
    };
    Tracker exact(m.bundle), irregular(m.bundle);
    std::vector<BodyPose> ref;
    for (int i = 0; i < 40; ++i) {
        const double t = i / 30.0;
        ref.push_back(exact.push(t, device(t, 0), device(t, 1), device(t, 2)));
    }
    // Pushes at uneven times: 0, then steps of 0.013 .. 0.06 s.
    Rng rng(9);
    double t = 0;
    int64_t ticks = 0;
    while (t < 39.0 / 30.0) {
        const BodyPose& p = irregular.push(t, device(t, 0), device(t, 1), device(t, 2));
        ticks += p.model_frames_run;
        if (p.model_frames_run > 0) {
            const int64_t k = p.frames_seen - 1;
            CHECK(p.time == doctest::Approx(k / 30.0));
            for (int j = 0; j < 22; ++j) CHECK(max_diff(p.local_rotations[j], ref[k].local_rotations[j], 9) < 2e-5);
            CHECK(max_diff(p.global_positions[15], ref[k].global_positions[15], 3) < 1e-9);
        }
        t += 0.013 + 0.047 * rng.uniform();
    }
    CHECK(ticks == irregular.pose().frames_seen);
}

TEST_CASE("Tracker: every caller frame gives the same body as the internal frame") {
    TinyModel m(6);
    const Recording rec = rt_test::amass_recording(12);
    Tracker ref(m.bundle);
    const std::vector<BodyPose> want = run(ref, rec, rec.n);
    for (Frame f : {Frame::amass, Frame::openxr, Frame::unity}) {
        for (bool quat : {false, true}) {
            CAPTURE(frame_name(f));
            CAPTURE(quat);
            TrackerOptions o;
            o.frame = f;
            Tracker tr(m.bundle, o);
            const FrameMap map(f);
            for (int64_t t = 0; t < rec.n; ++t) {
                const BodyPose& p = tr.push(t / 30.0, to_frame(rec.device(t, 0), map, quat), to_frame(rec.device(t, 1), map, quat),
                                            to_frame(rec.device(t, 2), map, quat));
                for (int j = 0; j < 22; ++j) {
                    const body::Vec3<double> pi = map.position_to_internal(Eigen::Map<const body::Vec3<double>>(p.global_positions[j]));
                    CHECK(max_diff(pi.data(), want[t].global_positions[j], 3) < 1e-5);
                    const body::Mat3<double> Gi = map.rotation_to_internal(Eigen::Map<const body::Mat3<double>>(p.global_rotations[j]));
                    const body::Mat3<double> Li = map.rotation_to_internal(Eigen::Map<const body::Mat3<double>>(p.local_rotations[j]));
                    CHECK(max_diff(Gi.data(), want[t].global_rotations[j], 9) < 1e-5);
                    CHECK(max_diff(Li.data(), want[t].local_rotations[j], 9) < 1e-5);
                }
            }
        }
    }
}

TEST_CASE("Tracker: floor, user height and device offsets") {
    TinyModel m(6);
    const Recording rec = rt_test::amass_recording(10);
    Tracker ref(m.bundle);
    const std::vector<BodyPose> want = run(ref, rec, rec.n);
    SUBCASE("floor: inputs raised by 1.2 m with floor_height 1.2 give the same body, raised") {
        TrackerOptions o;
        o.calibration.floor_height = 1.2;
        Tracker tr(m.bundle, o);
        for (int64_t t = 0; t < rec.n; ++t) {
            DevicePose d[3] = {rec.device(t, 0), rec.device(t, 1), rec.device(t, 2)};
            for (auto& x : d) x.position[1] += 1.2;
            const BodyPose& p = tr.push(t / 30.0, d[0], d[1], d[2]);
            for (int j = 0; j < 22; ++j) {
                CHECK(max_diff(p.local_rotations[j], want[t].local_rotations[j], 9) < 1e-6);
                const double up[3] = {want[t].global_positions[j][0], want[t].global_positions[j][1] + 1.2, want[t].global_positions[j][2]};
                CHECK(max_diff(p.global_positions[j], up, 3) < 1e-6);
            }
        }
    }
    SUBCASE("user height: a body 1.5 times the model's size gives the same rotations and 1.5 times the positions") {
        TrackerOptions o;
        o.calibration.user_height = 1.5 * model_height(m.bundle.skeleton);
        Tracker tr(m.bundle, o);
        CHECK(tr.scale() == doctest::Approx(1.5));
        CHECK(tr.rest_joints()[3 * 15 + 1] == doctest::Approx(1.5 * m.bundle.skeleton.joint(15, 1)));
        for (int64_t t = 0; t < rec.n; ++t) {
            DevicePose d[3] = {rec.device(t, 0), rec.device(t, 1), rec.device(t, 2)};
            for (auto& x : d)
                for (double& v : x.position) v *= 1.5;
            const BodyPose& p = tr.push(t / 30.0, d[0], d[1], d[2]);
            for (int j = 0; j < 22; ++j) {
                CHECK(max_diff(p.local_rotations[j], want[t].local_rotations[j], 9) < 1e-5);
                const double big[3] = {1.5 * want[t].global_positions[j][0], 1.5 * want[t].global_positions[j][1],
                                       1.5 * want[t].global_positions[j][2]};
                CHECK(max_diff(p.global_positions[j], big, 3) < 1e-5);
            }
        }
    }
    SUBCASE("offsets: device poses made from the joints with vr_estimates give the joints' body") {
        TrackerOptions o;
        o.offsets = DeviceOffsets::vr_estimates();
        Tracker tr(m.bundle, o);
        for (int64_t t = 0; t < rec.n; ++t) {
            DevicePose d[3];
            for (int k = 0; k < 3; ++k) {
                // joint = device * offset  =>  R_dev = R_joint R_off^T, p_dev = p_joint - R_dev t_off
                const DevicePose jp = rec.device(t, k);
                const Eigen::Map<const body::Mat3<double>> Rj(jp.matrix);
                const DeviceOffset& off = o.offsets[k];
                const body::Mat3<double> Rd = Rj * xyzw_to_matrix(off.rotation_xyzw).transpose();
                const body::Vec3<double> pd = Eigen::Map<const body::Vec3<double>>(jp.position) -
                                              Rd * body::Vec3<double>(off.translation[0], off.translation[1], off.translation[2]);
                d[k] = DevicePose::from_matrix(pd.data(), Rd.data());
            }
            const BodyPose& p = tr.push(t / 30.0, d[0], d[1], d[2]);
            for (int j = 0; j < 22; ++j) CHECK(max_diff(p.local_rotations[j], want[t].local_rotations[j], 9) < 1e-5);
        }
    }
}

TEST_CASE("Tracker: bad options are errors naming the field") {
    TinyModel m(6);
    TrackerOptions o;
    o.limits.max_jump_m = 0;
    CHECK_THROWS_WITH_AS(Tracker(m.bundle, o), doctest::Contains("limits.max_jump_m must be positive"), Error);
    o = TrackerOptions{};
    o.limits.hold_seconds = NAN;
    CHECK_THROWS_WITH_AS(Tracker(m.bundle, o), doctest::Contains("limits.hold_seconds"), Error);
    o.limits.hold_seconds = 0.5;
    o.limits.max_gap_seconds = 1e9;  // a push could then run 3e10 model frames
    CHECK_THROWS_WITH_AS(Tracker(m.bundle, o), doctest::Contains("limits.max_gap_seconds must be at most 10 s"), Error);
    o = TrackerOptions{};
    o.offsets.left.rotation_xyzw[3] = 3;
    CHECK_THROWS_WITH_AS(Tracker(m.bundle, o), doctest::Contains("offsets[1].rotation_xyzw is not a unit quaternion"), Error);
    o = TrackerOptions{};
    o.calibration.user_height = 0.2;
    CHECK_THROWS_WITH_AS(Tracker(m.bundle, o), doctest::Contains("user_height 0.2 m"), Error);
    CHECK_THROWS_AS(Tracker("no_such_model.safetensors"), Error);
}

TEST_CASE("data/models/demo_tracker.safetensors: the shipped trained model tracks test-split recordings plausibly") {
    // Expected values: the recordings' own FK truth (the bundled AMASS files, neutral body, as eval), the
    // tracker fed the joints' poses at 30 fps in the internal frame. "Plausible": every frame valid and
    // finite, the mean joint position error (MPJPE, cm) within kShippedMpjpeCm, and well below the
    // random-weights tiny model's on the same input. Two test-split files of data/splits/default.json.
    const std::string path = rt_test::source_dir() + "/data/models/demo_tracker.safetensors";
    const ModelBundle b = load_model_bundle(path);
    CHECK(b.metadata.count("source_commit") == 1);
    CHECK(b.metadata.at("licence").find("AMASS") != std::string::npos);
    CHECK(b.metadata.at("produced_by").find("make_demo_tracker.sh") != std::string::npos);
    CHECK(b.sequence_window() == 60);
    for (const char* file : {"data/amass_smplh/sup__dance_sync_poses__9666f22b.npz",
                             "data/amass_smplh/sup__walking_01_poses__d60eda83.npz"}) {
        CAPTURE(file);
        const Recording rec = rt_test::amass_recording(600, 0, file);
        auto mpjpe_cm = [&](Tracker& tr) {
            double sum = 0;
            for (int64_t f = 0; f < rec.n; ++f) {
                const BodyPose& p = tr.push(double(f) / 30.0, rec.device(f, 0), rec.device(f, 1), rec.device(f, 2));
                REQUIRE(p.valid);
                for (int j = 0; j < 22; ++j) {
                    double d2 = 0;
                    for (int a = 0; a < 3; ++a) {
                        REQUIRE(std::isfinite(p.global_positions[j][a]));
                        d2 += (p.global_positions[j][a] - rec.pos(f, j)[a]) * (p.global_positions[j][a] - rec.pos(f, j)[a]);
                    }
                    sum += std::sqrt(d2);
                }
            }
            return 100.0 * sum / double(rec.n * 22);
        };
        Tracker shipped(b);
        Tracker random(rt_test::source_dir() + "/data/models/tiny_tracker.safetensors");
        const double e = mpjpe_cm(shipped), r = mpjpe_cm(random);
        MESSAGE(std::string(file) << ": " << rec.n << " frames, MPJPE " << e << " cm (random tiny model: " << r << " cm)");
        CHECK(e < kShippedMpjpeCm);
        CHECK(e < 0.6 * r);
    }
}

TEST_CASE("data/models/tiny_tracker.safetensors is the tiny random-init model of runtime_test_support.hpp") {
    // The C example and the C API test load this file. Regenerate after a format change with
    //   SPARSEPOSE_WRITE_TINY_MODEL=1 build/tests/test_runtime_tracker -tc='data/models*'
    const std::string path = rt_test::source_dir() + "/data/models/tiny_tracker.safetensors";
    TinyModel m(rt_test::kTinyModelWindow);
    if (std::getenv("SPARSEPOSE_WRITE_TINY_MODEL"))
        write_model_bundle(path, *m.seq, m.cfg, m.enc.get(), &m.cfg, {{"note", "random-init tiny model for tests and examples"}});
    const ModelBundle b = load_model_bundle(path);
    CHECK(b.sequence_window() == rt_test::kTinyModelWindow);
    REQUIRE(b.sparse);
    double worst = 0;
    for (size_t i = 0; i < m.seq->store().entries().size(); ++i) {
        const Tensor<float>& a = m.seq->store().entries()[i].value;
        const Tensor<float>& c = b.seq->store().entries()[i].value;
        REQUIRE(a.numel() == c.numel());
        for (int64_t k = 0; k < a.numel(); ++k) worst = std::max(worst, static_cast<double>(std::fabs(a[k] - c[k])));
    }
    for (size_t i = 0; i < m.enc->store().entries().size(); ++i) {
        const Tensor<float>& a = m.enc->store().entries()[i].value;
        const Tensor<float>& c = b.sparse->store().entries()[i].value;
        REQUIRE(a.numel() == c.numel());
        for (int64_t k = 0; k < a.numel(); ++k) worst = std::max(worst, static_cast<double>(std::fabs(a[k] - c[k])));
    }
    CHECK(worst < 1e-6);  // the same random init (up to libm rounding on another machine)
}
}  // namespace test_runtime_tracker
