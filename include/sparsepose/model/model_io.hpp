#pragma once
// Saving and loading the models of model/ (io/weights.hpp: a safetensors file of the store's
// parameters, PyTorch state_dict names). On top of the weights format's metadata, a model file records
//   "config" = the whole run config (to_json(Config)), so a later stage can rebuild the model's sizes;
//   "model"  = the model's kind ("motion_prior", "sparse_encoder", "sequence_model").
// load_model() refuses a file of another kind (weights from the wrong stage) before touching the store,
// and then loads all-or-nothing (io::load_parameters: every name and shape checked first).
//
//   model::save_model("run/prior.safetensors", prior, cfg);
//   model::Config pc = model::weights_config("run/prior.safetensors");   // the sizes it was trained with
//   model::MotionPrior<float> prior2(pc);
//   model::load_model("run/prior.safetensors", prior2);
#include <map>
#include <string>

#include "../io/weights.hpp"
#include "config.hpp"
#include "model_base.hpp"

namespace sparsepose::model {

inline constexpr const char* kModelKindKey = "model";

template <class T>
void save_model(const std::string& path, const ModelBase<T>& model, const Config& config,
                std::map<std::string, std::string> extra = {}) {
    if (extra.count(kModelKindKey)) fail("save_model '", path, "': metadata key '", kModelKindKey, "' is reserved");
    extra[kModelKindKey] = model.kind();
    io::save_weights(path, model.store(), to_json(config), extra);
}

// The kind a weights file says it holds ("" when it carries none, e.g. a file from another tool).
inline std::string weights_kind(const io::WeightsInfo& info) {
    auto it = info.metadata.find(kModelKindKey);
    return it == info.metadata.end() ? std::string() : it->second;
}

// Loads a model file written by save_model into `model` (same kind, same names and shapes).
template <class T>
io::WeightsInfo load_model(const std::string& path, ModelBase<T>& model) {
    const io::SafetensorsFile f = io::SafetensorsFile::open(path);
    io::WeightsInfo info = io::weights_info(f);
    const std::string kind = weights_kind(info);
    if (kind != model.kind())
        fail("weights '", path, "' hold ", kind.empty() ? std::string("no model kind") : "a " + kind, ", expected a ",
             model.kind(), " (weights from the wrong stage?)");
    io::load_parameters(f, model.store());
    return info;
}

// The run config stored in a model file (validated like a config file; messages name the weights file).
inline Config weights_config(const std::string& path) {
    const io::WeightsInfo info = io::weights_info(io::SafetensorsFile::open(path));
    if (info.config.empty()) fail("weights '", path, "': no config stored in __metadata__");
    return parse_config(info.config, path + " (stored config)");
}

}  // namespace sparsepose::model
