#pragma once
// Training checkpoints: everything a killed run needs to continue bit for bit.
//
// A checkpoint in RUN_DIR is three files:
//   checkpoint-<STEP>.model.safetensors   the trained model's parameters (model/model_io.hpp format)
//   checkpoint-<STEP>.optim.safetensors   the optimizer state (optim/adam.hpp: m, v, step counts, lr, ...)
//   checkpoint.json                       the manifest: which two files, the counters (epoch, batch index
//                                         in the epoch's data order, global step), the RNG states (the
//                                         model store's generator: dropout; the augmentation generator),
//                                         the log size at that step, thread count, elapsed time
// Every file is written to NAME.tmp and renamed into place (atomic on POSIX); the manifest is renamed
// LAST, so checkpoint.json always names two complete files. A kill at any moment leaves either the old
// or the new checkpoint. Older checkpoint-*.safetensors files are removed after the new manifest is in
// place (a leftover from a kill in between is harmless and removed by the next checkpoint).
// No fsync: a power cut (not a kill) may lose the last checkpoint on some file systems.
//
// The epoch's data order is not stored: it is a function of (seed, epoch) (train/seeds.hpp).
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "../core/error.hpp"
#include "../core/rng.hpp"
#include "../io/npz.hpp"  // crc32
#include "../model/model_io.hpp"
#include "../optim/adam.hpp"

namespace sparsepose::train {

inline constexpr const char* kCheckpointFormat = "sparsepose-checkpoint";
inline constexpr int kCheckpointVersion = 1;
inline constexpr const char* kCheckpointManifest = "checkpoint.json";

// ---- small file helpers ------------------------------------------------------------------------------

// Writes `text` to path.tmp, then renames it to path.
inline void write_text_atomic(const std::string& path, const std::string& text) {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) fail("cannot write '", tmp, "' (", std::strerror(errno), ")");
        out.write(text.data(), static_cast<std::streamsize>(text.size()));
        out.flush();
        if (!out) {
            std::remove(tmp.c_str());
            fail("write error on '", tmp, "'");
        }
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
        std::remove(tmp.c_str());
        fail("cannot rename '", tmp, "' to '", path, "' (", ec.message(), ")");
    }
}

inline std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail("cannot open '", path, "'");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline nlohmann::json read_json_file(const std::string& path) {
    const std::string text = read_text(path);
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
        fail(path, ": not valid JSON (", e.what(), ")");
    }
}

// CRC-32 (zip polynomial) of a whole file: a fingerprint of weights and dataset files.
inline uint32_t file_crc32(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail("cannot open '", path, "' to fingerprint it");
    uint32_t crc = 0;
    std::vector<char> buf(1 << 20);
    while (in) {
        in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        const auto n = static_cast<size_t>(in.gcount());
        if (n) crc = io::detail::crc32_update(crc, reinterpret_cast<const unsigned char*>(buf.data()), n);
    }
    return crc;
}

// ---- RNG state <-> JSON (exact: the words as integers, the cached normal as its bit pattern) ------------

inline nlohmann::json rng_to_json(const Rng::State& s) {
    uint64_t spare_bits;
    std::memcpy(&spare_bits, &s.spare, 8);
    return {{"words", {s.words[0], s.words[1], s.words[2], s.words[3]}}, {"has_spare", s.has_spare}, {"spare_bits", spare_bits}};
}

inline Rng::State rng_from_json(const nlohmann::json& j, const std::string& where) {
    Rng::State s{};
    try {
        const auto& w = j.at("words");
        if (!w.is_array() || w.size() != 4) fail(where, ": 'words' must list 4 integers");
        for (size_t i = 0; i < 4; ++i) {
            if (!w[i].is_number_unsigned() && !(w[i].is_number_integer() && w[i].get<int64_t>() >= 0))
                fail(where, ": 'words' must list 4 unsigned integers");
            s.words[i] = w[i].get<uint64_t>();
        }
        s.has_spare = j.at("has_spare").get<bool>();
        const uint64_t bits = j.at("spare_bits").get<uint64_t>();
        std::memcpy(&s.spare, &bits, 8);
    } catch (const nlohmann::json::exception& e) {
        fail(where, ": malformed RNG state (", e.what(), ")");
    }
    return s;
}

// ---- the manifest -------------------------------------------------------------------------------------

struct CheckpointState {
    std::string stage;              // "prior" | "sparse" | "sequence"
    int64_t epoch = 0;              // the epoch in progress (or == epochs when done)
    int64_t batch = 0;              // batches of that epoch already trained (its data order is (seed, epoch))
    int64_t step = 0;               // optimizer steps so far
    bool done = false;              // the last epoch (and its validation) finished
    Rng::State store_rng{};         // the trained model's generator (dropout)
    Rng::State augment_rng{};       // the augmentation generator
    uint64_t log_bytes = 0;         // size of log.jsonl at this checkpoint (a resumed run truncates to it)
    int threads = 1;
    double elapsed_seconds = 0;     // training time before this checkpoint (progress / ETA only)
    std::string model_file, optim_file;  // relative to RUN_DIR
};

inline nlohmann::json to_json(const CheckpointState& c) {
    return {{"format", kCheckpointFormat}, {"version", kCheckpointVersion}, {"stage", c.stage},
            {"epoch", c.epoch},  {"batch", c.batch}, {"step", c.step}, {"done", c.done},
            {"rng", {{"store", rng_to_json(c.store_rng)}, {"augment", rng_to_json(c.augment_rng)}}},
            {"log_bytes", c.log_bytes}, {"threads", c.threads}, {"elapsed_seconds", c.elapsed_seconds},
            {"model_file", c.model_file}, {"optim_file", c.optim_file}};
}

inline CheckpointState checkpoint_from_json(const nlohmann::json& j, const std::string& where) {
    if (!j.is_object() || j.value("format", std::string()) != kCheckpointFormat)
        fail(where, ": not a ", kCheckpointFormat, " manifest");
    if (j.value("version", -1) != kCheckpointVersion)
        fail(where, ": checkpoint version ", j.value("version", -1), " is not supported (this build reads ",
             kCheckpointVersion, ")");
    CheckpointState c;
    try {
        c.stage = j.at("stage").get<std::string>();
        c.epoch = j.at("epoch").get<int64_t>();
        c.batch = j.at("batch").get<int64_t>();
        c.step = j.at("step").get<int64_t>();
        c.done = j.at("done").get<bool>();
        c.log_bytes = j.at("log_bytes").get<uint64_t>();
        c.threads = j.at("threads").get<int>();
        c.elapsed_seconds = j.at("elapsed_seconds").get<double>();
        c.model_file = j.at("model_file").get<std::string>();
        c.optim_file = j.at("optim_file").get<std::string>();
        c.store_rng = rng_from_json(j.at("rng").at("store"), where + ": rng.store");
        c.augment_rng = rng_from_json(j.at("rng").at("augment"), where + ": rng.augment");
    } catch (const nlohmann::json::exception& e) {
        fail(where, ": malformed checkpoint manifest (", e.what(), ")");
    }
    if (c.epoch < 0 || c.batch < 0 || c.step < 0) fail(where, ": negative counters");
    for (const std::string* f : {&c.model_file, &c.optim_file})
        if (f->empty() || f->find('/') != std::string::npos || f->find('\\') != std::string::npos)
            fail(where, ": bad file name '", *f, "'");
    return c;
}

// Writes the checkpoint files and then the manifest (see the top). `config` is stored with the model.
template <class T>
void write_checkpoint(const std::string& run_dir, const model::ModelBase<T>& model, const model::Config& config,
                      const optim::Adam<T>& optimizer, CheckpointState state) {
    char tag[32];
    std::snprintf(tag, sizeof tag, "checkpoint-%09lld", static_cast<long long>(state.step));
    state.model_file = std::string(tag) + ".model.safetensors";
    state.optim_file = std::string(tag) + ".optim.safetensors";
    model::save_model(run_dir + "/" + state.model_file, model, config,
                      {{"stage", state.stage}, {"checkpoint_step", std::to_string(state.step)}});
    optimizer.save_state(run_dir + "/" + state.optim_file, {{"checkpoint_step", std::to_string(state.step)}});
    write_text_atomic(run_dir + "/" + kCheckpointManifest, to_json(state).dump(1) + "\n");
    // Remove the files of older checkpoints.
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(run_dir, ec)) {
        const std::string name = e.path().filename().string();
        if (name.rfind("checkpoint-", 0) != 0) continue;
        if (name == state.model_file || name == state.optim_file) continue;
        std::filesystem::remove(e.path(), ec);
    }
}

// The manifest of RUN_DIR, or nothing when the run has no checkpoint yet.
inline std::optional<CheckpointState> read_checkpoint_manifest(const std::string& run_dir) {
    const std::string path = run_dir + "/" + kCheckpointManifest;
    if (!std::filesystem::exists(path)) return std::nullopt;
    return checkpoint_from_json(read_json_file(path), path);
}

// Restores the model's parameters and the optimizer's state of a checkpoint (RNG states and counters
// are in `state`; the caller applies them).
template <class T>
void load_checkpoint(const std::string& run_dir, const CheckpointState& state, model::ModelBase<T>& model,
                     optim::Adam<T>& optimizer) {
    model::load_model(run_dir + "/" + state.model_file, model);
    optimizer.load_state(run_dir + "/" + state.optim_file);
}

}  // namespace sparsepose::train
