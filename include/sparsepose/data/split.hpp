#pragma once
// Train / validation / test split files (JSON):
//
//   { "about": "...",
//     "train": ["amass_smplh/x.npz", "mosh_smpl/pack.npz:seq", "CMU", "BMLrub/rub001", ...],
//     "validation": [...], "test": [...],
//     "validation_from_train": {"fraction": 0.05, "seed": 1} }      (optional)
//
// Entries are paths relative to the data root with '/' separators. An entry matches
//   - the sequence of that exact name (a MoSh pack sequence is "PACK_PATH:seq_name"),
//   - every sequence of a MoSh pack when it names the pack file ("PACK_PATH"),
//   - every sequence under a directory when it names one ("CMU", "CMU/01" or "CMU/01/"),
// and when several entries match one sequence, the most specific (longest) one decides its split, so
// "CMU" in train with "CMU/142" in test puts subject 142 in test and the rest of CMU in train.
//
// AMASS subset aliases: AMASS releases name some subset folders differently (BMLrub was
// BioMotionLab_NTroje, HDM05 was MPI_HDM05, ...). The first path component of every entry and of every
// sequence name is compared through kAmassSubsetAliases, case-insensitively for the subset names in it,
// so a split written for one release matches a download of another.
//
// "validation_from_train" (optional): after matching, a seeded fraction of the sequences that landed in
// train move to validation (split lists without a validation list, e.g. protocol 1). The choice:
// the train names sorted, shuffled by Fisher-Yates with Rng(seed) (core/rng.hpp, identical on every
// platform), the first round(fraction * n) taken (at least 1 when n >= 2 and fraction > 0).
//
// Keys other than the lists and "validation_from_train" are ignored if they are not lists (an "about"
// text); the three lists are required. An entry may appear only once in the whole file (after aliases).
// assign_split() matches the sequences found in the input against the split: a sequence matched by no
// entry is an error naming it (or goes to train with Unlisted::train, or is left out with
// Unlisted::skip), and so is an entry that matches nothing in the input (or a warning with
// Missing::warn). A key given twice in the file is an error.
//
// split_from_lists() turns a directory of "<SUBSET>_train.txt" / "<SUBSET>_test.txt" file lists (one
// path a line, relative to the AMASS root: the protocol-1 lists of data/splits/protocol1/) into a split;
// lines naming shape.npz (body-shape files without motion) are dropped, and since the lists have no
// validation part, a seeded fraction of the training files becomes validation, chosen as above.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../io/input_file.hpp"
#include "../core/rng.hpp"

namespace sparsepose::data {

inline constexpr const char* kSplitNames[3] = {"train", "validation", "test"};

// What happens to a sequence of the input that no split entry matches.
enum class Unlisted { error, train, skip };
// What happens to a split entry that matches nothing in the input.
enum class Missing { error, warn };

// AMASS subset folder names: {name used in our split files (the current AMASS release), other names of
// the same subset in earlier releases or papers}.
struct SubsetAlias {
    const char* canonical;
    std::vector<const char*> others;
};
inline const std::vector<SubsetAlias>& amass_subset_aliases() {
    static const std::vector<SubsetAlias> table = {
        {"BMLrub", {"BioMotionLab_NTroje"}},
        {"HDM05", {"MPI_HDM05"}},
        {"PosePrior", {"MPI_Limits"}},
        {"MoSh", {"MPI_mosh"}},
        {"SSM", {"SSM_synced"}},
        {"Transitions", {"Transitions_mocap"}},
        {"TCDHands", {"TCD_handMocap"}},
        {"EyesJapanDataset", {"Eyes_Japan_Dataset"}},
        {"DFaust", {"DFaust_67", "DFaust67"}},
        {"BMLmovi", {"BMLmovi"}},
        {"BMLhandball", {"BMLhandball"}},
        {"ACCAD", {"ACCAD"}},
        {"CMU", {"CMU"}},
        {"EKUT", {"EKUT"}},
        {"HumanEva", {"HumanEva"}},
        {"KIT", {"KIT"}},
        {"SFU", {"SFU"}},
        {"TotalCapture", {"TotalCapture"}},
    };
    return table;
}

namespace detail {
inline std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}
// The canonical subset name of a first path component (itself when it is not an AMASS subset).
inline std::string canonical_subset(const std::string& component) {
    const std::string l = lower(component);
    for (const auto& a : amass_subset_aliases()) {
        if (lower(a.canonical) == l) return a.canonical;
        for (const char* o : a.others)
            if (lower(o) == l) return a.canonical;
    }
    return component;
}
}  // namespace detail

// The matching key of an entry or a sequence name: trailing '/' removed, the first path component
// mapped through the subset aliases (only when it is a directory, i.e. followed by '/').
inline std::string split_key(std::string name) {
    while (!name.empty() && name.back() == '/') name.pop_back();
    const size_t slash = name.find('/');
    const size_t colon = name.find(':');
    if (slash == std::string::npos || (colon != std::string::npos && colon < slash)) {
        // A single component: a top-level file, or a directory entry like "CMU".
        if (colon == std::string::npos && name.find('.') == std::string::npos) return detail::canonical_subset(name);
        return name;
    }
    return detail::canonical_subset(name.substr(0, slash)) + name.substr(slash);
}

struct ValidationFromTrain {
    double fraction = 0;  // 0: off
    uint64_t seed = 0;
};

struct Split {
    std::map<std::string, std::string> split_of;            // matching key -> "train" | "validation" | "test"
    std::map<std::string, std::vector<std::string>> lists;  // split -> entries as written, in file order
    ValidationFromTrain validation_from_train;

    // True when `name` is matched by some entry (exactly, or by a pack or a directory above it).
    bool contains(const std::string& name) const { return !match(name).empty(); }

    // The matching key of the most specific entry matching the sequence `name`, or "" when none does.
    std::string match(const std::string& name) const {
        std::string key = split_key(name);
        if (split_of.count(key)) return key;
        const size_t colon = key.find(':');
        if (colon != std::string::npos) {
            key = key.substr(0, colon);
            if (split_of.count(key)) return key;
        }
        for (size_t slash = key.rfind('/'); slash != std::string::npos && slash > 0; slash = key.rfind('/')) {
            key = split_key(key.substr(0, slash));
            if (split_of.count(key)) return key;
        }
        return "";
    }
};

// The seeded choice of validation names out of `train` (see the header comment); returns them sorted.
inline std::vector<std::string> choose_validation(std::vector<std::string> train, double fraction, uint64_t seed) {
    if (!(fraction > 0) || train.size() < 2) return {};
    std::sort(train.begin(), train.end());
    Rng rng(seed);
    for (size_t i = train.size() - 1; i > 0; --i) std::swap(train[i], train[static_cast<size_t>(rng.below(i + 1))]);
    size_t k = static_cast<size_t>(std::llround(fraction * static_cast<double>(train.size())));
    k = std::min(std::max<size_t>(k, 1), train.size() - 1);
    std::vector<std::string> out(train.begin(), train.begin() + static_cast<std::ptrdiff_t>(k));
    std::sort(out.begin(), out.end());
    return out;
}

inline Split parse_split(const nlohmann::json& j, const std::string& what) {
    if (!j.is_object()) fail("split ", what, ": expected a JSON object with train / validation / test lists");
    Split s;
    std::map<std::string, std::string> written;  // key -> entry as written (for the duplicate message)
    for (const char* key : kSplitNames) {
        if (!j.contains(key)) fail("split ", what, ": missing list '", key, "'");
        const auto& list = j.at(key);
        if (!list.is_array()) fail("split ", what, ": '", key, "' is not a list");
        auto& out = s.lists[key];
        for (size_t i = 0; i < list.size(); ++i) {
            if (!list[i].is_string()) fail("split ", what, ": ", key, "[", i, "] is not a string");
            const std::string name = list[i].get<std::string>();
            const std::string k = split_key(name);
            if (k.empty()) fail("split ", what, ": ", key, "[", i, "] is empty");
            if (name.front() == '/' || k.find('\\') != std::string::npos)
                fail("split ", what, ": ", key, "[", i, "] '", name,
                     "' is not a relative path with '/' separators (names are relative to the data root)");
            auto [it, fresh] = s.split_of.emplace(k, key);
            if (!fresh) {
                const std::string& first = written[k];
                if (first == name)
                    fail("split ", what, ": '", name, "' appears in '", it->second, "' and again in '", key, "'");
                fail("split ", what, ": '", name, "' in '", key, "' and '", first, "' in '", it->second,
                     "' name the same AMASS subset folder (aliases of one subset)");
            }
            written[k] = name;
            out.push_back(name);
        }
    }
    for (auto it = j.begin(); it != j.end(); ++it) {
        const bool known = it.key() == "train" || it.key() == "validation" || it.key() == "test";
        if (!known && it.value().is_array())
            fail("split ", what, ": unknown list '", it.key(), "' (expected train, validation and test)");
    }
    if (j.contains("validation_from_train")) {
        const auto& v = j.at("validation_from_train");
        if (!v.is_object() || !v.contains("fraction") || !v.at("fraction").is_number())
            fail("split ", what, ": 'validation_from_train' must be {\"fraction\": F, \"seed\": N} with 0 < F < 1");
        const double f = v.at("fraction").get<double>();
        if (!(f > 0 && f < 1)) fail("split ", what, ": validation_from_train.fraction ", f, " is not in (0, 1)");
        s.validation_from_train.fraction = f;
        if (v.contains("seed")) {
            if (!v.at("seed").is_number_unsigned())
                fail("split ", what, ": validation_from_train.seed is not a non-negative integer");
            s.validation_from_train.seed = v.at("seed").get<uint64_t>();
        }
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

// What assign_split found besides the assignment.
struct SplitAssignment {
    std::vector<std::string> split;         // per found name: "train" | "validation" | "test" | "" (skipped)
    std::vector<std::string> unlisted;      // found names no entry matched
    std::vector<std::string> missing;       // entries (as written) that matched nothing
    int64_t moved_to_validation = 0;        // by validation_from_train
};

// Split of every found name (same order as `found`). Throws listing the unlisted names (unless
// Unlisted::train / skip) and the split entries that matched nothing (unless Missing::warn).
inline SplitAssignment assign_split_detailed(const Split& split, const std::vector<std::string>& found, Unlisted unlisted,
                                             const std::string& split_path, Missing missing = Missing::error) {
    SplitAssignment a;
    std::set<std::string> used;
    for (const auto& n : found) {
        const std::string key = split.match(n);
        if (!key.empty()) {
            used.insert(key);
            a.split.push_back(split.split_of.at(key));
        } else {
            a.split.push_back(unlisted == Unlisted::skip ? "" : "train");
            a.unlisted.push_back(n);
        }
    }
    for (const char* key : kSplitNames)
        for (const auto& n : split.lists.at(key))
            if (!used.count(split_key(n))) a.missing.push_back(n);
    std::string msg;
    if (!a.unlisted.empty() && unlisted == Unlisted::error)
        msg += std::to_string(a.unlisted.size()) + " sequence(s) of the input are not in the split " + split_path +
               " (add them, or pass --unlisted train or --unlisted skip): " + detail::name_list(a.unlisted);
    if (!a.missing.empty() && missing == Missing::error)
        msg += std::string(msg.empty() ? "" : "; ") + std::to_string(a.missing.size()) + " name(s) of the split " +
               split_path + " were not found in the input (check --input and --root, or pass --missing warn): " +
               detail::name_list(a.missing);
    if (!msg.empty()) fail(msg);
    if (split.validation_from_train.fraction > 0) {
        std::vector<std::string> train;
        for (size_t i = 0; i < found.size(); ++i)
            if (a.split[i] == "train") train.push_back(found[i]);
        const std::vector<std::string> val =
            choose_validation(train, split.validation_from_train.fraction, split.validation_from_train.seed);
        const std::set<std::string> chosen(val.begin(), val.end());
        for (size_t i = 0; i < found.size(); ++i)
            if (a.split[i] == "train" && chosen.count(found[i])) a.split[i] = "validation";
        a.moved_to_validation = static_cast<int64_t>(val.size());
    }
    return a;
}

inline std::vector<std::string> assign_split(const Split& split, const std::vector<std::string>& found,
                                             Unlisted unlisted, const std::string& split_path) {
    return assign_split_detailed(split, found, unlisted, split_path).split;
}

// --- protocol-1 style file lists -> split JSON ---

struct SplitListsOptions {
    double validation_fraction = 0.05;  // of each subset's training files (0: empty validation list)
    uint64_t seed = 1;
};

// Reads DIR/<SUBSET>_train.txt and DIR/<SUBSET>_test.txt (every pair in DIR, sorted by subset) and
// returns the split JSON: test = the test files, validation = a seeded fraction of each subset's
// training files (choose_validation with seed + subset index), train = the other training files.
inline nlohmann::json split_from_lists(const std::string& dir, const SplitListsOptions& opt = {}) {
    namespace fs = std::filesystem;
    if (!fs::is_directory(dir)) fail("split lists: '", dir, "' is not a directory");
    if (!(opt.validation_fraction >= 0 && opt.validation_fraction < 1))
        fail("split lists: validation fraction ", opt.validation_fraction, " is not in [0, 1)");
    std::map<std::string, std::map<std::string, fs::path>> subsets;  // subset -> {"train"|"test" -> file}
    for (const auto& e : fs::directory_iterator(dir)) {
        const std::string f = e.path().filename().string();
        for (const char* part : {"train", "test"}) {
            const std::string suffix = std::string("_") + part + ".txt";
            if (f.size() > suffix.size() && f.compare(f.size() - suffix.size(), suffix.size(), suffix) == 0)
                subsets[f.substr(0, f.size() - suffix.size())][part] = e.path();
        }
    }
    if (subsets.empty()) fail("split lists: no <SUBSET>_train.txt / <SUBSET>_test.txt files in '", dir, "'");
    nlohmann::json j;
    std::vector<std::string> train_all, val_all, test_all;
    int64_t shapes = 0;
    uint64_t index = 0;
    std::string about_counts;
    for (const auto& [subset, parts] : subsets) {
        for (const char* part : {"train", "test"})
            if (!parts.count(part))
                fail("split lists: '", dir, "' has a ", (std::string(part) == "train" ? "test" : "train"),
                     " list for '", subset, "' but no ", subset, "_", part, ".txt");
        std::map<std::string, std::vector<std::string>> lines;
        for (const char* part : {"train", "test"}) {
            const fs::path& p = parts.at(part);
            std::ifstream in(p);
            if (!in) fail("split lists: cannot open '", p.string(), "'");
            std::string line;
            int64_t number = 0;
            while (std::getline(in, line)) {
                ++number;
                while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.pop_back();
                size_t b = 0;
                while (b < line.size() && (line[b] == ' ' || line[b] == '\t')) ++b;
                line = line.substr(b);
                if (line.empty()) continue;
                if (line.front() == '/' || line.find('\\') != std::string::npos)
                    fail("split lists: ", p.string(), " line ", number, ": '", line,
                         "' is not a relative path with '/' separators");
                const std::string file = line.substr(line.rfind('/') == std::string::npos ? 0 : line.rfind('/') + 1);
                if (file == "shape.npz") {
                    ++shapes;
                    continue;
                }
                lines[part].push_back(line);
            }
        }
        const std::vector<std::string> val = choose_validation(lines["train"], opt.validation_fraction, opt.seed + index);
        const std::set<std::string> chosen(val.begin(), val.end());
        int64_t n_train = 0;
        for (const auto& l : lines["train"])
            if (!chosen.count(l)) {
                train_all.push_back(l);
                ++n_train;
            }
        val_all.insert(val_all.end(), val.begin(), val.end());
        test_all.insert(test_all.end(), lines["test"].begin(), lines["test"].end());
        about_counts += (about_counts.empty() ? "" : ", ") + subset + " " + std::to_string(n_train) + " / " +
                        std::to_string(val.size()) + " / " + std::to_string(lines["test"].size());
        ++index;
    }
    j["about"] = "Made by split_from_lists (sparsepose prepare --split-lists) from the <SUBSET>_train.txt / _test.txt "
                 "lists: test = the test lists; validation = a seeded " +
                 std::to_string(static_cast<int>(std::lround(opt.validation_fraction * 100))) +
                 " % of each subset's training files (seed " + std::to_string(opt.seed) +
                 " + subset index); train = the rest; " + std::to_string(shapes) +
                 " shape.npz line(s) dropped. Train / validation / test files: " + about_counts + ".";
    j["train"] = train_all;
    j["validation"] = val_all;
    j["test"] = test_all;
    return j;
}

}  // namespace sparsepose::data
