#pragma once
// Writing safetensors files (the format: io/safetensors.hpp, weights_format.md):
//   SafetensorsWriter        builds a file in memory (tensors converted to F32 / F64 when added), writes it
//   SafetensorsStreamWriter  a file whose tensors' shapes are known up front, written one tensor (or part
//                            of a tensor) at a time: header first, then the data in the order given, so
//                            nothing is held in memory (the sequence stage's latent cache)
// Both write a temporary file and rename it into place.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <sys/stat.h>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "safetensors.hpp"

namespace sparsepose::io {

namespace detail {
struct HeaderEntry {
    std::string name;
    DType dtype;
    std::vector<int64_t> shape;
    uint64_t bytes;
};
// The 8-byte length and the JSON header (compact, padded with spaces to a multiple of 8 bytes) of tensors
// stored contiguously from data offset 0 in the order given.
inline std::string safetensors_header(const std::vector<HeaderEntry>& order, const std::map<std::string, std::string>& metadata) {
    nlohmann::json h = nlohmann::json::object();
    uint64_t off = 0;
    for (const HeaderEntry& p : order) {
        h[p.name] = {{"dtype", dtype_name(p.dtype)}, {"shape", p.shape}, {"data_offsets", {off, off + p.bytes}}};
        off += p.bytes;
    }
    if (!metadata.empty()) h["__metadata__"] = metadata;
    std::string header = h.dump();
    header.append((8 - header.size() % 8) % 8, ' ');
    std::string out(8, '\0');
    store_le(reinterpret_cast<unsigned char*>(&out[0]), header.size(), 8);
    out += header;
    return out;
}
}  // namespace detail

// Builds a safetensors file in memory and writes it. Tensors are copied (converted) when added.
// Layout follows the safetensors writer: data sorted by dtype size (largest first), then by name, offsets
// contiguous from 0; header = compact JSON padded with spaces to a multiple of 8 bytes.
class SafetensorsWriter {
    struct Pending {
        std::string name;
        DType dtype;
        std::vector<int64_t> shape;
        std::string bytes;
    };

public:
    void set_metadata(const std::string& key, const std::string& value) { metadata_[key] = value; }

    // Adds a tensor stored as `dtype` (F32 or F64). Names must be unique and not "__metadata__".
    template <class T>
    void add(const std::string& name, const T* data, const Shape& shape, DType dtype) {
        static_assert(std::is_floating_point<T>::value, "SafetensorsWriter::add: floating-point data only");
        if (name.empty()) fail("SafetensorsWriter: empty tensor name");
        if (name == "__metadata__") fail("SafetensorsWriter: '__metadata__' is reserved and cannot name a tensor");
        for (const auto& p : pending_)
            if (p.name == name) fail("SafetensorsWriter: duplicate tensor name '", name, "'");
        if (dtype != DType::F32 && dtype != DType::F64)
            fail("SafetensorsWriter: tensor '", name, "': writing ", dtype_name(dtype), " is not supported (F32, F64 only)");
        Pending p;
        p.name = name;
        p.dtype = dtype;
        p.shape = shape.to_vector();
        const int64_t n = shape.numel();
        const int w = static_cast<int>(dtype_size(dtype));
        p.bytes.resize(static_cast<size_t>(n) * static_cast<size_t>(w));
        auto* out = reinterpret_cast<unsigned char*>(p.bytes.empty() ? nullptr : &p.bytes[0]);
        const bool same = (dtype == DType::F32) == std::is_same<T, float>::value;
        if (same && detail::host_is_little_endian()) {
            if (n > 0) std::memcpy(out, static_cast<const void*>(data), p.bytes.size());
            pending_.push_back(std::move(p));
            return;
        }
        for (int64_t i = 0; i < n; ++i) {
            if (dtype == DType::F32) {
                const float f = static_cast<float>(data[i]);
                if (std::isfinite(data[i]) && !std::isfinite(f))
                    fail("SafetensorsWriter: tensor '", name, "' element ", i, " = ", data[i], " does not fit in F32");
                uint32_t b;
                std::memcpy(&b, &f, 4);
                detail::store_le(out + 4 * i, b, 4);
            } else {
                const double d = static_cast<double>(data[i]);
                uint64_t b;
                std::memcpy(&b, &d, 8);
                detail::store_le(out + 8 * i, b, 8);
            }
        }
        pending_.push_back(std::move(p));
    }
    template <class T>
    void add(const std::string& name, const Tensor<T>& t, DType dtype) {
        add(name, t.data(), t.shape(), dtype);
    }
    // Stored in T's own dtype (exact).
    template <class T>
    void add(const std::string& name, const Tensor<T>& t) {
        add(name, t.data(), t.shape(), native_dtype<T>());
    }

    // The complete file.
    std::string to_bytes() const {
        const std::vector<const Pending*> order = sorted();
        std::string out = header_bytes(order);
        size_t total = out.size();
        for (const Pending* p : order) total += p->bytes.size();
        out.reserve(total);
        for (const Pending* p : order) out += p->bytes;
        return out;
    }

    // Writes to `path` through a temporary file in the same directory, renamed into place at the end, so an
    // interrupted write never leaves a truncated file under the final name.
    void write(const std::string& path) const {
        const std::vector<const Pending*> order = sorted();
        const std::string header = header_bytes(order);
        const std::string tmp = path + ".tmp";
        {
            std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
            if (!out) fail("safetensors '", path, "': cannot open '", tmp, "' for writing (", std::strerror(errno), ")");
            out.write(header.data(), static_cast<std::streamsize>(header.size()));
            for (const Pending* p : order) out.write(p->bytes.data(), static_cast<std::streamsize>(p->bytes.size()));
            out.close();  // close() flushes; a full disk may only show here
            if (!out) {
                std::remove(tmp.c_str());
                fail("safetensors '", path, "': write error on '", tmp, "' (disk full?); the previous file is unchanged");
            }
        }
        if (std::rename(tmp.c_str(), path.c_str()) != 0) {
            std::remove(tmp.c_str());
            fail("safetensors '", path, "': cannot rename the temporary file into place (", std::strerror(errno), ")");
        }
    }

private:
    // Data order: largest dtype first, then by name.
    std::vector<const Pending*> sorted() const {
        std::vector<const Pending*> order;
        for (const auto& p : pending_) order.push_back(&p);
        std::sort(order.begin(), order.end(), [](const Pending* a, const Pending* b) {
            if (dtype_size(a->dtype) != dtype_size(b->dtype)) return dtype_size(a->dtype) > dtype_size(b->dtype);
            return a->name < b->name;
        });
        return order;
    }

    // The 8-byte length and the padded JSON header for tensors in `order`.
    std::string header_bytes(const std::vector<const Pending*>& order) const {
        std::vector<detail::HeaderEntry> h;
        for (const Pending* p : order) h.push_back({p->name, p->dtype, p->shape, p->bytes.size()});
        return detail::safetensors_header(h, metadata_);
    }

    std::vector<Pending> pending_;
    std::map<std::string, std::string> metadata_;
};

// Writes an F32 safetensors file whose tensors are declared up front (names, shapes, in data order) and
// whose values are then appended in that order, any number of values at a time, so a file larger than
// memory can be written. Same layout rules as SafetensorsWriter except the data order (the order declared),
// same temporary-file-and-rename, so an interrupted or abandoned write leaves no file under `path`.
//
//   SafetensorsStreamWriter w(path, {{"a", {2, 3}}, {"b", {4}}}, {{"format", "x"}});
//   w.append(p, 6); w.append(q, 1); w.append(q + 1, 3);   // 6 values of "a", then the 4 of "b"
//   w.finish();                                            // checks every value was written; renames
class SafetensorsStreamWriter {
public:
    struct Spec {
        std::string name;
        std::vector<int64_t> shape;
    };

    SafetensorsStreamWriter(const std::string& path, const std::vector<Spec>& tensors,
                            const std::map<std::string, std::string>& metadata)
        : path_(path), tmp_(path + ".tmp") {
        std::vector<detail::HeaderEntry> h;
        std::set<std::string> names;
        for (const Spec& t : tensors) {
            if (t.name.empty() || t.name == "__metadata__")
                fail("SafetensorsStreamWriter '", path, "': bad tensor name '", t.name, "'");
            if (!names.insert(t.name).second) fail("SafetensorsStreamWriter '", path, "': duplicate tensor name '", t.name, "'");
            uint64_t n = 1;
            for (int64_t d : t.shape) {
                if (d < 0) fail("SafetensorsStreamWriter '", path, "': tensor '", t.name, "' has a negative dimension");
                n *= static_cast<uint64_t>(d);
            }
            h.push_back({t.name, DType::F32, t.shape, 4 * n});
            total_ += n;
        }
        out_.open(tmp_, std::ios::binary | std::ios::trunc);
        if (!out_) fail("safetensors '", path, "': cannot open '", tmp_, "' for writing (", std::strerror(errno), ")");
        const std::string header = detail::safetensors_header(h, metadata);
        out_.write(header.data(), static_cast<std::streamsize>(header.size()));
    }
    SafetensorsStreamWriter(const SafetensorsStreamWriter&) = delete;
    SafetensorsStreamWriter& operator=(const SafetensorsStreamWriter&) = delete;
    ~SafetensorsStreamWriter() {
        if (!finished_) {
            out_.close();
            std::remove(tmp_.c_str());
        }
    }

    // The next n values (of the current tensor and, past its end, of the following ones).
    void append(const float* values, int64_t n) {
        if (n < 0 || written_ + static_cast<uint64_t>(n) > total_)
            fail("SafetensorsStreamWriter '", path_, "': ", written_, " + ", n, " values is more than the ", total_, " declared");
        if (detail::host_is_little_endian()) {
            out_.write(reinterpret_cast<const char*>(values), static_cast<std::streamsize>(4 * n));
        } else {
            unsigned char b[4];
            for (int64_t i = 0; i < n; ++i) {
                uint32_t u;
                std::memcpy(&u, values + i, 4);
                detail::store_le(b, u, 4);
                out_.write(reinterpret_cast<const char*>(b), 4);
            }
        }
        written_ += static_cast<uint64_t>(n);
    }

    // Checks that every declared value was written, closes the file and renames it into place.
    void finish() {
        if (written_ != total_) fail("SafetensorsStreamWriter '", path_, "': ", written_, " of ", total_, " values written");
        out_.close();  // close() flushes; a full disk may only show here
        if (!out_) {
            std::remove(tmp_.c_str());
            finished_ = true;
            fail("safetensors '", path_, "': write error on '", tmp_, "' (disk full?)");
        }
        finished_ = true;
        if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
            std::remove(tmp_.c_str());
            fail("safetensors '", path_, "': cannot rename the temporary file into place (", std::strerror(errno), ")");
        }
    }

private:
    std::string path_, tmp_;
    std::ofstream out_;
    uint64_t total_ = 0, written_ = 0;
    bool finished_ = false;
};

}  // namespace sparsepose::io
