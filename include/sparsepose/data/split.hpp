#pragma once
// Train / validation / test split files (JSON):
//
//   { "about": "...", "train": ["amass_smplh/x.npz", "mosh_smpl/pack.npz:seq", ...],
//     "validation": [...], "test": [...] }
//
// Names are paths relative to the data root with '/' separators; a MoSh pack sequence is
// "PACK_PATH:seq_name". Keys other than the three lists are ignored if they are not lists (an
// "about" text); the three lists are required. A name may appear only once in the whole file.
// assign() matches the sequences found in the input against the split: a sequence absent from the
// split is an error naming it (or goes to train with Unlisted::train), and so is a split name that
// is not in the input. A key given twice in the file is an error.
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/input_file.hpp"

namespace sparsepose::data {

inline constexpr const char* kSplitNames[3] = {"train", "validation", "test"};

enum class Unlisted { error, train };

struct Split {
    std::map<std::string, std::string> split_of;   // name -> "train" | "validation" | "test"
    std::map<std::string, std::vector<std::string>> lists;  // split -> names, in file order

    bool contains(const std::string& name) const { return split_of.count(name) != 0; }
};

inline Split parse_split(const nlohmann::json& j, const std::string& what) {
    if (!j.is_object()) fail("split ", what, ": expected a JSON object with train / validation / test lists");
    Split s;
    for (const char* key : kSplitNames) {
        if (!j.contains(key)) fail("split ", what, ": missing list '", key, "'");
        const auto& list = j.at(key);
        if (!list.is_array()) fail("split ", what, ": '", key, "' is not a list");
        auto& out = s.lists[key];
        for (size_t i = 0; i < list.size(); ++i) {
            if (!list[i].is_string()) fail("split ", what, ": ", key, "[", i, "] is not a string");
            const std::string name = list[i].get<std::string>();
            if (name.empty()) fail("split ", what, ": ", key, "[", i, "] is empty");
            auto [it, fresh] = s.split_of.emplace(name, key);
            if (!fresh) fail("split ", what, ": '", name, "' appears in '", it->second, "' and again in '", key, "'");
            out.push_back(name);
        }
    }
    for (auto it = j.begin(); it != j.end(); ++it) {
        const bool known = it.key() == "train" || it.key() == "validation" || it.key() == "test";
        if (!known && it.value().is_array())
            fail("split ", what, ": unknown list '", it.key(), "' (expected train, validation and test)");
    }
    return s;
}

// Strict JSON (io/input_file.hpp): a key given twice (a second "train" list) is an error.
inline Split read_split(const std::string& path) {
    return parse_split(io::read_json_strict(path, "split", io::kMaxTextInputBytes), path);
}

namespace detail {
inline std::string name_list(const std::vector<std::string>& names, size_t max_shown = 10) {
    std::string s;
    for (size_t i = 0; i < names.size() && i < max_shown; ++i) s += (i ? ", " : "") + names[i];
    if (names.size() > max_shown) s += ", ... (" + std::to_string(names.size() - max_shown) + " more)";
    return s;
}
}  // namespace detail

// Split of every found name (same order as `found`); throws listing the unlisted names (unless
// Unlisted::train) and the split names missing from the input.
inline std::vector<std::string> assign_split(const Split& split, const std::vector<std::string>& found,
                                             Unlisted unlisted, const std::string& split_path) {
    std::vector<std::string> out, not_listed, missing;
    std::set<std::string> seen;
    for (const auto& n : found) {
        seen.insert(n);
        auto it = split.split_of.find(n);
        if (it != split.split_of.end()) {
            out.push_back(it->second);
        } else {
            out.push_back("train");
            not_listed.push_back(n);
        }
    }
    for (const char* key : kSplitNames)
        for (const auto& n : split.lists.at(key))
            if (!seen.count(n)) missing.push_back(n);
    std::string msg;
    if (!not_listed.empty() && unlisted == Unlisted::error)
        msg += std::to_string(not_listed.size()) + " sequence(s) of the input are not in the split " + split_path +
               " (add them, or pass --unlisted train): " + detail::name_list(not_listed);
    if (!missing.empty())
        msg += std::string(msg.empty() ? "" : "; ") + std::to_string(missing.size()) + " name(s) of the split " +
               split_path + " were not found in the input (check --input and --root): " + detail::name_list(missing);
    if (!msg.empty()) fail(msg);
    return out;
}

}  // namespace sparsepose::data
