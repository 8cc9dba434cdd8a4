#pragma once
// Reading a prepared dataset (data/dataset_format.hpp, docs/dataset_format.md) back.
//
//   Dataset ds = Dataset::open("prepared/");     // reads and validates the index, maps sequences.bin
//   for (int64_t i : ds.indices("train")) {
//       SequenceData s = ds.view(i);               // all arrays of one sequence, CRC-checked, as views
//       s.array("rot6d")  ->  [T, 22, 6] floats      into the memory-mapped sequences.bin (no copy)
//   }
//   std::vector<SequenceData> train = ds.view_split("train");   // what training uses (train/stage_data.hpp)
//   SequenceData c = ds.load(i);                   // the same, but the arrays copied into owned memory
//
// open() checks the format name and version, that every array lies inside sequences.bin at a
// 64-byte-aligned offset, that its first dimension is the sequence's frame count, and that the
// required arrays (sparse, rot6d, trans, joints) have their documented shapes; view() and load() check the
// CRC-32 of the sequence's bytes and that every value is finite. The index is read as strict JSON (no
// duplicate keys) and its top-level "split" must list exactly the sequences. Errors name the directory
// and the sequence.
//
// Memory (docs/distributed.md "Memory per rank"): sequences.bin is memory-mapped read-only (io/mapped_file.hpp),
// so a view costs no anonymous memory; its pages are page cache, mapped in when first touched. The checks
// of view() read one sequence at a time with plain reads into a buffer freed at once, never through the
// mapping, so checking a 4 GB dataset does not leave it resident. The views stay valid as long as any SequenceData
// holding the mapping lives (it keeps a shared reference), also after the Dataset is gone. On a big-endian
// host view() copies (the file is little-endian); without POSIX mmap (Windows builds) MappedFile reads the
// whole file into memory instead.
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/finite.hpp"
#include "../io/input_file.hpp"
#include "../io/mapped_file.hpp"
#include "../io/npz.hpp"  // crc32, load_le
#include "dataset_format.hpp"

namespace sparsepose::data {

// A read-only run of float32 values: an array of a sequence, in the mapped sequences.bin or in a copy.
// Does not own the values (SequenceData keeps them alive).
class ArrayView {
public:
    ArrayView() = default;
    ArrayView(const float* data, size_t size) : data_(data), size_(size) {}
    const float* data() const { return data_; }
    size_t size() const { return size_; }
    bool empty() const { return size_ == 0; }
    const float& operator[](size_t i) const { return data_[i]; }
    const float* begin() const { return data_; }
    const float* end() const { return data_ + size_; }
    std::vector<float> to_vector() const { return std::vector<float>(begin(), end()); }

private:
    const float* data_ = nullptr;
    size_t size_ = 0;
};

// The arrays of one sequence, float32 C order, as views; `mapping` (views into sequences.bin) or `owned`
// (copies) keeps their values alive, so a SequenceData can be copied and outlive its Dataset.
struct SequenceData {
    SequenceRecord record;
    std::map<std::string, ArrayView> arrays;
    std::shared_ptr<const io::MappedFile> mapping;                 // set when the views point into the file
    std::vector<std::shared_ptr<const std::vector<float>>> owned;  // copies some views point into

    int64_t frames() const { return record.frames; }
    const ArrayView& array(const std::string& name) const {
        auto it = arrays.find(name);
        if (it == arrays.end()) fail("dataset sequence '", record.name, "': no array '", name, "'");
        return it->second;
    }
    // Sets (or replaces) an array to an owned copy of `values` (sequences built in memory, copies).
    void set_array(const std::string& name, std::vector<float> values) {
        auto v = std::make_shared<const std::vector<float>>(std::move(values));
        arrays[name] = ArrayView(v->data(), v->size());
        owned.push_back(std::move(v));
    }
    // Values per frame of an array (product of the dims after the first).
    int64_t width(const std::string& name) const {
        const auto& shape = record.arrays.at(name).shape;
        int64_t w = 1;
        for (size_t i = 1; i < shape.size(); ++i) w *= shape[i];
        return w;
    }
};

class Dataset {
public:
    static Dataset open(const std::string& dir) {
        Dataset d;
        d.dir_ = dir;
        const std::string index_path = dir + "/" + kDatasetIndexFile;
        if (std::filesystem::is_regular_file(dir)) fail("dataset ", dir, ": is a file, expected a prepared dataset directory");
        if (!std::ifstream(index_path)) fail("dataset ", dir, ": cannot open '", index_path, "' (not a prepared dataset?)");
        d.index_ = io::parse_json_strict(io::read_input_file(index_path, "dataset", io::kMaxTextInputBytes),
                                         "dataset " + index_path);
        if (!d.index_.is_object() || !d.index_.contains("format") || d.index_.at("format") != kDatasetFormat)
            fail("dataset ", index_path, ": not a ", kDatasetFormat, " index");
        const nlohmann::json version = d.index_.contains("version") ? d.index_.at("version") : nlohmann::json();
        if (!version.is_number_integer() || version != kDatasetVersion)
            fail("dataset ", index_path, ": format version ", version.dump(), " is not supported (this build reads ",
                 kDatasetVersion, ")");
        if (!d.index_.contains("dtype") || d.index_.at("dtype") != "<f4") fail("dataset ", index_path, ": dtype must be '<f4'");
        if (d.index_.contains("fps") && !(d.index_.at("fps").is_number() && d.index_.at("fps").get<double>() > 0))
            fail("dataset ", index_path, ": 'fps' must be a positive frame rate, got ", d.index_.at("fps").dump());
        const nlohmann::json data_file = d.index_.value("data_file", nlohmann::json(kDatasetDataFile));
        if (!data_file.is_string() || data_file.get<std::string>().empty() ||
            data_file.get<std::string>().find_first_of("/\\") != std::string::npos)
            fail("dataset ", index_path, ": 'data_file' must be a file name in the dataset directory, got ", data_file.dump());
        d.bin_path_ = dir + "/" + data_file.get<std::string>();
        if (std::filesystem::is_directory(d.bin_path_)) fail("dataset ", dir, ": '", d.bin_path_, "' is a directory, expected a file");
        std::error_code ec;
        const auto size = std::filesystem::file_size(d.bin_path_, ec);
        if (ec) fail("dataset ", dir, ": cannot read '", d.bin_path_, "'");
        const nlohmann::json& data_bytes = d.index_.contains("data_bytes") ? d.index_.at("data_bytes") : nlohmann::json(0);
        if (!data_bytes.is_number_unsigned()) fail("dataset ", index_path, ": 'data_bytes' must be a byte count, got ", data_bytes.dump());
        const uint64_t declared = data_bytes.get<uint64_t>();
        if (size != declared)
            fail("dataset ", dir, ": '", d.bin_path_, "' has ", size, " bytes, the index says ", declared,
                 " (truncated or from another run)");
        {
            std::ifstream b(d.bin_path_, std::ios::binary);
            unsigned char magic[8] = {};
            if (!b.read(reinterpret_cast<char*>(magic), 8) || std::memcmp(magic, kDatasetMagic, 8) != 0)
                fail("dataset ", dir, ": '", d.bin_path_, "' has the wrong magic");
        }
        d.file_ = io::MappedFile::open(d.bin_path_, "dataset " + dir);
        if (d.file_->size() != size)
            fail("dataset ", dir, ": '", d.bin_path_, "' changed size while it was opened (", size, " then ", d.file_->size(), " bytes)");
        if (!d.index_.contains("sequences") || !d.index_.at("sequences").is_array())
            fail("dataset ", index_path, ": no 'sequences' list");
        for (const auto& j : d.index_.at("sequences")) {
            SequenceRecord r = sequence_record_from_json(j, index_path);
            d.validate(r, size);
            if (!d.by_name_.emplace(r.name, static_cast<int64_t>(d.records_.size())).second)
                fail("dataset ", index_path, ": sequence '", r.name, "' appears twice");
            d.records_.push_back(std::move(r));
        }
        d.check_split_lists(index_path);
        return d;
    }

    const nlohmann::json& index() const { return index_; }
    const std::string& dir() const { return dir_; }
    int64_t size() const { return static_cast<int64_t>(records_.size()); }
    const SequenceRecord& record(int64_t i) const { return records_.at(static_cast<size_t>(i)); }
    double fps() const { return index_.value("fps", 0.0); }
    // Index of a sequence by name, or -1.
    int64_t find(const std::string& name) const {
        auto it = by_name_.find(name);
        return it == by_name_.end() ? -1 : it->second;
    }
    // Sequence indices of a split ("train", "validation", "test"), in index order.
    std::vector<int64_t> indices(const std::string& split) const {
        if (split != "train" && split != "validation" && split != "test")
            fail("dataset: unknown split '", split, "' (expected train, validation or test)");
        std::vector<int64_t> out;
        for (size_t i = 0; i < records_.size(); ++i)
            if (records_[i].split == split) out.push_back(static_cast<int64_t>(i));
        return out;
    }

    // Sequence i, its CRC-32 and values checked, its arrays views into the mapped sequences.bin (a copy on a
    // big-endian host).
    SequenceData view(int64_t i) const { return read(i, !io::detail::npy_host_is_little_endian()); }
    // The same with every array copied into owned memory (for code that keeps or edits the values).
    SequenceData load(int64_t i) const { return read(i, true); }

    std::vector<SequenceData> view_split(const std::string& split) const {
        std::vector<SequenceData> out;
        for (int64_t i : indices(split)) out.push_back(view(i));
        return out;
    }
    std::vector<SequenceData> load_split(const std::string& split) const {
        std::vector<SequenceData> out;
        for (int64_t i : indices(split)) out.push_back(load(i));
        return out;
    }

    // The mapped (or, without mmap, read) sequences.bin.
    const std::shared_ptr<const io::MappedFile>& data_file() const { return file_; }

private:
    // The index's top-level "split" (what the tools show and the sequences' "split" fields say) must
    // list every sequence exactly once, in its own split, and nothing else.
    void check_split_lists(const std::string& index_path) const {
        if (!index_.contains("split")) return;  // optional: the records' fields are authoritative
        const nlohmann::json& sp = index_.at("split");
        if (!sp.is_object()) fail("dataset ", index_path, ": 'split' must be an object of three lists");
        size_t listed = 0;
        for (auto it = sp.begin(); it != sp.end(); ++it) {
            const std::string& key = it.key();
            if (key != "train" && key != "validation" && key != "test")
                fail("dataset ", index_path, ": split.", io::printable(key), ": unknown split (expected train, validation, test)");
            if (!it.value().is_array()) fail("dataset ", index_path, ": split.", key, " must be a list of sequence names");
            for (const auto& n : it.value()) {
                if (!n.is_string()) fail("dataset ", index_path, ": split.", key, " holds ", n.dump(), ", not a name");
                const int64_t i = find(n.get<std::string>());
                if (i < 0)
                    fail("dataset ", index_path, ": split.", key, " names '", n.get<std::string>(),
                         "', which is not a sequence of the dataset");
                if (records_[static_cast<size_t>(i)].split != key)
                    fail("dataset ", index_path, ": split.", key, " names '", n.get<std::string>(), "', whose record says split '",
                         records_[static_cast<size_t>(i)].split, "'");
                ++listed;
            }
        }
        if (listed != records_.size())
            fail("dataset ", index_path, ": 'split' lists ", listed, " names for ", records_.size(), " sequences");
    }

    void validate(const SequenceRecord& r, uint64_t file_size) const {
        const std::string what = "dataset " + dir_ + ": sequence '" + r.name + "'";
        if (r.split != "train" && r.split != "validation" && r.split != "test")
            fail(what, " has split '", r.split, "'");
        if (r.frames < 1) fail(what, " has ", r.frames, " frames");
        const std::map<std::string, std::vector<int64_t>> required = {
            {"sparse", {r.frames, kSparseDim}}, {"rot6d", {r.frames, 22, 6}}, {"trans", {r.frames, 3}},
            {"joints", {r.frames, 22, 3}}};
        for (const auto& [k, shape] : required) {
            auto it = r.arrays.find(k);
            if (it == r.arrays.end()) fail(what, " lacks the array '", k, "'");
            if (it->second.shape != shape)
                fail(what, ": array '", k, "' has shape ", io::detail::shape_to_str(it->second.shape), ", expected ",
                     io::detail::shape_to_str(shape));
        }
        for (const auto& [k, a] : r.arrays) {
            // Element count without overflow: every dimension >= 0 and the product within the file.
            uint64_t elements = 1;
            for (int64_t d : a.shape) {
                if (d < 0 || d > (int64_t(1) << 40)) fail(what, ": array '", k, "' has a bad shape");
                if (d != 0 && elements > file_size / 4 / static_cast<uint64_t>(d))
                    fail(what, ": array '", k, "' of shape ", io::detail::shape_to_str(a.shape),
                         " is larger than the data file (", file_size, " bytes)");
                elements *= static_cast<uint64_t>(d);
            }
            if (a.shape.empty() || a.shape[0] != r.frames)
                fail(what, ": array '", k, "' does not have one row per frame");
            if (a.offset % kDatasetAlign != 0 || a.offset < kDatasetAlign)
                fail(what, ": array '", k, "' has a misaligned offset ", a.offset);
            if (a.offset > file_size || a.bytes() > file_size - a.offset)
                fail(what, ": array '", k, "' (", a.bytes(), " bytes at ", a.offset, ") lies past the end of the data file (",
                     file_size, " bytes)");
        }
    }

    // Checks sequence i (CRC-32 of its bytes, every value finite) and returns its arrays, as views into the
    // mapping or (copy) as owned little-endian-decoded copies.
    SequenceData read(int64_t i, bool copy) const {
        if (i < 0 || i >= size()) fail("dataset ", dir_, ": sequence index ", i, " is outside [0, ", size(), ")");
        const SequenceRecord& r = records_[static_cast<size_t>(i)];
        uint64_t first = UINT64_MAX, last = 0;
        for (const auto& [k, a] : r.arrays) {
            first = std::min(first, a.offset);
            last = std::max(last, a.offset + a.bytes());
        }
        // Checked from a read of the bytes, not through the mapping (io/mapped_file.hpp: the mapping stays
        // untouched until training gathers a window), one sequence at a time. A file truncated since open()
        // fails here; touching its lost pages through the mapping would be SIGBUS.
        std::vector<float> buf(static_cast<size_t>((last - first + 3) / 4));
        if (!file_->read(first, last - first, buf.data()))
            fail("dataset ", dir_, ": cannot read sequence '", r.name, "' ('", bin_path_, "' is shorter than its index says)");
        const auto* bytes = reinterpret_cast<const unsigned char*>(buf.data());
        const uint32_t crc = io::detail::crc32(bytes, static_cast<size_t>(last - first));
        if (crc != r.crc32)
            fail("dataset ", dir_, ": sequence '", r.name, "' fails its CRC-32 check (stored ", r.crc32, ", computed ", crc,
                 "); sequences.bin is corrupt");
        SequenceData s;
        s.record = r;
        const bool little = io::detail::npy_host_is_little_endian();
        for (const auto& [k, a] : r.arrays) {
            const auto n = static_cast<size_t>(a.numel());
            // The values, decoded from little-endian (in place in buf on a little-endian host: the offsets
            // are multiples of 64 bytes from `first`, so every array starts at a float of buf).
            float* values = buf.data() + (a.offset - first) / 4;
            if (!little)
                for (size_t e = 0; e < n; ++e) {
                    const auto u = static_cast<uint32_t>(io::detail::npy_load_le(bytes + (a.offset - first) + 4 * e, 4));
                    std::memcpy(values + e, &u, 4);
                }
            // Non-finite values are refused here, where they enter, naming the file (a NaN would
            // otherwise surface steps later as a degenerate rotation or a NaN loss).
            const int64_t bad = first_non_finite(values, static_cast<int64_t>(n));
            if (bad < static_cast<int64_t>(n))
                fail("dataset ", dir_, ": sequence '", r.name, "' array '", k, "' frame ", bad / std::max<int64_t>(1, s.width(k)),
                     " holds ", values[bad], " (", bin_path_, " must hold finite values)");
            if (copy || !little)
                s.set_array(k, std::vector<float>(values, values + n));
            else  // the same bytes, in the mapping (the offset is 64-byte aligned in a page-aligned mapping)
                s.arrays[k] = ArrayView(reinterpret_cast<const float*>(file_->data() + a.offset), n);
        }
        if (!copy && little) s.mapping = file_;
        return s;
    }

    std::string dir_, bin_path_;
    std::shared_ptr<const io::MappedFile> file_;
    nlohmann::json index_;
    std::vector<SequenceRecord> records_;
    std::map<std::string, int64_t> by_name_;
};

}  // namespace sparsepose::data
