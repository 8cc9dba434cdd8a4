#pragma once
// The rows of the paper's Table 4 (ablations) as changes to a run config, one function shared by the
// shipped configs (configs/<size>_<row>.json; a test checks each equals ablation_config of its base) and
// the demo (tools/cmd_demo.hpp), so the demo trains exactly what the shipped configs say.
//
//   row                 change to the config                              what trains differently
//   ours                none                                              -
//   no_motion_prior     model.sequence.motion_embedding = false,          the LSTM reads X_t alone; no
//                       loss.motion = 0                                   prior or sparse run is needed
//   no_motion_loss      loss.motion = 0                                   Eq. 15 without the motion term
//   finetuned_prior     train.sequence.finetune_sparse = true             the sparse encoder is trained
//                                                                         with the sequence model (no cache)
//   different_prior     model.prior_type = "actor_vae", loss.kl = 1e-5    an ACTOR-style VAE prior (mu and
//                                                                         sigma tokens, reparameterized
//                                                                         latent, KL term); sparse encoder
//                                                                         and sequence model trained on it
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::model {

inline const std::vector<std::string>& ablation_rows() {
    static const std::vector<std::string> rows = {"ours", "no_motion_prior", "no_motion_loss", "finetuned_prior",
                                                  "different_prior"};
    return rows;
}

// The Table 4 label of a row.
inline std::string ablation_label(const std::string& row) {
    if (row == "ours") return "Ours";
    if (row == "no_motion_prior") return "No Motion Prior";
    if (row == "no_motion_loss") return "No Motion Distance Loss";
    if (row == "finetuned_prior") return "With Finetuned Motion Prior";
    if (row == "different_prior") return "With a Different Motion Prior";
    fail("unknown Table 4 row '", row, "' (expected ours, no_motion_prior, no_motion_loss, finetuned_prior or different_prior)");
}

// ACTOR's KL weight (lambda_kl = 1e-5).
inline constexpr double kActorKlWeight = 1e-5;

// The config of a Table 4 row made from the base config JSON (name: "<base name>_<row>").
inline nlohmann::json ablation_config(nlohmann::json j, const std::string& row) {
    ablation_label(row);  // validates the row
    if (!j.is_object()) fail("ablation_config: the base config is not a JSON object");
    if (row == "ours") return j;
    if (row == "no_motion_prior") {
        j["model"]["sequence"]["motion_embedding"] = false;
        j["loss"]["motion"] = 0.0;
    } else if (row == "no_motion_loss") {
        j["loss"]["motion"] = 0.0;
    } else if (row == "finetuned_prior") {
        j["train"]["sequence"]["finetune_sparse"] = true;
    } else if (row == "different_prior") {
        j["model"]["prior_type"] = "actor_vae";
        j["loss"]["kl"] = kActorKlWeight;
    }
    j["name"] = j.value("name", std::string("config")) + "_" + row;
    return j;
}

}  // namespace sparsepose::model
