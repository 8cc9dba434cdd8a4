#pragma once
// JsonObjectReader: strict reading of one JSON object of a config file, with error messages that name
// the file and the key path ("small.json: model.prior.heads: must be an integer, got \"4\"").
//
// Contract:
//  - Every accessor marks its key as known; finish() throws for any key of the object that no accessor
//    asked for ("unknown key"), listing the known ones. Call finish() after reading every field.
//  - Optional fields take a default when absent; a present field of the wrong JSON type throws.
//    integer() accepts JSON integers only (64.0 is a float and is refused), number() any JSON number,
//    boolean() true / false only, text() strings only.
//  - object(key) returns a reader for a child object (an absent child reads as an empty object, so all
//    its fields take their defaults); its messages use the path "parent.key".
//  - fail_at(key, ...) throws a message for a key (use it for range and consistency checks).
// The training configuration (train/train_config.hpp) reads its part of the file with the same class.
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::model {

class JsonObjectReader {
public:
    // `file`: how messages name the file (the path given by the user); `path`: this object's key path
    // ("" for the top level, "model.prior" for a child).
    JsonObjectReader(const nlohmann::json& j, std::string file, std::string path = "")
        : j_(&j), file_(std::move(file)), path_(std::move(path)) {
        if (!j.is_object() && !j.is_null())
            fail(file_, ": ", path_.empty() ? std::string("the top level") : path_, ": must be a JSON object, got ",
                 describe(j));
    }

    const std::string& file() const { return file_; }
    const std::string& path() const { return path_; }
    // "model.prior.heads" for key "heads" of this object.
    std::string key_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

    bool has(const std::string& key) {
        known_.insert(key);
        return j_->is_object() && j_->contains(key);
    }

    // Throws "FILE: PATH.KEY: parts...".
    template <class... Parts>
    [[noreturn]] void fail_at(const std::string& key, Parts&&... parts) const {
        fail(file_, ": ", key_path(key), ": ", std::forward<Parts>(parts)...);
    }

    int64_t integer(const std::string& key, int64_t fallback) {
        return has(key) ? read_integer(key) : fallback;
    }
    int64_t integer(const std::string& key) {
        require(key);
        return read_integer(key);
    }
    double number(const std::string& key, double fallback) {
        if (!has(key)) return fallback;
        const nlohmann::json& v = j_->at(key);
        if (!v.is_number()) fail_at(key, "must be a number, got ", describe(v));
        return v.get<double>();
    }
    bool boolean(const std::string& key, bool fallback) {
        if (!has(key)) return fallback;
        const nlohmann::json& v = j_->at(key);
        if (!v.is_boolean()) fail_at(key, "must be true or false, got ", describe(v));
        return v.get<bool>();
    }
    std::string text(const std::string& key, const std::string& fallback) {
        if (!has(key)) return fallback;
        return read_text(key);
    }
    std::string text(const std::string& key) {
        require(key);
        return read_text(key);
    }
    // The raw value (nullptr when absent), for fields another module parses.
    const nlohmann::json* raw(const std::string& key) { return has(key) ? &j_->at(key) : nullptr; }

    // A reader for the child object `key` (absent: an empty object).
    JsonObjectReader object(const std::string& key) {
        if (!has(key)) return JsonObjectReader(null_json(), file_, key_path(key));
        const nlohmann::json& v = j_->at(key);
        if (!v.is_object()) fail_at(key, "must be a JSON object, got ", describe(v));
        return JsonObjectReader(v, file_, key_path(key));
    }

    // Throws for keys that no accessor asked for.
    void finish() const {
        if (!j_->is_object()) return;
        for (auto it = j_->begin(); it != j_->end(); ++it) {
            if (known_.count(it.key())) continue;
            std::string list;
            for (const auto& k : known_) list += (list.empty() ? "" : ", ") + k;
            fail(file_, ": ", key_path(it.key()), ": unknown key (known keys", path_.empty() ? "" : " of " + path_,
                 ": ", list, ")");
        }
    }

    // A short description of a JSON value for messages: its type and (abbreviated) text.
    static std::string describe(const nlohmann::json& v) {
        std::string s = v.dump();
        if (s.size() > 40) s = s.substr(0, 37) + "...";
        return std::string("a JSON ") + v.type_name() + " (" + s + ")";
    }

private:
    static const nlohmann::json& null_json() {
        static const nlohmann::json j = nullptr;
        return j;
    }
    void require(const std::string& key) {
        if (!has(key)) fail_at(key, "missing (required)");
    }
    int64_t read_integer(const std::string& key) const {
        const nlohmann::json& v = j_->at(key);
        if (v.is_number_unsigned()) {
            const uint64_t u = v.get<uint64_t>();
            if (u > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) fail_at(key, "integer ", u, " is too large");
            return static_cast<int64_t>(u);
        }
        if (!v.is_number_integer()) fail_at(key, "must be an integer, got ", describe(v));
        return v.get<int64_t>();
    }
    std::string read_text(const std::string& key) const {
        const nlohmann::json& v = j_->at(key);
        if (!v.is_string()) fail_at(key, "must be a string, got ", describe(v));
        return v.get<std::string>();
    }

    const nlohmann::json* j_;
    std::string file_, path_;
    std::set<std::string> known_;
};

}  // namespace sparsepose::model
