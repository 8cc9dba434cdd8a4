// sparsepose devices (tools/cmd_devices.hpp, runtime/device_recording.hpp: motion_device_samples) and its round
// trip through sparsepose track, for every caller frame.
// Where the expected numbers come from:
//  - `track INPUT.npz` (the AMASS adapter, the path `track` == `eval` is tested on in test_cmd_track_eval.cpp):
//    `track` of the CSV that `devices` wrote, with the same frame and offsets, must give the same body (internal
//    frame) within 1 mm when the file's rate is a multiple of 30 fps (the 30 fps ticks fall on samples);
//  - the device poses themselves against FK of the recording by hand (joint = device with the offset applied).
// Models: data/models/tiny_tracker.safetensors (random weights: any weights show the equality).
#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sparsepose/io/pose_stream.hpp>

#include "../tools/cmd_devices.hpp"
#include "../tools/cmd_track.hpp"

namespace test_cmd_devices {

namespace fs = std::filesystem;
using namespace sparsepose;
using namespace sparsepose::runtime;

inline std::string src() { return SPARSEPOSE_SOURCE_DIR; }
inline std::string model() { return src() + "/data/models/tiny_tracker.safetensors"; }

inline fs::path tmp(const std::string& name) {
    static int counter = 0;
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    return fs::temp_directory_path() / ("sparsepose_test_cmd_devices_" + std::to_string(stamp) + "_" + std::to_string(counter++) + "_" + name);
}

struct Track {
    std::vector<io::PoseFrame> frames;
    std::string frame;
};
inline Track read_jsonl(const std::string& path) {
    std::ifstream in(path);
    io::PoseStreamReader r(in, path);
    Track t;
    t.frame = r.frame();
    io::PoseFrame f;
    while (r.read(f)) t.frames.push_back(f);
    return t;
}

struct Diff {
    double pos = 0, rot = 0;
    size_t frames = 0;
};
// Global joint positions and local rotations of two tracks, both mapped to the internal frame (a's floor
// height removed).
inline Diff compare(const Track& a, const Track& b, double a_floor) {
    const FrameMap ma(parse_frame(a.frame)), mb(parse_frame(b.frame));
    Diff d;
    d.frames = std::min(a.frames.size(), b.frames.size());
    for (size_t i = 0; i < d.frames; ++i) {
        for (int j = 0; j < 22; ++j) {
            const auto& pa = a.frames[i].global_positions[j];
            const auto& pb = b.frames[i].global_positions[j];
            body::Vec3<double> A = ma.position_to_internal(body::Vec3<double>(pa[0], pa[1], pa[2]));
            A.y() -= a_floor;
            const body::Vec3<double> B = mb.position_to_internal(body::Vec3<double>(pb[0], pb[1], pb[2]));
            d.pos = std::max(d.pos, (A - B).norm());
            const body::Mat3<double> RA = ma.rotation_to_internal(xyzw_to_matrix(a.frames[i].local_quaternions[j].data()));
            const body::Mat3<double> RB = mb.rotation_to_internal(xyzw_to_matrix(b.frames[i].local_quaternions[j].data()));
            d.rot = std::max(d.rot, (RA - RB).cwiseAbs().maxCoeff());
        }
    }
    return d;
}

inline int run(const cli::Command& c, const std::vector<std::string>& a) { return c.run(a); }

}  // namespace test_cmd_devices

TEST_CASE("devices -> track round trip: every frame, with and without offsets, equals track of the .npz") {
    namespace t = test_cmd_devices;
    using namespace sparsepose;
    // The four AMASS files of the default test split plus one pack sequence (rates: see the MESSAGE lines).
    const std::vector<std::string> inputs = {
        t::src() + "/data/amass_smplh/human_body_prior__amass_sample.npz",
        t::src() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz",
        t::src() + "/data/amass_smplh/sup__dance_sync_poses__9666f22b.npz",
        t::src() + "/data/amass_smplh/sup__walking_01_poses__d60eda83.npz",
        t::src() + "/data/mosh_smpl/sup_history_smpl_qpose_pack.npz:female_1455_DropJump_qpose",
    };
    const cli::Command track = cli::track_command(), devices = cli::devices_command();
    for (const std::string& in : inputs) {
        CAPTURE(in);
        const double fps = runtime::load_motion_input(in).fps;
        const bool multiple = std::fabs(fps / 30.0 - std::round(fps / 30.0)) < 1e-9;
        const t::fs::path ref = t::tmp("ref.jsonl");
        REQUIRE(t::run(track, {"--model", t::model(), "--input", in, "--out", ref.string(), "--quiet", "--threads", "1"}) == 0);
        const t::Track want = t::read_jsonl(ref.string());
        for (const char* frame : {"openxr", "unity", "amass", "internal"}) {
            for (const char* offsets : {"none", "vr"}) {
                CAPTURE(frame);
                CAPTURE(offsets);
                const t::fs::path csv = t::tmp("d.csv"), out = t::tmp("o.jsonl");
                REQUIRE(t::run(devices, {in, "--frame", frame, "--offsets", offsets, "--floor", "0.25", "--out", csv.string(), "--quiet"}) == 0);
                REQUIRE(t::run(track, {"--model", t::model(), "--input", csv.string(), "--frame", frame, "--offsets", offsets,
                                       "--floor", "0.25", "--out", out.string(), "--quiet", "--threads", "1"}) == 0);
                const t::Track got = t::read_jsonl(out.string());
                CHECK(got.frame == frame);
                CHECK(got.frames.size() == want.frames.size());
                const t::Diff d = t::compare(got, want, 0.25);
                MESSAGE(in.substr(in.rfind('/') + 1) << " (" << fps << " fps) " << std::string(frame) << " offsets " << std::string(offsets) << ": "
                                                     << d.frames << " frames, max joint diff " << d.pos * 1e3
                                                     << " mm, local rotation " << d.rot);
                if (multiple) {
                    CHECK(d.pos < 1e-3);
                    CHECK(d.rot < 1e-3);
                } else {
                    CHECK(d.pos < 0.02);  // the measured bound of non-multiple rates (docs/tracker.md)
                }
                t::fs::remove(csv);
                t::fs::remove(out);
            }
        }
        t::fs::remove(ref);
    }
}

TEST_CASE("devices -> track at rates that are not multiples of 30 fps: the measured bound") {
    // devices --fps 50 / 72 / 100 resamples the joint angles to that rate; track then interpolates device poses
    // between samples to its 30 fps ticks, where track FILE.npz interpolates joint angles at the ticks. The
    // difference is the interpolation error of the device poses, seen through the model (tiny random model
    // here; measured with it and with a trained tiny run on these files: <= 3.1 mm for the walk, <= 8.7 mm for
    // the dance, up to 80 mm for the fast moves of human_body_prior's sample at 50 Hz: docs/tracker.md).
    namespace t = test_cmd_devices;
    using namespace sparsepose;
    const cli::Command track = cli::track_command(), devices = cli::devices_command();
    const std::string in = t::src() + "/data/amass_smplh/sup__walking_01_poses__d60eda83.npz";
    const t::fs::path ref = t::tmp("ref.jsonl");
    REQUIRE(t::run(track, {"--model", t::model(), "--input", in, "--out", ref.string(), "--quiet", "--threads", "1"}) == 0);
    const t::Track want = t::read_jsonl(ref.string());
    for (const char* fps : {"50", "72", "100"}) {
        CAPTURE(fps);
        const t::fs::path csv = t::tmp("d.csv"), out = t::tmp("o.jsonl");
        REQUIRE(t::run(devices, {in, "--frame", "openxr", "--fps", fps, "--out", csv.string(), "--quiet"}) == 0);
        REQUIRE(t::run(track, {"--model", t::model(), "--input", csv.string(), "--frame", "openxr", "--out", out.string(), "--quiet",
                               "--threads", "1"}) == 0);
        const t::Diff d = t::compare(t::read_jsonl(out.string()), want, 0.0);
        MESSAGE("walking_01 devices at " << std::string(fps) << " Hz: max joint diff " << d.pos * 1e3 << " mm");
        CHECK(d.frames == want.frames.size());
        CHECK(d.pos < 5e-3);  // measured 1.3 / 0.9 / 0.7 mm
        t::fs::remove(csv);
        t::fs::remove(out);
    }
    t::fs::remove(ref);
}

TEST_CASE("devices: the device poses are the joints with the offsets removed, in the caller's frame") {
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const std::string in = test_cmd_devices::src() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz";
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    MotionDeviceOptions internal;
    internal.frame = Frame::internal;
    internal.fps = 0;
    const std::vector<DeviceSample> joints = motion_device_samples(load_motion_input(in), sk, internal);
    for (Frame f : {Frame::openxr, Frame::unity, Frame::amass}) {
        CAPTURE(frame_name(f));
        MotionDeviceOptions o;
        o.frame = f;
        o.fps = 0;
        o.offsets = DeviceOffsets::vr_estimates();
        o.floor_height = -1.5;
        const std::vector<DeviceSample> dev = motion_device_samples(load_motion_input(in), sk, o);
        REQUIRE(dev.size() == joints.size());
        const FrameMap map(f);
        double worst = 0;
        for (size_t i = 0; i < dev.size(); i += 7) {
            CHECK(dev[i].t == doctest::Approx(joints[i].t));
            for (int k = 0; k < 3; ++k) {
                RigidPose d;
                d.R = map.rotation_to_internal(Eigen::Map<const body::Mat3<double>>(dev[i].device[k].matrix));
                d.p = map.position_to_internal(Eigen::Map<const body::Vec3<double>>(dev[i].device[k].position));
                d.p.y() += 1.5;
                const RigidPose j = apply_device_offset(d, o.offsets[k]);
                const body::Mat3<double> Rj = Eigen::Map<const body::Mat3<double>>(joints[i].device[k].matrix);
                worst = std::max(worst, (j.p - Eigen::Map<const body::Vec3<double>>(joints[i].device[k].position)).norm());
                worst = std::max(worst, (j.R - Rj).cwiseAbs().maxCoeff());
            }
        }
        CHECK(worst < 1e-12);
    }
    // The amass frame, zero offsets: a device's rotation is G M (the joint rotation G with its local axes
    // re-expressed in the amass device convention), not G: the head of a standing body looks along AMASS +X
    // with its up axis +Z when the body faces +X.
    MotionDeviceOptions am;
    am.fps = 0;
    const std::vector<DeviceSample> a = motion_device_samples(load_motion_input(in), sk, am);
    const body::Mat3<double> R = Eigen::Map<const body::Mat3<double>>(a[0].device[0].matrix);
    const body::Mat3<double> Rint = FrameMap(Frame::amass).rotation_to_internal(R);
    const body::Mat3<double> Gint = Eigen::Map<const body::Mat3<double>>(joints[0].device[0].matrix);
    CHECK((Rint - Gint).cwiseAbs().maxCoeff() < 1e-12);
    CHECK(R.col(2).z() > 0.8);  // the device's up axis (local +Z in the amass convention) points up (AMASS +Z)
}

TEST_CASE("devices: usage and input errors") {
    namespace t = test_cmd_devices;
    using namespace sparsepose;
    const cli::Command devices = cli::devices_command();
    auto err = [&](const std::vector<std::string>& a) {
        try {
            devices.run(a);
        } catch (const cli::UsageError& e) {
            return std::string(e.what());
        } catch (const Error& e) {
            return std::string("error: ") + e.what();
        }
        return std::string();
    };
    const std::string npz = t::src() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz";
    const std::string pack = t::src() + "/data/mosh_smpl/sup_history_smpl_qpose_pack.npz";
    CHECK(err({npz, "--out", "x.csv"}).find("missing required option --frame") == 0);
    CHECK(err({npz, "--frame", "gl", "--out", "x.csv"}).find("--frame: frame: unknown coordinate frame 'gl'") == 0);
    CHECK(err({npz, "--frame", "openxr", "--offsets", "big", "--out", "x.csv"}) == "--offsets must be none or vr, got 'big'");
    CHECK(err({"x.csv", "--frame", "openxr", "--out", "y.csv"}).find("INPUT must be an .npz") == 0);
    CHECK(err({pack, "--frame", "openxr", "--out", "y.csv"}).find("a MoSh pack of") != std::string::npos);
    CHECK(err({pack + ":no_such_sequence", "--frame", "openxr", "--out", "y.csv"}).find("the pack has no sequence 'no_such_sequence'") !=
          std::string::npos);
    CHECK(err({t::src() + "/data/no_such.npz", "--frame", "openxr", "--out", "y.csv"}).find("error: ") == 0);
}

TEST_CASE("docs/tracker.md worked example: one headset pose in every frame") {
    using namespace sparsepose;
    using namespace sparsepose::runtime;
    const double h = std::sqrt(0.5);
    const double p_int[3] = {0.2, 1.6, 0.5}, q_int[4] = {0, h, 0, h};
    struct Row {
        Frame f;
        double p[3], q[4];
    };
    const Row rows[] = {{Frame::internal, {0.2, 1.6, 0.5}, {0, h, 0, h}},
                        {Frame::amass, {0.5, 0.2, 1.6}, {0, 0, h, h}},
                        {Frame::openxr, {-0.2, 1.6, -0.5}, {0, h, 0, h}},
                        {Frame::unity, {-0.2, 1.6, 0.5}, {0, -h, 0, h}}};
    for (const Row& r : rows) {
        CAPTURE(frame_name(r.f));
        const FrameMap m(r.f);
        double p[3], q[4];
        m.position_from_internal(p_int, p);
        m.quaternion_from_internal(q_int, q);
        for (int a = 0; a < 3; ++a) CHECK(p[a] == doctest::Approx(r.p[a]).epsilon(1e-12));
        for (int a = 0; a < 4; ++a) CHECK(q[a] == doctest::Approx(r.q[a]).epsilon(1e-12));
        // "looks along": the frame's forward axis turned by the rotation is the body's left axis, +X internally.
        const body::Vec3<double> fwd_caller = m.position_from_internal(body::Vec3<double>(0, 0, 1));
        const body::Vec3<double> look = xyzw_to_matrix(q) * fwd_caller;
        CHECK((m.position_to_internal(look) - body::Vec3<double>(1, 0, 0)).norm() < 1e-12);
    }
}
