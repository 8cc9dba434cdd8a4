#pragma once
// Helpers of the training tests (test_train.cpp, test_train_long.cpp): a tiny prepared dataset made from
// four short bundled AMASS clips (real data, data/README.md), tiny run configs derived from
// configs/tiny.json, and small file utilities.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sparsepose/data/prepare.hpp>
#include <sparsepose/train/train.hpp>
#include <sstream>
#include <string>

#include "test_util.hpp"

namespace train_test {

namespace fs = std::filesystem;
using namespace sparsepose;

inline const std::string kRepo = SPARSEPOSE_SOURCE_DIR;
inline const std::string kData = kRepo + "/data";

using sparsepose_test::has;

using sparsepose_test::error_of;

inline std::string tmp_dir(const std::string& name) { return sparsepose_test::fresh_temp_dir("test_train", name); }

inline std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

inline void write_json(const std::string& path, const nlohmann::json& j) { std::ofstream(path) << j.dump(1); }

// 40 + 49 + 55 train frames and 58 validation frames at 30 fps (data/README.md lists the clips).
inline std::string tiny_dataset(const std::string& dir) {
    const std::string out = dir + "/prepared";
    if (fs::exists(out + "/dataset.json")) return out;
    const std::vector<std::string> train = {"amass_smplh/sup__clap_sync_poses__16594dd0.npz",
                                            "amass_smplh/sup__clap_sync_poses__ef6bdee3.npz",
                                            "amass_smplh/sup__special_move_sync_poses__94814924.npz"};
    const std::vector<std::string> val = {"amass_smplh/sup__dribble_shoot_sync_poses__4251b361.npz"};
    const std::string split = dir + "/split.json";
    write_json(split, {{"train", train}, {"validation", val}, {"test", nlohmann::json::array()}});
    std::vector<std::string> inputs;
    for (const auto& n : train) inputs.push_back(kData + "/" + n);
    for (const auto& n : val) inputs.push_back(kData + "/" + n);
    data::PrepareOptions opt;
    opt.root = kData;
    data::prepare_dataset(inputs, split, out, opt);
    return out;
}

// configs/tiny.json with `edit` applied to its JSON, written to dir/NAME.json.
template <class Edit>
std::string tiny_config(const std::string& dir, const std::string& name, Edit&& edit) {
    std::ifstream in(kRepo + "/configs/tiny.json");
    nlohmann::json j = nlohmann::json::parse(in);
    edit(j);
    const std::string p = dir + "/" + name + ".json";
    write_json(p, j);
    return p;
}
inline std::string tiny_config(const std::string& dir, const std::string& name) {
    return tiny_config(dir, name, [](nlohmann::json&) {});
}

inline train::TrainOptions options(train::Stage stage, const std::string& config, const std::string& data,
                                   const std::string& out, std::ostream& log) {
    train::TrainOptions o;
    o.stage = stage;
    o.config_path = config;
    o.data_dir = data;
    o.out_dir = out;
    o.threads = 2;
    o.progress = false;
    o.out = &log;
    return o;
}

// The train records of a log without their wall-clock field (comparable between runs).
inline std::vector<nlohmann::json> train_records(const std::string& run_dir) {
    std::vector<nlohmann::json> out;
    for (auto r : train::read_log(run_dir + "/log.jsonl")) {
        r.erase("seconds");
        out.push_back(r);
    }
    return out;
}

}  // namespace train_test
