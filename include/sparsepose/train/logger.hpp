#pragma once
// The training log RUN_DIR/log.jsonl: one JSON object per line, one line per optimizer step and one per
// validation, flushed after each line (a killed run loses at most the line being written; a resumed run
// truncates the file to the size recorded in its checkpoint, so the log never holds steps twice).
//
//   {"kind": "train", "epoch": 0, "step": 1, "batch": 0, "windows": 32, "lr": 0.001,
//    "loss": {"total": 1.9, "rot": 0.8, "pos": 0.3, ...}, "grad_norm": 2.1, "seconds": 0.41}
//   {"kind": "validation", "epoch": 0, "step": 213, "windows": 478, "loss": {"total": 1.2, ...}, "seconds": 88.2}
//
//   epoch: 0-based; step: optimizer steps so far (the train line's step is the step it made, from 1);
//   batch: 0-based index in the epoch's order; loss: every unweighted term of the stage objective
//   (model/losses.hpp) plus "total", the weighted sum that is optimized; grad_norm: the global L2 norm
//   before clipping (only when clipping is on); seconds: training time since the run started (resumed
//   runs continue the count). Validation losses are means over the validation windows (batch means
//   weighted by the batch's window count), in eval mode, without augmentation.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/input_file.hpp"

namespace sparsepose::train {

inline constexpr const char* kLogFile = "log.jsonl";

class TrainLog {
public:
    TrainLog() = default;
    // Opens `path` for appending after truncating it to `keep_bytes` (0: a fresh log).
    TrainLog(const std::string& path, uint64_t keep_bytes) : path_(path) {
        std::error_code ec;
        if (keep_bytes == 0) {
            std::filesystem::remove(path, ec);
        } else {
            const auto size = std::filesystem::file_size(path, ec);
            if (ec || size < keep_bytes)
                fail("training log '", path, "' is shorter (", ec ? 0 : size, " bytes) than its checkpoint says (", keep_bytes,
                     "); the run directory was modified");
            std::filesystem::resize_file(path, keep_bytes, ec);
            if (ec) fail("cannot truncate the training log '", path, "' (", ec.message(), ")");
        }
        out_.open(path, std::ios::binary | std::ios::app);
        if (!out_) fail("cannot open the training log '", path, "' for writing");
        bytes_ = keep_bytes;
    }

    void write(const nlohmann::json& record) {
        const std::string line = record.dump() + "\n";
        out_.write(line.data(), static_cast<std::streamsize>(line.size()));
        out_.flush();
        if (!out_) fail("write error on the training log '", path_, "'");
        bytes_ += line.size();
    }
    uint64_t bytes() const { return bytes_; }
    const std::string& path() const { return path_; }

private:
    std::string path_;
    std::ofstream out_;
    uint64_t bytes_ = 0;
};

// Reads a log back (blank lines skipped; a malformed line is an error naming its number).
inline std::vector<nlohmann::json> read_log(const std::string& path) {
    io::require_input_file(path, "training log");
    std::ifstream in(path, std::ios::binary);
    if (!in) fail("cannot open the training log '", path, "'");
    std::vector<nlohmann::json> out;
    std::string line;
    int64_t n = 0;
    while (std::getline(in, line)) {
        ++n;
        if (line.empty()) continue;
        out.push_back(io::parse_json_strict(line, "training log '" + path + "' line " + std::to_string(n)));
    }
    return out;
}

}  // namespace sparsepose::train
