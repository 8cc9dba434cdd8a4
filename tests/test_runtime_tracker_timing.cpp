// runtime::Tracker push timing (item 4 of the tracker issue) and the warnings about implausible input.
// Where the expected numbers come from:
//  - jittered 72 / 90 / 120 Hz push clocks against a regular 30 fps stream of the SAME continuous motion: a real
//    recording (CMU 01_01, bundled, 120 fps) sampled at any time t by data/resample.hpp's interpolation (slerp /
//    lerp between its frames) and FK; the regular stream pushes exactly the 30 fps ticks, so every difference is
//    the tracker's interpolation between pushes (bounded below; measured values printed);
//  - jump limits, the low-rate warning and the head warnings: hand-made streams with known speeds / poses.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/resample.hpp>
#include <sparsepose/data/y_up.hpp>
#include <sparsepose/runtime/device_recording.hpp>

#include "runtime_test_support.hpp"

namespace test_runtime_tracker_timing {

using namespace sparsepose;
using namespace sparsepose::runtime;

// CMU 01_01 in the internal frame at its own 120 fps, sampled at any time.
struct ContinuousMotion {
    data::Motion m;
    body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    ContinuousMotion() {
        m = data::load_amass(rt_test::source_dir() + "/data/amass_smplh/skel__CMU_01_01.npz", "CMU_01_01");
        const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
        data::to_y_up(m, J0);
    }
    // The three joints at time t (internal frame), as device poses.
    void at(double t, DevicePose out[3]) const {
        double pose[data::kPoseWidth], trans[3], G[22 * 9], P[22 * 3];
        data::interpolate_frame(m, t * m.fps, pose, trans);
        body::forward_kinematics_axis_angle<double>(pose, data::kPoseWidth, trans, 1, sk.data(), G, P);
        for (int k = 0; k < 3; ++k) {
            const int j = body::kTrackedJoints[k];
            out[k] = DevicePose::from_matrix(P + 3 * j, G + 9 * j);
        }
    }
};

struct Ticks {
    std::vector<BodyPose> poses;
};
inline Ticks run_clock(const rt_test::TinyModel& tm, const ContinuousMotion& cm, const std::vector<double>& times) {
    Tracker tr(tm.bundle);
    Ticks out;
    tr.set_tick_callback([&](const BodyPose& p) { out.poses.push_back(p); });
    DevicePose d[3];
    for (double t : times) {
        cm.at(t, d);
        tr.push(t, d[0], d[1], d[2]);
    }
    return out;
}

inline double max_diff(const double* a, const double* b, int n) {
    double m = 0;
    for (int i = 0; i < n; ++i) m = std::max(m, std::fabs(a[i] - b[i]));
    return m;
}

}  // namespace test_runtime_tracker_timing

TEST_CASE("Tracker timing: jittered 72 / 90 / 120 Hz push clocks give the 30 fps output of a regular stream") {
    namespace t = test_runtime_tracker_timing;
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(8);
    const t::ContinuousMotion cm;
    const double seconds = 6.0;
    std::vector<double> regular;
    for (int k = 0; k * (1.0 / 30.0) <= seconds; ++k) regular.push_back(k / 30.0);
    const t::Ticks want = t::run_clock(tm, cm, regular);
    REQUIRE(want.poses.size() == regular.size());
    for (double rate : {72.0, 90.0, 120.0}) {
        CAPTURE(rate);
        // Each push at i / rate plus a uniform jitter of +-30 % of the interval (display compositors' clocks);
        // the first push at exactly 0 so both clocks share t0.
        Rng rng(static_cast<uint64_t>(rate));
        std::vector<double> times{0.0};
        for (int i = 1; i / rate <= seconds + 0.05; ++i) times.push_back((i + 0.6 * (rng.uniform() - 0.5)) / rate);
        const t::Ticks got = t::run_clock(tm, cm, times);
        REQUIRE(got.poses.size() >= want.poses.size());
        double pos = 0, rot = 0, dt = 0;
        for (size_t k = 0; k < want.poses.size(); ++k) {
            const BodyPose& a = got.poses[k];
            const BodyPose& b = want.poses[k];
            dt = std::max(dt, std::fabs(a.time - b.time));
            for (int j = 0; j < 22; ++j) {
                pos = std::max(pos, t::max_diff(a.global_positions[j], b.global_positions[j], 3));
                rot = std::max(rot, t::max_diff(a.local_rotations[j], b.local_rotations[j], 9));
            }
            CHECK(a.warnings == 0u);
        }
        MESSAGE(rate << " Hz jittered: " << want.poses.size() << " ticks, max joint position diff " << pos * 1e3
                     << " mm, local rotation " << rot << ", tick time " << dt << " s");
        CHECK(dt < 1e-9);
        // Stated tolerance (docs/tracker.md): 5 mm and 0.01 (rotation matrix entries) for human motion; the
        // difference is the linear / slerp interpolation error over one push interval (<= 1/55 s here).
        CHECK(pos < 5e-3);
        CHECK(rot < 1e-2);
    }
}

TEST_CASE("Tracker timing: the jump limit scales with the time since the last good sample") {
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(6);
    auto device = [](double x) {
        const double p[3] = {x, 1.6, 0}, q[4] = {0, 0, 0, 1};
        return DevicePose::from_quaternion(p, q);
    };
    const DevicePose hand = device(0.3);
    // 120 Hz: 0.3 m in one push (36 m/s) is a jump; the old per-push 0.5 m limit let it through.
    {
        Tracker tr(tm.bundle);
        for (int i = 0; i < 10; ++i) tr.push(i / 120.0, device(0), hand, hand);
        CHECK(tr.push(10 / 120.0, device(0.3), hand, hand).inputs[0].reasons == kReasonJump);
        // 5 m/s (0.042 m per push) is motion.
        Tracker tr2(tm.bundle);
        for (int i = 0; i < 20; ++i) CHECK(tr2.push(i / 120.0, device(5.0 * i / 120.0), hand, hand).inputs[0].reasons == 0u);
    }
    // 10 Hz: 1 m in 0.1 s (10 m/s, a fast hand) is motion; a fixed 0.5 m per push would reject it.
    {
        Tracker tr(tm.bundle);
        for (int i = 0; i < 5; ++i) tr.push(i / 10.0, device(0), hand, hand);
        CHECK(tr.push(0.5, device(1.0), hand, hand).inputs[0].reasons == 0u);
        CHECK(tr.push(0.6, device(3.0), hand, hand).inputs[0].reasons == kReasonJump);  // 20 m/s
    }
    // While a device is held, the allowed distance grows with the time since its last good sample.
    {
        Tracker tr(tm.bundle);
        tr.push(0.0, device(0), hand, hand);
        DevicePose lost = device(0);
        lost.tracked = false;
        for (int i = 1; i <= 9; ++i) tr.push(i / 30.0, lost, hand, hand);
        CHECK(tr.push(10 / 30.0, device(4.0), hand, hand).inputs[0].reasons == 0u);  // 4 m after 1/3 s: 12 m/s
    }
}

TEST_CASE("Tracker warnings: a push rate below 10 Hz, the head below the floor, the head tilted for seconds, a jumping head") {
    namespace t = test_runtime_tracker_timing;
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const rt_test::TinyModel tm(6);
    const t::ContinuousMotion cm;
    DevicePose d[3];
    SUBCASE("push rate") {
        for (double rate : {8.0, 12.0}) {
            Tracker tr(tm.bundle);
            uint32_t seen = 0;
            for (int i = 0; i < 20; ++i) {
                cm.at(i / rate, d);
                seen |= tr.push(i / rate, d[0], d[1], d[2]).warnings;
            }
            CHECK(((seen & kWarningLowPushRate) != 0) == (rate < 10));
        }
        CHECK(tracker_warning_text(kWarningLowPushRate).find("below 10 Hz") != std::string::npos);
    }
    SUBCASE("the real recording in its own frame: no warning") {
        Tracker tr(tm.bundle);
        uint32_t seen = 0;
        for (int i = 0; i < 300; ++i) {
            cm.at(i / 30.0, d);
            seen |= tr.push(i / 30.0, d[0], d[1], d[2]).warnings;
        }
        CHECK(seen == 0u);
    }
    SUBCASE("a floor 1.8 m too high: the head is below it") {
        TrackerOptions o;
        o.calibration.floor_height = 1.8;
        Tracker tr(tm.bundle, o);
        WarningTally tally;
        for (int i = 0; i < 30; ++i) {
            cm.at(i / 30.0, d);
            tally.add(tr.push(i / 30.0, d[0], d[1], d[2]).warnings, i / 30.0);
        }
        CHECK(tally.count[1] > 0);
        CHECK(tally.first_time[1] == doctest::Approx(0.2667).epsilon(0.01));  // 0.25 s after the first push, next tick
        CHECK(tracker_warning_report(tally, "x.csv: ").find("x.csv: warning: the head has been below the floor") == 0);
    }
    SUBCASE("an amass-frame stream read as openxr: the head lies on its side") {
        // The device stream of a standing recording in the amass frame (Z up), pushed to an openxr tracker (Y up).
        const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
        const std::vector<DeviceSample> s =
            motion_device_samples(load_motion_input(rt_test::source_dir() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz"), sk);
        TrackerOptions o, a;
        o.frame = Frame::openxr;
        a.frame = Frame::amass;
        Tracker tr(tm.bundle, o), right(tm.bundle, a);
        WarningTally bad, good;
        for (const DeviceSample& x : s) {
            bad.add(tr.push(x.t, x.device[0], x.device[1], x.device[2]).warnings, x.t);
            good.add(right.push(x.t, x.device[0], x.device[1], x.device[2]).warnings, x.t);
        }
        CHECK(s.back().t > 2.5);
        CHECK(bad.count[2] > 0);
        CHECK(bad.first_time[2] > 2.0);
        CHECK_FALSE(good.any());
        CHECK(tracker_warning_text(kWarningHeadTilted).find("frame") != std::string::npos);
    }
    SUBCASE("a headset that teleports: most samples rejected as jumps") {
        // The motion moved 1 m further along x every tick from t = 0.5 s (30 m/s, beyond the default jump limit of
        // 0.5 m per 1/30 s): the head is rejected, re-acquired after hold_seconds, rejected again. A single
        // teleport of 0.2 s (5 m away, then back) is a glitch and does not warn.
        for (const bool glitch : {false, true}) {
            CAPTURE(glitch);
            Tracker tr(tm.bundle);
            WarningTally tally;
            for (int i = 0; i < 90; ++i) {
                const double time = i / 30.0;
                cm.at(time, d);
                const double shift = glitch ? (time >= 1.0 && time < 1.2 ? 5.0 : 0.0) : (i >= 15 ? i - 15.0 : 0.0);
                for (int k = 0; k < 3; ++k) d[k].position[0] += shift;
                tally.add(tr.push(time, d[0], d[1], d[2]).warnings, time);
            }
            CHECK((tally.count[3] > 0) == !glitch);
            if (!glitch) CHECK(tally.first_time[3] >= 1.0);  // the verdict of the first whole second
        }
        CHECK(tracker_warning_text(kWarningHeadJumps).find("meters") != std::string::npos);
    }
}
