#pragma once
// Opening a finished sequence-stage run together with the sparse encoder run it was trained with; shared by
// `sparsepose eval` and `sparsepose export` (one resolution and CRC check, not two copies).
//
// The sparse encoder run (unless it is the No Motion Prior ablation) is RUN_DIR/<"finetuned_sparse"> for a
// finetuned-encoder run (train_finetune.hpp), else the "inputs.sparse" path of RUN_DIR/run.json (as given to `sparsepose train seq --sparse`; tried as given, then relative to RUN_DIR's
// parent), checked against the "sparse_model_crc32" of the run's weights; or an explicit override (then the
// CRC is not checked: the caller chose the encoder). `who` starts every message ("eval", "export").
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "../core/error.hpp"
#include "../io/weights.hpp"
#include "run_dir.hpp"

namespace sparsepose::train {

// The sparse encoder run directory of a sequence run (override_dir when given).
inline std::string resolve_sparse_run(const std::string& run_dir, const std::string& override_dir,
                                      const std::string& who = "eval") {
    if (!override_dir.empty()) return override_dir;
    const std::string run_json = run_dir + "/" + kRunFile;
    if (!std::filesystem::exists(run_json))
        fail(who, ": run ", run_dir, " has no ", kRunFile, " naming its sparse encoder run; give --sparse RUN_DIR");
    const nlohmann::json j = read_json_file(run_json);
    // A finetuned-encoder run (train_finetune.hpp) carries its own trained sparse encoder.
    if (j.contains("finetuned_sparse") && j["finetuned_sparse"].is_string()) {
        const std::string own = run_dir + "/" + j["finetuned_sparse"].get<std::string>();
        if (!std::filesystem::exists(own + "/" + kModelFile))
            fail(who, ": ", run_json, " names its finetuned sparse encoder ", own, ", which has no ", kModelFile);
        return own;
    }
    std::string s;
    if (j.contains("inputs") && j["inputs"].is_object() && j["inputs"].value("sparse", std::string()) != "")
        s = j["inputs"]["sparse"].get<std::string>();
    if (s.empty()) fail(who, ": ", run_json, " names no sparse encoder run (inputs.sparse); give --sparse RUN_DIR");
    if (std::filesystem::exists(s + "/" + kModelFile)) return s;
    const std::string rel = (std::filesystem::path(run_dir).parent_path() / std::filesystem::path(s).filename()).string();
    if (std::filesystem::exists(rel + "/" + kModelFile)) return rel;
    fail(who, ": the sparse encoder run '", s, "' of ", run_dir, " (", run_json, " inputs.sparse) is not found (also tried ",
         rel, "); give --sparse RUN_DIR");
}

// A sequence run and (unless the ablation) its sparse encoder run, opened and checked; no model built yet.
struct SequenceRunFiles {
    RunModel seq;
    std::optional<RunModel> sparse;  // empty for the No Motion Prior ablation
};

inline SequenceRunFiles open_sequence_run(const std::string& run_dir, const std::string& sparse_override,
                                          const std::string& who = "eval", const std::string& option = "--run") {
    SequenceRunFiles r;
    r.seq = open_run(run_dir, Stage::sequence, option);
    if (!r.seq.config.model.sequence.motion_embedding) return r;
    const std::string sdir = resolve_sparse_run(run_dir, sparse_override, who);
    RunModel sm = open_run(sdir, Stage::sparse, "sparse encoder run");
    const io::WeightsInfo info = io::weights_info(io::SafetensorsFile::open(r.seq.path));
    auto it = info.metadata.find("sparse_model_crc32");
    if (sparse_override.empty() && it != info.metadata.end() && it->second != std::to_string(sm.crc32))
        fail(who, ": the sparse encoder ", sm.path, " (CRC-32 ", sm.crc32, ") is not the one run ", run_dir,
             " was trained with (CRC-32 ", it->second, ")");
    if (sm.config.model.sparse.d_model != r.seq.config.model.sparse.d_model)
        fail(who, ": the sparse encoder of ", sdir, " has d_model ", sm.config.model.sparse.d_model,
             ", the sequence model of ", run_dir, " expects ", r.seq.config.model.sparse.d_model);
    r.sparse = std::move(sm);
    return r;
}

}  // namespace sparsepose::train
