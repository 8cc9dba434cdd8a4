#pragma once
// The deployable tracker model: ONE weights file (io/weights.hpp, safetensors) with everything streaming
// inference needs (docs/tracker_model.md, weights_format.md section "Tracker model files"):
//
//   tensors      sequence_model.<name>   every parameter of the sequence model (embedding, LSTM, head)
//                sparse_encoder.<name>   every parameter of the sparse motion encoder (absent for the
//                                        No Motion Prior ablation, motion_embedding = false)
//   __metadata__ format = "sparsepose", format_version = "1", config = the sequence run's config (JSON)
//                model = "tracker_model" (so load_model() of a single stage refuses it)
//                tracker_format = "sparsepose-tracker-model", tracker_format_version = "1"
//                sparse_config = the sparse encoder run's config (JSON; "" for the ablation)
//                body = "neutral" | "male" | "female", feature_layout = "paper", fps = "30"
//                sequence_window = S, encoder_window = W (the sparse encoder's window; "0" for the ablation)
//                motion_embedding = "true" | "false", plus free provenance entries (the runs' CRC-32s)
//
//   runtime::write_model_bundle("model.safetensors", seq, seq_cfg, &sparse, &sparse_cfg, {{"k", "v"}});
//   runtime::ModelBundle b = runtime::load_model_bundle("model.safetensors");   // validated, see below
//
// load_model_bundle checks, with messages naming the file, the field and the problem: the tracker format
// name and version, the stored configs, the body and feature layout, the windows against the configs,
// and every tensor (missing, unexpected, mis-shaped, not finite) of both models.
#include <map>
#include <memory>
#include <string>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../io/safetensors.hpp"
#include "../io/safetensors_writer.hpp"
#include "../io/weights.hpp"
#include "../model/config.hpp"
#include "../model/model_io.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"

namespace sparsepose::runtime {

inline constexpr const char* kTrackerFormat = "sparsepose-tracker-model";
inline constexpr int kTrackerFormatVersion = 1;
inline constexpr const char* kTrackerModelKind = "tracker_model";
inline constexpr const char* kSequencePrefix = "sequence_model.";
inline constexpr const char* kSparsePrefix = "sparse_encoder.";
inline constexpr const char* kFeatureLayout = "paper";

// Everything the streaming pipeline needs, loaded. Copies share the (immutable after loading) models.
struct ModelBundle {
    std::string path;                 // where it was loaded from ("" when built in memory)
    model::Config seq_config;         // the sequence run's config: model sizes, S = window, body
    model::Config sparse_config;      // the sparse encoder run's config (meaningful when sparse is set)
    std::shared_ptr<const model::SequenceModel<float>> seq;
    std::shared_ptr<const model::SparseMotionEncoder<float>> sparse;  // null for the No Motion Prior ablation
    body::Skeleton skeleton = body::Skeleton::make(body::BodyModel::neutral);
    std::map<std::string, std::string> metadata;  // every __metadata__ entry of the file

    int64_t sequence_window() const { return seq_config.window; }
    int64_t encoder_window() const { return sparse ? sparse->window() : 0; }
    bool uses_motion_embedding() const { return seq && seq->uses_motion_embedding(); }
};

namespace detail {

inline void check_bundle_models(const model::SequenceModel<float>& seq, const model::SparseMotionEncoder<float>* sparse,
                                const std::string& where) {
    if (seq.uses_motion_embedding() && sparse == nullptr)
        fail(where, ": the sequence model uses motion embeddings (motion_embedding = true) but no sparse encoder was given");
    if (!seq.uses_motion_embedding() && sparse != nullptr)
        fail(where, ": the No Motion Prior sequence model (motion_embedding = false) takes no sparse encoder");
    if (sparse && sparse->d_model() != seq.latent_dim())
        fail(where, ": the sparse encoder's d_model ", sparse->d_model(), " does not match the sequence model's latent size ",
             seq.latent_dim());
}

inline std::string meta_or_fail(const std::map<std::string, std::string>& m, const std::string& key, const std::string& file) {
    auto it = m.find(key);
    if (it == m.end()) fail("tracker model '", file, "': __metadata__ has no '", key, "' entry");
    return it->second;
}

inline int64_t meta_integer(const std::map<std::string, std::string>& m, const std::string& key, const std::string& file) {
    const std::string v = meta_or_fail(m, key, file);
    char* end = nullptr;
    const long long x = std::strtoll(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0') fail("tracker model '", file, "': __metadata__ '", key, "' must be an integer, found '", v, "'");
    return static_cast<int64_t>(x);
}

}  // namespace detail

// Builds a bundle in memory from models (borrowed: the bundle keeps non-owning handles; the models must
// outlive it). For tests and benchmarks; files go through write_model_bundle / load_model_bundle.
inline ModelBundle borrow_model_bundle(const model::SequenceModel<float>& seq, const model::Config& seq_cfg,
                                       const model::SparseMotionEncoder<float>* sparse = nullptr,
                                       const model::Config* sparse_cfg = nullptr) {
    detail::check_bundle_models(seq, sparse, "model bundle");
    ModelBundle b;
    b.seq_config = seq_cfg;
    b.sparse_config = sparse_cfg ? *sparse_cfg : seq_cfg;
    b.seq = std::shared_ptr<const model::SequenceModel<float>>(&seq, [](const model::SequenceModel<float>*) {});
    if (sparse)
        b.sparse = std::shared_ptr<const model::SparseMotionEncoder<float>>(sparse, [](const model::SparseMotionEncoder<float>*) {});
    b.skeleton = body::Skeleton::make(seq_cfg.body);
    return b;
}

// Writes the tracker model file. sparse / sparse_cfg: null for the No Motion Prior ablation.
inline void write_model_bundle(const std::string& path, const model::SequenceModel<float>& seq, const model::Config& seq_cfg,
                               const model::SparseMotionEncoder<float>* sparse, const model::Config* sparse_cfg,
                               std::map<std::string, std::string> extra = {}) {
    detail::check_bundle_models(seq, sparse, "export '" + path + "'");
    if (sparse && !sparse_cfg) fail("export '", path, "': a sparse encoder needs its config");
    for (const char* k : {"model", "tracker_format", "tracker_format_version", "sparse_config", "body", "feature_layout", "fps",
                          "sequence_window", "encoder_window", "motion_embedding"})
        if (extra.count(k)) fail("export '", path, "': metadata key '", k, "' is reserved");
    extra[model::kModelKindKey] = kTrackerModelKind;
    extra["tracker_format"] = kTrackerFormat;
    extra["tracker_format_version"] = std::to_string(kTrackerFormatVersion);
    extra["sparse_config"] = sparse ? model::to_json(*sparse_cfg).dump() : std::string();
    extra["body"] = body::body_model_name(seq_cfg.body);
    extra["feature_layout"] = kFeatureLayout;
    extra["fps"] = "30";
    extra["sequence_window"] = std::to_string(seq_cfg.window);
    extra["encoder_window"] = std::to_string(sparse ? sparse->window() : 0);
    extra["motion_embedding"] = seq.uses_motion_embedding() ? "true" : "false";
    io::SafetensorsWriter w;
    for (const auto& [k, v] : io::weights_metadata(model::to_json(seq_cfg), extra)) w.set_metadata(k, v);
    for (const auto& p : seq.store().entries()) w.add(kSequencePrefix + p.name, p.value);
    if (sparse)
        for (const auto& p : sparse->store().entries()) w.add(kSparsePrefix + p.name, p.value);
    w.write(path);
}

// Loads and validates a tracker model file (see the top of this file for what is checked).
inline ModelBundle load_model_bundle(const std::string& path) {
    const io::SafetensorsFile f = io::SafetensorsFile::open(path);
    const io::WeightsInfo info = io::weights_info(f);
    const auto& m = info.metadata;
    const std::string file = path;
    auto bad = [&file](const std::string& field, const std::string& problem) {
        fail("tracker model '", file, "': ", field, ": ", problem);
    };
    if (!m.count("tracker_format")) {
        const std::string kind = model::weights_kind(info);
        bad("__metadata__ 'tracker_format'", "missing (not a tracker model file" +
                                                 (kind.empty() ? std::string(")") : "; it holds a " + kind + ", use `sparsepose export`)"));
    }
    if (m.at("tracker_format") != kTrackerFormat)
        bad("__metadata__ 'tracker_format'", "must be \"" + std::string(kTrackerFormat) + "\", found \"" + m.at("tracker_format") + "\"");
    const int64_t version = detail::meta_integer(m, "tracker_format_version", file);
    if (version < 1 || version > kTrackerFormatVersion)
        bad("__metadata__ 'tracker_format_version'", std::to_string(version) + " is not supported (this build reads version " +
                                                         std::to_string(kTrackerFormatVersion) + ")");
    if (info.format != io::kFormatName) bad("__metadata__ 'format'", "must be \"sparsepose\", found \"" + info.format + "\"");
    if (model::weights_kind(info) != kTrackerModelKind)
        bad("__metadata__ 'model'", "must be \"" + std::string(kTrackerModelKind) + "\", found \"" + model::weights_kind(info) + "\"");
    ModelBundle b;
    b.path = path;
    b.metadata = m;
    if (info.config.empty()) bad("__metadata__ 'config'", "missing (the sequence model's config)");
    b.seq_config = model::parse_config(info.config, path + " (stored config)");
    const std::string layout = detail::meta_or_fail(m, "feature_layout", file);
    if (layout != kFeatureLayout) bad("__metadata__ 'feature_layout'", "must be \"paper\", found \"" + layout + "\"");
    const std::string body_name = detail::meta_or_fail(m, "body", file);
    if (body_name != "neutral" && body_name != "male" && body_name != "female")
        bad("__metadata__ 'body'", "unknown body '" + body_name + "' (expected neutral, male or female)");
    if (body::parse_body_model(body_name) != b.seq_config.body)
        bad("__metadata__ 'body'", "'" + body_name + "' differs from the config's body '" + body::body_model_name(b.seq_config.body) + "'");
    b.skeleton = body::Skeleton::make(b.seq_config.body);
    const std::string fps = detail::meta_or_fail(m, "fps", file);
    if (fps != "30") bad("__metadata__ 'fps'", "must be \"30\" (the models run at 30 fps), found \"" + fps + "\"");
    const int64_t S = detail::meta_integer(m, "sequence_window", file);
    if (S != b.seq_config.window)
        bad("__metadata__ 'sequence_window'", std::to_string(S) + " differs from the config's window " + std::to_string(b.seq_config.window));
    const bool emb = b.seq_config.model.sequence.motion_embedding;
    const std::string me = detail::meta_or_fail(m, "motion_embedding", file);
    if (me != (emb ? "true" : "false"))
        bad("__metadata__ 'motion_embedding'", "\"" + me + "\" contradicts the config (motion_embedding = " + (emb ? "true" : "false") + ")");
    // No tensor outside the two prefixes.
    for (const auto& e : f.entries())
        if (e.name.rfind(kSequencePrefix, 0) != 0 && e.name.rfind(kSparsePrefix, 0) != 0)
            bad("tensor '" + e.name + "'", "unexpected (tensor names start with sequence_model. or sparse_encoder.)");
    if (!emb)
        for (const auto& e : f.entries())
            if (e.name.rfind(kSparsePrefix, 0) == 0)
                bad("tensor '" + e.name + "'", "unexpected: the No Motion Prior model (motion_embedding = false) has no sparse encoder");
    // The configs decide what is allocated; a file that stores far fewer values than its config describes
    // is refused before that (a small file must not make the reader allocate a large model).
    auto stored_values = [&](const char* prefix) {
        double n = 0;
        for (const auto& e : f.entries())
            if (e.name.rfind(prefix, 0) == 0) n += static_cast<double>(e.numel());
        return n;
    };
    auto check_stored = [&](const char* what, double rough, const char* prefix) {
        const double stored = stored_values(prefix);
        if (rough > 4 * stored + 1048576)
            bad(what, "the stored config describes about " + std::to_string(static_cast<int64_t>(rough)) +
                          " parameters, but the file holds only " + std::to_string(static_cast<int64_t>(stored)) +
                          " values under '" + prefix + "'");
    };
    check_stored("sequence model", model::rough_lstm_parameters(b.seq_config.model.sequence), kSequencePrefix);
    auto seq = std::make_shared<model::SequenceModel<float>>(b.seq_config);
    try {
        io::load_parameters(f, seq->store(), kSequencePrefix);
    } catch (const Error& e) {
        bad("sequence model", e.what());
    }
    b.seq = seq;
    const int64_t W = detail::meta_integer(m, "encoder_window", file);
    if (emb) {
        const std::string sc = detail::meta_or_fail(m, "sparse_config", file);
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(sc);
        } catch (const nlohmann::json::exception& e) {
            bad("__metadata__ 'sparse_config'", std::string("not valid JSON (") + e.what() + ")");
        }
        b.sparse_config = model::parse_config(j, path + " (stored sparse_config)");
        if (W != b.sparse_config.window)
            bad("__metadata__ 'encoder_window'", std::to_string(W) + " differs from sparse_config's window " +
                                                     std::to_string(b.sparse_config.window));
        if (b.sparse_config.model.sparse.d_model != b.seq_config.model.sparse.d_model)
            bad("__metadata__ 'sparse_config'", "model.sparse.d_model " + std::to_string(b.sparse_config.model.sparse.d_model) +
                                                    " does not match the sequence model's latent size " +
                                                    std::to_string(b.seq_config.model.sparse.d_model));
        check_stored("sparse encoder", model::rough_transformer_parameters(b.sparse_config.model.sparse, 1), kSparsePrefix);
        auto sp = std::make_shared<model::SparseMotionEncoder<float>>(b.sparse_config);
        try {
            io::load_parameters(f, sp->store(), kSparsePrefix);
        } catch (const Error& e) {
            bad("sparse encoder", e.what());
        }
        b.sparse = sp;
    } else {
        b.sparse_config = b.seq_config;
        if (W != 0) bad("__metadata__ 'encoder_window'", "must be 0 for a model without a sparse encoder, found " + std::to_string(W));
    }
    return b;
}

}  // namespace sparsepose::runtime
