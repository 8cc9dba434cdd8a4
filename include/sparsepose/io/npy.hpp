#pragma once
// NumPy .npy arrays: parse from memory, read from a file, write float64 / float32 (and any NpyArray).
//
// Format (numpy.lib.format): magic "\x93NUMPY", major version 1, 2 or 3, minor version, header length
// (uint16 LE for v1, uint32 LE for v2/v3), then an ASCII (v3: UTF-8) Python dict literal
//   {'descr': '<f8', 'fortran_order': False, 'shape': (N, 3), }
// padded with spaces and ended by '\n', then the raw array bytes in C order.
//
// Supported dtypes (descr): little-endian or byte-order-free numeric types
//   <f4 <f8  <i1..<i8 / |i1  <u1..<u8 / |u1  |b1  (also '<' and '=' spellings of 1-byte types),
//   <Un unicode strings (UTF-32LE, n code points per element, converted to UTF-8 by to_strings()),
//   |Sn byte strings (n bytes per element).
// 0-d arrays have shape {} and one element. Rejected with a message naming the file or entry:
// wrong magic, unknown version, truncated header or data, malformed header dict, big-endian ('>')
// dtypes, Fortran order (for arrays with more than one non-trivial dimension), object / structured /
// complex / datetime dtypes, and a data size that does not match shape x itemsize.
//
// Contracts: NpyArray::bytes holds exactly numel() * itemsize() bytes, in the file's byte order
// (little-endian); the conversions decode byte by byte, so they are correct on any host.
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::io {

struct NpyArray {
    std::string dtype;                // normalized descr: "<f8", "<f4", "<i4", "<i8", "|u1", "|b1", "<U7", "|S5"
    std::vector<int64_t> shape;       // {} for a 0-d array
    std::vector<unsigned char> bytes; // numel() * itemsize() bytes, C order, little-endian

    int64_t numel() const {
        int64_t n = 1;
        for (int64_t d : shape) n *= d;
        return n;
    }
    char kind() const { return dtype.size() >= 2 ? dtype[1] : '?'; }  // f, i, u, b, U, S
    // Bytes per element ("<U7" -> 28).
    int64_t itemsize() const;
    bool is_numeric() const { return kind() == 'f' || kind() == 'i' || kind() == 'u' || kind() == 'b'; }
    bool is_string() const { return kind() == 'U' || kind() == 'S'; }
    std::string shape_str() const;
    // Throws unless bytes.size() == numel() * itemsize() (the conversions call it).
    void check_size() const;

    // Every element as double (numeric dtypes only; int64 beyond 2^53 rounds).
    std::vector<double> to_double() const;
    // Every element as int64 (integer and bool dtypes only; exact).
    std::vector<int64_t> to_int64() const;
    // Every element as a UTF-8 string, trailing NULs removed as numpy does (<U and |S only).
    std::vector<std::string> to_strings() const;
};

namespace detail {

inline uint64_t npy_load_le(const unsigned char* p, int n) {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}
inline void npy_store_le(unsigned char* p, uint64_t v, int n) {
    for (int i = 0; i < n; ++i) {
        p[i] = static_cast<unsigned char>(v & 0xffu);
        v >>= 8;
    }
}

// Parses the header dict literal. Grammar: a tiny subset of Python literals (dict, str, True,
// False, None, int with optional L suffix, tuple / list), nesting depth at most 4.
class NpyHeaderParser {
public:
    NpyHeaderParser(const std::string& text, const std::string& what) : s_(text), what_(what) {}

    struct Value {
        enum Kind { Str, Bool, None, Int, Seq, Dict } kind = None;
        std::string str;
        bool b = false;
        int64_t i = 0;
        std::vector<Value> items;                          // Seq
        std::vector<std::pair<std::string, Value>> fields; // Dict
    };

    Value parse() {
        Value v = value(0);
        skip_ws();
        if (pos_ != s_.size()) bad("unexpected text after the header dict");
        return v;
    }

private:
    [[noreturn]] void bad(const std::string& why) const {
        fail("npy ", what_, ": malformed header (", why, " at character ", pos_, "): ", printable());
    }
    std::string printable() const {
        std::string out;
        for (char c : s_.substr(0, 200)) out += (c >= 32 && c < 127) ? c : '?';
        if (s_.size() > 200) out += "...";
        return out;
    }
    void skip_ws() {
        while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
            ++pos_;
    }
    bool eat(char c) {
        skip_ws();
        if (pos_ < s_.size() && s_[pos_] == c) {
            ++pos_;
            return true;
        }
        return false;
    }
    bool word(const char* w) {
        size_t n = std::strlen(w);
        if (s_.compare(pos_, n, w) == 0) {
            pos_ += n;
            return true;
        }
        return false;
    }
    Value value(int depth) {
        if (depth > 4) bad("nesting too deep");
        skip_ws();
        if (pos_ >= s_.size()) bad("header ends early");
        Value v;
        char c = s_[pos_];
        if (c == '\'' || c == '"') {
            v.kind = Value::Str;
            v.str = string_literal();
        } else if (c == '{') {
            ++pos_;
            v.kind = Value::Dict;
            while (!eat('}')) {
                skip_ws();
                if (pos_ >= s_.size() || (s_[pos_] != '\'' && s_[pos_] != '"')) bad("expected a string key");
                std::string key = string_literal();
                if (!eat(':')) bad("expected ':'");
                v.fields.emplace_back(key, value(depth + 1));
                if (!eat(',')) {
                    if (!eat('}')) bad("expected ',' or '}'");
                    break;
                }
            }
        } else if (c == '(' || c == '[') {
            const char close = c == '(' ? ')' : ']';
            ++pos_;
            v.kind = Value::Seq;
            while (!eat(close)) {
                v.items.push_back(value(depth + 1));
                if (!eat(',')) {
                    if (!eat(close)) bad(std::string("expected ',' or '") + close + "'");
                    break;
                }
            }
        } else if (word("True")) {
            v.kind = Value::Bool;
            v.b = true;
        } else if (word("False")) {
            v.kind = Value::Bool;
            v.b = false;
        } else if (word("None")) {
            v.kind = Value::None;
        } else if ((c >= '0' && c <= '9') || c == '-') {
            v.kind = Value::Int;
            bool neg = false;
            if (c == '-') {
                neg = true;
                ++pos_;
            }
            if (pos_ >= s_.size() || s_[pos_] < '0' || s_[pos_] > '9') bad("expected a digit");
            uint64_t x = 0;
            while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') {
                x = x * 10 + static_cast<uint64_t>(s_[pos_] - '0');
                if (x > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) bad("integer too large");
                ++pos_;
            }
            if (pos_ < s_.size() && (s_[pos_] == 'L' || s_[pos_] == 'l')) ++pos_;  // Python 2 long
            v.i = neg ? -static_cast<int64_t>(x) : static_cast<int64_t>(x);
        } else {
            bad(std::string("unexpected character '") + ((c >= 32 && c < 127) ? c : '?') + "'");
        }
        return v;
    }
    std::string string_literal() {
        const char q = s_[pos_++];
        std::string out;
        while (true) {
            if (pos_ >= s_.size()) bad("unterminated string");
            char c = s_[pos_++];
            if (c == q) break;
            if (c == '\\') {
                if (pos_ >= s_.size()) bad("unterminated string");
                c = s_[pos_++];
            }
            out += c;
        }
        return out;
    }

    const std::string& s_;
    std::string what_;
    size_t pos_ = 0;
};

// Normalizes a descr and returns its itemsize, or throws naming `what`.
inline int64_t npy_normalize_dtype(std::string& d, const std::string& what) {
    if (d.size() < 2) fail("npy ", what, ": unsupported dtype '", d, "'");
    char order = d[0];
    char kind = d[1];
    std::string num = d.substr(2);
    if (order != '<' && order != '>' && order != '|' && order != '=')
        fail("npy ", what, ": unsupported dtype '", d, "' (expected a byte-order character < > | =)");
    int64_t n = 0;
    if (num.empty() || num.size() > 12) fail("npy ", what, ": unsupported dtype '", d, "'");
    for (char c : num) {
        if (c < '0' || c > '9') fail("npy ", what, ": unsupported dtype '", d, "' (structured, datetime or other)");
        n = n * 10 + (c - '0');
    }
    int64_t itemsize = 0;
    switch (kind) {
        case 'f':
            if (n != 4 && n != 8) fail("npy ", what, ": unsupported dtype '", d, "' (only float32 and float64)");
            itemsize = n;
            break;
        case 'i':
        case 'u':
            if (n != 1 && n != 2 && n != 4 && n != 8) fail("npy ", what, ": unsupported dtype '", d, "'");
            itemsize = n;
            break;
        case 'b':
            if (n != 1) fail("npy ", what, ": unsupported dtype '", d, "'");
            itemsize = 1;
            break;
        case 'U':
            itemsize = n * 4;
            break;
        case 'S':
            itemsize = n;
            break;
        default:
            fail("npy ", what, ": unsupported dtype '", d,
                 "' (supported: float32/64, int/uint 8-64, bool, <U unicode, |S bytes; not object, complex, "
                 "datetime or structured arrays)");
    }
    if (itemsize == 0) fail("npy ", what, ": dtype '", d, "' has itemsize 0");
    const bool multibyte = (kind == 'U') || ((kind == 'f' || kind == 'i' || kind == 'u') && n > 1);
    if (multibyte && order == '>')
        fail("npy ", what, ": big-endian dtype '", d,
             "' is not supported; convert with arr.astype(arr.dtype.newbyteorder('<'))");
    if (multibyte && order == '|') fail("npy ", what, ": dtype '", d, "' has no byte order");
    // '=' (native) is accepted as little-endian: numpy writes '<' or '>' explicitly.
    order = multibyte ? '<' : '|';
    d = std::string(1, order) + kind + num;
    return itemsize;
}

inline std::string shape_to_str(const std::vector<int64_t>& shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

inline void append_utf8(std::string& out, uint32_t cp) {
    if (cp < 0x80) {
        out += static_cast<char>(cp);
    } else if (cp < 0x800) {
        out += static_cast<char>(0xC0 | (cp >> 6));
        out += static_cast<char>(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
        out += static_cast<char>(0xE0 | (cp >> 12));
        out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
        out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
        out += static_cast<char>(0xF0 | (cp >> 18));
        out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
        out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
        out += static_cast<char>(0x80 | (cp & 0x3F));
    }
}

}  // namespace detail

inline int64_t NpyArray::itemsize() const {
    std::string d = dtype;
    return detail::npy_normalize_dtype(d, "array");
}

inline std::string NpyArray::shape_str() const { return detail::shape_to_str(shape); }

inline void NpyArray::check_size() const {
    uint64_t need = static_cast<uint64_t>(itemsize());
    for (int64_t d : shape) {
        if (d < 0) fail("npy: negative dimension in shape ", shape_str());
        if (d != 0 && need > std::numeric_limits<uint64_t>::max() / static_cast<uint64_t>(d))
            fail("npy: shape ", shape_str(), " is too large");
        need *= static_cast<uint64_t>(d);
    }
    if (need != bytes.size())
        fail("npy: shape ", shape_str(), " of dtype '", dtype, "' needs ", need, " bytes, the array holds ",
             bytes.size());
}

// Reference decoding, byte by byte (any host): element i of a numeric array as double.
inline std::vector<double> npy_to_double_ref(const NpyArray& a) {
    const int64_t n = a.numel(), w = a.itemsize();
    std::vector<double> out(static_cast<size_t>(n));
    const unsigned char* p = a.bytes.data();
    const char k = a.kind();
    for (int64_t i = 0; i < n; ++i, p += w) {
        const uint64_t raw = detail::npy_load_le(p, static_cast<int>(w));
        double v = 0;
        if (k == 'f' && w == 8) {
            std::memcpy(&v, &raw, 8);
        } else if (k == 'f') {
            const auto r32 = static_cast<uint32_t>(raw);
            float f;
            std::memcpy(&f, &r32, 4);
            v = f;
        } else if (k == 'i') {
            const int shift = 64 - 8 * static_cast<int>(w);  // sign-extend
            v = static_cast<double>(static_cast<int64_t>(raw << shift) >> shift);
        } else if (k == 'b') {
            v = raw != 0 ? 1.0 : 0.0;
        } else {
            v = static_cast<double>(raw);
        }
        out[static_cast<size_t>(i)] = v;
    }
    return out;
}

namespace detail {
inline bool npy_host_is_little_endian() {
    const uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}
}  // namespace detail

// Fast path for float64 / float32 on little-endian hosts (a copy, or a widening loop); everything
// else goes through npy_to_double_ref. Tested equal to the reference.
inline std::vector<double> NpyArray::to_double() const {
    if (!is_numeric()) fail("npy: to_double() needs a numeric array, got dtype '", dtype, "' ", shape_str());
    check_size();
    if (kind() == 'f' && detail::npy_host_is_little_endian()) {
        const auto n = static_cast<size_t>(numel());
        std::vector<double> out(n);
        if (itemsize() == 8) {
            if (n) std::memcpy(out.data(), bytes.data(), 8 * n);
        } else {
            std::vector<float> f(n);
            if (n) std::memcpy(f.data(), bytes.data(), 4 * n);
            for (size_t i = 0; i < n; ++i) out[i] = f[i];
        }
        return out;
    }
    return npy_to_double_ref(*this);
}

inline std::vector<int64_t> NpyArray::to_int64() const {
    const char k = kind();
    if (k != 'i' && k != 'u' && k != 'b')
        fail("npy: to_int64() needs an integer or bool array, got dtype '", dtype, "' ", shape_str());
    check_size();
    const int64_t n = numel(), w = itemsize();
    std::vector<int64_t> out(static_cast<size_t>(n));
    const unsigned char* p = bytes.data();
    for (int64_t i = 0; i < n; ++i, p += w) {
        const uint64_t raw = detail::npy_load_le(p, static_cast<int>(w));
        int64_t v;
        if (k == 'i') {
            const int shift = 64 - 8 * static_cast<int>(w);
            v = static_cast<int64_t>(raw << shift) >> shift;
        } else if (k == 'b') {
            v = raw != 0;
        } else {
            if (raw > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
                fail("npy: to_int64(): uint64 value ", raw, " does not fit in int64");
            v = static_cast<int64_t>(raw);
        }
        out[static_cast<size_t>(i)] = v;
    }
    return out;
}

inline std::vector<std::string> NpyArray::to_strings() const {
    if (!is_string()) fail("npy: to_strings() needs a <U or |S array, got dtype '", dtype, "' ", shape_str());
    check_size();
    const int64_t n = numel(), w = itemsize();
    std::vector<std::string> out(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
        const unsigned char* p = bytes.data() + i * w;
        std::string& s = out[static_cast<size_t>(i)];
        if (kind() == 'S') {
            int64_t len = w;
            while (len > 0 && p[len - 1] == 0) --len;
            s.assign(reinterpret_cast<const char*>(p), static_cast<size_t>(len));
        } else {
            int64_t chars = w / 4;
            while (chars > 0 && detail::npy_load_le(p + 4 * (chars - 1), 4) == 0) --chars;
            for (int64_t c = 0; c < chars; ++c) {
                const auto cp = static_cast<uint32_t>(detail::npy_load_le(p + 4 * c, 4));
                if (cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
                    fail("npy: to_strings(): element ", i, " holds an invalid code point ", cp);
                detail::append_utf8(s, cp);
            }
        }
    }
    return out;
}

// Parses the header of a .npy image: dtype and shape (bytes left empty) and the offset at which the
// data starts. `size` may be just the leading part of the image (the header must be complete).
inline NpyArray parse_npy_header(const unsigned char* data, size_t size, const std::string& what, size_t* data_offset) {
    static const unsigned char magic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
    if (size < 10) fail("npy ", what, ": truncated (", size, " bytes, a .npy file has at least 10)");
    if (std::memcmp(data, magic, 6) != 0) fail("npy ", what, ": wrong magic (not a .npy file)");
    const int major = data[6];
    size_t header_len = 0, header_start = 0;
    if (major == 1) {
        header_len = static_cast<size_t>(detail::npy_load_le(data + 8, 2));
        header_start = 10;
    } else if (major == 2 || major == 3) {
        if (size < 12) fail("npy ", what, ": truncated header (", size, " bytes)");
        header_len = static_cast<size_t>(detail::npy_load_le(data + 8, 4));
        header_start = 12;
    } else {
        fail("npy ", what, ": unsupported format version ", major, ".", static_cast<int>(data[7]),
             " (supported: 1.0, 2.0, 3.0)");
    }
    if (header_len > size - header_start)
        fail("npy ", what, ": truncated header (header length ", header_len, " but only ", size - header_start,
             " bytes follow)");
    const std::string text(reinterpret_cast<const char*>(data + header_start), header_len);
    detail::NpyHeaderParser parser(text, what);
    const auto dict = parser.parse();
    using V = detail::NpyHeaderParser::Value;
    if (dict.kind != V::Dict) fail("npy ", what, ": malformed header (not a dict): ", text.substr(0, 200));

    NpyArray a;
    bool have_descr = false, have_order = false, have_shape = false, fortran = false;
    for (const auto& [key, v] : dict.fields) {
        if (key == "descr") {
            if (v.kind != V::Str)
                fail("npy ", what, ": unsupported dtype (structured arrays are not supported)");
            a.dtype = v.str;
            have_descr = true;
        } else if (key == "fortran_order") {
            if (v.kind != V::Bool) fail("npy ", what, ": header field 'fortran_order' is not True/False");
            fortran = v.b;
            have_order = true;
        } else if (key == "shape") {
            if (v.kind != V::Seq) fail("npy ", what, ": header field 'shape' is not a tuple");
            for (const auto& d : v.items) {
                if (d.kind != V::Int || d.i < 0) fail("npy ", what, ": header field 'shape' has a bad dimension");
                a.shape.push_back(d.i);
            }
            have_shape = true;
        } else {
            fail("npy ", what, ": unexpected header key '", key, "'");
        }
    }
    if (!have_descr || !have_order || !have_shape)
        fail("npy ", what, ": header lacks ", !have_descr ? "'descr'" : !have_order ? "'fortran_order'" : "'shape'");
    detail::npy_normalize_dtype(a.dtype, what);
    if (fortran) {
        int nontrivial = 0;
        for (int64_t d : a.shape) nontrivial += d > 1;
        if (nontrivial > 1)
            fail("npy ", what, ": Fortran-order arrays are not supported (shape ", a.shape_str(),
                 "); save np.ascontiguousarray(arr) instead");
    }
    *data_offset = header_start + header_len;
    return a;
}

// Bytes of data a header announces (numel * itemsize), or throws if that overflows 64 bits.
inline uint64_t npy_data_bytes(const NpyArray& a, const std::string& what) {
    uint64_t need = static_cast<uint64_t>(a.itemsize());
    for (int64_t d : a.shape) {
        if (d != 0 && need > std::numeric_limits<uint64_t>::max() / static_cast<uint64_t>(d))
            fail("npy ", what, ": data size mismatch: shape ", a.shape_str(), " of dtype '", a.dtype,
                 "' needs more than 2^64 bytes");
        need *= static_cast<uint64_t>(d);
    }
    return need;
}

// Parses a complete .npy image. `what` names the file (or "archive.npz:entry.npy") in messages.
inline NpyArray parse_npy(const unsigned char* data, size_t size, const std::string& what) {
    size_t offset = 0;
    NpyArray a = parse_npy_header(data, size, what, &offset);
    const size_t avail = size - offset;
    const uint64_t need = npy_data_bytes(a, what);
    if (need != avail)
        fail("npy ", what, ": data size mismatch: shape ", a.shape_str(), " of dtype '", a.dtype, "' needs ", need,
             " bytes, the file has ", avail);
    a.bytes.assign(data + offset, data + size);
    return a;
}

// Reads a whole file into memory; throws naming the path if it cannot be opened or read.
inline std::vector<unsigned char> read_file_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail("cannot open '", path, "'");
    in.seekg(0, std::ios::end);
    const std::streamoff n = in.tellg();
    if (n < 0) fail("cannot read '", path, "'");
    in.seekg(0, std::ios::beg);
    std::vector<unsigned char> buf(static_cast<size_t>(n));
    if (n > 0 && !in.read(reinterpret_cast<char*>(buf.data()), n)) fail("cannot read '", path, "'");
    return buf;
}

inline NpyArray read_npy(const std::string& path) {
    const auto buf = read_file_bytes(path);
    return parse_npy(buf.data(), buf.size(), path);
}

// The complete .npy image of `a` (format 1.0, header padded so that data starts at a multiple of 64).
inline std::vector<unsigned char> encode_npy(const NpyArray& a) {
    std::string d = a.dtype;
    const int64_t itemsize = detail::npy_normalize_dtype(d, "encode_npy");
    for (int64_t s : a.shape)
        if (s < 0) fail("encode_npy: negative dimension in shape ", a.shape_str());
    if (static_cast<uint64_t>(a.numel()) * static_cast<uint64_t>(itemsize) != a.bytes.size())
        fail("encode_npy: shape ", a.shape_str(), " of dtype '", d, "' needs ", a.numel() * itemsize,
             " bytes, got ", a.bytes.size());
    std::string shape = "(";
    for (size_t i = 0; i < a.shape.size(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape[i]);
    if (a.shape.size() == 1) shape += ",";
    shape += ")";
    std::string header = "{'descr': '" + d + "', 'fortran_order': False, 'shape': " + shape + ", }";
    const size_t unpadded = 10 + header.size() + 1;
    header.append((64 - unpadded % 64) % 64, ' ');
    header += '\n';
    if (header.size() > 65535) fail("encode_npy: header too long (", header.size(), " bytes)");
    std::vector<unsigned char> out(10 + header.size() + a.bytes.size());
    const unsigned char pre[8] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
    std::memcpy(out.data(), pre, 8);
    detail::npy_store_le(out.data() + 8, header.size(), 2);
    std::memcpy(out.data() + 10, header.data(), header.size());
    if (!a.bytes.empty()) std::memcpy(out.data() + 10 + header.size(), a.bytes.data(), a.bytes.size());
    return out;
}

inline void write_file_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) fail("cannot write '", path, "'");
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) fail("error while writing '", path, "'");
}

inline void write_npy(const std::string& path, const NpyArray& a) { write_file_bytes(path, encode_npy(a)); }

// Builds an NpyArray of float64 ("<f8") or float32 ("<f4") from C-order data.
inline NpyArray make_npy(const std::vector<int64_t>& shape, const double* data) {
    NpyArray a;
    a.dtype = "<f8";
    a.shape = shape;
    for (int64_t s : shape)
        if (s < 0) fail("write_npy: negative dimension in shape ", detail::shape_to_str(shape));
    const int64_t n = a.numel();
    a.bytes.resize(static_cast<size_t>(n) * 8);
    for (int64_t i = 0; i < n; ++i) {
        uint64_t raw;
        std::memcpy(&raw, data + i, 8);
        detail::npy_store_le(a.bytes.data() + 8 * i, raw, 8);
    }
    return a;
}
inline NpyArray make_npy(const std::vector<int64_t>& shape, const float* data) {
    NpyArray a;
    a.dtype = "<f4";
    a.shape = shape;
    for (int64_t s : shape)
        if (s < 0) fail("write_npy: negative dimension in shape ", detail::shape_to_str(shape));
    const int64_t n = a.numel();
    a.bytes.resize(static_cast<size_t>(n) * 4);
    for (int64_t i = 0; i < n; ++i) {
        uint32_t raw;
        std::memcpy(&raw, data + i, 4);
        detail::npy_store_le(a.bytes.data() + 4 * i, raw, 4);
    }
    return a;
}

// Writes a float64 array, C order, format 1.0.
inline void write_npy(const std::string& path, const std::vector<int64_t>& shape, const double* data) {
    write_npy(path, make_npy(shape, data));
}
// Writes a float32 array, C order, format 1.0.
inline void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* data) {
    write_npy(path, make_npy(shape, data));
}

}  // namespace sparsepose::io
