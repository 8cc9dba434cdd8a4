// BVH writer and reader (io/bvh_writer.hpp, io/bvh_reader.hpp), Euler angles (body/euler.hpp), the JSON
// pose stream (io/pose_stream.hpp) and the viewer's loading / page generation (io/viewer_motion.hpp,
// io/html_viewer.hpp; the page itself runs in chromium in tests/viewer_browser_test.sh).
// Expected numbers: our own FK (body/forward_kinematics.hpp, tested against the SMPL reference
// elsewhere) for write -> read; hand derivations for the general-reader case; the values printed in
// the CMU 01_01 file (fairmotion, BSD / CMU) for the real-file case; exact equality for round trips.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sparsepose/body/euler.hpp>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/y_up.hpp>
#include <sparsepose/io/bvh_reader.hpp>
#include <sparsepose/io/bvh_writer.hpp>
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/io/npz.hpp>
#include <sparsepose/io/pose_stream.hpp>
#include <sparsepose/io/viewer_motion.hpp>
#include <sstream>
#include <string>
#include "test_util.hpp"

namespace test_io_bvh {
using namespace sparsepose_test;

using namespace sparsepose;
using body::Mat3;

namespace {
std::string data_dir() { return test_data_dir().string(); }
const std::string kRepoData = SPARSEPOSE_SOURCE_DIR "/data";
const std::string kSharedBvh = extra_data("bvh/fairmotion__CMU_01_01.bvh").string();

std::string tmp_path(const std::string& name) {
    return (std::filesystem::temp_directory_path() / ("sparsepose_test_io_bvh_" + name)).string();
}
std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}
Mat3<double> random_rotation(Rng& rng) {
    body::Vec3<double> r(rng.normal(), rng.normal(), rng.normal());
    r *= 3.0 * rng.uniform() / std::max(r.norm(), 1e-9);
    Mat3<double> R;
    body::axis_angle_to_matrix<double>(r.data(), R.data());
    return R;
}
double max_abs_diff(const Mat3<double>& a, const Mat3<double>& b) { return (a - b).cwiseAbs().maxCoeff(); }

// A real motion in the internal frame: `frames` frames of AMASS CMU 01_01 (repo data/) from `first`
// with stride `stride`, as local rotation matrices and the pelvis world position (neutral body).
struct RealMotion {
    Tensor<double> local;  // [N, 22, 3, 3]
    Tensor<double> root;   // [N, 3] pelvis world position
    Tensor<double> trans;  // [N, 3] FK translation (root - J0)
    Tensor<double> joints; // [N, 22, 3] FK world positions
};
RealMotion real_motion(int64_t first, int64_t frames, int64_t stride) {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    data::Motion m = data::load_amass(kRepoData + "/amass_smplh/skel__CMU_01_01.npz");
    const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
    data::to_y_up(m, J0);
    REQUIRE(first + (frames - 1) * stride < m.frames());
    RealMotion r{Tensor<double>(Shape{frames, 22, 3, 3}), Tensor<double>(Shape{frames, 3}), Tensor<double>(Shape{frames, 3}),
                 Tensor<double>(Shape{frames, 22, 3})};
    for (int64_t f = 0; f < frames; ++f) {
        const int64_t src = first + f * stride;
        for (int j = 0; j < 22; ++j) body::axis_angle_to_matrix<double>(m.pose(src) + 3 * j, r.local.data() + 9 * (22 * f + j));
        for (int k = 0; k < 3; ++k) {
            r.trans[3 * f + k] = m.trans[static_cast<size_t>(3 * src + k)];
            r.root[3 * f + k] = r.trans[3 * f + k] + J0[k];
        }
    }
    body::forward_kinematics<double>(r.local.data(), r.trans.data(), frames, sk.data(), nullptr, r.joints.data());
    return r;
}
}  // namespace

// ---- Euler angles ------------------------------------------------------------------------------------

TEST_CASE("euler: every Tait-Bryan order round-trips random rotations") {
    Rng rng(11);
    for (const char* o : {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"}) {
        const body::EulerOrder order = body::EulerOrder::parse(o);
        for (int n = 0; n < 200; ++n) {
            const Mat3<double> R = random_rotation(rng);
            const auto a = body::matrix_to_euler<double>(R, order);
            CHECK(max_abs_diff(body::euler_to_matrix<double>(a, order), R) < 1e-12);
            CHECK(std::fabs(a[1]) <= 3.14159265358979323846 / 2 + 1e-15);
        }
        // Angles in the principal range come back as given.
        const std::array<double, 3> a{0.3, -0.7, 1.9};
        const auto b = body::matrix_to_euler<double>(body::euler_to_matrix<double>(a, order), order);
        for (int k = 0; k < 3; ++k) CHECK(b[static_cast<size_t>(k)] == doctest::Approx(a[static_cast<size_t>(k)]).epsilon(1e-12));
    }
}

TEST_CASE("euler: at and near gimbal lock the decomposition reproduces the matrix") {
    Rng rng(12);
    const double half_pi = 3.14159265358979323846 / 2;
    for (const char* o : {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"}) {
        const body::EulerOrder order = body::EulerOrder::parse(o);
        for (double mid : {half_pi, -half_pi, half_pi - 1e-7, -half_pi + 1e-7, half_pi - 1e-4, half_pi + 1e-9}) {
            for (int n = 0; n < 20; ++n) {
                const std::array<double, 3> a{3 * (2 * rng.uniform() - 1), mid, 3 * (2 * rng.uniform() - 1)};
                const Mat3<double> R = body::euler_to_matrix<double>(a, order);
                const auto b = body::matrix_to_euler<double>(R, order);
                for (double v : b) CHECK(std::isfinite(v));
                CHECK(max_abs_diff(body::euler_to_matrix<double>(b, order), R) < 1e-12);
            }
        }
    }
    CHECK(error_of([] { body::EulerOrder::parse("ZZX"); }).find("distinct") != std::string::npos);
    CHECK(error_of([] { body::EulerOrder::parse("ZQX"); }).find("'Q' is not an axis") != std::string::npos);
}

// ---- writer + reader on a real motion ------------------------------------------------------------------

TEST_CASE("bvh: write -> read gives our FK joint positions within 1e-4 m on 400 frames of CMU 01_01") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const RealMotion r = real_motion(100, 400, 2);
    const std::string path = tmp_path("real.bvh");
    io::write_bvh(path, sk, r.local, r.root, 60.0);
    const io::BvhMotion m = io::read_bvh(path);
    REQUIRE(m.num_joints() == 22);
    CHECK(m.frames == 400);
    CHECK(m.frame_time == doctest::Approx(1.0 / 60).epsilon(1e-9));
    CHECK(m.end_sites.size() == 5);  // feet, head, wrists
    CHECK(m.num_channels == 6 + 21 * 3);
    const io::BvhPose pose = io::bvh_forward_kinematics(m);
    double worst = 0, worst_rot = 0;
    for (int j = 0; j < 22; ++j) {
        const int b = m.find_joint(body::joint_name(j));
        REQUIRE(b >= 0);
        CHECK((m.parents[static_cast<size_t>(b)] < 0 ? -1 : body::joint_index(m.names[static_cast<size_t>(m.parents[static_cast<size_t>(b)])])) ==
              body::joint_parent(j));
        for (int64_t f = 0; f < 400; ++f) {
            for (int k = 0; k < 3; ++k)
                worst = std::max(worst, std::fabs(pose.positions[(22 * f + b) * 3 + k] - r.joints[(22 * f + j) * 3 + k]));
            const Mat3<double> L = io::bvh_local_rotation(m, f, b);
            worst_rot = std::max(worst_rot, max_abs_diff(L, Eigen::Map<const Mat3<double>>(r.local.data() + 9 * (22 * f + j))));
        }
    }
    MESSAGE("write -> read: max joint position error " << worst << " m, max local rotation entry error " << worst_rot);
    CHECK(worst < 1e-4);
    CHECK(worst_rot < 1e-6);
    // Scale option: centimeters in the file, read back with scale 0.01.
    io::BvhWriteOptions cm;
    cm.scale = 100;
    cm.rotation_order = "YXZ";
    io::write_bvh(path, sk, r.local, r.root, 60.0, cm);
    const io::BvhMotion mc = io::read_bvh(path);
    CHECK(mc.channels[0][3] == io::BvhChannel::Yrotation);
    const Tensor<double> pc = io::bvh_world_positions(mc, 0.01);
    double worst_cm = 0;
    for (int64_t i = 0; i < pc.numel(); ++i) worst_cm = std::max(worst_cm, std::fabs(pc[i] - pose.positions[i]));
    CHECK(worst_cm < 1e-4);
    std::remove(path.c_str());
}

TEST_CASE("bvh writer: hierarchy text, offsets from the rest joints, gimbal-lock frames, errors") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    Tensor<double> L(Shape{2, 22, 3, 3}), t(Shape{2, 3});
    for (int i = 0; i < 2 * 22; ++i) Eigen::Map<Mat3<double>>(L.data() + 9 * i).setIdentity();
    for (int i = 0; i < 6; ++i) t[i] = 0.1 * i;
    // Frame 1: every joint exactly at the ZYX singularity (Y = 90 degrees).
    const Mat3<double> G = body::euler_to_matrix<double>({0.4, 3.14159265358979323846 / 2, -1.1}, body::EulerOrder::parse("ZYX"));
    for (int j = 0; j < 22; ++j) Eigen::Map<Mat3<double>>(L.data() + 9 * (22 + j)) = G;
    std::ostringstream os;
    io::write_bvh(os, sk, L, t, 30.0);
    const std::string text = os.str();
    CHECK(text.rfind("HIERARCHY\nROOT pelvis\n{\n\tOFFSET 0.000000 0.000000 0.000000\n\tCHANNELS 6 Xposition Yposition Zposition "
                     "Zrotation Yrotation Xrotation\n",
                     0) == 0);
    CHECK(text.find("Frame Time: 0.03333333333\n") != std::string::npos);
    CHECK(text.find("Frames: 2\n") != std::string::npos);
    const io::BvhMotion m = io::parse_bvh(text);
    for (int b = 1; b < m.num_joints(); ++b) {
        const int j = body::joint_index(m.names[static_cast<size_t>(b)]), p = body::joint_parent(j);
        for (int k = 0; k < 3; ++k)
            CHECK(m.offsets[static_cast<size_t>(b)][static_cast<size_t>(k)] == doctest::Approx(sk.joint(j, k) - sk.joint(p, k)).epsilon(1e-6));
    }
    for (int b = 0; b < m.num_joints(); ++b)
        CHECK(max_abs_diff(io::bvh_local_rotation(m, 1, b), G) < 1e-6);  // 6 decimals of a degree
    CHECK(m.value(1, 1) == doctest::Approx(0.4));
    // Errors name the problem.
    CHECK(error_of([&] { io::write_bvh(os, sk, L, t, 0.0); }).find("fps must be positive") != std::string::npos);
    CHECK(error_of([&] { io::write_bvh(os, sk, L.reshape(Shape{2, 22, 9}), t, 30.0); }).find("[N, 22, 3, 3]") != std::string::npos);
    CHECK(error_of([&] { io::write_bvh(os, sk, L, Tensor<double>(Shape{3, 3}), 30.0); }).find("root translation must be [2, 3]") !=
          std::string::npos);
    Tensor<double> bad = L.clone();
    bad[9 * 5] = 2.0;
    CHECK(error_of([&] { io::write_bvh(os, sk, bad, t, 30.0); }).find("joint 5 (right_knee) is not a rotation matrix") != std::string::npos);
    bad[9 * 5] = std::nan("");
    CHECK(error_of([&] { io::write_bvh(os, sk, bad, t, 30.0); }).find("non-finite rotation") != std::string::npos);
    CHECK(error_of([&] { io::write_bvh("/nonexistent_dir_zz/x.bvh", sk, L, t, 30.0); }).find("/nonexistent_dir_zz/x.bvh") !=
          std::string::npos);
    io::BvhWriteOptions o;
    o.rotation_order = "ZZY";
    CHECK(error_of([&] { io::write_bvh(os, sk, L, t, 30.0, o); }).find("distinct") != std::string::npos);
}

// ---- the general reader --------------------------------------------------------------------------------

TEST_CASE("bvh reader: CRLF, tabs, channel subsets in any order, zero-channel joints (hand-derived positions)") {
    const std::string text =
        "HIERARCHY\r\nROOT root\r\n{\r\n\tOFFSET 1 2 3\r\n\tCHANNELS 4 Zposition Yrotation Xposition Yposition\r\n"
        "\tJOINT a\r\n\t{\r\n  OFFSET 0 1 0\r\n\t\tCHANNELS 1 Xrotation\r\n\t\tJOINT b\r\n\t\t{\r\n OFFSET 0 0 2\r\n"
        " CHANNELS 0\r\n End Site\r\n {\r\n\t\tOFFSET 0 0 1\r\n }\r\n }\r\n }\r\n}\r\nMOTION\r\nFrames:\t1\r\n"
        "Frame Time:\t0.5\r\n 10 90 20 30\t45 \r\n\r\n";
    const io::BvhMotion m = io::parse_bvh(text, "inline.bvh");
    REQUIRE(m.num_joints() == 3);
    CHECK(m.parents == std::vector<int>{-1, 0, 1});
    CHECK(m.num_channels == 5);
    CHECK(m.channel_start == std::vector<int>{0, 4, 5});
    CHECK(m.end_sites.size() == 1);
    CHECK(m.frame_time == 0.5);
    const Tensor<double> p = io::bvh_world_positions(m);
    // root: offset (1,2,3) + (X 20, Y 30, Z 10) = (21, 32, 13); G_root = Ry(90): (0,1,0) stays,
    // a = root + (0, 1, 0); b = a + Ry(90) Rx(45) (0, 0, 2) = a + Ry(90) (0, -sqrt2, sqrt2) = a + (sqrt2, -sqrt2, 0).
    const double s2 = std::sqrt(2.0);
    const double expect[9] = {21, 32, 13, 21, 33, 13, 21 + s2, 33 - s2, 13};
    for (int i = 0; i < 9; ++i) CHECK(p[i] == doctest::Approx(expect[i]).epsilon(1e-12));
    // A joint name may be on the same line as "{" of a lowercase channel list.
    const io::BvhMotion m2 = io::parse_bvh("HIERARCHY\nROOT r\n{ OFFSET 0 0 0 CHANNELS 1 xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 1\n90\n");
    CHECK(m2.channels[0][0] == io::BvhChannel::Xrotation);
}

TEST_CASE("bvh reader: one malformed file per error, each message names the file, the line and the problem") {
    const std::string dir = data_dir() + "/bvh_bad/";
    auto msg = [&](const std::string& f) { return error_of([&] { io::read_bvh(dir + f); }); };
    CHECK(error_of([&] { io::read_bvh(dir + "good.bvh"); }).empty());
    struct Case {
        const char* file;
        const char* line;
        const char* text;
    };
    const Case cases[] = {
        {"no_hierarchy.bvh", ":1:", "expected HIERARCHY"},
        {"missing_motion.bvh", ":15:", "no MOTION section"},
        {"unbalanced_missing_close.bvh", ":14:", "unbalanced braces"},
        {"unbalanced_extra_close.bvh", ":16:", "unbalanced braces: '}' without a matching '{'"},
        {"unknown_channel.bvh", ":9:", "unknown channel 'Wrotation' of joint 'spine'"},
        {"channel_count_mismatch.bvh", ":9:", "CHANNELS says 3 but lists 2 names"},
        {"unknown_keyword.bvh", ":8:", "unknown keyword 'OFSET' in joint 'spine'"},
        {"wrong_value_count.bvh", ":20:", "frame 1 has 8 values; the hierarchy has 9 channels"},
        {"non_numeric_value.bvh", ":20:", "'abc' is not a number"},
        {"nan_value.bvh", ":20:", "'nan' is not finite"},
        {"fewer_frames.bvh", ":", "the file ends after 2 frame lines; 'Frames: 3' announces 3"},
        {"more_frames.bvh", ":20:", "more frame lines than 'Frames: 1' announces"},
        {"bad_frame_time.bvh", ":18:", "Frame Time 0 is not positive"},
        {"missing_frames_line.bvh", ":17:", "expected 'Frames: N' after MOTION"},
    };
    for (const Case& c : cases) {
        const std::string e = msg(c.file);
        INFO(c.file << ": " << e);
        CHECK(e.find(std::string("bvh ") + dir + c.file + c.line) == 0);
        CHECK(e.find(c.text) != std::string::npos);
    }
    // A huge Frames: count fails on the missing lines, without allocating for them.
    std::ifstream good_file(dir + "good.bvh");
    std::stringstream good_text;
    good_text << good_file.rdbuf();
    std::string huge = good_text.str();
    huge.replace(huge.find("Frames: 2"), 9, "Frames: 900000000000");
    CHECK(error_of([&] { io::parse_bvh(huge, "huge.bvh"); }).find("the file ends after 2 frame lines") != std::string::npos);
    huge.replace(huge.find("Frames: 900000000000"), 20, "Frames: 1e300");
    CHECK(error_of([&] { io::parse_bvh(huge, "huge.bvh"); }).find("is not a frame count") != std::string::npos);
    // Two BVHs with the same non-SMPL hierarchy pair up in the viewer.
    const io::ViewerMotion cmu = io::load_viewer_motion(data_dir() + "/bvh/cmu_01_01_first120.bvh", io::ViewerRole::pred);
    CHECK(io::match_viewer_motions(cmu, cmu).mean_error_cm == 0.0);
    CHECK(error_of([] { io::read_bvh("no_such_file_zz.bvh"); }).find("no_such_file_zz.bvh: cannot open") != std::string::npos);
}

TEST_CASE("bvh reader: CMU 01_01 (fairmotion), first 120 frames; the whole file when the extra data are present") {
    auto check = [](const io::BvhMotion& m, int64_t frames) {
        CHECK(m.num_joints() == 31);  // Hips + 30 JOINTs (End Sites apart)
        CHECK(m.end_sites.size() == 7);
        CHECK(m.frames == frames);
        CHECK(m.num_channels == 6 + 30 * 3);
        CHECK(m.frame_time == doctest::Approx(0.0083333));
        CHECK(m.names[0] == "Hips");
        CHECK(m.value(0, 0) == doctest::Approx(9.3722));  // the first frame line of the file
        CHECK(m.value(0, 1) == doctest::Approx(17.8693));
        CHECK(m.value(0, 2) == doctest::Approx(-17.3198));
        const Tensor<double> p = io::bvh_world_positions(m);
        const int J = m.num_joints();
        // Bone lengths equal the OFFSET lengths in every frame (no joint below the root translates).
        double worst = 0;
        for (int64_t f = 0; f < m.frames; f += 7)
            for (int j = 1; j < J; ++j) {
                const int par = m.parents[static_cast<size_t>(j)];
                double d2 = 0, o2 = 0;
                for (int k = 0; k < 3; ++k) {
                    const double d = p[(f * J + j) * 3 + k] - p[(f * J + par) * 3 + k];
                    d2 += d * d;
                    o2 += m.offsets[static_cast<size_t>(j)][static_cast<size_t>(k)] * m.offsets[static_cast<size_t>(j)][static_cast<size_t>(k)];
                }
                worst = std::max(worst, std::fabs(std::sqrt(d2) - std::sqrt(o2)));
            }
        CHECK(worst < 1e-9);
        // Frame 0 is the calibration pose (all rotations 0 but the clavicles): the root at its channels,
        // toes on the floor (y in [0, 2] of the file's inch-like units), head at about 25.5. In every frame
        // (forward jumps): head above hips above the lower toe, which never sinks below the floor and is
        // within 6 units of it (the highest jump measured 5.74); the lowest toe of the take touches it.
        CHECK(p[0] == doctest::Approx(9.3722));
        const int ltoe = m.find_joint("LeftToeBase"), rtoe = m.find_joint("RightToeBase"), head = m.find_joint("Head");
        REQUIRE(ltoe > 0);
        REQUIRE(rtoe > 0);
        REQUIRE(head > 0);
        CHECK(p[ltoe * 3 + 1] == doctest::Approx(0.985299).epsilon(1e-5));
        CHECK(p[head * 3 + 1] == doctest::Approx(25.4613).epsilon(1e-5));
        double floor_y = 1e9;
        for (int64_t f = 0; f < m.frames; ++f) {
            const double toe = std::min(p[(f * J + ltoe) * 3 + 1], p[(f * J + rtoe) * 3 + 1]);
            floor_y = std::min(floor_y, toe);
            CHECK(toe >= 0.0);
            CHECK(toe < 6.0);
            CHECK(p[(f * J + head) * 3 + 1] > p[(f * J) * 3 + 1]);
            CHECK(p[(f * J) * 3 + 1] > toe + 10.0);
        }
        CHECK(floor_y < 1.5);
    };
    check(io::read_bvh(data_dir() + "/bvh/cmu_01_01_first120.bvh"), 120);
    if (!kSharedBvh.empty() && std::filesystem::exists(kSharedBvh)) check(io::read_bvh(kSharedBvh), 2752);
}

// ---- pose stream ---------------------------------------------------------------------------------------

TEST_CASE("pose stream: write -> read round trip is exact; quaternions and positions match the matrices and FK") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const RealMotion r = real_motion(300, 20, 5);
    std::stringstream ss;
    std::vector<io::PoseFrame> written;
    {
        io::PoseStreamWriter w(ss);
        for (int64_t f = 0; f < 20; ++f) {
            written.push_back(io::make_pose_frame(f / 30.0, r.local.data() + 198 * f, r.root.data() + 3 * f, sk));
            w.write(written.back());
        }
        CHECK(w.frames_written() == 20);
    }
    const std::string text = ss.str();
    CHECK(text.rfind("{\"format\":\"sparsepose-pose-stream\"", 0) == 0);
    io::PoseStreamReader rd(ss);
    CHECK(rd.frame() == "y_up");
    io::PoseFrame f;
    int64_t n = 0;
    while (rd.read(f)) {
        const io::PoseFrame& w = written[static_cast<size_t>(n)];
        CHECK(f.time == w.time);
        CHECK(f.root_translation == w.root_translation);
        CHECK(f.local_quaternions == w.local_quaternions);
        CHECK(f.global_positions == w.global_positions);
        for (int j = 0; j < 22; ++j) {
            const auto& q = f.local_quaternions[static_cast<size_t>(j)];
            CHECK(q[3] >= 0);
            const Mat3<double> R = body::quaternion_to_matrix<double>(body::quaternion_from_xyzw<double>(q.data()));
            CHECK(max_abs_diff(R, Eigen::Map<const Mat3<double>>(r.local.data() + 9 * (22 * n + j))) < 1e-12);
            for (int k = 0; k < 3; ++k)
                CHECK(f.global_positions[static_cast<size_t>(j)][static_cast<size_t>(k)] ==
                      doctest::Approx(r.joints[(22 * n + j) * 3 + k]).epsilon(1e-12));
        }
        ++n;
    }
    CHECK(n == 20);
    // Errors.
    io::PoseFrame nanf = written[0];
    nanf.global_positions[3][1] = std::nan("");
    std::stringstream s2;
    io::PoseStreamWriter w2(s2);
    CHECK(error_of([&] { w2.write(nanf); }).find("field 'pos' has a non-finite value") != std::string::npos);
    std::stringstream empty;
    CHECK(error_of([&] { io::PoseStreamReader x(empty); }).find("empty stream") != std::string::npos);
    std::stringstream notheader("{\"t\":0}\n");
    CHECK(error_of([&] { io::PoseStreamReader x(notheader); }).find(":1: the first line is not a sparsepose-pose-stream header") !=
          std::string::npos);
    // Header fields of the wrong type: our message, not the JSON library's.
    std::stringstream format_number("{\"format\":5,\"version\":1}\n");
    CHECK(error_of([&] { io::PoseStreamReader x(format_number); }).find("not a sparsepose-pose-stream header") != std::string::npos);
    std::stringstream version_text("{\"format\":\"sparsepose-pose-stream\",\"version\":\"1\"}\n");
    CHECK(error_of([&] { io::PoseStreamReader x(version_text); }).find(":1: header field 'version' must be an integer") !=
          std::string::npos);
    nlohmann::json header = nlohmann::json::parse(text.substr(0, text.find('\n')));
    header["frame"] = 3;
    std::stringstream frame_number(header.dump() + "\n");
    CHECK(error_of([&] { io::PoseStreamReader x(frame_number); }).find(":1: header field 'frame' must be a string, got 3") !=
          std::string::npos);
    std::stringstream badframe(text.substr(0, text.find('\n') + 1) + "{\"t\":0,\"root\":[1,2]}\n");
    io::PoseStreamReader rb(badframe);
    CHECK(error_of([&] { rb.read(f); }).find(":2: field 'root' must be an array of 3") != std::string::npos);
    std::stringstream badjson(text.substr(0, text.find('\n') + 1) + "{\"t\":\n");
    io::PoseStreamReader rj(badjson);
    CHECK(error_of([&] { rj.read(f); }).find(":2: not valid JSON") != std::string::npos);
}

// ---- viewer: loading, matching, page --------------------------------------------------------------------

namespace {
// A prediction file as `eval --save-predictions` writes it (float32), from the real motion: truth =
// FK joints, prediction = the joints `lag` frames later (a visibly different pose).
std::string write_predictions(const std::string& name, const RealMotion& r, int64_t frames, int64_t lag) {
    std::vector<float> pred, truth;
    for (int64_t f = 0; f < frames; ++f)
        for (int i = 0; i < 66; ++i) {
            truth.push_back(static_cast<float>(r.joints[66 * f + i]));
            pred.push_back(static_cast<float>(r.joints[66 * (f + lag) + i]));
        }
    const std::string path = tmp_path(name);
    io::write_npz(path, {{"pred_joints", io::make_npy({frames, 22, 3}, pred.data())},
                         {"true_joints", io::make_npy({frames, 22, 3}, truth.data())}});
    return path;
}
}  // namespace

TEST_CASE("viewer: prediction files, SMPL BVHs, frame-count notice, skeleton mismatch errors, the page") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const RealMotion r = real_motion(0, 60, 4);
    const std::string npz = write_predictions("pred.npz", r, 50, 8);
    const io::ViewerMotion p = io::load_viewer_motion(npz, io::ViewerRole::pred);
    const io::ViewerMotion t = io::load_viewer_motion(npz, io::ViewerRole::truth);
    CHECK(p.frames == 50);
    CHECK(p.joints() == 22);
    CHECK(p.source == npz + ":pred_joints");
    CHECK(t.positions[66 * 3 + 5] == doctest::Approx(r.joints[66 * 3 + 5]).epsilon(1e-6));
    const io::ViewerPair same = io::match_viewer_motions(t, t);
    CHECK(same.mean_error_cm == 0.0);
    const io::ViewerPair pair = io::match_viewer_motions(p, t);
    CHECK(pair.notice.empty());
    // Error of frame 0: mean distance between frame 8 and frame 0 of the motion, in cm.
    double e0 = 0;
    for (int j = 0; j < 22; ++j) {
        double d2 = 0;
        for (int k = 0; k < 3; ++k) {
            const double d = r.joints[66 * 8 + 3 * j + k] - r.joints[3 * j + k];
            d2 += d * d;
        }
        e0 += std::sqrt(d2);
    }
    CHECK(pair.error_cm[0] == doctest::Approx(100 * e0 / 22).epsilon(1e-5));
    CHECK(pair.error_cm[0] > 1.0);
    // An SMPL BVH (our writer) against the prediction file: 60 vs 50 frames -> 50, with a notice.
    const std::string bvh = tmp_path("viewer.bvh");
    io::write_bvh(bvh, sk, r.local, r.root, 30.0);
    const io::ViewerMotion b = io::load_viewer_motion(bvh, io::ViewerRole::truth);
    CHECK(b.frames == 60);
    CHECK(b.parents == t.parents);
    double worst = 0;
    for (size_t i = 0; i < t.positions.size(); ++i) worst = std::max(worst, std::fabs(b.positions[i] - t.positions[i]));
    CHECK(worst < 1e-4);
    const io::ViewerPair mixed = io::match_viewer_motions(p, b);
    CHECK(mixed.frames == 50);
    CHECK(mixed.notice == "pred has 50 frames and truth 60; showing the first 50");
    // Another hierarchy (CMU, 31 joints) cannot be paired with the SMPL body.
    const io::ViewerMotion cmu = io::load_viewer_motion(data_dir() + "/bvh/cmu_01_01_first120.bvh", io::ViewerRole::truth);
    CHECK(cmu.joints() == 31);
    CHECK(error_of([&] { io::match_viewer_motions(p, cmu); }).find("has 22 joints, truth") != std::string::npos);
    CHECK(error_of([&] { io::load_viewer_motion("x.csv", io::ViewerRole::pred); }).find("expected a .bvh file") != std::string::npos);
    const std::string only_truth = tmp_path("only_truth.npz");
    io::write_npz(only_truth, {{"true_joints", io::make_npy({1, 22, 3}, std::vector<double>(66, 0.0).data())}});
    CHECK(error_of([&] { io::load_viewer_motion(only_truth, io::ViewerRole::pred); }).find("no array 'pred_joints'") != std::string::npos);
    // Frame rate of prediction files: --fps, else index.json beside the file, else 30.
    CHECK(p.fps == 30.0);
    const std::string pdir = tmp_path("preds_dir");
    std::filesystem::create_directories(pdir);
    std::filesystem::copy_file(npz, pdir + "/0_seq.npz", std::filesystem::copy_options::overwrite_existing);
    {
        std::ofstream idx(pdir + "/index.json");
        idx << R"({"format": "sparsepose-predictions", "version": 1, "model": "m", "sequences": [{"name": "a", "file": "1_other.npz", "frames": 50, "fps": 24.0}, {"name": "b", "file": "0_seq.npz", "frames": 50, "fps": 60.0}]})";
    }
    CHECK(io::load_viewer_motion(pdir + "/0_seq.npz", io::ViewerRole::pred).fps == 60.0);
    io::ViewerLoadOptions fps25;
    fps25.npz_fps = 25;
    CHECK(io::load_viewer_motion(pdir + "/0_seq.npz", io::ViewerRole::pred, fps25).fps == 25.0);
    {
        std::ofstream idx(pdir + "/index.json");
        idx << "{not json";
    }
    // An unreadable index is an error naming it (it used to be ignored silently, giving 30 fps).
    CHECK(has(error_of([&] { io::load_viewer_motion(pdir + "/0_seq.npz", io::ViewerRole::pred); }),
              "predictions index " + pdir + "/index.json: not valid JSON"));
    std::filesystem::remove_all(pdir);
    // The page: self-contained, both colours, the data.
    const std::string html = io::viewer_html(mixed, "a <test> title");
    CHECK(html.find("<title>a &lt;test&gt; title</title>") != std::string::npos);
    CHECK(html.find("#e6550d") != std::string::npos);
    CHECK(html.find("#3182bd") != std::string::npos);
    CHECK(html.find("\"frames\":50") != std::string::npos);
    CHECK(html.find("showing the first 50") != std::string::npos);
    CHECK(html.find("src=") == std::string::npos);   // no external script or image
    CHECK(html.find("http") == std::string::npos);   // no network address at all
    CHECK(html.find("<link") == std::string::npos);
    const std::string out = tmp_path("view.html");
    io::write_viewer_html(out, mixed);
    CHECK(std::filesystem::file_size(out) == io::viewer_html(mixed).size());
    for (const std::string& f : {npz, bvh, only_truth, out}) std::remove(f.c_str());
}

// The inputs of the browser test (tests/viewer_browser_test.sh): tests/data/viewer/predictions.npz
// (true_joints = 50 frames of CMU 01_01 at 30 fps, pred_joints = the same 8 frames later) and
// tests/data/viewer/truth.bvh (60 frames of the same motion, our writer). SPARSEPOSE_REGENERATE_TEST_DATA=1
// rewrites them; otherwise the committed copies must still load and agree with the data they came from.
TEST_CASE("viewer: the committed browser-test inputs agree with their source motion") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const RealMotion r = real_motion(0, 60, 4);
    const std::string dir = data_dir() + "/viewer/";
    const char* regen = std::getenv("SPARSEPOSE_REGENERATE_TEST_DATA");
    if (regen && std::string(regen) == "1") {
        std::filesystem::create_directories(dir);
        const std::string npz = write_predictions("pred_regen.npz", r, 50, 8);
        std::filesystem::copy_file(npz, dir + "predictions.npz", std::filesystem::copy_options::overwrite_existing);
        std::remove(npz.c_str());
        io::BvhWriteOptions o;
        o.decimals = 5;
        io::write_bvh(dir + "truth.bvh", sk, r.local, r.root, 30.0, o);
    }
    const io::ViewerMotion p = io::load_viewer_motion(dir + "predictions.npz", io::ViewerRole::pred);
    const io::ViewerMotion t = io::load_viewer_motion(dir + "predictions.npz", io::ViewerRole::truth);
    const io::ViewerMotion b = io::load_viewer_motion(dir + "truth.bvh", io::ViewerRole::truth);
    REQUIRE(p.frames == 50);
    REQUIRE(t.frames == 50);
    REQUIRE(b.frames == 60);
    double worst = 0;
    for (int64_t i = 0; i < 50 * 66; ++i) {
        worst = std::max(worst, std::fabs(t.positions[static_cast<size_t>(i)] - r.joints[i]));
        worst = std::max(worst, std::fabs(p.positions[static_cast<size_t>(i)] - r.joints[i + 8 * 66]));
    }
    for (int64_t i = 0; i < 60 * 66; ++i) worst = std::max(worst, std::fabs(b.positions[static_cast<size_t>(i)] - r.joints[i]));
    CHECK(worst < 1e-4);
}
}  // namespace test_io_bvh
