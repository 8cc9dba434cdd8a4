#pragma once
// Streaming writer of the prepared-dataset format (data/dataset_format.hpp, docs/dataset_format.md).
// Sequences are appended one at a time straight to disk (memory holds one sequence plus the small
// index); the files are written as DIR/sequences.bin.part and DIR/dataset.json.part and renamed on
// finish(), so an interrupted or failed run never leaves a dataset that looks complete. A writer
// destroyed without finish() removes its .part files, and the directories it created (when they are
// empty then), so a failed `prepare` leaves nothing behind.
//
//   DatasetWriter w(dir, header);                 // header: conventions shared by all sequences
//   w.add(record, {{"rot6d", {T, 22, 6}, ptr}, ...});
//   w.finish();                                   // writes the index, renames
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/npz.hpp"  // crc32
#include "dataset_format.hpp"

namespace sparsepose::data {

struct ArrayInput {
    std::string name;
    std::vector<int64_t> shape;
    const float* data = nullptr;  // numel(shape) values, C order
};

class DatasetWriter {
public:
    DatasetWriter(const std::string& dir, nlohmann::json header) : dir_(dir), header_(std::move(header)) {
        std::error_code ec;
        // The directories this writer creates, deepest first (removed again when it fails).
        for (std::filesystem::path p = std::filesystem::absolute(dir_, ec).lexically_normal(); !p.empty() && !ec;
             p = p.parent_path()) {
            if (std::filesystem::exists(p, ec) || p == p.parent_path()) break;
            created_.push_back(p);
        }
        ec.clear();
        std::filesystem::create_directories(dir_, ec);
        if (ec) fail("dataset: cannot create directory '", dir_, "' (", ec.message(), ")");
        bin_part_ = dir_ + "/" + kDatasetDataFile + ".part";
        json_part_ = dir_ + "/" + kDatasetIndexFile + ".part";
        out_.open(bin_part_, std::ios::binary | std::ios::trunc);
        if (!out_) fail("dataset: cannot write '", bin_part_, "'");
        unsigned char pre[kDatasetAlign] = {};
        for (int i = 0; i < 8; ++i) pre[i] = kDatasetMagic[i];
        write(pre, sizeof pre);
    }
    DatasetWriter(const DatasetWriter&) = delete;
    DatasetWriter& operator=(const DatasetWriter&) = delete;
    ~DatasetWriter() {
        if (!finished_) {
            out_.close();
            std::remove(bin_part_.c_str());
            std::remove(json_part_.c_str());
            std::error_code ec;
            for (const auto& d : created_)
                if (!std::filesystem::remove(d, ec)) break;  // remove() of a non-empty directory fails: kept
        }
    }

    // Appends one sequence. `r.arrays` and `r.crc32` are filled in here; every array's first
    // dimension must equal r.frames.
    void add(SequenceRecord r, const std::vector<ArrayInput>& arrays) {
        if (finished_) fail("dataset: add() after finish()");
        if (r.frames < 1) fail("dataset: sequence '", r.name, "' has no frames");
        if (r.split != "train" && r.split != "validation" && r.split != "test")
            fail("dataset: sequence '", r.name, "' has split '", r.split, "' (expected train, validation or test)");
        if (!(r.fps > 0)) fail("dataset: sequence '", r.name, "' has frame rate ", r.fps);
        pad();
        const uint64_t first = offset_;
        uint32_t crc = 0;
        r.arrays.clear();
        for (const auto& a : arrays) {
            if (a.shape.empty() || a.shape[0] != r.frames)
                fail("dataset: array '", a.name, "' of sequence '", r.name, "' has ", a.shape.empty() ? 0 : a.shape[0],
                     " rows; the sequence has ", r.frames, " frames");
            if (r.arrays.count(a.name)) fail("dataset: array '", a.name, "' given twice for '", r.name, "'");
            if (offset_ != first) {
                const uint64_t before = offset_;
                pad();
                crc = crc_zeros(crc, offset_ - before);
            }
            ArrayRef ref;
            ref.offset = offset_;
            ref.shape = a.shape;
            std::vector<unsigned char> bytes(static_cast<size_t>(ref.bytes()));
            for (int64_t i = 0; i < ref.numel(); ++i) {
                uint32_t u;
                std::memcpy(&u, a.data + i, 4);
                io::detail::npy_store_le(bytes.data() + 4 * i, u, 4);
            }
            crc = io::detail::crc32_update(crc, bytes.data(), bytes.size());
            write(bytes.data(), bytes.size());
            r.arrays[a.name] = ref;
        }
        r.crc32 = crc;
        frames_ += r.frames;
        seconds_ += static_cast<double>(r.frames) / r.fps;
        records_.push_back(to_json(r));
        by_split_[r.split] += 1;
    }

    int64_t sequences() const { return static_cast<int64_t>(records_.size()); }
    uint64_t bytes_written() const { return offset_; }

    // Writes the index and renames both files into place. Returns the index written.
    nlohmann::json finish() {
        if (finished_) fail("dataset: finish() called twice");
        out_.close();
        if (!out_) fail("dataset: error while writing '", bin_part_, "' (disk full?)");
        nlohmann::json index = header_;
        index["format"] = kDatasetFormat;
        index["version"] = kDatasetVersion;
        index["data_file"] = kDatasetDataFile;
        index["data_bytes"] = offset_;
        index["dtype"] = "<f4";
        nlohmann::json split = {{"train", nlohmann::json::array()},
                                {"validation", nlohmann::json::array()},
                                {"test", nlohmann::json::array()}};
        for (const auto& r : records_) split[r.at("split").get<std::string>()].push_back(r.at("name"));
        index["split"] = split;
        index["totals"] = {{"sequences", records_.size()}, {"frames", frames_}, {"seconds", seconds_},
                           {"train", split["train"].size()}, {"validation", split["validation"].size()},
                           {"test", split["test"].size()}};
        index["sequences"] = records_;
        {
            std::ofstream j(json_part_, std::ios::trunc);
            if (!j) fail("dataset: cannot write '", json_part_, "'");
            j << index.dump(1) << "\n";
            j.close();
            if (!j) fail("dataset: error while writing '", json_part_, "'");
        }
        std::error_code ec;
        std::filesystem::rename(bin_part_, dir_ + "/" + kDatasetDataFile, ec);
        if (!ec) std::filesystem::rename(json_part_, dir_ + "/" + kDatasetIndexFile, ec);
        if (ec) fail("dataset: cannot move the finished files into '", dir_, "' (", ec.message(), ")");
        finished_ = true;
        return index;
    }

private:
    void write(const unsigned char* p, size_t n) {
        out_.write(reinterpret_cast<const char*>(p), static_cast<std::streamsize>(n));
        if (!out_) fail("dataset: error while writing '", bin_part_, "' (disk full?)");
        offset_ += n;
    }
    void pad() {
        static const unsigned char zeros[kDatasetAlign] = {};
        const uint64_t r = offset_ % kDatasetAlign;
        if (r) write(zeros, static_cast<size_t>(kDatasetAlign - r));
    }
    static uint32_t crc_zeros(uint32_t crc, uint64_t n) {
        static const unsigned char zeros[kDatasetAlign] = {};
        return io::detail::crc32_update(crc, zeros, static_cast<size_t>(n));
    }

    std::string dir_, bin_part_, json_part_;
    std::vector<std::filesystem::path> created_;
    nlohmann::json header_;
    std::ofstream out_;
    uint64_t offset_ = 0;
    int64_t frames_ = 0;
    double seconds_ = 0;
    std::vector<nlohmann::json> records_;
    std::map<std::string, int64_t> by_split_;
    bool finished_ = false;
};

}  // namespace sparsepose::data
