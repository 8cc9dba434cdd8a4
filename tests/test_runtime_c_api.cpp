// The C API (runtime/sparsepose_c.h) against the C++ Tracker it wraps: the same pushes give the same
// arrays (bit for bit); every error path returns a status and a message, no exception escapes; the struct
// layouts match docs/c_api.md (offsets and sizes the C# declarations rely on).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <sparsepose/runtime/device_recording.hpp>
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
// Frame f's three device poses as the C API takes them (d) and, read back through the quaternion, as the
// C++ tracker takes them (dq): both trackers see exactly the same input.
void frame_poses(const rt_test::Recording& rec, int64_t f, sp_device_pose d[3], runtime::DevicePose dq[3]) {
    for (int k = 0; k < 3; ++k) {
        d[k] = c_pose(rec.device(f, k));
        dq[k] = runtime::DevicePose::from_quaternion(d[k].position, d[k].rotation_xyzw);
    }
}
}  // namespace

TEST_CASE("C API: struct layouts of docs/c_api.md") {
    CHECK(sizeof(sp_device_pose) == 64);
    CHECK(offsetof(sp_device_pose, rotation_xyzw) == 24);
    CHECK(offsetof(sp_device_pose, tracked) == 56);
    CHECK(sizeof(sp_tracker_options) == 64);
    CHECK(offsetof(sp_tracker_options, precision) == 12);
    CHECK(offsetof(sp_tracker_options, floor_height) == 16);
    CHECK(offsetof(sp_tracker_options, max_gap_seconds) == 56);
    CHECK(sizeof(sp_pose_info) == 56);
    CHECK(offsetof(sp_pose_info, valid) == 16);
    CHECK(offsetof(sp_pose_info, input_status) == 32);
    CHECK(offsetof(sp_pose_info, input_reasons) == 44);
    CHECK(std::string(sp_version()) == version_string());
}

TEST_CASE("C API: options.precision: bf16 gives the C++ tracker's bf16 pose, or a clear error without AVX512_BF16") {
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    CHECK(o.precision == SP_PRECISION_FP32);
    o.precision = 7;
    CHECK(sp_tracker_create(tiny_model().c_str(), &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("options.precision 7 is not an sp_precision") != std::string::npos);
    o.precision = SP_PRECISION_BF16;
    sp_tracker* t = sp_tracker_create(tiny_model().c_str(), &o);
    if (!kernels::cpu_supports_bf16() || kernels::kernel_path() != kernels::KernelPath::avx512) {
        CHECK(t == nullptr);
        CHECK(std::string(sp_last_error()).find("options.precision") != std::string::npos);
        return;
    }
    REQUIRE_MESSAGE(t != nullptr, sp_last_error());
    runtime::TrackerOptions to;
    to.precision = kernels::Precision::bf16;
    runtime::Tracker ref(tiny_model(), to);
    runtime::Tracker fp32(tiny_model());
    const rt_test::Recording rec = rt_test::amass_recording(12);
    double gp[22 * 3];
    sp_pose_info info;
    double bf16_vs_fp32 = 0;
    for (int64_t f = 0; f < rec.n; ++f) {
        sp_device_pose d[3];
        runtime::DevicePose dq[3];
        frame_poses(rec, f, d, dq);
        REQUIRE(sp_tracker_push(t, f / 30.0, &d[0], &d[1], &d[2]) == SP_OK);
        const runtime::BodyPose& p = ref.push(f / 30.0, dq[0], dq[1], dq[2]);
        REQUIRE(sp_tracker_get_pose(t, nullptr, nullptr, gp, nullptr, nullptr, &info) == SP_OK);
        const runtime::BodyPose& q = fp32.push(f / 30.0, dq[0], dq[1], dq[2]);
        for (int j = 0; j < 22; ++j)
            for (int c = 0; c < 3; ++c) {
                // The same bf16 products; the library's element-wise kernels are built without -march=native
                // (see the next test), so equal within 1e-5.
                CHECK(std::abs(gp[j * 3 + c] - p.global_positions[j][c]) <= 1e-5);
                bf16_vs_fp32 = std::max(bf16_vs_fp32, std::abs(gp[j * 3 + c] - q.global_positions[j][c]));
            }
    }
    CHECK(bf16_vs_fp32 > 0.0);   // the bf16 weights were really used
    CHECK(bf16_vs_fp32 < 0.05);  // and stay close to fp32 (meters; a sanity bound, docs/tracker.md has the measurement)
    sp_tracker_destroy(t);
}

TEST_CASE("C API: sp_tracker_batch streams equal single sp_trackers fed the same pushes; bad arguments") {
    // Expected values: one sp_tracker per stream (checked against the C++ tracker below).
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    o.frame = SP_FRAME_OPENXR;
    const int32_t N = 3;
    CHECK(sp_tracker_batch_create(tiny_model().c_str(), 0, &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("streams must be in 1 .. 4096, got 0") != std::string::npos);
    CHECK(sp_tracker_batch_create("no/such/model.safetensors", N, &o) == nullptr);
    CHECK(std::string(sp_last_error()).find("no/such/model.safetensors") != std::string::npos);
    sp_tracker_batch* b = sp_tracker_batch_create(tiny_model().c_str(), N, &o);
    REQUIRE_MESSAGE(b != nullptr, sp_last_error());
    CHECK(sp_tracker_batch_streams(b) == N);
    CHECK(sp_tracker_batch_streams(nullptr) == 0);
    sp_tracker* single[N];
    for (int32_t s = 0; s < N; ++s) single[s] = sp_tracker_create(tiny_model().c_str(), &o);
    const rt_test::Recording rec = rt_test::amass_recording(40);
    double gp[22 * 3], want[22 * 3];
    sp_pose_info info, winfo;
    CHECK(sp_tracker_batch_get_pose(b, 0, nullptr, nullptr, gp, nullptr, nullptr, &info) == SP_NO_POSE);
    double worst = 0;
    for (int64_t f = 0; f < 30; ++f) {
        double times[N];
        sp_device_pose h[N], l[N], r[N];
        for (int32_t s = 0; s < N; ++s) {
            const int64_t g = std::min<int64_t>(f + 5 * s, rec.n - 1);  // each stream another part of the motion
            times[s] = s == 2 ? (f / 2) * 2 / 30.0 : f / 30.0;           // stream 2 pushes at 15 Hz
            h[s] = c_pose(rec.device(g, 0));
            l[s] = c_pose(rec.device(g, 1));
            r[s] = c_pose(rec.device(g, 2));
        }
        if (f == 15) {
            REQUIRE(sp_tracker_batch_reset(b, 1) == SP_OK);
            REQUIRE(sp_tracker_reset(single[1]) == SP_OK);
        }
        REQUIRE(sp_tracker_batch_push(b, times, h, l, r) == SP_OK);
        for (int32_t s = 0; s < N; ++s) {
            REQUIRE(sp_tracker_push(single[s], times[s], &h[s], &l[s], &r[s]) == SP_OK);
            const sp_status a = sp_tracker_batch_get_pose(b, s, nullptr, nullptr, gp, nullptr, nullptr, &info);
            const sp_status e = sp_tracker_get_pose(single[s], nullptr, nullptr, want, nullptr, nullptr, &winfo);
            REQUIRE(a == e);
            CHECK(info.frames_seen == winfo.frames_seen);
            CHECK(info.model_frames_run == winfo.model_frames_run);
            CHECK(info.time_rejected == winfo.time_rejected);
            worst = std::max(worst, max_abs_diff(gp, want, 66));
        }
    }
    CHECK(worst < 1e-6);
    CHECK(sp_tracker_batch_get_pose(b, 3, nullptr, nullptr, gp, nullptr, nullptr, &info) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(sp_last_error()).find("stream 3 is not in 0 .. 2") != std::string::npos);
    CHECK(sp_tracker_batch_reset(b, -2) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(sp_tracker_batch_reset(b, -1) == SP_OK);
    CHECK(sp_tracker_batch_get_pose(b, 0, nullptr, nullptr, gp, nullptr, nullptr, &info) == SP_NO_POSE);
    CHECK(sp_tracker_batch_push(b, nullptr, nullptr, nullptr, nullptr) == SP_ERROR_INVALID_ARGUMENT);
    CHECK(std::string(sp_last_error()).find("times is NULL") != std::string::npos);
    CHECK(sp_tracker_batch_push(nullptr, nullptr, nullptr, nullptr, nullptr) == SP_ERROR_INVALID_ARGUMENT);
    for (sp_tracker* t : single) sp_tracker_destroy(t);
    sp_tracker_batch_destroy(b);
    sp_tracker_batch_destroy(nullptr);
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
        frame_poses(rec, f, d, dq);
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

// tests/data/track/cmu_01_01_openxr.demo_tracker.txt is what examples/c_tracker/track_csv.c prints for the
// shipped model on the bundled OpenXR recording; scripts/cross.sh compares the ARM64 build's output (run
// under qemu) with it. This test keeps it true: the same calls, the same lines, within 1e-6 (the reference
// was written with the AVX-512 kernels; other kernel paths round differently by about 1e-7 m).
// SPARSEPOSE_WRITE_C_REFERENCE=1 rewrites it (after a change of the shipped model).
TEST_CASE("C API: the shipped model on the bundled OpenXR recording gives the committed reference output") {
    const std::string dir = rt_test::source_dir();
    const std::string csv_path = dir + "/tests/data/track/cmu_01_01_openxr.csv";
    const std::string ref_path = dir + "/tests/data/track/cmu_01_01_openxr.demo_tracker.txt";
    sp_tracker_options o;
    sp_tracker_options_default(&o);
    o.frame = SP_FRAME_OPENXR;
    o.offsets = SP_OFFSETS_NONE;
    sp_tracker* t = sp_tracker_create((dir + "/data/models/demo_tracker.safetensors").c_str(), &o);
    REQUIRE_MESSAGE(t != nullptr, sp_last_error());
    // The recording's sample lines, parsed as the C program parses them (strtod of the 25 fields).
    std::ifstream csv(csv_path);
    REQUIRE(csv.good());
    std::string line;
    std::vector<std::vector<double>> rows;
    bool header = false;
    while (std::getline(csv, line)) {
        if (line.empty() || line[0] == '#') continue;
        if (!header) { header = true; continue; }
        std::vector<double> v;
        for (const std::string& field : runtime::detail::split_csv(line)) v.push_back(std::strtod(field.c_str(), nullptr));
        REQUIRE(v.size() == 25);
        double positions[SP_NUM_JOINTS * 3], root[3];
        sp_pose_info info;
        sp_device_pose d[3];
        for (int k = 0; k < 3; ++k) {
            for (int c = 0; c < 3; ++c) d[k].position[c] = v[1 + 8 * k + c];
            for (int c = 0; c < 4; ++c) d[k].rotation_xyzw[c] = v[4 + 8 * k + c];
            d[k].tracked = v[8 + 8 * k] != 0.0;
            d[k].reserved = 0;
        }
        REQUIRE(sp_tracker_push(t, v[0], &d[0], &d[1], &d[2]) == SP_OK);
        REQUIRE(sp_tracker_get_pose(t, nullptr, nullptr, positions, nullptr, root, &info) == SP_OK);
        std::vector<double> row = {static_cast<double>(rows.size()), info.time, static_cast<double>(info.valid),
                                   static_cast<double>(info.model_frames_run)};
        row.insert(row.end(), root, root + 3);
        row.insert(row.end(), positions, positions + SP_NUM_JOINTS * 3);
        rows.push_back(row);
    }
    sp_tracker_destroy(t);
    REQUIRE(rows.size() == 90);
    if (std::getenv("SPARSEPOSE_WRITE_C_REFERENCE")) {
        std::ifstream old(ref_path);
        std::string comments, l;
        while (std::getline(old, l) && !l.empty() && l[0] == '#') comments += l + "\n";
        std::ofstream out(ref_path, std::ios::trunc);
        out << comments;
        char buf[40];
        for (const auto& row : rows) {
            for (size_t k = 0; k < row.size(); ++k) {
                std::snprintf(buf, sizeof buf, k < 4 && k != 1 ? "%.0f" : "%.17g", row[k]);
                out << (k ? " " : "") << buf;
            }
            out << "\n";
        }
    }
    std::ifstream ref(ref_path);
    REQUIRE_MESSAGE(ref.good(), "cannot open " << ref_path);
    size_t n = 0;
    double worst = 0;
    while (std::getline(ref, line)) {
        if (line.empty() || line[0] == '#') continue;
        REQUIRE(n < rows.size());
        std::istringstream in(line);
        std::vector<double> r;
        for (double x; in >> x;) r.push_back(x);
        REQUIRE(r.size() == rows[n].size());
        for (size_t k = 0; k < r.size(); ++k) worst = std::max(worst, std::abs(r[k] - rows[n][k]));
        ++n;
    }
    CHECK(n == rows.size());
    MESSAGE("largest difference from the committed reference: " << worst << " m");
    CHECK(worst <= 1e-6);
    // Every push gives a valid pose (the head is tracked throughout).
    for (const auto& row : rows) CHECK(row[2] == 1.0);
}
}  // namespace test_runtime_c_api
