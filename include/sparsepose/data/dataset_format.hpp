#pragma once
// The prepared-dataset format (docs/dataset_format.md is the spec): a directory with
//   dataset.json   the index: format/version, conventions, the split, one record per sequence
//   sequences.bin  a 64-byte preamble ("SPDSBIN" 0x01, zeros), then every array of every sequence,
//                  float32 little-endian, C order, each starting at a multiple of 64 bytes
// Sequence arrays (T = frames of the sequence after resampling):
//   sparse  [T, 54]      sparse motion signals X_t (paper Eq. 2; layout in the index's "sparse_layout")
//   rot6d   [T, 22, 6]   local joint rotations in 6D, canonical columns layout; joint 0 = root orientation
//   trans   [T, 3]       root translation (world pelvis = rest_joints[0] + trans)
//   joints  [T, 22, 3]   world joint positions, FK of the dataset body (rest_joints)
// all in the internal Y-up world frame at the dataset rate.
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/json_numbers.hpp"
#include "sparse_signals.hpp"

namespace sparsepose::data {

inline constexpr const char* kDatasetFormat = "sparsepose-dataset";
inline constexpr int kDatasetVersion = 1;
inline constexpr const char* kDatasetIndexFile = "dataset.json";
inline constexpr const char* kDatasetDataFile = "sequences.bin";
inline constexpr unsigned char kDatasetMagic[8] = {'S', 'P', 'D', 'S', 'B', 'I', 'N', 0x01};
inline constexpr uint64_t kDatasetAlign = 64;
inline constexpr int kSparseDim = kSparseSignalSize;  // 54 (defined once, data/sparse_signals.hpp)

// Where one array of a sequence lives in sequences.bin.
struct ArrayRef {
    uint64_t offset = 0;          // bytes from the start of sequences.bin, multiple of 64
    std::vector<int64_t> shape;   // float32 elements, C order
    int64_t numel() const {
        int64_t n = 1;
        for (int64_t d : shape) n *= d;
        return n;
    }
    uint64_t bytes() const { return static_cast<uint64_t>(numel()) * 4; }
};

// Metadata of one sequence (its record in dataset.json).
struct SequenceRecord {
    std::string name;            // split name, e.g. "amass_smplh/x.npz" or "mosh_smpl/pack.npz:seq"
    std::string split;           // "train" | "validation" | "test"
    int64_t frames = 0;          // T
    std::string model;           // "smplh" | "smpl" (the source fit)
    std::string gender;          // of the source fit (the dataset body is in the index)
    std::vector<double> betas;   // of the source fit
    double source_fps = 0;       // as stored in the source file
    int64_t source_frames = 0;
    double fps = 0;              // of this sequence in the dataset (stride resampling can give 29.5)
    uint32_t crc32 = 0;          // CRC-32 of the sequence's bytes [first array offset, end of last array)
    std::map<std::string, ArrayRef> arrays;
};

inline nlohmann::json to_json(const SequenceRecord& r) {
    nlohmann::json arrays = nlohmann::json::object();
    for (const auto& [k, a] : r.arrays) arrays[k] = {{"offset", a.offset}, {"shape", a.shape}};
    return {{"name", r.name},     {"split", r.split},         {"frames", r.frames},
            {"fps", r.fps},       {"model", r.model},         {"gender", r.gender},
            {"betas", r.betas},   {"source_fps", r.source_fps}, {"source_frames", r.source_frames},
            {"crc32", r.crc32},   {"arrays", arrays}};
}

inline SequenceRecord sequence_record_from_json(const nlohmann::json& j, const std::string& what) {
    SequenceRecord r;
    try {
        r.name = j.at("name").get<std::string>();
        r.split = j.at("split").get<std::string>();
        r.frames = io::json_integer(j.at("frames"), what + ": 'frames'", 0);
        r.fps = j.at("fps").get<double>();
        r.model = j.at("model").get<std::string>();
        r.gender = j.at("gender").get<std::string>();
        r.betas = j.at("betas").get<std::vector<double>>();
        r.source_fps = j.at("source_fps").get<double>();
        r.source_frames = io::json_integer(j.at("source_frames"), what + ": 'source_frames'", 0);
        r.crc32 = static_cast<uint32_t>(io::json_integer(j.at("crc32"), what + ": 'crc32'", 0, 0xffffffffLL));
        for (auto it = j.at("arrays").begin(); it != j.at("arrays").end(); ++it) {
            ArrayRef a;
            a.offset = io::json_unsigned(it.value().at("offset"), what + ": arrays." + it.key() + ".offset");
            const nlohmann::json& shape = it.value().at("shape");
            if (!shape.is_array()) fail(what, ": arrays.", it.key(), ".shape must be a list of integers");
            for (const nlohmann::json& d : shape)
                a.shape.push_back(io::json_integer(d, what + ": arrays." + it.key() + ".shape", 0));
            r.arrays[it.key()] = a;
        }
    } catch (const nlohmann::json::exception& e) {
        fail("dataset ", what, ": malformed sequence record (", e.what(), ")");
    }
    return r;
}

}  // namespace sparsepose::data
