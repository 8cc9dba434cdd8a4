// data/prepare.hpp end to end on bundled files: the written arrays against independent recomputation
// (AMASS Z-up FK rotated by M, frames picked by 120 -> 30 fps), split matching errors, SMPL-X and
// shape-only files in the input, and that a failed run leaves no dataset behind.
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/data/dataset.hpp>
#include <sparsepose/data/prepare.hpp>
#include <string>
#include "test_util.hpp"

namespace test_data_prepare {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
const std::string kData = SPARSEPOSE_SOURCE_DIR "/data";
const std::string kClap = "amass_smplh/sup__clap_sync_poses__16594dd0.npz";     // 160 frames at 120 fps
const std::string kPunch = "amass_smplh/sup__punching_poses__f0464c73.npz";     // 234 frames at 59.99999
bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }
std::string tmp_dir(const std::string& name) { return fresh_temp_dir("test_prepare", name); }
std::string write_split(const std::string& dir, const nlohmann::json& train, const nlohmann::json& validation,
                        const nlohmann::json& test) {
    const std::string p = dir + "/split.json";
    std::ofstream(p) << nlohmann::json{{"train", train}, {"validation", validation}, {"test", test}}.dump();
    return p;
}
PrepareOptions quiet() { return PrepareOptions{}; }
}  // namespace

TEST_CASE("prepare: two AMASS files, arrays match an independent recomputation") {
    const std::string dir = tmp_dir("two");
    const std::string split = write_split(dir, {kClap}, nlohmann::json::array(), {kPunch});
    PrepareOptions opt = quiet();
    opt.root = kData;
    int64_t calls = 0;
    opt.progress = [&](int64_t done, int64_t total, const std::string&) {
        ++calls;
        CHECK(total == 2);
        CHECK(done == calls);
    };
    PrepareReport r = prepare_dataset({kData + "/" + kClap, kData + "/" + kPunch}, split, dir + "/out", opt);
    CHECK(calls == 2);
    CHECK(r.sequences == 2);
    CHECK(r.per_split["train"] == 1);
    CHECK(r.per_split["test"] == 1);
    CHECK(r.source_frames == 160 + 234);
    Dataset ds = Dataset::open(dir + "/out");
    REQUIRE(ds.size() == 2);
    CHECK(ds.index().at("body") == "neutral");
    CHECK(ds.index().at("sparse_layout").at("fields")[2].at("offset") == 18);
    const int64_t ic = ds.find(kClap);
    REQUIRE(ic >= 0);
    CHECK(ds.record(ic).split == "train");
    CHECK(ds.record(ic).frames == 40);  // floor(159 / 4) + 1
    CHECK(ds.record(ds.find(kPunch)).frames == 117);  // 60 fps: floor(233 / 2) + 1
    SequenceData s = ds.load(ic);

    // Independent: FK of the file in AMASS Z-up (neutral body), then M (x, y, z) -> (y, z, x).
    Motion z = load_amass(kData + "/" + kClap);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    std::vector<double> G(static_cast<size_t>(z.frames()) * 22 * 9), P(static_cast<size_t>(z.frames()) * 66);
    body::forward_kinematics_axis_angle<double>(z.poses.data(), 66, z.trans.data(), z.frames(), sk.data(), G.data(), P.data());
    double worst_p = 0, worst_r = 0, worst_s = 0;
    const auto& J = s.array("joints");
    const auto& R6 = s.array("rot6d");
    const auto& X = s.array("sparse");
    for (int64_t k = 0; k < 40; ++k) {
        const int64_t t = 4 * k;  // 120 -> 30 fps
        for (int j = 0; j < 22; ++j) {
            const double* p = P.data() + (t * 22 + j) * 3;
            const float* q = J.data() + (k * 22 + j) * 3;
            worst_p = std::max({worst_p, std::fabs(q[0] - p[1]), std::fabs(q[1] - p[2]), std::fabs(q[2] - p[0])});
        }
        // Local rotations of joints 1..21 are untouched by the frame change: 6D columns of Rodrigues.
        for (int j = 1; j < 22; ++j) {
            double R[9];
            body::axis_angle_to_matrix<double>(z.pose(t) + 3 * j, R);
            const double cols[6] = {R[0], R[3], R[6], R[1], R[4], R[7]};
            for (int c = 0; c < 6; ++c) worst_r = std::max(worst_r, std::fabs(R6[static_cast<size_t>((k * 22 + j) * 6 + c)] - cols[c]));
        }
        // Sparse positions slot = head, left wrist, right wrist world positions.
        const int tracked[3] = {15, 20, 21};
        for (int i = 0; i < 3; ++i)
            for (int c = 0; c < 3; ++c)
                worst_s = std::max(worst_s, std::fabs(static_cast<double>(X[static_cast<size_t>(k * 54 + 3 * i + c)]) -
                                                      J[static_cast<size_t>((k * 22 + tracked[i]) * 3 + c)]));
    }
    CHECK(worst_p < 2e-6);  // float32 storage of positions of about 1 m
    CHECK(worst_r < 1e-7);
    CHECK(worst_s == 0.0);
    // Upright in Y-up: the head is above the pelvis.
    CHECK(J[15 * 3 + 1] - J[1] > 0.4f);
    // Frame 0 velocities are zero.
    for (int c = 9; c < 18; ++c) CHECK(X[static_cast<size_t>(c)] == 0.0f);
    fs::remove_all(dir);
}

TEST_CASE("prepare errors: unlisted sequence, missing split name, --unlisted train") {
    const std::string dir = tmp_dir("split");
    PrepareOptions opt = quiet();
    opt.root = kData;
    const std::vector<std::string> in = {kData + "/" + kClap, kData + "/" + kPunch};
    std::string split = write_split(dir, {kClap}, nlohmann::json::array(), nlohmann::json::array());
    CHECK(has(error_of([&] { prepare_dataset(in, split, dir + "/out", opt); }),
              "1 sequence(s) of the input are not in the split " + split + " (add them, or pass --unlisted train or --unlisted skip): " + kPunch));
    CHECK_FALSE(fs::exists(dir + "/out/dataset.json"));
    opt.unlisted = Unlisted::train;
    PrepareReport r = prepare_dataset(in, split, dir + "/out", opt);
    CHECK(r.per_split["train"] == 2);
    split = write_split(dir, {kClap, "amass_smplh/not_there.npz"}, nlohmann::json::array(), {kPunch});
    CHECK(has(error_of([&] { prepare_dataset(in, split, dir + "/out2", opt); }),
              "were not found in the input (check --input and --root, or pass --missing warn): amass_smplh/not_there.npz"));
    // Without --root the names are relative to the inputs' common directory (amass_smplh/).
    opt.root.clear();
    split = write_split(dir, {"sup__clap_sync_poses__16594dd0.npz"}, nlohmann::json::array(), {"sup__punching_poses__f0464c73.npz"});
    CHECK(prepare_dataset(in, split, dir + "/out3", opt).sequences == 2);
    // A root that does not contain the inputs.
    opt.root = kData + "/mosh_smpl";
    CHECK(has(error_of([&] { prepare_dataset(in, split, dir + "/out4", opt); }), "is outside the data root"));
    fs::remove_all(dir);
}

TEST_CASE("prepare: directory walk skips shape-only archives and rejects SMPL-X") {
    const std::string dir = tmp_dir("walk");
    fs::create_directories(dir + "/root/sub/deeper");
    fs::copy_file(kData + "/" + kClap, dir + "/root/sub/deeper/clap_poses.npz");
    const double betas[16] = {};
    io::NpyArray g;
    g.dtype = "|S6";
    g.bytes = {'f', 'e', 'm', 'a', 'l', 'e'};
    io::write_npz(dir + "/root/sub/shape.npz", {{"betas", io::make_npy({16}, betas)}, {"gender", g}});
    std::ofstream(dir + "/root/sub/notes.txt") << "not an npz";
    const std::string split = write_split(dir, {"sub/deeper/clap_poses.npz"}, nlohmann::json::array(), nlohmann::json::array());
    PrepareOptions opt = quiet();
    opt.root = dir + "/root";
    PrepareReport r = prepare_dataset({dir + "/root"}, split, dir + "/out", opt);
    CHECK(r.sequences == 1);
    CHECK(r.skipped == std::vector<std::string>{"sub/shape.npz"});
    // An SMPL-X file in the tree stops the run with a clear message.
    std::vector<double> px(2 * 165, 0.0), tx(6, 0.0), fps = {120.0};
    io::write_npz(dir + "/root/smplx_poses.npz", {{"poses", io::make_npy({2, 165}, px.data())},
                                                  {"trans", io::make_npy({2, 3}, tx.data())},
                                                  {"mocap_frame_rate", io::make_npy({}, fps.data())}});
    CHECK(has(error_of([&] { prepare_dataset({dir + "/root"}, split, dir + "/out2", opt); }),
              "smplx_poses.npz: an SMPL-X file"));
    CHECK(has(error_of([&] { prepare_dataset({dir + "/nope"}, split, dir + "/out2", opt); }), "does not exist"));
    fs::remove_all(dir);
}

TEST_CASE("prepare: a file that fails mid-run leaves no dataset") {
    const std::string dir = tmp_dir("midrun");
    fs::create_directories(dir + "/root");
    fs::copy_file(kData + "/" + kClap, dir + "/root/a.npz");
    // b.npz passes inspection (right keys and shapes) but has a NaN pose, found only when loaded.
    std::vector<double> poses(3 * 156, 0.0), trans(9, 0.0), betas(16, 0.0), fps = {60.0};
    poses[200] = std::nan("");
    io::NpyArray g;
    g.dtype = "|S4";
    g.bytes = {'m', 'a', 'l', 'e'};
    io::write_npz(dir + "/root/b.npz", {{"poses", io::make_npy({3, 156}, poses.data())},
                                        {"trans", io::make_npy({3, 3}, trans.data())},
                                        {"betas", io::make_npy({16}, betas.data())},
                                        {"gender", g},
                                        {"mocap_framerate", io::make_npy({}, fps.data())}});
    const std::string split = write_split(dir, {"a.npz", "b.npz"}, nlohmann::json::array(), nlohmann::json::array());
    PrepareOptions opt = quiet();
    CHECK(has(error_of([&] { prepare_dataset({dir + "/root"}, split, dir + "/out", opt); }), "field 'poses' frame 1 column 44 is not finite"));
    CHECK_FALSE(fs::exists(dir + "/out"));  // prepare created it, so it removed it again (issue 13)
    fs::remove_all(dir);
}
}  // namespace test_data_prepare
