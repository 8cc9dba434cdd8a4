// `sparsepose fk` (tools/cmd_fk.hpp), run in-process through its Command. Expected joints: the SMPL
// reference ground truth (fk_truth, tests/data/README.md, made from the same AMASS files at every second frame
// for 120 fps input): the bundled 16-frame subset (tests/data/fk_truth, frames 100..115 = source frames
// 200..230 of CMU 01_01, 100..115 of sup walking) always, and the full check
// (skel__CMU_01_01.npz --first 0 --count 300 --stride 2, all three bodies) when the extra data exist.
#include <doctest/doctest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <sparsepose/io/npy.hpp>
#include <sparsepose/io/npz.hpp>

#include "../tools/cmd_fk.hpp"
#include "test_util.hpp"

namespace test_cmd_fk {
using namespace sparsepose_test;

using namespace sparsepose;
namespace fs = std::filesystem;

namespace {
fs::path repo() { return source_dir(); }
fs::path test_data() { return test_data_dir(); }
// Unique per call (test cases may run in parallel under ctest -j).
fs::path tmp(const std::string& name) { return unique_temp_path("test_cmd_fk", name); }

int run_fk(const std::vector<std::string>& args) { return cli::fk_command().run(args); }

// Runs the command and returns the kind of failure: "usage", "error" or "" (success).
std::string failure_of(const std::vector<std::string>& args) {
    try {
        run_fk(args);
    } catch (const cli::UsageError& e) {
        return std::string("usage: ") + e.what();
    } catch (const Error& e) {
        return std::string("error: ") + e.what();
    }
    return "";
}

// numpy arrays of the kinds a MoSh pack holds.
io::NpyArray npy_i8(const std::vector<int64_t>& v) {
    io::NpyArray a;
    a.dtype = "<i8";
    a.shape = {static_cast<int64_t>(v.size())};
    for (int64_t x : v)
        for (int b = 0; b < 8; ++b) a.bytes.push_back(static_cast<unsigned char>((static_cast<uint64_t>(x) >> (8 * b)) & 0xFF));
    return a;
}
io::NpyArray npy_u(const std::vector<std::string>& v, int width) {  // <U (UTF-32LE), ASCII input
    io::NpyArray a;
    a.dtype = "<U" + std::to_string(width);
    a.shape = {static_cast<int64_t>(v.size())};
    for (const std::string& s : v)
        for (int c = 0; c < width; ++c) {
            const unsigned char ch = c < static_cast<int>(s.size()) ? static_cast<unsigned char>(s[static_cast<size_t>(c)]) : 0;
            a.bytes.insert(a.bytes.end(), {ch, 0, 0, 0});
        }
    return a;
}

// Writes a two-clip pack (frames 0..19 and 40..69 of `source`, float32, 72-wide SMPL rows, 10 betas)
// and returns the second clip's name.
std::string write_small_pack(const fs::path& path, const fs::path& source) {
    data::Motion m = data::load_amass(source.string());
    const int64_t starts[2] = {0, 40}, lens[2] = {20, 30};
    std::vector<float> poses, trans;
    for (int s = 0; s < 2; ++s)
        for (int64_t f = starts[s]; f < starts[s] + lens[s]; ++f) {
            for (int k = 0; k < 72; ++k) poses.push_back(k < 66 ? static_cast<float>(m.pose(f)[k]) : 0.0f);
            for (int k = 0; k < 3; ++k) trans.push_back(static_cast<float>(m.trans[static_cast<size_t>(3 * f + k)]));
        }
    std::vector<float> betas(20);
    for (int b = 0; b < 10; ++b) betas[static_cast<size_t>(b)] = betas[static_cast<size_t>(10 + b)] = 0.1f * static_cast<float>(b - 4);
    const double fps[2] = {60.0, 60.0};
    io::write_npz(path.string(), {{"poses", io::make_npy({50, 72}, poses.data())},
                                  {"trans", io::make_npy({50, 3}, trans.data())},
                                  {"seq_start", npy_i8({0, 20})},
                                  {"seq_len", npy_i8({20, 30})},
                                  {"seq_fps", io::make_npy({2}, fps)},
                                  {"seq_betas", io::make_npy({2, 10}, betas.data())},
                                  {"seq_gender", npy_u({"male", "female"}, 6)},
                                  {"seq_name", npy_u({"clip_a", "walk_40"}, 8)}});
    return "walk_40";
}

double max_diff(const std::vector<double>& a, const std::vector<double>& b) {
    REQUIRE(a.size() == b.size());
    double d = 0;
    for (size_t i = 0; i < a.size(); ++i) d = std::max(d, std::fabs(a[i] - b[i]));
    return d;
}

// Runs fk and compares with a ground-truth case directory (joints and rotations).
void check_against(const fs::path& input, const fs::path& truth_dir, const std::string& body,
                   const std::vector<std::string>& frames) {
    const fs::path out = tmp("joints.npy"), rots = tmp("rots.npy");
    std::vector<std::string> args = {input.string(), "--body", body, "--out", out.string(), "--rotations", rots.string()};
    args.insert(args.end(), frames.begin(), frames.end());
    REQUIRE(run_fk(args) == 0);
    io::NpyArray j = io::read_npy(out.string()), r = io::read_npy(rots.string());
    const std::vector<double> tj = io::read_npy((truth_dir / "joints_22.npy").string()).to_double();
    const std::vector<double> tr = io::read_npy((truth_dir / "global_rotmats_22.npy").string()).to_double();
    const int64_t n = static_cast<int64_t>(tj.size() / 66);
    CHECK(j.dtype == "<f8");
    CHECK(j.shape == std::vector<int64_t>{n, 22, 3});
    CHECK(r.shape == std::vector<int64_t>{n, 22, 3, 3});
    const double ej = max_diff(j.to_double(), tj), er = max_diff(r.to_double(), tr);
    MESSAGE(input.filename().string() << " --body " << body << " vs " << truth_dir.parent_path().filename().string()
                                      << "/" << truth_dir.filename().string() << ": " << n << " frames, max |joint error| "
                                      << ej << " m, max |rotation error| " << er);
    CHECK(ej < 1e-7);
    CHECK(er < 1e-7);
    fs::remove(out);
    fs::remove(rots);
}
}  // namespace

TEST_CASE("sparsepose fk matches the reference on the bundled frames (all three bodies)") {
    const fs::path cmu = repo() / "data" / "amass_smplh" / "skel__CMU_01_01.npz";
    const fs::path walk = repo() / "data" / "amass_smplh" / "sup__walking_poses__810f4b68.npz";
    REQUIRE(fs::exists(cmu));
    REQUIRE(fs::exists(walk));
    const fs::path t = test_data() / "fk_truth";
    const std::vector<std::string> cmu_frames = {"--first", "200", "--count", "16", "--stride", "2"};
    check_against(cmu, t / "CMU_01_01" / "neutral_beta0", "neutral", cmu_frames);
    check_against(cmu, t / "CMU_01_01" / "male_beta0", "male", cmu_frames);
    check_against(cmu, t / "CMU_01_01" / "gender_betas", "file", cmu_frames);  // male, 16 betas
    const std::vector<std::string> walk_frames = {"--first", "100", "--count", "16"};
    check_against(walk, t / "sup_walking" / "gender_betas", "file", walk_frames);  // female, 16 betas
    check_against(walk, t / "sup_walking" / "neutral_beta0", "neutral", walk_frames);
}

TEST_CASE("sparsepose fk on skel__CMU_01_01.npz --first 0 --count 300 --stride 2 (needs the extra data)") {
    const fs::path shared = extra_data_dir().value_or(fs::path("no-extra-data"));
    if (!fs::exists(shared / "fk_truth" / "CMU_01_01")) {
        MESSAGE("the extra data are not present: full check skipped");
        return;
    }
    const fs::path input = shared / "amass_smplh" / "skel__CMU_01_01.npz";
    const std::vector<std::string> frames = {"--first", "0", "--count", "300", "--stride", "2"};
    check_against(input, shared / "fk_truth" / "CMU_01_01" / "neutral_beta0", "neutral", frames);
    check_against(input, shared / "fk_truth" / "CMU_01_01" / "male_beta0", "male", frames);
    check_against(input, shared / "fk_truth" / "CMU_01_01" / "gender_betas", "file", frames);
}

TEST_CASE("sparsepose fk: frame selection, defaults, MoSh packs") {
    const fs::path walk = repo() / "data" / "amass_smplh" / "sup__walking_poses__810f4b68.npz";
    const fs::path out = tmp("sel.npy");
    // Defaults: every frame (477 in this file), neutral body.
    REQUIRE(run_fk({walk.string(), "--out", out.string()}) == 0);
    io::NpyArray all = io::read_npy(out.string());
    CHECK(all.shape == std::vector<int64_t>{477, 22, 3});
    // Row k is frame F + k S: --first 10 --stride 7 row 3 = frame 31; N defaults to all remaining
    // (frames 10, 17, ..., 472: 67 rows).
    REQUIRE(run_fk({walk.string(), "--out", out.string(), "--first", "10", "--stride", "7"}) == 0);
    io::NpyArray sel = io::read_npy(out.string());
    CHECK(sel.shape == std::vector<int64_t>{67, 22, 3});
    const std::vector<double> a = all.to_double(), s = sel.to_double();
    for (int i = 0; i < 66; ++i) CHECK(s[static_cast<size_t>(3 * 66 + i)] == a[static_cast<size_t>(31 * 66 + i)]);
    // The last frame exactly reachable: --first 476 --count 1.
    CHECK(failure_of({walk.string(), "--out", out.string(), "--first", "476", "--count", "1"}).empty());

    // A MoSh pack sequence by name; the pack needs --sequence. A small pack in the MoSh pack layout
    // (data/amass.hpp) holding two clips cut from the walking file, as SMPL rows (72 values).
    const fs::path pack = tmp("pack.npz");
    const std::string name = write_small_pack(pack, walk);
    REQUIRE(run_fk({pack.string(), "--sequence", name, "--body", "file", "--out", out.string(), "--count", "5"}) == 0);
    io::NpyArray pj = io::read_npy(out.string());
    CHECK(pj.shape == std::vector<int64_t>{5, 22, 3});
    // Same as FK of the loader's motion with its own gender and (10) betas.
    data::MoshPack p(pack.string());
    data::Motion m = p.sequence(p.find(name));
    CHECK(m.betas.size() == 10);
    body::Skeleton sk = body::Skeleton::make(m.gender, m.betas.data(), static_cast<int>(m.betas.size()));
    std::vector<double> G(5 * 198), J(5 * 66);
    body::forward_kinematics_axis_angle<double>(m.poses.data(), 66, m.trans.data(), 5, sk.data(), G.data(), J.data());
    CHECK(max_diff(pj.to_double(), J) == 0.0);
    // ... and it is clip 2 (frames 40..44 of the walking file, female, the pack's betas), up to the
    // pack's float32 rounding: the wrong clip or the wrong gender would be centimetres off.
    CHECK(m.gender == body::BodyModel::female);
    data::Motion w = data::load_amass(walk.string());
    body::forward_kinematics_axis_angle<double>(w.pose(40), 66, w.trans.data() + 3 * 40, 5, sk.data(), G.data(), J.data());
    CHECK(max_diff(pj.to_double(), J) < 1e-5);
    CHECK(failure_of({pack.string(), "--out", out.string()}).find("usage: ") == 0);
    CHECK(failure_of({pack.string(), "--sequence", "no_such_clip", "--out", out.string()}).find("no_such_clip") !=
          std::string::npos);
    CHECK(failure_of({walk.string(), "--sequence", name, "--out", out.string()}).find("usage: ") == 0);
    fs::remove(pack);
    fs::remove(out);
}

TEST_CASE("sparsepose fk: bad usage and bad input are errors with a message (exit 2)") {
    const std::string walk = (repo() / "data" / "amass_smplh" / "sup__walking_poses__810f4b68.npz").string();
    const std::string out = tmp("bad.npy").string();
    std::string e;
    e = failure_of({walk, "--out", out, "--stride", "0"});
    CHECK(e.find("usage: --stride must be positive") == 0);
    e = failure_of({walk, "--out", out, "--count", "-3"});
    CHECK(e.find("usage: --count must be positive") == 0);
    e = failure_of({walk, "--out", out, "--first", "477"});
    CHECK(e.find("past the end") != std::string::npos);
    e = failure_of({walk, "--out", out, "--first", "400", "--count", "20", "--stride", "4"});
    CHECK(e.empty());  // 400 + 19*4 = 476 is the last frame: fine
    fs::remove(out);
    e = failure_of({walk, "--out", out, "--first", "400", "--count", "21", "--stride", "4"});
    CHECK(e.find("source frame 480") != std::string::npos);
    e = failure_of({walk, "--out", out, "--body", "robot"});
    CHECK(e.find("usage: --body") == 0);
    e = failure_of({walk});
    CHECK(e.find("--out") != std::string::npos);
    e = failure_of({"--out", out});
    CHECK(e.find("missing INPUT") != std::string::npos);
    e = failure_of({(test_data() / "fk_truth" / "no_such.npz").string(), "--out", out});
    CHECK(e.find("error: ") == 0);
    e = failure_of({(repo() / "data" / "amass_smplh" / "no_such.npz").string(), "--out", out});
    CHECK(e.find("no_such.npz") != std::string::npos);
    CHECK_FALSE(fs::exists(out));
}
}  // namespace test_cmd_fk
