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
// No fsync: a power cut (not a kill) may lose the last checkpoint on some file systems. A write that fails
// (a full disk) is an error and leaves the previous checkpoint in place. The manifest carries a checksum
// of its own content; loading checks it, that both files belong to its step, and that they are finite.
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
#include "../core/finite.hpp"
#include "../io/json_numbers.hpp"
#include "../core/rng.hpp"
#include "../io/input_file.hpp"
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
        out.close();  // close() flushes; a full disk may only show here
        if (!out) {
            std::remove(tmp.c_str());
            fail("write error on '", tmp, "' (disk full?); '", path, "' is unchanged");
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
    if (!std::ifstream(path)) fail("cannot open '", path, "'");
    return io::read_input_file(path, "file", io::kMaxConfigBytes);
}

// Strict JSON (io/input_file.hpp: no duplicate keys, bounded depth and size).
inline nlohmann::json read_json_file(const std::string& path) {
    return io::parse_json_strict(read_text(path), path);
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
        for (size_t i = 0; i < 4; ++i) s.words[i] = io::json_unsigned(w[i], where + ": 'words'[" + std::to_string(i) + "]");
        s.has_spare = j.at("has_spare").get<bool>();
        const uint64_t bits = io::json_unsigned(j.at("spare_bits"), where + ": 'spare_bits'");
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
    Rng::State store_rng{};         // the trained model's generator (its init; dropout draws are batch-keyed)
    Rng::State augment_rng{};       // unused since augmentation draws are keyed per window (trainer.hpp)
    uint64_t log_bytes = 0;         // size of log.jsonl at this checkpoint (a resumed run truncates to it)
    int threads = 1;
    int ranks = 1;                  // processes of a data-parallel run (MPI); absent in older manifests: 1
    double elapsed_seconds = 0;     // training time before this checkpoint (progress / ETA only)
    std::string model_file, optim_file;  // relative to RUN_DIR
};

// The manifest's "checksum": CRC-32 of its compact dump without the checksum key (nlohmann::json keeps
// keys sorted, so the dump is canonical). An edited counter (a step changed by hand) fails the check.
inline uint32_t manifest_checksum(nlohmann::json j) {
    j.erase("checksum");
    const std::string text = j.dump();
    return io::detail::crc32(reinterpret_cast<const unsigned char*>(text.data()), text.size());
}

inline nlohmann::json to_json(const CheckpointState& c) {
    nlohmann::json j = {{"format", kCheckpointFormat}, {"version", kCheckpointVersion}, {"stage", c.stage},
                        {"epoch", c.epoch},  {"batch", c.batch}, {"step", c.step}, {"done", c.done},
                        {"rng", {{"store", rng_to_json(c.store_rng)}, {"augment", rng_to_json(c.augment_rng)}}},
                        {"log_bytes", c.log_bytes}, {"threads", c.threads}, {"ranks", c.ranks}, {"elapsed_seconds", c.elapsed_seconds},
                        {"model_file", c.model_file}, {"optim_file", c.optim_file}};
    j["checksum"] = manifest_checksum(j);
    return j;
}

inline CheckpointState checkpoint_from_json(const nlohmann::json& j, const std::string& where) {
    if (!j.is_object() || !j.contains("format") || j.at("format") != kCheckpointFormat)
        fail(where, ": not a ", kCheckpointFormat, " manifest");
    const nlohmann::json version = j.contains("version") ? j.at("version") : nlohmann::json();
    if (!version.is_number_integer() || version != kCheckpointVersion)
        fail(where, ": checkpoint version ", version.dump(), " is not supported (this build reads ", kCheckpointVersion, ")");
    CheckpointState c;
    try {
        c.stage = j.at("stage").get<std::string>();
        c.epoch = io::json_integer(j.at("epoch"), where + ": 'epoch'", 0);
        c.batch = io::json_integer(j.at("batch"), where + ": 'batch'", 0);
        c.step = io::json_integer(j.at("step"), where + ": 'step'", 0);
        c.done = j.at("done").get<bool>();
        c.log_bytes = io::json_unsigned(j.at("log_bytes"), where + ": 'log_bytes'");
        c.threads = static_cast<int>(io::json_integer(j.at("threads"), where + ": 'threads'", 1, 1 << 16));
        if (j.contains("ranks")) c.ranks = static_cast<int>(io::json_integer(j.at("ranks"), where + ": 'ranks'", 1, 1 << 20));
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
    // Last, so that the messages above say what is malformed: a well-formed but edited manifest.
    if (!j.contains("checksum") || !j.at("checksum").is_number_unsigned())
        fail(where, ": no 'checksum' (written by an older build, or edited); start the run over with --force");
    if (j.at("checksum").get<uint64_t>() != manifest_checksum(j))
        fail(where, ": the checksum does not match the content (the manifest was edited or is corrupt); "
                    "start the run over with --force");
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
// Both files must belong to the manifest's step (their "checkpoint_step" metadata) and hold finite values
// only (a NaN would otherwise surface steps later as "the loss is nan"); errors name the file.
template <class T>
void load_checkpoint(const std::string& run_dir, const CheckpointState& state, model::ModelBase<T>& model,
                     optim::Adam<T>& optimizer) {
    for (const std::string* name : {&state.model_file, &state.optim_file}) {
        const std::string path = run_dir + "/" + *name;
        const io::SafetensorsFile f = io::SafetensorsFile::open(path);
        const std::string step = f.metadata_or("checkpoint_step", "");
        if (step != std::to_string(state.step))
            fail(path, ": written at step '", step, "', but ", kCheckpointManifest, " says step ", state.step,
                 " (files of different checkpoints?)");
        std::vector<double> values;
        for (const io::TensorEntry& e : f.entries()) {
            values.resize(static_cast<size_t>(e.numel()));
            f.read_into(e, values.data());
            const int64_t bad = first_non_finite(values.data(), e.numel());
            if (bad < e.numel())
                fail(path, ": tensor '", e.name, "' element ", bad, " is ", values[static_cast<size_t>(bad)],
                     " (a checkpoint holds finite values only; the run diverged before it, or the file is corrupt)");
        }
    }
    model::load_model(run_dir + "/" + state.model_file, model);
    optimizer.load_state(run_dir + "/" + state.optim_file);
}

}  // namespace sparsepose::train
