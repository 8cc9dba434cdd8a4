#pragma once
// Model weights: a nn::ParameterStore saved as / loaded from a safetensors file (weights_format.md).
//
//   tensors:       one per parameter, named as in the store (PyTorch state_dict() names), shape as in the store
//   __metadata__:  "format" = "sparsepose", "format_version" = "1", "config" = the model config as a JSON
//                  string, plus any free string entries
//
// Loading is all-or-nothing: every name and shape is checked first, and a mismatch lists ALL missing,
// unexpected and mis-shaped tensors in one message; the store is only written when everything matches.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "../core/finite.hpp"
#include "../nn/parameter_store.hpp"
#include "safetensors.hpp"
#include "safetensors_writer.hpp"

namespace sparsepose::io {

inline constexpr const char* kFormatName = "sparsepose";
inline constexpr int kFormatVersion = 1;

// What our metadata says about a file. Files written by other tools (PyTorch, the fixtures) have no
// "format" entry: then format is "" and version 0, and they still load.
struct WeightsInfo {
    std::string format;
    int version = 0;
    nlohmann::json config = nlohmann::json::object();
    std::map<std::string, std::string> metadata;  // every __metadata__ entry, including the three above
};

inline WeightsInfo weights_info(const SafetensorsFile& f) {
    WeightsInfo info;
    info.metadata = f.metadata();
    info.format = f.metadata_or("format", "");
    if (info.format == kFormatName) {
        const std::string v = f.metadata_or("format_version", "");
        char* end = nullptr;
        const long parsed = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || parsed < 1)
            fail("weights '", f.label(), "': __metadata__ 'format_version' must be a positive integer, found '", v, "'");
        if (parsed > kFormatVersion)
            fail("weights '", f.label(), "': format_version ", parsed, " is newer than this build reads (", kFormatVersion,
                 ")");
        info.version = static_cast<int>(parsed);
    }
    if (f.has_metadata("config")) {
        try {
            info.config = nlohmann::json::parse(f.metadata("config"));
        } catch (const nlohmann::json::exception& e) {
            fail("weights '", f.label(), "': __metadata__ 'config' is not valid JSON: ", e.what());
        }
        if (!info.config.is_object())
            fail("weights '", f.label(), "': __metadata__ 'config' must be a JSON object, found a JSON ",
                 info.config.type_name());
    }
    return info;
}

// The metadata our writer puts in every file.
inline std::map<std::string, std::string> weights_metadata(const nlohmann::json& config,
                                                           const std::map<std::string, std::string>& extra) {
    std::map<std::string, std::string> m = extra;
    for (const char* reserved : {"format", "format_version", "config"})
        if (m.count(reserved)) fail("save_weights: metadata key '", reserved, "' is reserved");
    if (!config.is_object()) fail("save_weights: the model config must be a JSON object, got a JSON ", config.type_name());
    m["format"] = kFormatName;
    m["format_version"] = std::to_string(kFormatVersion);
    m["config"] = config.dump();
    return m;
}

// Saves every parameter of `store` (trainable or not) as `dtype` (default: T's own, so the round trip is exact).
template <class T>
void save_weights(const std::string& path, const nn::ParameterStore<T>& store,
                  const nlohmann::json& config = nlohmann::json::object(),
                  const std::map<std::string, std::string>& extra = {}, DType dtype = native_dtype<T>()) {
    SafetensorsWriter w;
    for (const auto& [k, v] : weights_metadata(config, extra)) w.set_metadata(k, v);
    for (const auto& p : store.entries()) w.add(p.name, p.value, dtype);
    w.write(path);
}

// Copies the tensors named `prefix + parameter name` into the store (converted to T). Tensors of the file
// without that prefix are ignored; with it, each must be a parameter of the store. Non-finite values are
// rejected.
template <class T>
void load_parameters(const SafetensorsFile& f, nn::ParameterStore<T>& store, const std::string& prefix = "") {
    std::ostringstream missing, unexpected, misshaped;
    int n_missing = 0, n_unexpected = 0, n_misshaped = 0;
    for (const auto& p : store.entries()) {
        const std::string name = prefix + p.name;
        if (!f.contains(name)) {
            missing << (n_missing++ ? ", " : "") << "'" << name << "' " << p.shape().str();
            continue;
        }
        const TensorEntry& e = f.entry(name);
        if (e.shape != p.shape().to_vector())
            misshaped << (n_misshaped++ ? ", " : "") << "'" << name << "' (file " << e.shape_str() << ", model "
                      << p.shape().str() << ")";
    }
    for (const auto& e : f.entries()) {
        if (e.name.compare(0, prefix.size(), prefix) != 0) continue;
        if (!store.contains(e.name.substr(prefix.size())))
            unexpected << (n_unexpected++ ? ", " : "") << "'" << e.name << "' " << e.shape_str();
    }
    if (n_missing + n_unexpected + n_misshaped > 0) {
        std::ostringstream msg;
        msg << "weights '" << f.label() << "' do not match the model:";
        if (n_missing) msg << " missing " << n_missing << " tensor(s): " << missing.str() << ";";
        if (n_unexpected) msg << " unexpected " << n_unexpected << " tensor(s): " << unexpected.str() << ";";
        if (n_misshaped) msg << " mis-shaped " << n_misshaped << " tensor(s): " << misshaped.str() << ";";
        std::string s = msg.str();
        s.pop_back();
        throw Error(s);
    }
    // Check every value first (converted in small blocks, no second copy of the model), then copy, so a bad
    // value leaves the store untouched.
    constexpr int64_t kBlock = 16384;
    std::vector<T> scratch(static_cast<size_t>(kBlock));
    for (const auto& p : store.entries()) {
        const TensorEntry& e = f.entry(prefix + p.name);
        for (int64_t b = 0; b < e.numel(); b += kBlock) {
            const int64_t n = std::min(kBlock, e.numel() - b);
            f.read_into(e, scratch.data(), b, n);
            if (!all_finite(scratch.data(), n)) {
                const int64_t i = first_non_finite(scratch.data(), n);
                fail("weights '", f.label(), "': tensor '", e.name, "' element ", b + i, " is ", scratch[static_cast<size_t>(i)],
                     " (not finite)");
            }
        }
    }
    for (auto& p : store.entries()) f.read_into(f.entry(prefix + p.name), p.value.data());
}

// Opens, validates and loads a weights file; returns its metadata (config included).
template <class T>
WeightsInfo load_weights(const std::string& path, nn::ParameterStore<T>& store) {
    SafetensorsFile f = SafetensorsFile::open(path);
    WeightsInfo info = weights_info(f);
    load_parameters(f, store);
    return info;
}

}  // namespace sparsepose::io
