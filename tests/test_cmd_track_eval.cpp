// `sparsepose track` equals `sparsepose eval --save-predictions`, end to end through the real tool binary.
// Where the expected numbers come from: eval's saved predictions (docs/predictions_format.md), the offline
// path the paper's tables use, run by the same binary on a dataset made by `sparsepose prepare`. Nothing
// is shared with the tracker except the model file: prepare -> train prior / sparse / seq (configs/tiny.json,
// one epoch on four short bundled clips) -> export -> eval --save-predictions on a second dataset whose test
// split is the four AMASS files of the bundled default split (data/splits/default.json) and its first three
// MoSh pack sequences; then `track --input FILE.npz` / `PACK.npz:SEQUENCE` of each, JSON lines, read back.
// Compared per frame, in the internal frame (the tracker's amass-frame output mapped by C = M): the
// pelvis-relative joint positions and the root (pelvis position and orientation) within 1 mm / 1e-3, and every
// local rotation. Before the AMASS adapter fix (runtime/device_recording.hpp) the pelvis-relative joints
// differed by 0.29-0.53 m here (measured on the four AMASS files with the old adapter).
#include <doctest/doctest.h>

#if defined(SPARSEPOSE_TOOL_PATH) && !defined(_WIN32)
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sparsepose/core/kernels/cpu.hpp>
#include <sparsepose/io/npz.hpp>
#include <sparsepose/io/pose_stream.hpp>
#include <sparsepose/runtime/coordinates.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <vector>

namespace test_cmd_track_eval {

namespace fs = std::filesystem;
using namespace sparsepose;

inline const std::string kRepo = SPARSEPOSE_SOURCE_DIR;

inline std::string quote(const std::string& s) {
    std::string o = "'";
    for (char c : s) o += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return o + "'";
}

// Runs the tool with `args`; stdout + stderr go to dir/log.txt; returns the exit code.
inline int tool(const std::string& dir, const std::vector<std::string>& args) {
    std::string cmd = quote(SPARSEPOSE_TOOL_PATH);
    for (const auto& a : args) cmd += " " + quote(a);
    cmd += " >>" + quote(dir + "/log.txt") + " 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

inline std::string log_of(const std::string& dir) {
    std::ifstream in(dir + "/log.txt");
    std::ostringstream s;
    s << in.rdbuf();
    const std::string t = s.str();
    return t.size() > 3000 ? t.substr(t.size() - 3000) : t;
}

inline void write_json(const std::string& path, const nlohmann::json& j) { std::ofstream(path) << j.dump(1); }

struct Diff {
    double rel_joints = 0, root_pos = 0, root_rot = 0, local_rot = 0;
    int64_t frames = 0;
};

// The tracker's JSON lines (amass frame) against one eval prediction file.
inline Diff compare(const std::string& jsonl, const std::string& npz) {
    const auto a = io::read_npz(npz);
    const std::vector<double> pj = a.at("pred_joints").to_double(), pr = a.at("pred_rotations").to_double();
    const int64_t n = a.at("pred_joints").shape[0];
    std::ifstream in(jsonl);
    io::PoseStreamReader r(in, jsonl);
    REQUIRE(r.frame() == "amass");
    const runtime::FrameMap map(runtime::Frame::amass);
    Diff d;
    io::PoseFrame f;
    while (r.read(f)) {
        REQUIRE(d.frames < n);
        const int64_t t = d.frames++;
        CHECK(f.time == doctest::Approx(static_cast<double>(t) / 30.0));
        body::Vec3<double> P[22];
        for (int j = 0; j < 22; ++j) P[j] = map.position_to_internal(body::Vec3<double>(f.global_positions[j][0], f.global_positions[j][1], f.global_positions[j][2]));
        const double* E = pj.data() + t * 66;
        const body::Vec3<double> E0(E[0], E[1], E[2]);
        d.root_pos = std::max(d.root_pos, (P[0] - E0).norm());
        for (int j = 1; j < 22; ++j) {
            const body::Vec3<double> Ej(E[3 * j], E[3 * j + 1], E[3 * j + 2]);
            d.rel_joints = std::max(d.rel_joints, ((P[j] - P[0]) - (Ej - E0)).norm());
        }
        for (int j = 0; j < 22; ++j) {
            const body::Mat3<double> L = map.rotation_to_internal(runtime::xyzw_to_matrix(f.local_quaternions[j].data()));
            const body::Mat3<double> W = Eigen::Map<const body::Mat3<double>>(pr.data() + (t * 22 + j) * 9);
            const double e = (L - W).cwiseAbs().maxCoeff();
            d.local_rot = std::max(d.local_rot, e);
            if (j == 0) d.root_rot = std::max(d.root_rot, e);
        }
    }
    CHECK(d.frames == n);
    return d;
}

}  // namespace test_cmd_track_eval

TEST_CASE("track of AMASS files and MoSh pack sequences equals eval --save-predictions (real tool, trained run)") {
    namespace t = test_cmd_track_eval;
    namespace fs = std::filesystem;
    const char* tmp = std::getenv("TMPDIR");
    const std::string dir = std::string(tmp ? tmp : "/tmp") + "/sparsepose_test_cmd_track_eval";
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::string data = t::kRepo + "/data";
    auto ok = [&](const std::vector<std::string>& args) {
        const int rc = t::tool(dir, args);
        INFO(args[0], " ", (args.size() > 1 ? args[1] : ""), ":\n", t::log_of(dir));
        REQUIRE(rc == 0);
    };

    // 1. A run trained for one epoch of the tiny config on four short clips (a few steps per stage).
    const std::vector<std::string> train = {"amass_smplh/sup__clap_sync_poses__16594dd0.npz",
                                            "amass_smplh/sup__clap_sync_poses__ef6bdee3.npz",
                                            "amass_smplh/sup__special_move_sync_poses__94814924.npz"};
    const std::vector<std::string> val = {"amass_smplh/sup__dribble_shoot_sync_poses__4251b361.npz"};
    t::write_json(dir + "/train_split.json", {{"train", train}, {"validation", val}, {"test", nlohmann::json::array()}});
    std::vector<std::string> prep = {"prepare", "--split", dir + "/train_split.json", "--root", data, "--out", dir + "/train_data", "--quiet"};
    for (const auto& n : train) prep.insert(prep.end(), {"--input", data + "/" + n});
    for (const auto& n : val) prep.insert(prep.end(), {"--input", data + "/" + n});
    ok(prep);
    const std::string cfg = t::kRepo + "/configs/tiny.json";
    const std::vector<std::string> common = {"--config", cfg, "--data", dir + "/train_data", "--threads", "1", "--quiet"};
    auto stage = [&](const std::string& s, const std::vector<std::string>& extra) {
        std::vector<std::string> a = {"train", s, "--out", dir + "/runs/" + s};
        a.insert(a.end(), common.begin(), common.end());
        a.insert(a.end(), extra.begin(), extra.end());
        ok(a);
    };
    stage("prior", {});
    stage("sparse", {"--prior", dir + "/runs/prior"});
    stage("seq", {"--prior", dir + "/runs/prior", "--sparse", dir + "/runs/sparse"});
    const std::string model = dir + "/model.safetensors";
    ok({"export", "--seq", dir + "/runs/seq", "--out", model});

    // 2. The eval dataset: the four AMASS test files of the default split and its first three pack sequences.
    nlohmann::json split;
    std::ifstream(data + "/splits/default.json") >> split;
    std::vector<std::string> test;
    std::string pack;
    int packs = 0;
    for (const auto& n : split["test"]) {
        const std::string s = n.get<std::string>();
        const bool in_pack = s.find(".npz:") != std::string::npos;
        if (in_pack && packs >= 3) continue;
        if (in_pack) {
            ++packs;
            pack = s.substr(0, s.find(".npz:") + 4);
        }
        test.push_back(s);
    }
    REQUIRE(test.size() == 7);
    t::write_json(dir + "/eval_split.json", {{"train", nlohmann::json::array()}, {"validation", nlohmann::json::array()}, {"test", test}});
    std::vector<std::string> prep2 = {"prepare", "--split", dir + "/eval_split.json", "--root", data, "--out", dir + "/eval_data",
                                      "--unlisted", "train", "--quiet", "--input", data + "/" + pack};
    for (const auto& n : test)
        if (n.find(".npz:") == std::string::npos) prep2.insert(prep2.end(), {"--input", data + "/" + n});
    ok(prep2);
    ok({"eval", "--run", dir + "/runs/seq", "--data", dir + "/eval_data", "--save-predictions", dir + "/pred", "--threads", "1", "--quiet"});

    // 3. track each test sequence through the same model, compare with eval's predictions.
    nlohmann::json index;
    std::ifstream(dir + "/pred/seq/index.json") >> index;
    REQUIRE(index["sequences"].size() == test.size());
    double worst_rel = 0, worst_root = 0, worst_rot = 0;
    for (const auto& s : index["sequences"]) {
        const std::string name = s["name"].get<std::string>();
        CAPTURE(name);
        const std::string out = dir + "/track_" + s["file"].get<std::string>() + ".jsonl";
        ok({"track", "--model", model, "--input", data + "/" + name, "--out", out, "--threads", "1", "--quiet"});
        const t::Diff d = t::compare(out, dir + "/pred/seq/" + s["file"].get<std::string>());
        MESSAGE(name << ": " << d.frames << " frames, max |pelvis-relative joint diff| " << d.rel_joints * 1e3 << " mm, root "
                     << d.root_pos * 1e3 << " mm, root rotation " << d.root_rot << ", local rotations " << d.local_rot);
        CHECK(d.rel_joints < 1e-3);
        CHECK(d.root_pos < 1e-3);
        CHECK(d.root_rot < 1e-3);
        CHECK(d.local_rot < 1e-3);
        worst_rel = std::max(worst_rel, d.rel_joints);
        worst_root = std::max(worst_root, d.root_pos);
        worst_rot = std::max(worst_rot, d.local_rot);
    }
    MESSAGE("worst over " << test.size() << " sequences: pelvis-relative " << worst_rel * 1e3 << " mm, root " << worst_root * 1e3
                          << " mm, local rotations " << worst_rot);

    // 4. --precision: a bad value is a clear error; bf16 (on a CPU with AVX512_BF16) through track equals
    //    eval --precision bf16 (the same per-frame path), and stays close to fp32.
    CHECK(t::tool(dir, {"track", "--model", model, "--input", data + "/" + test[0], "--out", dir + "/x.jsonl",
                        "--precision", "fp16"}) == 2);
    CHECK(t::log_of(dir).find("--precision='fp16' is not a precision (use fp32 or bf16)") != std::string::npos);
    const bool bf16 = sparsepose::kernels::cpu_supports_bf16() &&
                      sparsepose::kernels::kernel_path() == sparsepose::kernels::KernelPath::avx512;
    if (!bf16) {
        CHECK(t::tool(dir, {"eval", "--run", dir + "/runs/seq", "--data", dir + "/eval_data", "--precision", "bf16", "--quiet"}) == 2);
        CHECK(t::log_of(dir).find("bf16") != std::string::npos);
    } else {
        ok({"eval", "--run", dir + "/runs/seq", "--data", dir + "/eval_data", "--save-predictions", dir + "/pred16", "--threads",
            "1", "--quiet", "--precision", "bf16"});
        for (const auto& s : index["sequences"]) {
            const std::string name = s["name"].get<std::string>(), file = s["file"].get<std::string>();
            CAPTURE(name);
            const std::string out = dir + "/track16_" + file + ".jsonl";
            ok({"track", "--model", model, "--input", data + "/" + name, "--out", out, "--threads", "1", "--quiet", "--precision",
                "bf16"});
            const t::Diff d = t::compare(out, dir + "/pred16/seq/" + file);
            CHECK(d.rel_joints < 1e-3);
            CHECK(d.local_rot < 1e-3);
            const t::Diff f = t::compare(out, dir + "/pred/seq/" + file);  // bf16 track against fp32 eval
            MESSAGE(name << ": bf16 against fp32: pelvis-relative joints " << f.rel_joints * 1e3 << " mm");
            CHECK(f.rel_joints < 0.02);  // a sanity bound; docs/tracker.md has the measured accuracy
        }
    }
    if (!std::getenv("SPARSEPOSE_KEEP_TEST_OUTPUT")) fs::remove_all(dir);
}
#endif
