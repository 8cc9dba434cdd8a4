// The C API (runtime/sparsepose_c.h) against the C++ Tracker it wraps: the same pushes give the same
// arrays (bit for bit); every error path returns a status and a message, no exception escapes; the struct
// layouts match docs/c_api.md (offsets and sizes the C# declarations rely on).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include <cstddef>
#include <cstring>
#include <string>
#include <sparsepose/runtime/sparsepose_c.h>
#include <sparsepose/version.hpp>

#include "runtime_test_support.hpp"
#include "test_util.hpp"

namespace test_runtime_c_api {
using namespace sparsepose_test;

using namespace sparsepose;

namespace {
double max_abs_diff(const double* a, const double* b, size_t n) {
    double m = 0;
    for (size_t i = 0; i < n; ++i) m = std::max(m, std::abs(a[i] - b[i]));
    return m;
}
std::string tiny_model() { return rt_test::source_dir() + "/data/models/tiny_tracker.safetensors"; }

sp_device_pose c_pose(const runtime::DevicePose& d) {
    sp_device_pose p{};
    std::memcpy(p.position, d.position, sizeof p.position);
    runtime::matrix_to_xyzw(Eigen::Map<const body::Mat3<double>>(d.matrix), p.rotation_xyzw);
    p.tracked = d.tracked ? 1 : 0;
    return p;
}
}  // namespace

TEST_CASE("C API: struct layouts of docs/c_api.md") {
    CHECK(sizeof(sp_device_pose) == 64);
    CHECK(offsetof(sp_device_pose, rotation_xyzw) == 24);
    CHECK(offsetof(sp_device_pose, tracked) == 56);
    CHECK(sizeof(sp_tracker_options) == 64);
    CHECK(offsetof(sp_tracker_options, floor_height) == 16);
    CHECK(offsetof(sp_tracker_options, max_gap_seconds) == 56);
    CHECK(sizeof(sp_pose_info) == 56);
    CHECK(offsetof(sp_pose_info, valid) == 16);
    CHECK(offsetof(sp_pose_info, input_status) == 32);
    CHECK(offsetof(sp_pose_info, input_reasons) == 44);
    CHECK(std::string(sp_version()) == version_string());
}

TEST_CASE("C API: the same pushes give the C++ tracker's pose") {
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    o.frame = SP_FRAME_OPENXR;
    sp_tracker* t = sp_tracker_create(tiny_model().c_str(), &o);
    REQUIRE_MESSAGE(t != nullptr, sp_last_error());
    runtime::TrackerOptions to;
    to.frame = runtime::Frame::openxr;
    runtime::Tracker ref(tiny_model(), to);
    const rt_test::Recording rec = rt_test::amass_recording(12);
    double lq[22 * 4], lm[22 * 9], gp[22 * 3], gq[22 * 4], root[3];
    sp_pose_info info;
    CHECK(sp_tracker_get_pose(t, lq, lm, gp, gq, root, &info) == SP_NO_POSE);
    CHECK(info.valid == 0);
    CHECK(std::string(sp_last_error()).find("no pose yet") != std::string::npos);
    for (int64_t f = 0; f < rec.n; ++f) {
        sp_device_pose d[3];
        runtime::DevicePose dq[3];
        for (int k = 0; k < 3; ++k) {
            d[k] = c_pose(rec.device(f, k));
            dq[k] = runtime::DevicePose::from_quaternion(d[k].position, d[k].rotation_xyzw);
        }
        if (f == 5) d[1].tracked = dq[1].tracked = false;
        REQUIRE(sp_tracker_push(t, f / 30.0, &d[0], &d[1], &d[2]) == SP_OK);
        const runtime::BodyPose& p = ref.push(f / 30.0, dq[0], dq[1], dq[2]);
        REQUIRE(sp_tracker_get_pose(t, lq, lm, gp, gq, root, &info) == SP_OK);
        // The shared library is built for any x86-64 CPU (no -march=native; GEMM picks its ISA at run time),
        // this test with -march=native: element-wise kernels round differently, so equal within 1e-5.
        CHECK(max_abs_diff(lq, &p.local_quaternions[0][0], sizeof lq / sizeof(double)) <= 1e-5);
        CHECK(max_abs_diff(lm, &p.local_rotations[0][0], sizeof lm / sizeof(double)) <= 1e-5);
        CHECK(max_abs_diff(gp, &p.global_positions[0][0], sizeof gp / sizeof(double)) <= 1e-5);
        CHECK(max_abs_diff(gq, &p.global_quaternions[0][0], sizeof gq / sizeof(double)) <= 1e-5);
        CHECK(max_abs_diff(root, p.root_translation, 3) <= 1e-5);
        CHECK(info.valid == 1);
        CHECK(info.frames_seen == f + 1);
        CHECK(info.cold_start == (f + 1 < rt_test::kTinyModelWindow ? 1 : 0));
        CHECK(info.input_status[1] == (f == 5 ? SP_INPUT_HELD : SP_INPUT_USED));
        CHECK(info.input_reasons[1] == (f == 5 ? SP_REASON_NOT_TRACKED : 0u));
    }
    // Repeated time: not an error, flagged.
    sp_device_pose d0 = c_pose(rec.device(0, 0));
    CHECK(sp_tracker_push(t, 0.0, &d0, &d0, &d0) == SP_OK);
    CHECK(sp_tracker_get_pose(t, nullptr, nullptr, nullptr, nullptr, nullptr, &info) == SP_OK);
    CHECK(info.time_rejected == 1);
    // A time no double resolves ticks at (beyond 1e10 s): flagged too, and the call returns.
    CHECK(sp_tracker_push(t, 1e300, &d0, &d0, &d0) == SP_OK);
    CHECK(sp_tracker_get_pose(t, nullptr, nullptr, nullptr, nullptr, nullptr, &info) == SP_OK);
    CHECK(info.time_rejected == 1);
    CHECK(sp_tracker_reset(t) == SP_OK);
    CHECK(sp_tracker_get_pose(t, nullptr, nullptr, nullptr, nullptr, nullptr, &info) == SP_NO_POSE);
    sp_tracker_destroy(t);
}

TEST_CASE("C API: errors are statuses and messages") {
    CHECK(sp_tracker_create(nullptr, nullptr) == nullptr);
    CHECK(std::string(sp_last_error()).find("model_path is NULL") != std::string::npos);
    CHECK(sp_tracker_create("no_such_model.safetensors", nullptr) == nullptr);
    CHECK(std::string(sp_last_error()).find("sp_tracker_create: ") == 0);
    CHECK(std::string(sp_last_error()).find("no_such_model.safetensors") != std::string::npos);
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    o.struct_size = 12;
    CHECK(sp_tracker_create(tiny_model().c_str(), &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("struct_size is 12, expected 64") != std::string::npos);
    sp_tracker_options_default(&o);
    o.frame = 9;
    CHECK(sp_tracker_create(tiny_model().c_str(), &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("options.frame 9") != std::string::npos);
    sp_tracker_options_default(&o);
    o.max_jump_m = -1;
    CHECK(sp_tracker_create(tiny_model().c_str(), &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("limits.max_jump_m") != std::string::npos);
    sp_tracker_options_default(&o);
    o.user_height = 7;
    CHECK(sp_tracker_create(tiny_model().c_str(), &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("user_height 7 m") != std::string::npos);
    sp_device_pose d{};
    d.rotation_xyzw[3] = 1;
    CHECK(sp_tracker_push(nullptr, 0.0, &d, &d, &d) == SP_ERROR_INVALID_ARGUMENT);
    sp_tracker* t = sp_tracker_create(tiny_model().c_str(), nullptr);
    REQUIRE(t != nullptr);
    CHECK(sp_tracker_push(t, 0.0, &d, nullptr, &d) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(sp_last_error()).find("the left pose is NULL") != std::string::npos);
    CHECK(sp_tracker_get_pose(nullptr, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(sp_tracker_reset(nullptr) == SP_ERROR_INVALID_ARGUMENT);
    sp_tracker_destroy(t);
    sp_tracker_destroy(nullptr);
}

namespace test_runtime_c_api_calibrate {
// 2 s at 60 Hz of a still user of scale 1.1 in the calibration pose on a floor at 0.4 m (OpenXR frame, zero
// offsets: the devices are the joints), the controllers turned by known rotations; `walk` m/s moves the user.
inline std::vector<sparsepose::runtime::DeviceSample> still_user(double walk) {
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const auto cal = calibration_pose_joints(sk);
    const FrameMap xr(Frame::openxr);
    const body::Mat3<double> hidden[3] = {body::Mat3<double>::Identity(),
                                          body::axis_angle_to_matrix<double>(body::Vec3<double>(0.2, 0.3, -0.1)),
                                          body::axis_angle_to_matrix<double>(body::Vec3<double>(-0.3, 0.1, 0.4))};
    std::vector<DeviceSample> out;
    for (int i = 0; i <= 120; ++i) {
        DeviceSample s;
        s.t = i / 60.0;
        for (int k = 0; k < 3; ++k) {
            const int j = body::kTrackedJoints[k];
            body::Vec3<double> p(1.1 * cal[3 * j] + walk * s.t, 1.1 * cal[3 * j + 1] + 0.4, 1.1 * cal[3 * j + 2]);
            const body::Mat3<double> R = (k == 0 ? body::Mat3<double>::Identity() : calibration_wrist_rotation(k)) * hidden[k].transpose();
            const body::Mat3<double> Rc = xr.rotation_from_internal(R);
            s.device[k] = DevicePose::from_matrix(xr.position_from_internal(p).data(), Rc.data());
        }
        out.push_back(s);
    }
    return out;
}
}  // namespace test_runtime_c_api_calibrate

TEST_CASE("C API: sp_tracker_calibrate equals Tracker::calibrate; a moving user is an error; warnings") {
    using namespace sparsepose;
    CHECK(sizeof(sp_calibration_options) == 24);
    CHECK(offsetof(sp_calibration_options, floor_height) == 8);
    CHECK(offsetof(sp_calibration_options, min_seconds) == 16);
    CHECK(sizeof(sp_calibration_result) == 88);
    CHECK(offsetof(sp_calibration_result, left_rotation_xyzw) == 16);
    CHECK(offsetof(sp_calibration_result, right_rotation_xyzw) == 48);
    CHECK(offsetof(sp_calibration_result, position_spread_m) == 80);
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    o.frame = SP_FRAME_OPENXR;
    sp_tracker* t = sp_tracker_create(tiny_model().c_str(), &o);
    REQUIRE(t != nullptr);
    runtime::TrackerOptions to;
    to.frame = runtime::Frame::openxr;
    runtime::Tracker ref(tiny_model(), to);
    auto as_c = [](const std::vector<runtime::DeviceSample>& s, std::vector<double>& times, std::vector<sp_device_pose> (&d)[3]) {
        for (const auto& x : s) {
            times.push_back(x.t);
            for (int k = 0; k < 3; ++k) d[k].push_back(c_pose(x.device[k]));
        }
    };
    std::vector<double> times;
    std::vector<sp_device_pose> d[3];
    const std::vector<runtime::DeviceSample> still = test_runtime_c_api_calibrate::still_user(0);
    as_c(still, times, d);
    sp_calibration_options co;
    sp_calibration_options_default(&co);
    CHECK(co.struct_size == 24);
    CHECK(co.min_seconds == 1.0);
    sp_calibration_result r;
    REQUIRE_MESSAGE(sp_tracker_calibrate(t, static_cast<int32_t>(times.size()), times.data(), d[0].data(), d[1].data(), d[2].data(), &co, &r) == SP_OK,
                    sp_last_error());
    // The C++ path on the same samples, converted to quaternions as the C API receives them.
    std::vector<runtime::DeviceSample> q = still;
    for (size_t i = 0; i < q.size(); ++i)
        for (int k = 0; k < 3; ++k) q[i].device[k] = runtime::DevicePose::from_quaternion(d[k][i].position, d[k][i].rotation_xyzw);
    const runtime::CalibrationResult want = ref.calibrate(q);
    // Equal up to rounding: the shared library is built without -march=native (see the push test above).
    CHECK(std::abs(r.floor_height - want.calibration.floor_height) <= 1e-12);
    CHECK(std::abs(r.user_height - want.calibration.user_height) <= 1e-12);
    for (int a = 0; a < 4; ++a) {
        CHECK(std::abs(r.left_rotation_xyzw[a] - want.offsets.left.rotation_xyzw[a]) <= 1e-12);
        CHECK(std::abs(r.right_rotation_xyzw[a] - want.offsets.right.rotation_xyzw[a]) <= 1e-12);
    }
    CHECK(r.floor_height == doctest::Approx(0.4).epsilon(1e-9));
    CHECK(r.user_height == doctest::Approx(1.1 * runtime::model_height(ref.bundle().skeleton)).epsilon(1e-9));
    // A walking user: an error naming the problem.
    std::vector<double> t2;
    std::vector<sp_device_pose> d2[3];
    as_c(test_runtime_c_api_calibrate::still_user(0.3), t2, d2);
    CHECK(sp_tracker_calibrate(t, static_cast<int32_t>(t2.size()), t2.data(), d2[0].data(), d2[1].data(), d2[2].data(), nullptr, nullptr) ==
          SP_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(sp_last_error()).find("sp_tracker_calibrate: calibrate: the user is moving") == 0);
    CHECK(sp_tracker_calibrate(t, 5, nullptr, d2[0].data(), d2[1].data(), d2[2].data(), nullptr, nullptr) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(sp_last_error()) == "sp_tracker_calibrate: times is NULL");
    co.struct_size = 3;
    CHECK(sp_tracker_calibrate(t, 0, nullptr, nullptr, nullptr, nullptr, &co, nullptr) == SP_ERROR_INVALID_ARGUMENT);
    // Warnings: two pushes 0.2 s apart (5 Hz).
    uint32_t w = 99;
    CHECK(sp_tracker_push(t, 0.0, &d[0][0], &d[1][0], &d[2][0]) == SP_OK);
    CHECK(sp_tracker_get_warnings(t, &w) == SP_OK);
    CHECK(w == 0u);
    CHECK(sp_tracker_push(t, 0.2, &d[0][1], &d[1][1], &d[2][1]) == SP_OK);
    CHECK(sp_tracker_get_warnings(t, &w) == SP_OK);
    CHECK(w == SP_WARNING_LOW_PUSH_RATE);
    CHECK(sp_tracker_get_warnings(nullptr, &w) == SP_ERROR_INVALID_ARGUMENT);
    sp_tracker_destroy(t);
}
}  // namespace test_runtime_c_api
