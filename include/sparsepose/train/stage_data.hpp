#pragma once
// The data of a training stage: the train and validation sequences of a prepared dataset
// (data/dataset.hpp), checked against the run config, and their windows (data/windows.hpp).
//
//   windows: length = config.window (or the `length` given: model.avatarposer.window for AvatarPoser, 1 for
//            the VAE-HMD pose phase, model.vaehmd.window for its window phase), ending at every
//            `window_stride`-th frame of each sequence (from
//            frame 0: windows ending early are start-padded by repeating frame 0; `real` marks padding)
//   batch(split, ids): the windows ids[...] of that split gathered into one data::Batch
//                      sparse [B, L, 54] raw, rot6d [B, L, 132], trans [B, L, 3], joints [B, L, 66], real [B, L]
// Checks (errors name the dataset directory and the config file): the dataset's body and sparse layout
// must be the config's ("body", paper layout), the train split must give at least one window, and the
// arrays must have the widths the models read (the dataset reader checks the shapes of every sequence).
// Memory: the sequences are views into the memory-mapped sequences.bin and the windows are (sequence, end
// frame) pairs, gathered into a batch only when it is drawn, so a stage holds no copy of the dataset
// (docs/distributed.md "Memory per rank").
// fingerprint(): CRC-32 of dataset.json (which holds the CRC of every sequence's bytes), so a changed
// dataset is noticed by --resume and by the sequence stage's latent cache.
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../data/dataset.hpp"
#include "../data/windows.hpp"
#include "../model/clip_targets.hpp"
#include "../model/config.hpp"
#include "checkpoint.hpp"  // file_crc32

namespace sparsepose::train {

class StageData {
public:
    StageData(const std::string& dir, const model::Config& config, int64_t window_stride, int64_t length = 0)
        : dir_(dir), length_(length > 0 ? length : config.window) {
        data::Dataset ds = data::Dataset::open(dir);
        const std::string cfg_file = config.file.empty() ? std::string("the config") : config.file;
        const nlohmann::json& index = ds.index();
        // dataset.json fields this stage reads, type-checked here (our message, not the JSON library's).
        auto text = [&](const nlohmann::json& obj, const char* key, const char* field, const std::string& dflt) {
            if (!obj.contains(key)) return dflt;
            if (!obj.at(key).is_string()) fail("dataset ", dir, ": '", field, "' must be a string, got ", obj.at(key).dump());
            return obj.at(key).get<std::string>();
        };
        const std::string body = text(index, "body", "body", std::string());
        if (body != body::body_model_name(config.body))
            fail("dataset ", dir, " was prepared with body '", body, "' but ", cfg_file, " says body '",
                 body::body_model_name(config.body), "' (re-run sparsepose prepare --body ", body::body_model_name(config.body),
                 " or change the config)");
        std::string layout;
        if (index.contains("sparse_layout") && index.at("sparse_layout").is_object())
            layout = text(index.at("sparse_layout"), "layout", "sparse_layout.layout", std::string());
        if (layout != "paper")
            fail("dataset ", dir, ": sparse_layout '", layout, "' is not the paper layout the models read (Eq. 2)");
        if (text(index, "rot6d_layout", "rot6d_layout", "columns") != "columns")
            fail("dataset ", dir, ": rot6d_layout must be 'columns'");
        if (!index.contains("rest_joints")) fail("dataset ", dir, ": 'rest_joints' is missing");
        const auto& rest = index.at("rest_joints");
        bool rest_ok = rest.is_array() && rest.size() == 22;
        for (size_t i = 0; rest_ok && i < rest.size(); ++i) {
            rest_ok = rest[i].is_array() && rest[i].size() == 3;
            for (size_t k = 0; rest_ok && k < 3; ++k) rest_ok = rest[i][k].is_number() && std::isfinite(rest[i][k].get<double>());
        }
        if (!rest_ok) fail("dataset ", dir, ": rest_joints must be [22][3] finite numbers");
        for (int k = 0; k < 3; ++k) rest_pelvis_[static_cast<size_t>(k)] = rest[0][static_cast<size_t>(k)].get<double>();
        // Views into the memory-mapped sequences.bin (data/dataset.hpp): no copy of the arrays in RAM; the
        // batches gather their windows' frames from the mapping (data::make_batch).
        train_ = ds.view_split("train");
        validation_ = ds.view_split("validation");
        for (const auto* split : {&train_, &validation_})
            for (const auto& s : *split)
                for (const auto& [name, width] : {std::pair<const char*, int64_t>{"sparse", 54}, {"rot6d", 132}})
                    if (s.width(name) != width)
                        fail("dataset ", dir, ": sequence '", s.record.name, "' array '", name, "' has ", s.width(name),
                             " values per frame; the models read ", width);
        const data::WindowSpec spec{length_, window_stride, -1};
        train_windows_ = data::cut_windows(train_, spec);
        validation_windows_ = data::cut_windows(validation_, spec);
        if (train_windows_.empty()) fail("dataset ", dir, ": the train split has no sequences, so there is nothing to train on");
        fingerprint_ = file_crc32(dir + "/" + data::kDatasetIndexFile);
    }

    const std::string& dir() const { return dir_; }
    int64_t window() const { return length_; }
    uint32_t fingerprint() const { return fingerprint_; }
    const double* rest_pelvis() const { return rest_pelvis_.data(); }

    const std::vector<data::SequenceData>& sequences(bool validation) const { return validation ? validation_ : train_; }
    const std::vector<data::Window>& windows(bool validation) const {
        return validation ? validation_windows_ : train_windows_;
    }
    int64_t num_windows(bool validation) const { return static_cast<int64_t>(windows(validation).size()); }

    // The windows ids[first .. first + count) of a split, in that order, as one batch.
    data::Batch batch(bool validation, const std::vector<int64_t>& ids, size_t first, size_t count) const {
        const auto& all = windows(validation);
        std::vector<data::Window> sel;
        sel.reserve(count);
        for (size_t i = first; i < first + count; ++i) sel.push_back(all.at(static_cast<size_t>(ids.at(i))));
        return data::make_batch(sequences(validation), sel, 0, sel.size(), length_);
    }

    // The (sequence name, end frame) of each window of a batch, for CLIP targets.
    std::vector<model::ClipWindow> clip_windows(bool validation, const data::Batch& b) const {
        std::vector<model::ClipWindow> out;
        for (const auto& w : b.windows)
            out.push_back({sequences(validation)[static_cast<size_t>(w.sequence)].record.name, w.end});
        return out;
    }

private:
    std::string dir_;
    int64_t length_;
    std::array<double, 3> rest_pelvis_{};
    std::vector<data::SequenceData> train_, validation_;
    std::vector<data::Window> train_windows_, validation_windows_;
    uint32_t fingerprint_ = 0;
};

}  // namespace sparsepose::train
