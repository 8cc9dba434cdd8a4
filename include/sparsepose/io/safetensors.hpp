#pragma once
// Safetensors files: the format and reading (F16, BF16, F32, F64, converted to float or double);
// writing (F32, F64) is io/safetensors_writer.hpp.
// The byte layout and every rule the reader enforces are specified in weights_format.md at the repo root.
//
//   bytes [0, 8)        N: header length, unsigned 64-bit little-endian
//   bytes [8, 8 + N)    header: one JSON object, UTF-8, padded with spaces (our writer: to a multiple of 8)
//                       { "<tensor name>": {"dtype": "F32", "shape": [d0, d1, ...], "data_offsets": [begin, end]},
//                         ...,
//                         "__metadata__": {"<key>": "<string value>", ...} }   (optional)
//   bytes [8 + N, end)  data: every tensor's raw little-endian row-major bytes; `data_offsets` are relative to
//                       the start of the data, the tensors tile it exactly (from 0, no holes, no overlaps,
//                       nothing after the last one).
//
// Note [no aliasing]: SafetensorsFile keeps the file's bytes; tensor<T>() always copies (and converts) into a
// fresh Tensor<T>, so nothing aliases the file buffer and byte order is handled on any host. The exception
// is the memory-mapped file of map() (large caches: train/latent_cache.hpp): f32_view() points into the
// mapping, which the SafetensorsFile (and its copies) keep alive.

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
#include "mapped_file.hpp"

namespace sparsepose::io {

// The safetensors limit on the header length (safetensors' MAX_HEADER_SIZE).
inline constexpr uint64_t kMaxHeaderBytes = 100000000;

enum class DType { F16, BF16, F32, F64 };

inline const char* dtype_name(DType d) {
    switch (d) {
        case DType::F16: return "F16";
        case DType::BF16: return "BF16";
        case DType::F32: return "F32";
        case DType::F64: return "F64";
    }
    return "?";
}
inline uint64_t dtype_size(DType d) {
    switch (d) {
        case DType::F16:
        case DType::BF16: return 2;
        case DType::F32: return 4;
        case DType::F64: return 8;
    }
    return 0;
}
inline std::optional<DType> parse_dtype(const std::string& s) {
    if (s == "F16") return DType::F16;
    if (s == "BF16") return DType::BF16;
    if (s == "F32") return DType::F32;
    if (s == "F64") return DType::F64;
    return std::nullopt;
}
// The dtype a Tensor<T> is written as by default (exact).
template <class T>
constexpr DType native_dtype() {
    return std::is_same<T, float>::value ? DType::F32 : DType::F64;
}

// One tensor of the header. Offsets are relative to the start of the data section.
struct TensorEntry {
    std::string name;
    DType dtype = DType::F32;
    std::vector<int64_t> shape;
    uint64_t begin = 0, end = 0;

    int64_t numel() const {
        int64_t n = 1;
        for (int64_t d : shape) n *= d;
        return n;
    }
    std::string shape_str() const {
        std::string s = "[";
        for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
        return s + "]";
    }
};

namespace detail {

// Whether the host stores numbers little-endian (then file data is copied as is).
inline bool host_is_little_endian() {
#if defined(__BYTE_ORDER__) && defined(__ORDER_LITTLE_ENDIAN__)
    return __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;
#else
    const uint16_t one = 1;
    unsigned char first;
    std::memcpy(&first, &one, 1);
    return first == 1;
#endif
}

inline uint64_t load_le(const unsigned char* p, int bytes) {
    uint64_t v = 0;
    for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}
inline void store_le(unsigned char* p, uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) p[i] = static_cast<unsigned char>((v >> (8 * i)) & 0xffu);
}
inline float bits_to_float(uint32_t b) {
    float f;
    std::memcpy(&f, &b, 4);
    return f;
}
inline double bits_to_double(uint64_t b) {
    double d;
    std::memcpy(&d, &b, 8);
    return d;
}
// IEEE binary16 -> binary32 (exact: every half value is a float value), including subnormals, inf, NaN.
inline float half_to_float(uint16_t h) {
    const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
    const uint32_t exp = (h >> 10) & 0x1fu;
    const uint32_t mant = h & 0x3ffu;
    if (exp == 0) {
        const float v = std::ldexp(static_cast<float>(mant), -24);
        return sign ? -v : v;
    }
    if (exp == 31) return bits_to_float(sign | 0x7f800000u | (mant << 13));
    return bits_to_float(sign | ((exp + 112u) << 23) | (mant << 13));
}
// bfloat16 is the top half of a binary32.
inline float bf16_to_float(uint16_t h) { return bits_to_float(static_cast<uint32_t>(h) << 16); }

// Parser callback state: detects a key repeated inside one JSON object (nlohmann keeps only one of them).
struct DuplicateKeyScan {
    std::vector<std::set<std::string>> open;  // keys seen so far in each enclosing object
    std::vector<std::string> path;            // the key under which each open object sits ("" for the root)
    std::string pending_key;
    std::optional<std::string> duplicate;  // the repeated key
    std::string duplicate_parent;          // "" when it is a top-level (tensor) name
};

}  // namespace detail

class SafetensorsFile {
public:
    SafetensorsFile() = default;

    // Reads and validates a whole file; throws sparsepose::Error naming the file (and tensor) on any problem.
    static SafetensorsFile open(const std::string& path) {
        {
            struct stat st {};
            if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
                fail("safetensors '", path, "': ", S_ISDIR(st.st_mode) ? "is a directory" : "is not a regular file",
                     ", expected a weights file");
        }
        std::ifstream in(path, std::ios::binary | std::ios::ate);
        if (!in) fail("safetensors '", path, "': cannot open the file (", std::strerror(errno), ")");
        const std::streamoff size = in.tellg();
        if (size < 0) fail("safetensors '", path, "': cannot determine the file size");
        std::string bytes(static_cast<size_t>(size), '\0');
        in.seekg(0);
        if (size > 0) in.read(&bytes[0], static_cast<std::streamsize>(size));
        if (!in || in.gcount() != static_cast<std::streamsize>(size)) fail("safetensors '", path, "': read error");
        return from_bytes(std::move(bytes), path);
    }

    // Validates bytes already in memory; `label` (usually the path) names them in messages.
    static SafetensorsFile from_bytes(std::string bytes, const std::string& label) {
        SafetensorsFile f;
        f.label_ = label;
        auto owned = std::make_shared<const std::string>(std::move(bytes));
        f.base_ = reinterpret_cast<const unsigned char*>(owned->data());
        f.size_ = owned->size();
        f.owner_ = std::move(owned);
        f.parse();
        return f;
    }

    // Memory-maps a file (io/mapped_file.hpp) instead of reading it: the same checks (they read only the
    // header), the data stays in the page cache until it is touched.
    static SafetensorsFile map(const std::string& path) {
        {
            struct stat st {};
            if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
                fail("safetensors '", path, "': ", S_ISDIR(st.st_mode) ? "is a directory" : "is not a regular file",
                     ", expected a weights file");
        }
        std::shared_ptr<const MappedFile> m = MappedFile::open(path, "safetensors '" + path + "'");
        SafetensorsFile f;
        f.label_ = path;
        f.base_ = m->data();
        f.size_ = m->size();
        f.owner_ = std::move(m);
        f.parse();
        return f;
    }

    // The values of an F32 tensor in place (no copy; alive as long as this file or a copy of it), or
    // nullptr when they cannot be used in place (another dtype, a big-endian host, a misaligned offset).
    const float* f32_view(const std::string& name) const {
        const TensorEntry& e = entry(name);
        if (e.dtype != DType::F32 || !detail::host_is_little_endian()) return nullptr;
        const unsigned char* p = data_begin() + e.begin;
        if (reinterpret_cast<uintptr_t>(p) % alignof(float) != 0) return nullptr;
        return reinterpret_cast<const float*>(p);
    }

    const std::string& label() const { return label_; }
    // Tensors in data order (by offset).
    const std::vector<TensorEntry>& entries() const { return entries_; }
    std::vector<std::string> names() const {
        std::vector<std::string> n;
        for (const auto& e : entries_) n.push_back(e.name);
        return n;
    }
    bool contains(const std::string& name) const { return index_.count(name) != 0; }
    const TensorEntry& entry(const std::string& name) const {
        auto it = index_.find(name);
        if (it == index_.end()) fail("safetensors '", label_, "': no tensor named '", name, "'");
        return entries_[it->second];
    }

    const std::map<std::string, std::string>& metadata() const { return metadata_; }
    bool has_metadata(const std::string& key) const { return metadata_.count(key) != 0; }
    const std::string& metadata(const std::string& key) const {
        auto it = metadata_.find(key);
        if (it == metadata_.end()) fail("safetensors '", label_, "': __metadata__ has no entry '", key, "'");
        return it->second;
    }
    std::string metadata_or(const std::string& key, const std::string& fallback) const {
        auto it = metadata_.find(key);
        return it == metadata_.end() ? fallback : it->second;
    }

    // Copies one tensor out, converted to T. A finite value that does not fit T (F64 -> float overflow) is an
    // error, not a silent inf. Ranks above kMaxDims are an error (Tensor holds at most 6 dims).
    template <class T>
    Tensor<T> tensor(const std::string& name) const {
        const TensorEntry& e = entry(name);
        if (static_cast<int>(e.shape.size()) > kMaxDims)
            fail("safetensors '", label_, "': tensor '", name, "' has rank ", e.shape.size(), " ", e.shape_str(),
                 "; at most ", kMaxDims, " dims are supported");
        Tensor<T> t(Shape(e.shape));
        read_into(e, t.data());
        return t;
    }

    // Converts the entry's elements [first, first + count) (default: all) into dst.
    template <class T>
    void read_into(const TensorEntry& e, T* dst, int64_t first = 0, int64_t count = -1) const {
        if (count < 0) count = e.numel() - first;
        if (first < 0 || first + count > e.numel())
            fail("safetensors '", label_, "': tensor '", e.name, "': elements [", first, ", ", first + count,
                 ") out of range for ", e.numel());
        const unsigned char* src = data_begin() + e.begin + static_cast<uint64_t>(first) * dtype_size(e.dtype);
        const int64_t n = count;
        switch (e.dtype) {
            case DType::F16:
                for (int64_t i = 0; i < n; ++i)
                    dst[i] = static_cast<T>(detail::half_to_float(static_cast<uint16_t>(detail::load_le(src + 2 * i, 2))));
                break;
            case DType::BF16:
                for (int64_t i = 0; i < n; ++i)
                    dst[i] = static_cast<T>(detail::bf16_to_float(static_cast<uint16_t>(detail::load_le(src + 2 * i, 2))));
                break;
            case DType::F32:
                if (detail::host_is_little_endian()) {
                    if (std::is_same<T, float>::value) {
                        if (n > 0) std::memcpy(static_cast<void*>(dst), src, static_cast<size_t>(n) * 4);
                    } else {
                        for (int64_t i = 0; i < n; ++i) {
                            float f;
                            std::memcpy(&f, src + 4 * i, 4);
                            dst[i] = static_cast<T>(f);
                        }
                    }
                } else {
                    for (int64_t i = 0; i < n; ++i)
                        dst[i] = static_cast<T>(detail::bits_to_float(static_cast<uint32_t>(detail::load_le(src + 4 * i, 4))));
                }
                break;
            case DType::F64:
                if (detail::host_is_little_endian() && std::is_same<T, double>::value) {
                    if (n > 0) std::memcpy(static_cast<void*>(dst), src, static_cast<size_t>(n) * 8);
                    break;
                }
                for (int64_t i = 0; i < n; ++i) {
                    const double v = detail::bits_to_double(detail::load_le(src + 8 * i, 8));
                    dst[i] = static_cast<T>(v);
                    if (std::isinf(dst[i]) && !std::isinf(v))
                        fail("safetensors '", label_, "': tensor '", e.name, "' element ", first + i, " = ", v,
                             " does not fit in float");
                }
                break;
        }
    }

private:
    const unsigned char* data_begin() const {
        return base_ + 8 + header_len_;
    }

    static std::string trimmed(std::string s) {
        while (!s.empty() && s.back() == ' ') s.pop_back();
        return s;
    }

    template <class... Parts>
    [[noreturn]] void bad(Parts&&... parts) const {
        fail("safetensors '", label_, "': ", std::forward<Parts>(parts)...);
    }

    void parse() {
        const uint64_t size = size_;
        if (size < 8) bad("file is ", size, " bytes, shorter than the 8-byte header length field");
        const uint64_t n = detail::load_le(base_, 8);
        if (n > kMaxHeaderBytes) bad("header length ", n, " is larger than the 100 MB limit (", kMaxHeaderBytes, " bytes)");
        if (n > size - 8) bad("header length ", n, " is larger than the rest of the file (", size - 8, " bytes after the length field)");
        header_len_ = n;
        const std::string header(reinterpret_cast<const char*>(base_) + 8, static_cast<size_t>(n));
        if (header.empty() || header[0] != '{')
            bad("header is not a JSON object (it must start with '{', found ",
                header.empty() ? std::string("an empty header") : "'" + trimmed(header.substr(0, 16)) + "'", ")");

        detail::DuplicateKeyScan scan;
        using Ev = nlohmann::json::parse_event_t;
        auto cb = [&scan](int /*depth*/, Ev ev, nlohmann::json& j) -> bool {
            switch (ev) {
                case Ev::object_start:
                    scan.open.emplace_back();
                    scan.path.push_back(scan.pending_key);
                    break;
                case Ev::object_end:
                    if (!scan.open.empty()) {
                        scan.open.pop_back();
                        scan.path.pop_back();
                    }
                    break;
                case Ev::key: {
                    const std::string k = j.get<std::string>();
                    scan.pending_key = k;
                    if (!scan.open.empty() && !scan.open.back().insert(k).second && !scan.duplicate) {
                        scan.duplicate = k;
                        scan.duplicate_parent = scan.open.size() == 1 ? std::string() : scan.path.back();
                    }
                    break;
                }
                default: break;
            }
            return true;
        };
        nlohmann::json h;
        try {
            h = nlohmann::json::parse(header, cb);
        } catch (const nlohmann::json::exception& e) {
            bad("header is not valid JSON: ", e.what());
        }
        if (!h.is_object()) bad("header is not a JSON object (found a JSON ", h.type_name(), ")");
        if (scan.duplicate) {
            if (scan.duplicate_parent.empty()) bad("duplicate tensor name '", *scan.duplicate, "' in the header");
            bad("duplicate key '", *scan.duplicate, "' inside '", scan.duplicate_parent, "' in the header");
        }

        const uint64_t data_size = size - 8 - n;
        for (auto it = h.begin(); it != h.end(); ++it) {
            const std::string& name = it.key();
            if (name == "__metadata__") {
                parse_metadata(it.value());
                continue;
            }
            entries_.push_back(parse_entry(name, it.value()));
        }
        for (const auto& e : entries_)
            if (e.end > data_size)
                bad("tensor '", e.name, "': data_offsets [", e.begin, ", ", e.end, "] run past the end of the data (",
                    data_size, " bytes after the header)");
        std::stable_sort(entries_.begin(), entries_.end(), [](const TensorEntry& a, const TensorEntry& c) {
            return a.begin != c.begin ? a.begin < c.begin : a.end < c.end;
        });
        uint64_t pos = 0;
        const TensorEntry* prev = nullptr;
        for (const auto& e : entries_) {
            if (e.begin < pos)
                bad("tensor '", e.name, "': data_offsets [", e.begin, ", ", e.end, "] overlap tensor '", prev->name,
                    "' [", prev->begin, ", ", prev->end, "]");
            if (e.begin > pos)
                bad("tensor '", e.name, "': data_offsets start at ", e.begin, " but ",
                    prev ? "the previous tensor '" + prev->name + "' ends at " : std::string("the data starts at "), pos,
                    ": a hole of ", e.begin - pos, " bytes");
            pos = e.end;
            prev = &e;
        }
        if (pos != data_size)
            bad(data_size - pos, " trailing bytes after the last tensor", prev ? " '" + prev->name + "'" : std::string(),
                " (data section is ", data_size, " bytes, tensors cover ", pos, ")");
        for (size_t i = 0; i < entries_.size(); ++i) index_[entries_[i].name] = i;
    }

    void parse_metadata(const nlohmann::json& m) {
        if (!m.is_object()) bad("__metadata__ must be an object of strings, found a JSON ", m.type_name());
        for (auto it = m.begin(); it != m.end(); ++it) {
            if (!it.value().is_string())
                bad("__metadata__ value of '", it.key(), "' must be a string, found a JSON ", it.value().type_name(),
                    " (", it.value().dump(), ")");
            metadata_[it.key()] = it.value().get<std::string>();
        }
    }

    TensorEntry parse_entry(const std::string& name, const nlohmann::json& j) const {
        if (!j.is_object()) bad("tensor '", name, "': entry must be an object, found a JSON ", j.type_name());
        TensorEntry e;
        e.name = name;
        auto dt = j.find("dtype");
        if (dt == j.end() || !dt->is_string()) bad("tensor '", name, "': missing or non-string \"dtype\"");
        const auto parsed = parse_dtype(dt->get<std::string>());
        if (!parsed)
            bad("tensor '", name, "': unknown or unsupported dtype '", dt->get<std::string>(),
                "' (supported: F16, BF16, F32, F64)");
        e.dtype = *parsed;

        auto sh = j.find("shape");
        if (sh == j.end() || !sh->is_array()) bad("tensor '", name, "': missing or non-array \"shape\"");
        uint64_t numel = 1;
        for (const auto& d : *sh) {
            if (!d.is_number_unsigned())
                bad("tensor '", name, "': shape ", sh->dump(), " must hold non-negative integers");
            const uint64_t v = d.get<uint64_t>();
            if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) ||
                (v != 0 && numel > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) / v))
                bad("tensor '", name, "': shape ", sh->dump(), " has an element count that overflows 64 bits");
            numel *= v;
            e.shape.push_back(static_cast<int64_t>(v));
        }
        const uint64_t esize = dtype_size(e.dtype);
        if (numel > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) / esize)
            bad("tensor '", name, "': shape ", sh->dump(), " x ", esize, " bytes (", dtype_name(e.dtype),
                ") overflows 64 bits");
        const uint64_t nbytes = numel * esize;

        auto off = j.find("data_offsets");
        if (off == j.end() || !off->is_array() || off->size() != 2 || !(*off)[0].is_number_unsigned() ||
            !(*off)[1].is_number_unsigned())
            bad("tensor '", name, "': \"data_offsets\" must be two non-negative integers [begin, end], found ",
                off == j.end() ? std::string("nothing") : off->dump());
        e.begin = (*off)[0].get<uint64_t>();
        e.end = (*off)[1].get<uint64_t>();
        if (e.end < e.begin) bad("tensor '", name, "': data_offsets [", e.begin, ", ", e.end, "] end before they begin");
        if (e.end - e.begin != nbytes)
            bad("tensor '", name, "': shape ", e.shape_str(), " ", dtype_name(e.dtype), " needs ", nbytes,
                " bytes but data_offsets [", e.begin, ", ", e.end, "] hold ", e.end - e.begin);
        return e;
    }

    std::string label_;
    std::shared_ptr<const void> owner_;  // the bytes: a std::string or a MappedFile
    const unsigned char* base_ = nullptr;
    uint64_t size_ = 0;
    uint64_t header_len_ = 0;
    std::vector<TensorEntry> entries_;
    std::map<std::string, size_t> index_;
    std::map<std::string, std::string> metadata_;
};

}  // namespace sparsepose::io
