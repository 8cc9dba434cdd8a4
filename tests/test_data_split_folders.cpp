// Split entries naming folders and packs, AMASS subset aliases, validation_from_train, the protocol-1
// list converter (data/split.hpp) and `sparsepose prepare --split-lists` end to end, on a synthetic
// AMASS-like directory tree made here (short random-pose files in the AMASS SMPL+H layout, folder names
// of two AMASS releases), plus the shipped split files: data/splits/protocol1.json must be exactly what
// the converter makes of the shipped lists (data/splits/protocol1/, AvatarPoser's lists), and its
// counts must be the lists' (README there) minus the shape.npz lines.
#include <doctest/doctest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sparsepose/data/dataset.hpp>
#include <sparsepose/data/prepare.hpp>
#include <sparsepose/io/npz.hpp>
#include <string>

#include "../tools/cmd_prepare.hpp"

#include "test_util.hpp"

namespace test_data_split_folders {
using namespace sparsepose_test;
namespace fs = std::filesystem;
namespace sd = sparsepose::data;

inline const fs::path kRepo = SPARSEPOSE_SOURCE_DIR;

inline fs::path tmp(const std::string& name) {
    static int counter = 0;
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    fs::path d = fs::temp_directory_path() /
                 ("sparsepose_test_split_folders_" + std::to_string(stamp) + "_" + std::to_string(counter++) + "_" + name);
    fs::create_directories(d);
    return d;
}
// A 4-frame AMASS SMPL+H file (small random poses, 60 fps) at root/rel.
inline void write_motion(const fs::path& root, const std::string& rel, double phase) {
    fs::create_directories((root / rel).parent_path());
    std::vector<double> poses(4 * 156), trans(4 * 3, 0.0), betas(16, 0.0), fps = {60.0};
    for (size_t i = 0; i < poses.size(); ++i) poses[i] = 0.05 * std::sin(0.37 * static_cast<double>(i) + phase);
    sparsepose::io::NpyArray g;
    g.dtype = "|S4";
    g.bytes = {'m', 'a', 'l', 'e'};
    sparsepose::io::write_npz((root / rel).string(), {{"poses", sparsepose::io::make_npy({4, 156}, poses.data())},
                                                     {"trans", sparsepose::io::make_npy({4, 3}, trans.data())},
                                                     {"betas", sparsepose::io::make_npy({16}, betas.data())},
                                                     {"gender", g},
                                                     {"mocap_framerate", sparsepose::io::make_npy({}, fps.data())}});
}
inline void write_shape(const fs::path& root, const std::string& rel) {
    fs::create_directories((root / rel).parent_path());
    const double betas[16] = {};
    sparsepose::io::write_npz((root / rel).string(), {{"betas", sparsepose::io::make_npy({16}, betas)}});
}
inline std::string write_json(const fs::path& p, const nlohmann::json& j) {
    std::ofstream(p) << j.dump(1);
    return p.string();
}
inline std::map<std::string, std::string> splits_of(const fs::path& out) {
    const sd::Dataset ds = sd::Dataset::open(out.string());
    std::map<std::string, std::string> m;
    for (int64_t i = 0; i < ds.size(); ++i) m[ds.record(i).name] = ds.record(i).split;
    return m;
}
inline sd::Split split_of(const nlohmann::json& j) { return sd::parse_split(j, "test.json"); }
}  // namespace test_data_split_folders

TEST_CASE("split keys: AMASS subset aliases, folders, packs, the most specific entry wins") {
    using namespace test_data_split_folders;
    CHECK(sd::split_key("BioMotionLab_NTroje/rub001/a_poses.npz") == "BMLrub/rub001/a_poses.npz");
    CHECK(sd::split_key("MPI_HDM05/") == "HDM05");
    CHECK(sd::split_key("mpi_hdm05") == "HDM05");
    CHECK(sd::split_key("Transitions_mocap/x/y.npz") == "Transitions/x/y.npz");
    CHECK(sd::split_key("amass_smplh/x.npz") == "amass_smplh/x.npz");  // not a subset: unchanged
    CHECK(sd::split_key("x.npz") == "x.npz");
    const sd::Split s = split_of({{"train", {"CMU", "mosh/pack.npz"}},
                                  {"validation", {"BMLrub/rub002/"}},
                                  {"test", {"CMU/142", "CMU/01/01_01_poses.npz", "mosh/pack.npz:seq_b"}}});
    CHECK(s.split_of.at(s.match("CMU/02/02_01_poses.npz")) == "train");
    CHECK(s.split_of.at(s.match("CMU/142/142_01_poses.npz")) == "test");
    CHECK(s.split_of.at(s.match("CMU/01/01_01_poses.npz")) == "test");
    CHECK(s.split_of.at(s.match("CMU/01/01_02_poses.npz")) == "train");
    CHECK(s.split_of.at(s.match("BioMotionLab_NTroje/rub002/0001_walk_poses.npz")) == "validation");
    CHECK(s.split_of.at(s.match("mosh/pack.npz:seq_a")) == "train");
    CHECK(s.split_of.at(s.match("mosh/pack.npz:seq_b")) == "test");
    CHECK(s.match("BMLrub/rub003/a_poses.npz").empty());
    CHECK(s.match("CMU142/a_poses.npz").empty());  // a folder prefix is a whole path component
    // Errors name the file, the entries and the problem.
    CHECK(has(error_of([] { split_of({{"train", {"BMLrub"}}, {"validation", nlohmann::json::array()}, {"test", {"BioMotionLab_NTroje/"}}}); }),
              "split test.json: 'BioMotionLab_NTroje/' in 'test' and 'BMLrub' in 'train' name the same AMASS subset folder"));
    CHECK(has(error_of([] { split_of({{"train", {"/abs/CMU"}}, {"validation", nlohmann::json::array()}, {"test", nlohmann::json::array()}}); }),
              "train[0] '/abs/CMU' is not a relative path"));
    CHECK(has(error_of([] {
              split_of({{"train", {"CMU"}}, {"validation", nlohmann::json::array()}, {"test", nlohmann::json::array()},
                        {"validation_from_train", {{"fraction", 1.5}}}});
          }),
              "validation_from_train.fraction 1.5 is not in (0, 1)"));
}

TEST_CASE("choose_validation: seeded, a fixed fraction, independent of the input order") {
    using namespace test_data_split_folders;
    std::vector<std::string> names;
    for (int i = 0; i < 200; ++i) names.push_back("S/" + std::to_string(i) + ".npz");
    const auto a = sd::choose_validation(names, 0.05, 7);
    std::vector<std::string> reversed(names.rbegin(), names.rend());
    CHECK(a.size() == 10);
    CHECK(sd::choose_validation(reversed, 0.05, 7) == a);
    CHECK(sd::choose_validation(names, 0.05, 8) != a);
    CHECK(sd::choose_validation({"a", "b", "c"}, 0.05, 1).size() == 1);  // at least one
    CHECK(sd::choose_validation({"a"}, 0.05, 1).empty());                 // never the only training file
}

TEST_CASE("prepare: folder entries on an AMASS-like tree, aliases of another release, --unlisted skip") {
    using namespace test_data_split_folders;
    const fs::path dir = tmp("tree");
    const fs::path root = dir / "amass";
    // The download uses the older folder names (BioMotionLab_NTroje, MPI_HDM05, SSM_synced).
    write_motion(root, "BioMotionLab_NTroje/rub001/0000_walk_poses.npz", 0.1);
    write_motion(root, "BioMotionLab_NTroje/rub001/0001_jog_poses.npz", 0.2);
    write_shape(root, "BioMotionLab_NTroje/rub001/shape.npz");
    write_motion(root, "CMU/01/01_01_poses.npz", 0.3);
    write_motion(root, "CMU/142/142_01_poses.npz", 0.4);
    write_motion(root, "MPI_HDM05/dg/HDM_dg_01_poses.npz", 0.5);
    write_motion(root, "SSM_synced/20160330/a_poses.npz", 0.6);
    write_motion(root, "DanceDB/x/y_poses.npz", 0.7);  // a subset the split does not name
    // The split uses the current names.
    const std::string split = write_json(dir / "split.json", {{"train", {"BMLrub", "CMU"}},
                                                              {"validation", {"HDM05/"}},
                                                              {"test", {"SSM", "CMU/142"}}});
    sd::PrepareOptions opt;
    CHECK(has(error_of([&] { sd::prepare_dataset({root.string()}, split, (dir / "o0").string(), opt); }),
              "1 sequence(s) of the input are not in the split " + split +
                  " (add them, or pass --unlisted train or --unlisted skip): DanceDB/x/y_poses.npz"));
    opt.unlisted = sd::Unlisted::skip;
    sd::PrepareReport r = sd::prepare_dataset({root.string()}, split, (dir / "o1").string(), opt);
    CHECK(r.sequences == 6);
    CHECK(r.unlisted == std::vector<std::string>{"DanceDB/x/y_poses.npz"});
    CHECK(r.skipped == std::vector<std::string>{"BioMotionLab_NTroje/rub001/shape.npz"});
    const auto m = splits_of(dir / "o1");
    CHECK(m.size() == 6);
    CHECK(m.at("BioMotionLab_NTroje/rub001/0000_walk_poses.npz") == "train");
    CHECK(m.at("BioMotionLab_NTroje/rub001/0001_jog_poses.npz") == "train");
    CHECK(m.at("CMU/01/01_01_poses.npz") == "train");
    CHECK(m.at("CMU/142/142_01_poses.npz") == "test");
    CHECK(m.at("MPI_HDM05/dg/HDM_dg_01_poses.npz") == "validation");
    CHECK(m.at("SSM_synced/20160330/a_poses.npz") == "test");
    // An entry that matches nothing: an error, or a listed warning with Missing::warn.
    const std::string split2 = write_json(dir / "split2.json", {{"train", {"BMLrub", "CMU", "KIT"}},
                                                                {"validation", {"HDM05"}},
                                                                {"test", {"SSM"}}});
    CHECK(has(error_of([&] { sd::prepare_dataset({root.string()}, split2, (dir / "o2").string(), opt); }),
              "1 name(s) of the split " + split2 + " were not found in the input (check --input and --root, or pass --missing warn): KIT"));
    opt.missing = sd::Missing::warn;
    r = sd::prepare_dataset({root.string()}, split2, (dir / "o2").string(), opt);
    CHECK(r.missing == std::vector<std::string>{"KIT"});
    CHECK(r.sequences == 6);
    fs::remove_all(dir);
}

TEST_CASE("prepare: the shipped paper_protocol.json on a tree with one file per subset") {
    using namespace test_data_split_folders;
    const fs::path dir = tmp("paper");
    const fs::path root = dir / "amass";
    const nlohmann::json j = nlohmann::json::parse(std::ifstream(kRepo / "data/splits/paper_protocol.json"));
    REQUIRE(j["train"].size() == 9);
    REQUIRE(j["test"].size() == 6);
    // Two releases' folder names mixed, 4 files per training subset, 1 per test subset, and an extra subset.
    const std::map<std::string, std::string> folder = {{"BMLrub", "BioMotionLab_NTroje"}, {"PosePrior", "MPI_Limits"},
                                                       {"HDM05", "MPI_HDM05"}, {"MoSh", "MPI_mosh"},
                                                       {"Transitions", "Transitions_mocap"}, {"SSM", "SSM_synced"},
                                                       {"TCDHands", "TCD_handMocap"}, {"EyesJapanDataset", "Eyes_Japan_Dataset"}};
    double phase = 0;
    for (const auto& part : {"train", "test"})
        for (const auto& s : j[part]) {
            const std::string name = s.get<std::string>();
            const std::string f = folder.count(name) ? folder.at(name) : name;
            for (int k = 0; k < (std::string(part) == "train" ? 4 : 1); ++k)
                write_motion(root, f + "/subj/" + std::to_string(k) + "_poses.npz", phase += 0.1);
        }
    write_motion(root, "BMLmovi/Subject_1_F_MoSh/a_poses.npz", 9.0);
    sd::PrepareOptions opt;
    opt.unlisted = sd::Unlisted::skip;
    const sd::PrepareReport r =
        sd::prepare_dataset({root.string()}, (kRepo / "data/splits/paper_protocol.json").string(), (dir / "out").string(), opt);
    CHECK(r.sequences == 36 + 6);
    CHECK(r.per_split.at("test") == 6);
    CHECK(r.moved_to_validation == 2);  // round(0.05 * 36)
    CHECK(r.per_split.at("validation") == 2);
    CHECK(r.per_split.at("train") == 34);
    const auto m = splits_of(dir / "out");
    CHECK(m.at("MPI_HDM05/subj/0_poses.npz") == "test");
    CHECK(m.at("SSM_synced/subj/0_poses.npz") == "test");
    CHECK(m.count("BMLmovi/Subject_1_F_MoSh/a_poses.npz") == 0);
    // The paper code's variant: 4 validation subsets, 2 test subsets.
    const sd::PrepareReport rc = sd::prepare_dataset({root.string()}, (kRepo / "data/splits/paper_code_protocol.json").string(),
                                                     (dir / "out_code").string(), opt);
    CHECK(rc.per_split.at("train") == 36);
    CHECK(rc.per_split.at("validation") == 4);
    CHECK(rc.per_split.at("test") == 2);
    fs::remove_all(dir);
}

TEST_CASE("split_from_lists and prepare --split-lists: protocol-1 style lists on a synthetic tree") {
    using namespace test_data_split_folders;
    const fs::path dir = tmp("lists");
    const fs::path root = dir / "amass";
    const fs::path lists = dir / "lists";
    fs::create_directories(lists);
    // Lists written with the old name (as AvatarPoser's are); the download uses the new one for BMLrub.
    std::ofstream(lists / "BioMotionLab_NTroje_train.txt") << "BioMotionLab_NTroje/rub001/0000_a_poses.npz\n"
                                                            << "BioMotionLab_NTroje/rub001/0001_b_poses.npz\r\n"
                                                            << "BioMotionLab_NTroje/rub001/0002_c_poses.npz\n"
                                                            << "\n";
    std::ofstream(lists / "BioMotionLab_NTroje_test.txt") << "BioMotionLab_NTroje/rub002/0000_d_poses.npz\n";
    std::ofstream(lists / "CMU_train.txt") << "CMU/01/01_01_poses.npz\nCMU/01/01_02_poses.npz\nCMU/01/shape.npz\n";
    std::ofstream(lists / "CMU_test.txt") << "CMU/02/02_01_poses.npz\n";
    write_motion(root, "BMLrub/rub001/0000_a_poses.npz", 0.1);
    write_motion(root, "BMLrub/rub001/0001_b_poses.npz", 0.2);
    write_motion(root, "BMLrub/rub001/0002_c_poses.npz", 0.3);
    write_motion(root, "BMLrub/rub002/0000_d_poses.npz", 0.4);
    write_motion(root, "CMU/01/01_01_poses.npz", 0.5);
    write_motion(root, "CMU/01/01_02_poses.npz", 0.6);
    write_shape(root, "CMU/01/shape.npz");
    write_motion(root, "CMU/02/02_01_poses.npz", 0.7);

    const nlohmann::json j = sd::split_from_lists(lists.string());
    CHECK(j["test"] == nlohmann::json({"BioMotionLab_NTroje/rub002/0000_d_poses.npz", "CMU/02/02_01_poses.npz"}));
    CHECK(j["validation"].size() == 2);  // one of each subset's training files (at least one, 5 % of 3 and 2)
    CHECK(j["train"].size() == 3);
    CHECK(has(j["about"].get<std::string>(), "1 shape.npz line(s) dropped"));

    // The command: convert and prepare in one run; the saved split is the converter's output.
    const fs::path saved = dir / "p1.json";
    const int rc = sparsepose::cli::prepare_command().run({"--input", root.string(), "--split-lists", lists.string(), "--save-split",
                                                           saved.string(), "--out", (dir / "out").string(), "--quiet"});
    CHECK(rc == 0);
    CHECK(nlohmann::json::parse(std::ifstream(saved)) == j);
    const auto m = splits_of(dir / "out");
    CHECK(m.size() == 7);
    CHECK(m.at("BMLrub/rub002/0000_d_poses.npz") == "test");
    CHECK(m.at("CMU/02/02_01_poses.npz") == "test");
    int val = 0;
    for (const auto& [name, s] : m) val += s == "validation";
    CHECK(val == 2);
    // Convert only (no --input, no --out), with another fraction and seed.
    const fs::path other = dir / "p2.json";
    CHECK(sparsepose::cli::prepare_command().run({"--split-lists", lists.string(), "--save-split", other.string(),
                                                  "--validation-fraction", "0", "--validation-seed", "3"}) == 0);
    CHECK(nlohmann::json::parse(std::ifstream(other))["validation"].empty());
    // Bad input: a lone list, a missing directory, both --split and --split-lists.
    std::ofstream(lists / "KIT_train.txt") << "KIT/3/a_poses.npz\n";
    CHECK(has(error_of([&] { sd::split_from_lists(lists.string()); }), "has a train list for 'KIT' but no KIT_test.txt"));
    CHECK(has(error_of([&] { sd::split_from_lists((dir / "nope").string()); }), "is not a directory"));
    CHECK(has(error_of([&] {
              sparsepose::cli::prepare_command().run({"--input", root.string(), "--split", "x.json", "--split-lists",
                                                      lists.string(), "--out", (dir / "o").string()});
          }),
              "give --split or --split-lists, not both"));
    fs::remove_all(dir);
}

TEST_CASE("shipped protocol1.json: the converter's output of the shipped lists, AvatarPoser's counts") {
    using namespace test_data_split_folders;
    const nlohmann::json shipped = nlohmann::json::parse(std::ifstream(kRepo / "data/splits/protocol1.json"));
    const nlohmann::json made = sd::split_from_lists((kRepo / "data/splits/protocol1").string());
    CHECK(made == shipped);
    // Lists: BMLrub 2754 / 307, CMU 1872 / 208 (5 + 1 shape.npz lines), HDM05 193 / 22.
    CHECK(shipped["test"].size() == 307 + 207 + 22);
    CHECK(shipped["train"].size() + shipped["validation"].size() == 2754 + 1867 + 193);
    // 5 % of each subset's training files: round(0.05 * 2754) + round(0.05 * 1867) + round(0.05 * 193).
    CHECK(shipped["validation"].size() == 138 + 93 + 10);
    const sd::Split s = sd::parse_split(shipped, "protocol1.json");  // loads: no duplicates after aliases
    CHECK(s.split_of.size() == 307 + 207 + 22 + 2754 + 1867 + 193);
}
