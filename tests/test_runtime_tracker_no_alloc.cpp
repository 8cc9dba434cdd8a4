// runtime/tracker.hpp allocates nothing in its steady state (push + reading the pose). The counting harness
// (a replacement global operator new / delete and EIGEN_RUNTIME_NO_MALLOC) is tests/alloc_counter.hpp.
#include "alloc_counter.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/core/parallel.hpp>
#include <string>
#include <vector>

#include <sparsepose/runtime/tracker_batch.hpp>

#include "runtime_test_support.hpp"

using namespace sparsepose;
using namespace sparsepose::runtime;

// Tracker::push + reading the pose allocates nothing in its steady state: 300 pushes over a real recording
// (CMU 01_01, 30 fps and irregular times, several ticks per push and pushes with none), with rejected inputs
// (NaN, not tracked for longer than hold_seconds: held, then held relative to the head), in the openxr frame
// with the VR offset estimates and a user-height scale, at 1 and 2 threads. Expected: 0 (the contract); the
// counters themselves are checked in test_runtime_no_alloc.cpp's first case and here by a std::string.
TEST_CASE("tracker no-alloc: steady-state pushes allocate nothing") {
    const int saved = num_threads();
    const rt_test::Recording rec = rt_test::amass_recording(400);
    for (int threads : {1, 2}) {
        CAPTURE(threads);
        set_num_threads(threads);
        TrackerOptions o;
        o.frame = Frame::openxr;
        o.offsets = DeviceOffsets::vr_estimates();
        o.calibration.user_height = 1.8;
        o.calibration.floor_height = -1.5;
        Tracker tr(rt_test::source_dir() + "/data/models/tiny_tracker.safetensors", o);
        const FrameMap map(Frame::openxr);
        std::vector<DevicePose> dev(static_cast<size_t>(rec.n * 3));
        for (int64_t f = 0; f < rec.n; ++f)
            for (int k = 0; k < 3; ++k) {
                const DevicePose d = rec.device(f, k);
                const body::Vec3<double> p = map.position_from_internal(Eigen::Map<const body::Vec3<double>>(d.position));
                double q[4];
                matrix_to_xyzw(map.rotation_from_internal(Eigen::Map<const body::Mat3<double>>(d.matrix)), q);
                DevicePose& out = dev[static_cast<size_t>(f * 3 + k)];
                out = DevicePose::from_quaternion(p.data(), q);
                if (k > 0 && f >= 150 && f < 200) out.tracked = false;  // > hold_seconds: held, then relative
                if (k == 2 && f >= 220 && f < 225) out.position[0] = std::nan("");
            }
        auto push = [&](int64_t f, double t) -> const BodyPose& {
            return tr.push(t, dev[static_cast<size_t>(3 * f)], dev[static_cast<size_t>(3 * f + 1)], dev[static_cast<size_t>(3 * f + 2)]);
        };
        for (int64_t f = 0; f < 30; ++f) push(f, f / 30.0);  // warm-up
        AllocationWindow window;
        double checksum = 0;
        int64_t frames = 0;
        int statuses = 0;
        for (int64_t f = 30; f < rec.n; ++f) {
            // 30 fps, then from frame 250 on irregular: 0.6 .. 1.7 frame periods per push
            const double t = f < 250 ? f / 30.0 : 250 / 30.0 + (f - 250) * (0.6 + 1.1 * std::fabs(std::sin(0.7 * double(f)))) / 30.0;
            const BodyPose& p = push(f, t);
            checksum += p.global_positions[20][1] + p.local_quaternions[3][0];
            frames += p.model_frames_run;
            statuses |= 1 << static_cast<int>(p.inputs[1].status);
        }
        window.stop();
        CHECK(g_news.load() == 0);
        CAPTURE(std::string(g_eigen_first));
        CHECK(g_eigen_violations.load() == 0);
        CHECK(std::isfinite(checksum));
        CHECK(frames > 300);
        CHECK(statuses == ((1 << 0) | (1 << 1) | (1 << 2)));  // used, held and held_relative all ran
        // The counter works: a heap string inside the window is seen.
        g_news = 0;
        g_counting = true;
        std::string* s = new std::string(100, 'x');
        g_counting = false;
        CHECK(g_news.load() >= 1);
        delete s;
    }
    set_num_threads(saved);
}

// TrackerBatch::push + reading the poses allocates nothing in its steady state either: 4 streams over the
// same recording at different offsets, one pushed at 15 Hz (two ticks, two rounds per push), 1 and 2
// threads. Expected: 0.
TEST_CASE("tracker no-alloc: TrackerBatch steady-state pushes allocate nothing") {
    const int saved = num_threads();
    const rt_test::Recording rec = rt_test::amass_recording(200);
    for (int threads : {1, 2}) {
        CAPTURE(threads);
        set_num_threads(threads);
        const int64_t N = 4;
        TrackerBatch batch(rt_test::source_dir() + "/data/models/tiny_tracker.safetensors", N);
        double times[N];
        DevicePose heads[N], lefts[N], rights[N];
        auto push = [&](int64_t step) {
            for (int64_t s = 0; s < N; ++s) {
                const int64_t f = std::min<int64_t>(step + 10 * s, rec.n - 1);
                times[s] = s == 3 ? double(step / 2 * 2) / 30.0 : double(step) / 30.0;
                heads[s] = rec.device(f, 0);
                lefts[s] = rec.device(f, 1);
                rights[s] = rec.device(f, 2);
            }
            batch.push(times, heads, lefts, rights);
        };
        for (int64_t step = 0; step < 30; ++step) push(step);  // warm-up
        AllocationWindow window;
        double checksum = 0;
        for (int64_t step = 30; step < 150; ++step) {
            push(step);
            for (int64_t s = 0; s < N; ++s) checksum += batch.pose(s).global_positions[20][1];
        }
        window.stop();
        CHECK(g_news.load() == 0);
        CAPTURE(std::string(g_eigen_first));
        CHECK(g_eigen_violations.load() == 0);
        CHECK(std::isfinite(checksum));
        CHECK(batch.pose(3).frames_seen == batch.pose(0).frames_seen - 1);  // t = 148/30 vs 149/30: one tick fewer
    }
    set_num_threads(saved);
}
