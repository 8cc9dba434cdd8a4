// sparsepose track (tools/cmd_track.hpp) and the device CSV (runtime/device_recording.hpp).
// Where expected numbers come from:
//  - the tool's output against runtime::Tracker run directly on the same samples (the tool must add nothing);
//  - BVH: re-imported through io/bvh_reader.hpp (V's reader), world joint positions equal the tracker's within
//    1e-4 m (the acceptance figure; 6 decimals of degrees in the file);
//  - JSON lines: read back with io::PoseStreamReader, exact (shortest round-trip numbers);
//  - bad CSVs: each error message names the file, the line and the column (hand-made inputs);
//  - tests/data/track/cmu_01_01_openxr.csv: 2 s of CMU 01_01 (the real recording, internal frame -> OpenXR,
//    devices = joints, pushed at uneven 40-50 Hz sample times, the left controller lost for 0.3 s),
//    regenerated with SPARSEPOSE_WRITE_TRACK_CSV=1 (see the last test case).
#include <doctest/doctest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <sparsepose/io/bvh_reader.hpp>

#include "../tools/cmd_track.hpp"
#include "runtime_test_support.hpp"
#include "test_util.hpp"

namespace test_cmd_track {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::runtime;
namespace fs = std::filesystem;

namespace {
fs::path tmp(const std::string& name) { return unique_temp_path("test_cmd_track", name); }
std::string model_file() { return rt_test::source_dir() + "/data/models/tiny_tracker.safetensors"; }
std::string csv_path() { return rt_test::source_dir() + "/tests/data/track/cmu_01_01_openxr.csv"; }

int run_track(const std::vector<std::string>& args) { return cli::track_command().run(args); }

// The samples of the bundled CSV, made from the recording (see the header comment).
std::vector<DeviceSample> make_csv_samples() {
    const rt_test::Recording rec = rt_test::amass_recording(61);
    const FrameMap xr(Frame::openxr);
    std::vector<DeviceSample> out;
    Rng rng(4);
    for (double t = 0; t < 2.0; t += 0.02 + 0.005 * rng.uniform()) {
        // positions / rotations at t: linear / slerp between the two recording frames around it
        const int64_t f = static_cast<int64_t>(t * 30);
        const double a = t * 30 - static_cast<double>(f);
        DeviceSample s;
        s.t = t;
        for (int k = 0; k < 3; ++k) {
            const int j = body::kTrackedJoints[k];
            const body::Vec3<double> p = (1 - a) * Eigen::Map<const body::Vec3<double>>(rec.pos(f, j)) +
                                         a * Eigen::Map<const body::Vec3<double>>(rec.pos(f + 1, j));
            const body::Mat3<double> R0 = Eigen::Map<const body::Mat3<double>>(rec.rot(f, j));
            const body::Mat3<double> R1 = Eigen::Map<const body::Mat3<double>>(rec.rot(f + 1, j));
            const body::Mat3<double> R = body::slerp<double>(R0, R1, a);
            double q[4];
            matrix_to_xyzw(xr.rotation_from_internal(R), q);
            s.device[k] = DevicePose::from_quaternion(xr.position_from_internal(p).data(), q, !(k == 1 && t > 1.0 && t < 1.3));
        }
        out.push_back(s);
    }
    return out;
}

// The tracker run directly on samples, every tick's pose.
std::vector<BodyPose> direct(const std::vector<DeviceSample>& samples, const TrackerOptions& o) {
    Tracker tr(model_file(), o);
    std::vector<BodyPose> ticks;
    tr.set_tick_callback([&](const BodyPose& p) { ticks.push_back(p); });
    for (const DeviceSample& s : samples) tr.push(s.t, s.device[0], s.device[1], s.device[2]);
    return ticks;
}

std::string error_of(const std::string& csv) {
    std::istringstream in(csv);
    try {
        parse_device_csv(in, "x.csv");
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST_CASE("device CSV: write -> read round trip, any column order, comments, nan") {
    const std::vector<DeviceSample> s = make_csv_samples();
    std::stringstream ss;
    write_device_csv(ss, s);
    const std::vector<DeviceSample> back = parse_device_csv(ss, "mem");
    REQUIRE(back.size() == s.size());
    for (size_t i = 0; i < s.size(); ++i) {
        CHECK(back[i].t == s[i].t);
        for (int k = 0; k < 3; ++k) {
            for (int a = 0; a < 3; ++a) CHECK(back[i].device[k].position[a] == s[i].device[k].position[a]);
            for (int a = 0; a < 4; ++a) CHECK(back[i].device[k].quaternion[a] == s[i].device[k].quaternion[a]);
            CHECK(back[i].device[k].tracked == s[i].device[k].tracked);
        }
    }
    // Columns in another order, a comment, an empty line, nan and true/false.
    std::vector<std::string> cols = device_csv_columns();
    std::reverse(cols.begin(), cols.end());
    std::string text = "# reversed\n";
    for (size_t i = 0; i < cols.size(); ++i) text += (i ? "," : "") + cols[i];
    text += "\n\n";
    for (size_t i = 0; i < cols.size(); ++i) {
        const std::string& c = cols[i];
        const std::string v = c == "t" ? "0.5" : c.find("tracked") != std::string::npos ? (c[0] == 'l' ? "false" : "true")
                              : c == "head_px" ? "nan" : c.find("_qw") != std::string::npos ? "1" : "0.25";
        text += (i ? ", " : "") + v;
    }
    std::istringstream in(text + "\n");
    const std::vector<DeviceSample> r = parse_device_csv(in, "rev.csv");
    REQUIRE(r.size() == 1);
    CHECK(r[0].t == 0.5);
    CHECK(std::isnan(r[0].device[0].position[0]));
    CHECK(r[0].device[0].position[1] == 0.25);
    CHECK(r[0].device[2].quaternion[3] == 1.0);
    CHECK_FALSE(r[0].device[1].tracked);
    CHECK(r[0].device[2].tracked);
}

TEST_CASE("device CSV: errors name the file, line and column") {
    std::string header;
    for (const std::string& c : device_csv_columns()) header += (header.empty() ? "" : ",") + c;
    std::string row = "0";
    for (int k = 0; k < 3; ++k) row += ",0,1.6,0,0,0,0,1,1";
    CHECK(error_of("") == "track input x.csv: no header line (the file is empty)");
    CHECK(error_of(header + "\n") == "track input x.csv: a header but no samples");
    CHECK(error_of("t,head_px,bogus\n").find("x.csv:1: column 3: unknown column name 'bogus'") != std::string::npos);
    CHECK(error_of("t,t\n").find("x.csv:1: column 2: 't' appears twice") != std::string::npos);
    CHECK(error_of("t,head_px\n").find("x.csv:1: the header has no column 'head_py'") != std::string::npos);
    CHECK(error_of(header + "\n" + row + "\n0.1,1,2\n").find("x.csv:3: 3 values, the header has 25 columns") != std::string::npos);
    std::string bad_num = row;
    bad_num.replace(bad_num.find("1.6"), 3, "1.6x");
    CHECK(error_of("# c\n" + header + "\n" + bad_num + "\n").find("x.csv:3: column 3 (head_py): '1.6x' is not a number") != std::string::npos);
    std::string bad_flag = row.substr(0, row.size() - 1) + "yes";
    CHECK(error_of(header + "\n" + bad_flag + "\n").find("x.csv:2: column 25 (right_tracked): 'yes' is not a tracked flag") !=
          std::string::npos);
    CHECK(error_of(header + "\nnan" + row.substr(1) + "\n").find("column 1 (t): 'nan' is not a finite time") != std::string::npos);
    CHECK_THROWS_WITH_AS(read_device_csv("no_such_file.csv"), doctest::Contains("no_such_file.csv: cannot open"), Error);
}

TEST_CASE("track: the bundled CSV (OpenXR, irregular times, a lost controller) to BVH re-imports with the tracker's joints") {
    const std::vector<DeviceSample> samples = read_device_csv(csv_path());
    TrackerOptions o;
    o.frame = Frame::openxr;
    o.offsets = DeviceOffsets::vr_estimates();  // the tool's default for openxr
    o.calibration.user_height = 1.8;
    const std::vector<BodyPose> want = direct(samples, o);
    REQUIRE(want.size() == 60);  // ticks 0 .. 59 / 30 within 2 s
    const fs::path out = tmp("a.bvh");
    CHECK(run_track({"--model", model_file(), "--input", csv_path(), "--frame", "openxr", "--user-height", "1.8", "--out", out.string(),
                     "--quiet"}) == 0);
    const io::BvhMotion m = io::read_bvh(out.string());
    CHECK(m.frames == 60);
    CHECK(m.fps() == doctest::Approx(30.0));
    const Tensor<double> P = io::bvh_world_positions(m);
    const FrameMap xr(Frame::openxr);
    double worst = 0;
    for (int64_t f = 0; f < m.frames; ++f)
        for (int j = 0; j < 22; ++j) {
            const int bj = m.find_joint(body::joint_name(j));
            REQUIRE(bj >= 0);
            const body::Vec3<double> p = xr.position_to_internal(Eigen::Map<const body::Vec3<double>>(want[f].global_positions[j]));
            for (int k = 0; k < 3; ++k) worst = std::max(worst, std::fabs(P[(f * m.num_joints() + bj) * 3 + k] - p[k]));
        }
    CHECK(worst < 1e-4);
    MESSAGE("BVH re-import vs tracker joints: max " << worst << " m");
    fs::remove(out);
}

TEST_CASE("track: JSON lines in the input's frame, exact") {
    const std::vector<DeviceSample> samples = read_device_csv(csv_path());
    TrackerOptions o;
    o.frame = Frame::openxr;  // --offsets none below
    const std::vector<BodyPose> want = direct(samples, o);
    const fs::path out = tmp("a.jsonl");
    CHECK(run_track({"--model", model_file(), "--input", csv_path(), "--frame", "openxr", "--offsets", "none", "--out", out.string(),
                     "--quiet"}) == 0);
    std::ifstream f(out);
    io::PoseStreamReader r(f, out.string());
    CHECK(r.frame() == "openxr");
    io::PoseFrame pf;
    size_t n = 0;
    while (r.read(pf)) {
        REQUIRE(n < want.size());
        CHECK(pf.time == want[n].time);
        for (int j = 0; j < 22; ++j)
            for (int k = 0; k < 3; ++k) CHECK(pf.global_positions[static_cast<size_t>(j)][static_cast<size_t>(k)] == want[n].global_positions[j][k]);
        CHECK(pf.local_quaternions[3][0] == want[n].local_quaternions[3][0]);
        ++n;
    }
    CHECK(n == want.size());
    fs::remove(out);
}

TEST_CASE("track: an AMASS .npz input (head and wrists from FK, amass frame)") {
    const std::string npz = rt_test::source_dir() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz";
    const fs::path out = tmp("n.bvh");
    CHECK(run_track({"--model", model_file(), "--input", npz, "--out", out.string(), "--quiet"}) == 0);
    const Tracker probe(model_file());
    const size_t n = amass_device_samples(npz, probe.bundle().skeleton).size();
    CHECK(io::read_bvh(out.string()).frames == static_cast<int64_t>(n));
    fs::remove(out);
}

TEST_CASE("track: usage errors") {
    auto usage = [](const std::vector<std::string>& a) {
        try {
            run_track(a);
        } catch (const cli::UsageError& e) {
            return std::string(e.what());
        } catch (const Error& e) {
            return std::string("error: ") + e.what();
        }
        return std::string();
    };
    const std::string npz = rt_test::source_dir() + "/data/amass_smplh/smplminitask__ACCAD_A1_Stand.npz";
    CHECK(usage({"--input", csv_path(), "--out", "x.bvh"}) == "missing required option --model");
    CHECK(usage({"--model", model_file(), "--input", csv_path(), "--out", "x.txt", "--frame", "openxr"}).find("--out must end in .bvh or .jsonl") == 0);
    CHECK(usage({"--model", model_file(), "--input", csv_path(), "--out", "x.bvh"}).find("missing required option --frame") == 0);
    CHECK(usage({"--model", model_file(), "--input", csv_path(), "--out", "x.bvh", "--frame", "gl"}).find("--frame: frame: unknown coordinate frame 'gl'") == 0);
    CHECK(usage({"--model", model_file(), "--input", npz, "--out", "x.bvh", "--frame", "openxr"}).find("--frame: an AMASS .npz input is in the amass frame") == 0);
    CHECK(usage({"--model", model_file(), "--input", csv_path(), "--out", "x.bvh", "--frame", "openxr", "--offsets", "big"}) ==
          "--offsets must be none or vr, got 'big'");
    CHECK(usage({"--model", model_file(), "--input", csv_path(), "--out", "x.bvh", "--frame", "openxr", "--user-height", "9"}).find("error: calibration: user_height 9 m") == 0);
}

TEST_CASE("tests/data/track/cmu_01_01_openxr.csv is make_csv_samples()") {
    if (std::getenv("SPARSEPOSE_WRITE_TRACK_CSV")) {
        std::ofstream f(csv_path());
        f << "# 2 s of CMU 01_01 (data/amass_smplh/skel__CMU_01_01.npz, AMASS licence: non-commercial research), OpenXR frame,\n"
             "# devices = SMPL joints 15 / 20 / 21 (no offsets), uneven sample times, left controller lost for 0.3 s.\n"
             "# Written by tests/test_cmd_track.cpp (SPARSEPOSE_WRITE_TRACK_CSV=1). Columns: docs/track_input.md.\n";
        write_device_csv(f, make_csv_samples());
    }
    const std::vector<DeviceSample> a = read_device_csv(csv_path()), b = make_csv_samples();
    REQUIRE(a.size() == b.size());
    double worst = 0;
    for (size_t i = 0; i < a.size(); ++i)
        for (int k = 0; k < 3; ++k) {
            for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(a[i].device[k].position[c] - b[i].device[k].position[c]));
            CHECK(a[i].device[k].tracked == b[i].device[k].tracked);
        }
    CHECK(worst < 1e-9);
}
}  // namespace test_cmd_track
