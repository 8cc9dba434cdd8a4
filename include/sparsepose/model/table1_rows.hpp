#pragma once
// The rows of the paper's Table 1 (ours against the baselines) as changes to a run config, one function
// shared by the shipped configs (configs/<size>_<row>.json for the 60-frame variants; a test checks each
// equals table1_config of its base) and the demo (include/sparsepose/demo.hpp).
//
//   row              trained by                          change to the config
//   ours             prior, sparse, seq                  none
//   avatarposer      train avatarposer                   none (model.avatarposer.window: 40 in the paper)
//   avatarposer60    train avatarposer                   model.avatarposer.window = 60
//   vaehmd           train vaehmd-pose, train vaehmd     none (model.vaehmd.window: 16 in the paper)
//   vaehmd60         train vaehmd-pose, train vaehmd     model.vaehmd.window = 60
// The 60-frame variants see as many frames as our motion prior does (the paper's Section 4.2).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::model {

inline const std::vector<std::string>& table1_rows() {
    static const std::vector<std::string> rows = {"ours", "avatarposer", "avatarposer60", "vaehmd", "vaehmd60"};
    return rows;
}

// The Table 1 label of a row.
inline std::string table1_label(const std::string& row) {
    if (row == "ours") return "Ours";
    if (row == "avatarposer") return "AvatarPoser";
    if (row == "avatarposer60") return "AvatarPoser-60";
    if (row == "vaehmd") return "VAE-HMD";
    if (row == "vaehmd60") return "VAE-HMD-60";
    fail("unknown Table 1 row '", row, "' (expected ours, avatarposer, avatarposer60, vaehmd or vaehmd60)");
}

// The window of the 60-frame variants: the motion prior's window in the paper.
inline constexpr int kTable1VariantWindow = 60;

// The config of a Table 1 row made from the base config JSON (name: "<base name>_<row>" for the variants).
inline nlohmann::json table1_config(nlohmann::json j, const std::string& row) {
    table1_label(row);  // validates the row
    if (!j.is_object()) fail("table1_config: the base config is not a JSON object");
    if (row != "avatarposer60" && row != "vaehmd60") return j;
    const char* block = row == "avatarposer60" ? "avatarposer" : "vaehmd";
    if (!j.contains("model") || !j["model"].is_object() || !j["model"].contains(block))
        fail("table1_config: the base config has no model.", block, " block for the ", table1_label(row), " row");
    j["model"][block]["window"] = kTable1VariantWindow;
    j["name"] = j.value("name", std::string("config")) + "_" + row;
    return j;
}

}  // namespace sparsepose::model
