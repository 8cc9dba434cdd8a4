// data/amass.hpp, data/y_up.hpp, data/resample.hpp: loading every bundled AMASS file and every MoSh pack
// sequence, the frame change, both resamplers, and the loader's errors.
// Expected numbers: frame counts, rates and genders from the data's provenance notes (copied into
// data/README.md); the frame change is checked against forward kinematics (M applied to every world
// joint); interpolation against hand-derived rotations; stride factors against Python's
// int() / round() by hand (round(2.5) = 2, round(3.5) = 4).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/resample.hpp>
#include <sparsepose/data/y_up.hpp>
#include <string>
#include "test_util.hpp"

namespace test_data_amass {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
const std::string kData = SPARSEPOSE_SOURCE_DIR "/data";
const std::string kShared = extra_data_dir().value_or(fs::path("no-extra-data")).string();
const std::string kPack = "/mosh_smpl/sup_history_smpl_qpose_pack.npz";

// A fresh path per call: ctest runs test cases as parallel processes, and a fixed name let two of them
// overwrite each other's file between write and load.
std::string tmp(const std::string& name) { return unique_temp_path("test_amass", name).string(); }
io::NpyArray f8(const std::vector<int64_t>& shape, const std::vector<double>& v) { return io::make_npy(shape, v.data()); }
io::NpyArray str(const std::string& s) {
    io::NpyArray a;
    a.dtype = "|S" + std::to_string(s.size());
    a.bytes.assign(s.begin(), s.end());
    return a;
}
// A small AMASS-style file: n frames of `width`-wide poses with recognisable values.
std::vector<std::pair<std::string, io::NpyArray>> fake_amass(int64_t n, int64_t width, const std::string& gender = "female",
                                                             double fps = 60.0) {
    std::vector<double> poses(static_cast<size_t>(n * width)), trans(static_cast<size_t>(n * 3)), betas(10, 0.5);
    for (size_t i = 0; i < poses.size(); ++i) poses[i] = 0.001 * static_cast<double>(i % 997);
    for (size_t i = 0; i < trans.size(); ++i) trans[i] = 0.01 * static_cast<double>(i);
    return {{"poses", f8({n, width}, poses)},
            {"trans", f8({n, 3}, trans)},
            {"betas", f8({10}, betas)},
            {"gender", str(gender)},
            {"mocap_framerate", f8({}, {fps})}};
}
void set(std::vector<std::pair<std::string, io::NpyArray>>& arrays, const std::string& key, io::NpyArray a) {
    for (auto& [k, v] : arrays)
        if (k == key) {
            v = std::move(a);
            return;
        }
    arrays.emplace_back(key, std::move(a));
}
void drop(std::vector<std::pair<std::string, io::NpyArray>>& arrays, const std::string& key) {
    for (size_t i = 0; i < arrays.size(); ++i)
        if (arrays[i].first == key) arrays.erase(arrays.begin() + static_cast<std::ptrdiff_t>(i));
}
std::string load_error(const std::vector<std::pair<std::string, io::NpyArray>>& arrays) {
    const std::string p = tmp("bad.npz");
    io::write_npz(p, arrays);
    std::string e = error_of([&] { load_amass(p); });
    std::remove(p.c_str());
    return e;
}
std::vector<std::string> npz_files(const std::string& dir) {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().extension() == ".npz") out.push_back(e.path().string());
    std::sort(out.begin(), out.end());
    return out;
}
}  // namespace

TEST_CASE("amass: every bundled SMPL+H file loads") {
    // (The full copies in the extra data are checked by test_data_amass_shared, a "long" test.)
    for (const std::string& root : {kData}) {
        if (!fs::exists(root + "/amass_smplh")) {
            MESSAGE("no " << root << "/amass_smplh, skipped");
            continue;
        }
        const auto files = npz_files(root + "/amass_smplh");
        CHECK(files.size() == 32);
        double seconds = 0;
        for (const auto& path : files) {
            CAPTURE(path);
            AmassFileInfo info = inspect_amass(path);
            CHECK(info.kind == AmassFileKind::smplh);
            Motion m = load_amass(path, "x");
            CHECK(m.model == "smplh");
            CHECK(m.betas.size() == 16);
            CHECK((m.fps == 60.0 || m.fps == 120.0));
            CHECK(m.frames() == m.source_frames);
            CHECK(m.poses.size() == static_cast<size_t>(m.frames()) * 66);
            seconds += static_cast<double>(m.frames()) / m.fps;
        }
        CHECK(seconds == doctest::Approx(137.7).epsilon(0.001));  // data/README.md: 137.7 s in 32 files
    }
    // Per-file facts from data/README.md.
    Motion cmu = load_amass(kData + "/amass_smplh/skel__CMU_01_01.npz", "amass_smplh/skel__CMU_01_01.npz");
    CHECK(cmu.name == "amass_smplh/skel__CMU_01_01.npz");
    CHECK(cmu.frames() == 2751);
    CHECK(cmu.gender == body::BodyModel::male);  // <U4 'male'
    CHECK(cmu.betas[0] == -0.26276120134648573);
    Motion punch = load_amass(kData + "/amass_smplh/sup__punching_poses__f0464c73.npz");
    CHECK(punch.frames() == 234);
    CHECK(punch.gender == body::BodyModel::female);  // |S6 'female'
    CHECK(punch.fps == 60.0);
    CHECK(punch.source_fps != 60.0);  // stored as 59.9999885559082
    CHECK(punch.source_fps == doctest::Approx(59.9999885559082).epsilon(1e-12));
    // The body joints are the first 66 columns of the file's poses, untouched.
    io::NpzFile raw(kData + "/amass_smplh/skel__CMU_01_01.npz");
    const auto p = raw.read("poses").to_double();
    CHECK(cmu.poses[0] == p[0]);
    CHECK(cmu.poses[65] == p[65]);
    CHECK(cmu.poses[66] == p[156]);
    CHECK(cmu.poses[2750 * 66 + 65] == p[2750 * 156 + 65]);
}

TEST_CASE("amass: every MoSh pack sequence loads") {
    for (const std::string& root : {kData}) {
        if (!fs::exists(root + kPack)) continue;
        AmassFileInfo info = inspect_amass(root + kPack);
        CHECK(info.kind == AmassFileKind::mosh_pack);
        REQUIRE(info.sequences.size() == 366);
        MoshPack pack(root + kPack, "mosh_smpl/sup_history_smpl_qpose_pack.npz");
        REQUIRE(pack.size() == 366);
        int64_t rows = 0, male = 0;
        double seconds = 0;
        for (int64_t i = 0; i < pack.size(); ++i) {
            Motion m = pack.sequence(i);
            CHECK(m.model == "smpl");
            CHECK(m.betas.size() == 10);
            rows += m.frames();
            seconds += static_cast<double>(m.frames()) / m.fps;
            male += m.gender == body::BodyModel::male;
        }
        CHECK(rows == 107839);                                      // data/README.md: poses (107839, 72)
        CHECK(seconds == doctest::Approx(902.06).epsilon(0.0001));  // 902.06 s
        CHECK(male == 313);  // 313 male / 53 female (counted from seq_gender with Python zipfile + struct)
        const int64_t k = pack.find("female_1912_DropJump_qpose");
        REQUIRE(k >= 0);
        CHECK(pack.sequence(k).name == "mosh_smpl/sup_history_smpl_qpose_pack.npz:female_1912_DropJump_qpose");
        CHECK(pack.sequence(k).gender == body::BodyModel::female);
        CHECK(pack.find("no such sequence") == -1);
        CHECK(has(error_of([&] { pack.sequence(366); }), "outside [0, 366)"));
        CHECK(has(error_of([&] { load_amass(root + kPack); }), "MoSh pack"));
    }
}

TEST_CASE("amass: SMPL (72) files drop the two hand joints") {
    const std::string p = tmp("smpl72.npz");
    io::write_npz(p, fake_amass(5, 72, "male", 120.00004577636719));
    CHECK(inspect_amass(p).kind == AmassFileKind::smpl);
    Motion m = load_amass(p);
    CHECK(m.model == "smpl");
    CHECK(m.frames() == 5);
    CHECK(m.fps == 120.0);
    CHECK(m.gender == body::BodyModel::male);
    // Row t of the file starts at value index 72 t; joint 21's last value is column 65.
    CHECK(m.pose(3)[0] == 0.001 * static_cast<double>((3 * 72) % 997));
    CHECK(m.pose(3)[65] == 0.001 * static_cast<double>((3 * 72 + 65) % 997));
    std::remove(p.c_str());
}

TEST_CASE("amass errors: SMPL-X files are rejected") {
    auto a = fake_amass(4, 165);
    CHECK(has(load_error(a), "an SMPL-X file (poses [4, 165] = 55 joints x 3)"));
    CHECK(has(load_error(a), "SMPL+H G"));
    auto b = fake_amass(4, 156);
    set(b, "surface_model_type", str("smplx"));
    CHECK(has(load_error(b), "an SMPL-X file (surface_model_type 'smplx')"));
    auto c = fake_amass(4, 156);
    drop(c, "mocap_framerate");
    set(c, "mocap_frame_rate", f8({}, {120.0}));
    CHECK(has(load_error(c), "'mocap_frame_rate'"));
    if (fs::exists(kShared + "/amass_smplx/human_body_prior_v0__amass_sample_smplx.npz")) {
        const std::string real = kShared + "/amass_smplx/human_body_prior_v0__amass_sample_smplx.npz";
        CHECK(has(error_of([&] { load_amass(real); }), "an SMPL-X file (poses [1000, 165]"));
        CHECK(has(error_of([&] { inspect_amass(real); }), "SMPL-X"));
    }
}

TEST_CASE("amass errors: missing field") {
    auto a = fake_amass(4, 156);
    drop(a, "trans");
    CHECK(has(load_error(a), "missing field 'trans' (the file has: poses, betas, gender, mocap_framerate)"));
}
TEST_CASE("amass errors: trans does not match poses") {
    auto a = fake_amass(4, 156);
    set(a, "trans", f8({3, 3}, std::vector<double>(9, 0.0)));
    CHECK(has(load_error(a), "field 'trans' has shape [3, 3]; expected [4, 3]"));
}
TEST_CASE("amass errors: unsupported pose width") {
    CHECK(has(load_error(fake_amass(4, 99)), "field 'poses' has shape [4, 99]; expected [N, 156] (SMPL+H) or [N, 72]"));
}
TEST_CASE("amass errors: no frames") { CHECK(has(load_error(fake_amass(0, 156)), "no frames")); }
TEST_CASE("amass errors: non-finite pose") {
    auto a = fake_amass(4, 156);
    std::vector<double> poses(4 * 156, 0.0);
    poses[2 * 156 + 7] = std::nan("");
    set(a, "poses", f8({4, 156}, poses));
    CHECK(has(load_error(a), "field 'poses' frame 2 column 7 is not finite"));
}
TEST_CASE("amass errors: unknown gender") {
    auto a = fake_amass(4, 156);
    set(a, "gender", str("robot"));
    CHECK(has(load_error(a), "unknown gender 'robot'"));
}
TEST_CASE("amass errors: gender that is not a string") {
    auto a = fake_amass(4, 156);
    set(a, "gender", f8({}, {1.0}));
    CHECK(has(load_error(a), "field 'gender' should be one string"));
}
TEST_CASE("amass errors: bad frame rate") {
    CHECK(has(load_error(fake_amass(4, 156, "male", 0.0)), "field 'mocap_framerate' is 0"));
}
TEST_CASE("amass errors: pack index out of range, duplicate names") {
    auto pack = [](std::vector<double> start, std::vector<double> len, std::vector<std::string> names) {
        const int64_t S = static_cast<int64_t>(start.size());
        std::vector<int64_t> s64(start.begin(), start.end()), l64(len.begin(), len.end());
        io::NpyArray s, l;
        s.dtype = l.dtype = "<i8";
        s.shape = l.shape = {S};
        s.bytes.resize(static_cast<size_t>(8 * S));
        l.bytes.resize(static_cast<size_t>(8 * S));
        std::memcpy(s.bytes.data(), s64.data(), s.bytes.size());  // little-endian host (x86 / arm)
        std::memcpy(l.bytes.data(), l64.data(), l.bytes.size());
        io::NpyArray n, g;
        n.dtype = g.dtype = "|S8";
        n.shape = g.shape = {S};
        for (int64_t i = 0; i < S; ++i) {
            std::string a = names[static_cast<size_t>(i)], b = "male";
            a.resize(8, '\0');
            b.resize(8, '\0');
            n.bytes.insert(n.bytes.end(), a.begin(), a.end());
            g.bytes.insert(g.bytes.end(), b.begin(), b.end());
        }
        const std::string p = tmp("pack.npz");
        io::write_npz(p, {{"poses", f8({10, 72}, std::vector<double>(720, 0.0))},
                          {"trans", f8({10, 3}, std::vector<double>(30, 0.0))},
                          {"seq_start", s},
                          {"seq_len", l},
                          {"seq_fps", f8({S}, std::vector<double>(static_cast<size_t>(S), 120.0))},
                          {"seq_betas", f8({S, 10}, std::vector<double>(static_cast<size_t>(10 * S), 0.0))},
                          {"seq_gender", g},
                          {"seq_name", n}});
        std::string e = error_of([&] { MoshPack pk(p, "pk.npz"); });
        std::remove(p.c_str());
        return e;
    };
    CHECK(pack({0, 5}, {5, 5}, {"a", "b"}).empty());
    CHECK(has(pack({0, 5}, {5, 6}, {"a", "b"}), "sequence 1 ('b'): rows [5, 11) lie outside the 10 pose rows"));
    CHECK(has(pack({0, 5}, {5, 0}, {"a", "b"}), "rows [5, 5)"));
    CHECK(has(pack({0, 5}, {5, 5}, {"a", "a"}), "pack sequence name 'a' appears twice"));
}

TEST_CASE("y_up: the whole body rotates by M (every FK joint), not only the translation") {
    Motion m = load_amass(kData + "/amass_smplh/sup__walking_poses__810f4b68.npz");
    m.poses.resize(40 * 66);
    m.trans.resize(40 * 3);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const int64_t n = m.frames();
    std::vector<double> before(static_cast<size_t>(n) * 66), after(before.size());
    body::forward_kinematics_axis_angle<double>(m.poses.data(), 66, m.trans.data(), n, sk.data(), nullptr, before.data());
    const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
    Motion y = m;
    to_y_up(y, J0);
    CHECK(y.frame == WorldFrame::y_up);
    body::forward_kinematics_axis_angle<double>(y.poses.data(), 66, y.trans.data(), n, sk.data(), nullptr, after.data());
    double worst = 0;
    for (int64_t i = 0; i < n * 22; ++i) {
        const double* b = before.data() + 3 * i;
        const double* a = after.data() + 3 * i;
        // M (x, y, z) = (y, z, x)
        worst = std::max({worst, std::fabs(a[0] - b[1]), std::fabs(a[1] - b[2]), std::fabs(a[2] - b[0])});
    }
    CHECK(worst < 1e-12);
    // Only the root rotation changed.
    for (int64_t t = 0; t < n; ++t)
        for (int c = 3; c < 66; ++c) REQUIRE(y.pose(t)[c] == m.pose(t)[c]);
    CHECK(has(error_of([&] { to_y_up(y, J0); }), "already in the Y-up frame"));
}

TEST_CASE("resample: 120 and 60 fps to 30 by interpolation pick exact source frames") {
    Motion cmu = load_amass(kData + "/amass_smplh/skel__CMU_01_01.npz");  // 2751 frames at 120
    Motion a = resample_interpolate(cmu, 30.0);
    CHECK(a.fps == 30.0);
    CHECK(a.frames() == 688);  // floor(2750 / 4) + 1
    Motion s = resample_stride(cmu, 30.0);
    CHECK(s.fps == 30.0);
    CHECK(s.frames() == 688);  // len(range(0, 2751, 4))
    CHECK(a.poses == s.poses);
    CHECK(a.trans == s.trans);
    CHECK(a.pose(687)[5] == cmu.pose(2748)[5]);

    Motion walk = load_amass(kData + "/amass_smplh/sup__walking_poses__810f4b68.npz");  // 477 at 59.99999
    Motion wi = resample_interpolate(walk, 30.0);
    CHECK(wi.fps == 30.0);
    CHECK(wi.frames() == 239);  // floor(476 / 2) + 1
    CHECK(wi.pose(238)[10] == walk.pose(476)[10]);
    // The paper code truncates 59.99999 to 59: factor round(59 / 30) = 2, nominal rate 29.5.
    Motion ws = resample_stride(walk, 30.0);
    CHECK(ws.fps == 29.5);
    CHECK(ws.poses == wi.poses);
}

TEST_CASE("resample: interpolation between frames is slerp / lerp (hand-derived)") {
    Motion m;
    m.name = "two frames";
    m.fps = m.source_fps = 1.0;
    m.poses.assign(2 * 66, 0.0);
    m.trans = {0, 0, 0, 2, -4, 6};
    const double half_pi = std::acos(-1.0) / 2;
    m.pose(1)[2] = half_pi;       // root: 90 degrees about z
    m.pose(1)[3 * 5 + 0] = -0.4;  // joint 5: -0.4 rad about x
    m.pose(0)[3 * 7 + 1] = 0.3;   // joint 7: 0.3 -> 0.1 about y
    m.pose(1)[3 * 7 + 1] = 0.1;
    Motion r = resample_interpolate(m, 4.0);  // frames at t = 0, 0.25, 0.5, 0.75, 1
    REQUIRE(r.frames() == 5);
    // Same-axis rotations slerp to the linearly interpolated angle.
    CHECK(r.pose(2)[2] == doctest::Approx(half_pi / 2).epsilon(1e-14));
    CHECK(r.pose(1)[2] == doctest::Approx(half_pi / 4).epsilon(1e-14));
    CHECK(r.pose(3)[3 * 5] == doctest::Approx(-0.3).epsilon(1e-14));
    CHECK(r.pose(1)[3 * 7 + 1] == doctest::Approx(0.25).epsilon(1e-14));
    CHECK(std::fabs(r.pose(2)[0]) < 1e-15);
    CHECK(r.trans[3 * 1 + 0] == 0.5);
    CHECK(r.trans[3 * 3 + 1] == -3.0);
    CHECK(r.trans[3 * 4 + 2] == 6.0);
    // A rotation through more than pi between frames takes the shorter arc: 170 deg -> -170 deg about z
    // passes through 180, not through 0.
    Motion w = m;
    const double d170 = 170.0 * std::acos(-1.0) / 180.0;
    w.pose(0)[2] = d170;
    w.pose(1)[2] = -d170;
    Motion wr = resample_interpolate(w, 2.0);
    const double mid = std::fabs(wr.pose(1)[2]);
    CHECK(mid == doctest::Approx(std::acos(-1.0)).epsilon(1e-12));
}

TEST_CASE("resample: counts and the paper code's stride factors") {
    Motion m;
    m.name = "n";
    m.poses.assign(121 * 66, 0.0);
    m.trans.assign(121 * 3, 0.0);
    m.fps = m.source_fps = 120.0;
    CHECK(resample_interpolate(m, 30.0).frames() == 31);  // 0 .. 1 s inclusive
    CHECK(resample_interpolate(m, 50.0).frames() == 51);
    m.fps = m.source_fps = 30.0;
    CHECK(resample_interpolate(m, 60.0).frames() == 241);  // upsampling
    CHECK(resample_stride(m, 30.0).frames() == 121);        // at the target: unchanged
    m.fps = m.source_fps = 75.0;                            // 75 / 30 = 2.5 -> round half to even = 2
    CHECK(resample_stride(m, 30.0).fps == 37.5);
    CHECK(resample_stride(m, 30.0).frames() == 61);
    m.fps = m.source_fps = 105.0;  // 3.5 -> 4
    CHECK(resample_stride(m, 30.0).fps == 26.25);
    m.fps = m.source_fps = 100.0;  // 3.33 -> 3
    CHECK(resample_stride(m, 30.0).fps == doctest::Approx(100.0 / 3));
    CHECK(parse_resample_method("stride") == ResampleMethod::stride);
    CHECK(has(error_of([] { parse_resample_method("cubic"); }), "unknown method 'cubic'"));
    CHECK(has(error_of([&] { resample_interpolate(m, 0.0); }), "not positive"));
    CHECK(normalize_fps(120.00004577636719) == 120.0);
    CHECK(normalize_fps(59.9999885559082) == 60.0);
    CHECK(normalize_fps(59.94) == 59.94);
}
}  // namespace test_data_amass
