#pragma once
// Reading files we did not write (docs/input_limits.md): the checks every reader of outside data shares.
//
//   std::string text = read_input_file(path, "bvh", kMaxTextInputBytes);  // whole file, size-capped
//   nlohmann::json j = parse_json_strict(text, "split " + path);          // no duplicate keys, depth <= 64
//   if (!is_valid_utf8(name)) ...                                         // before a name enters JSON
//
// read_input_file refuses a missing path, a directory, and anything larger than its cap with a message
// that names the file ("bvh walk.bvh: is a directory, expected a file"); a device or pipe (no size to
// check) is read up to the cap and refused beyond it, so /dev/zero costs at most the cap.
// parse_json_strict refuses what nlohmann::json would silently accept or turn into its own messages:
// duplicate keys (the last would win), nesting deeper than kMaxJsonDepth (the library's dump and
// destructor recurse), and invalid UTF-8 (reported by the library's parser, with our file name in front).
#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::io {

// Caps of the whole-file readers (a text format far beyond these is not a file of ours or a mistake).
inline constexpr uint64_t kMaxTextInputBytes = uint64_t(1) << 31;   // BVH, CSV, dataset.json: 2 GiB
inline constexpr uint64_t kMaxConfigBytes = uint64_t(16) << 20;     // config / split / manifest JSON: 16 MiB
inline constexpr int kMaxJsonDepth = 64;                            // nesting of any JSON file we read

// Throws unless `path` names an existing file that is not a directory. `what` starts the message.
inline void require_input_file(const std::string& path, const std::string& what) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) fail(what, " ", path, ": cannot open the file (it does not exist or is not readable)");
    if (S_ISDIR(st.st_mode)) fail(what, " ", path, ": is a directory, expected a file");
}

// Whole file as bytes, at most `max_bytes` (see the top).
inline std::string read_input_file(const std::string& path, const std::string& what, uint64_t max_bytes) {
    require_input_file(path, what);
    struct stat st {};
    ::stat(path.c_str(), &st);
    if (S_ISREG(st.st_mode) && static_cast<uint64_t>(st.st_size) > max_bytes)
        fail(what, " ", path, ": the file has ", st.st_size, " bytes, more than the limit of ", max_bytes,
             " for this kind of file");
    std::ifstream in(path, std::ios::binary);
    if (!in) fail(what, " ", path, ": cannot open the file");
    std::string out;
    if (S_ISREG(st.st_mode)) out.reserve(static_cast<size_t>(st.st_size));
    std::vector<char> buf(1 << 16);
    while (in) {
        in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        const auto n = static_cast<size_t>(in.gcount());
        if (out.size() + n > max_bytes)
            fail(what, " ", path, ": more than ", max_bytes, " bytes (the limit for this kind of file); not a regular file?");
        out.append(buf.data(), n);
    }
    if (in.bad()) fail(what, " ", path, ": read error");
    return out;
}

// Whether `s` is well-formed UTF-8 (no overlong forms, no surrogates, at most U+10FFFF).
inline bool is_valid_utf8(const std::string& s) {
    const auto* p = reinterpret_cast<const unsigned char*>(s.data());
    const size_t n = s.size();
    for (size_t i = 0; i < n;) {
        const unsigned c = p[i];
        size_t len;
        uint32_t cp;
        if (c < 0x80) {
            ++i;
            continue;
        } else if ((c & 0xE0) == 0xC0) {
            len = 2;
            cp = c & 0x1F;
        } else if ((c & 0xF0) == 0xE0) {
            len = 3;
            cp = c & 0x0F;
        } else if ((c & 0xF8) == 0xF0) {
            len = 4;
            cp = c & 0x07;
        } else {
            return false;
        }
        if (i + len > n) return false;
        for (size_t k = 1; k < len; ++k) {
            if ((p[i + k] & 0xC0) != 0x80) return false;
            cp = (cp << 6) | (p[i + k] & 0x3F);
        }
        if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) || cp > 0x10FFFF ||
            (cp >= 0xD800 && cp <= 0xDFFF))
            return false;
        i += len;
    }
    return true;
}

// `s` with every byte outside printable ASCII written as \xHH, for messages about bad names.
inline std::string printable(const std::string& s, size_t max_chars = 80) {
    static const char* hex = "0123456789abcdef";
    std::string out;
    for (unsigned char c : s) {
        if (out.size() >= max_chars) {
            out += "...";
            break;
        }
        if (c >= 0x20 && c < 0x7f) {
            out += static_cast<char>(c);
        } else {
            out += "\\x";
            out += hex[c >> 4];
            out += hex[c & 15];
        }
    }
    return out;
}

namespace detail {

// SAX pass over a JSON text: depth and duplicate keys (the DOM is built by a second, ordinary parse).
class JsonStrictChecker : public nlohmann::json_sax<nlohmann::json> {
public:
    explicit JsonStrictChecker(int max_depth) : max_depth_(max_depth) {}
    std::string problem;  // set when a check failed

    bool null() override { return value(); }
    bool boolean(bool) override { return value(); }
    bool number_integer(number_integer_t) override { return value(); }
    bool number_unsigned(number_unsigned_t) override { return value(); }
    bool number_float(number_float_t, const string_t&) override { return value(); }
    bool string(string_t&) override { return value(); }
    bool binary(binary_t&) override { return value(); }
    bool start_object(std::size_t) override { return open(true); }
    bool key(string_t& k) override {
        Level& l = stack_.back();
        if (!l.keys.insert(k).second) {
            problem = "duplicate key '" + printable(k) + "' in " + (path().empty() ? std::string("the top-level object") : path());
            return false;
        }
        l.key = k;
        return true;
    }
    bool end_object() override { return close(); }
    bool start_array(std::size_t) override { return open(false); }
    bool end_array() override { return close(); }
    bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception& e) override {
        problem = std::string("not valid JSON (") + e.what() + ")";
        return false;
    }

private:
    struct Level {
        bool object;
        std::set<std::string> keys;
        std::string key;
        size_t index = 0;
    };
    bool value() {
        if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
        return true;
    }
    bool open(bool object) {
        if (static_cast<int>(stack_.size()) >= max_depth_) {
            problem = "nested deeper than " + std::to_string(max_depth_) + " levels";
            return false;
        }
        if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
        stack_.push_back({object, {}, {}, 0});
        return true;
    }
    bool close() {
        stack_.pop_back();
        return true;
    }
    // Where the object being read sits: the keys and indices of the enclosing levels.
    std::string path() const {
        std::string p;
        for (size_t i = 0; i + 1 < stack_.size(); ++i) {
            const Level& l = stack_[i];
            if (l.object && !l.key.empty()) p += (p.empty() ? "" : ".") + printable(l.key, 40);
            else if (!l.object && l.index > 0) p += "[" + std::to_string(l.index - 1) + "]";
        }
        return p;
    }
    int max_depth_;
    std::vector<Level> stack_;
};

}  // namespace detail

// Parses a JSON text strictly (see the top); errors read "WHAT: problem".
inline nlohmann::json parse_json_strict(const std::string& text, const std::string& what, int max_depth = kMaxJsonDepth) {
    detail::JsonStrictChecker check(max_depth);
    bool ok = false;
    try {
        ok = nlohmann::json::sax_parse(text, &check);
    } catch (const nlohmann::json::exception& e) {
        fail(what, ": not valid JSON (", e.what(), ")");
    }
    if (!ok) fail(what, ": ", check.problem.empty() ? std::string("not valid JSON") : check.problem);
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
        fail(what, ": not valid JSON (", e.what(), ")");
    }
}

// read_input_file + parse_json_strict.
inline nlohmann::json read_json_strict(const std::string& path, const std::string& what, uint64_t max_bytes = kMaxConfigBytes) {
    return parse_json_strict(read_input_file(path, what, max_bytes), what + " " + path);
}

}  // namespace sparsepose::io
