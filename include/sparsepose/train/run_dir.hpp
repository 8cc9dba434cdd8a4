#pragma once
// Run directories: what `sparsepose train STAGE --out RUN_DIR` writes, and reading a finished run back.
//
//   RUN_DIR/run.json            stage, identity (fingerprints of the data, the runs and files it depends
//                               on), seed, threads, the paths given (information only), tool version
//   RUN_DIR/config.json         the whole run config as used (model/config.hpp to_json, seed override applied)
//   RUN_DIR/log.jsonl           every loss term of every step and validation (train/logger.hpp)
//   RUN_DIR/curves.svg          the loss curves (train/svg_plot.hpp), rewritten after every epoch
//   RUN_DIR/checkpoint.json + checkpoint-<STEP>.{model,optim}.safetensors   (train/checkpoint.hpp)
//   RUN_DIR/model.safetensors   the final weights, written last (model/model_io.hpp: the config and the
//                               model kind in __metadata__, plus "stage", "steps", "epochs", fingerprints)
//   RUN_DIR/latents.safetensors sequence stage only: the cached sparse latents (train/latent_cache.hpp)
//
// Rules (prepare_run_dir): an existing non-empty RUN_DIR is refused unless --resume (continue it: its
// stage, identity and config must match this invocation) or --force (start over: the directory is
// deleted first, but only when it is a run directory, i.e. holds run.json, so a mistyped --out never
// deletes unrelated files). --resume on a missing or empty directory starts a new run.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "../core/error.hpp"
#include "../model/model_io.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"
#include "checkpoint.hpp"
#include "train_config.hpp"

namespace sparsepose::train {

inline constexpr const char* kRunFile = "run.json";
inline constexpr const char* kRunConfigFile = "config.json";
inline constexpr const char* kModelFile = "model.safetensors";
inline constexpr const char* kCurvesFile = "curves.svg";

inline const char* model_kind_of(Stage s) {
    return s == Stage::prior ? model::MotionPrior<float>::kKind
           : s == Stage::sparse ? model::SparseMotionEncoder<float>::kKind
                                : model::SequenceModel<float>::kKind;
}

inline bool dir_is_empty_or_missing(const std::string& dir) {
    std::error_code ec;
    if (!std::filesystem::exists(dir, ec)) return true;
    if (!std::filesystem::is_directory(dir, ec)) fail("--out ", dir, " exists and is not a directory");
    return std::filesystem::directory_iterator(dir, ec) == std::filesystem::directory_iterator();
}

// Creates or checks RUN_DIR; returns true when an existing run is continued. `run` is the new run.json
// content (its "stage" and "identity" must match an existing run's for --resume); `config` the config.
inline bool prepare_run_dir(const std::string& dir, bool resume, bool force, const nlohmann::json& run,
                            const nlohmann::json& config) {
    if (resume && force) fail("--resume and --force contradict each other (continue the run, or start it over?)");
    const bool fresh = dir_is_empty_or_missing(dir);
    const std::string run_path = dir + "/" + kRunFile;
    if (!fresh) {
        const bool is_run = std::filesystem::exists(run_path);
        if (force) {
            if (!is_run)
                fail("--out ", dir, " exists and is not a sparsepose run directory (no ", kRunFile,
                     "); refusing to delete it with --force");
            std::error_code ec;
            std::filesystem::remove_all(dir, ec);
            if (ec) fail("--force: cannot remove ", dir, " (", ec.message(), ")");
        } else if (resume) {
            if (!is_run) fail("--resume: ", dir, " is not a sparsepose run directory (no ", kRunFile, ")");
            const nlohmann::json old = read_json_file(run_path);
            if (old.value("stage", std::string()) != run.value("stage", std::string()))
                fail("--resume: ", dir, " holds a '", old.value("stage", std::string()), "' run, not a '",
                     run.value("stage", std::string()), "' run");
            if (old.value("identity", nlohmann::json()) != run.at("identity"))
                fail("--resume: the inputs differ from the ones the run in ", dir, " started with (", kRunFile,
                     " identity ", old.value("identity", nlohmann::json()).dump(), ", now ", run.at("identity").dump(),
                     "); use --force to start over");
            const nlohmann::json old_cfg = read_json_file(dir + "/" + kRunConfigFile);
            if (old_cfg != config)
                fail("--resume: the config differs from the one the run in ", dir, " started with (", kRunConfigFile,
                     "); use --force to start over");
            return true;
        } else {
            fail("--out ", dir, " already exists; use --resume to continue that run or --force to start it over");
        }
    }
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) fail("cannot create the run directory ", dir, " (", ec.message(), ")");
    write_text_atomic(dir + "/" + kRunConfigFile, config.dump(2) + "\n");
    write_text_atomic(run_path, run.dump(2) + "\n");
    return false;
}

// A finished run read back: the path of its model and the config stored in it.
struct RunModel {
    std::string dir, path;
    model::Config config;
    uint32_t crc32 = 0;  // fingerprint of the model file
};

// Opens RUN_DIR/model.safetensors of a finished run of `stage`; `option` names it in messages ("--prior").
inline RunModel open_run(const std::string& dir, Stage stage, const std::string& option) {
    RunModel r;
    r.dir = dir;
    r.path = dir + "/" + kModelFile;
    if (!std::filesystem::exists(r.path)) {
        if (std::filesystem::exists(dir + "/" + kCheckpointManifest))
            fail(option, " ", dir, ": the run is unfinished (no ", kModelFile, " yet; continue it with --resume)");
        if (std::filesystem::is_regular_file(dir))
            fail(option, " ", dir, ": expected a run directory (with ", kModelFile, "), got a file");
        fail(option, " ", dir, ": not a finished run directory (no ", kModelFile, ")");
    }
    const io::WeightsInfo info = io::weights_info(io::SafetensorsFile::open(r.path));
    const std::string kind = model::weights_kind(info);
    if (kind != model_kind_of(stage)) {
        const std::string got = info.metadata.count("stage") ? info.metadata.at("stage") : std::string("?");
        fail(option, " ", dir, " holds a ", kind.empty() ? std::string("model of no known kind") : kind, " (a '", got,
             "' run), expected a ", model_kind_of(stage), " (a '", stage_name(stage), "' run)");
    }
    r.config = model::weights_config(r.path);
    r.crc32 = file_crc32(r.path);
    return r;
}

}  // namespace sparsepose::train
