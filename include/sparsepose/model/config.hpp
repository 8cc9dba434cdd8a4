#pragma once
// The run configuration file (docs/config.md is the reference for every key): the top-level fields,
// the "model" part (sizes of the motion prior, the sparse motion encoder and the sequence model) and
// the "loss" part (coefficients of Eq. 8, 11-13 and 15, the warm-up). The "train" part belongs to the
// training stages: parse_config() keeps it as raw JSON (Config::train) for train/train_config.hpp.
//
//   { "format": "sparsepose-config", "version": 1, "name": "small", "seed": 1, "body": "neutral",
//     "window": 60,
//     "model": { "prior_type": "motionclip" | "actor_vae",
//                "prior":  {"d_model", "layers", "heads", "feedforward", "dropout", "activation"},
//                "sparse": {the same keys},
//                "embedding_dim": 64,
//                "sequence": {"hidden", "layers", "dropout", "motion_embedding"},
//                "avatarposer": {"d_model", "layers", "heads", "feedforward", "dropout", "window",
//                                "head_hidden"} (optional: the AvatarPoser baseline, model/avatarposer.hpp)
//                "vaehmd": {"latent", "hidden", "blocks", "window", "dropout", "beta"} (optional: only the
//                           VAE-HMD baseline's stages read it, model/vae_hmd.hpp) },
//     "loss":  { "rot", "pos", "vel", "motion", "prior_rot", "prior_pos", "prior_vel", "clip_text",
//                "clip_image", "sparse_latent", "sparse_recon", "kl", "warmup" },
//     "train": { ... } }
//
// Strictness: "format" and "version" are required; every other field is optional and defaults to the
// paper's value (the structs below). Unknown keys, wrong JSON types and impossible values are errors
// that name the file and the key path, e.g.
//   "small.json: model.prior.heads: 3 does not divide d_model 64".
// The sparse encoder's d_model must equal the prior's (its latent is matched to the prior's latent).
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "../body/skeleton.hpp"
#include "../io/input_file.hpp"
#include "../nn/transformer_config.hpp"
#include "json_reader.hpp"

namespace sparsepose::model {

inline constexpr const char* kConfigFormat = "sparsepose-config";
inline constexpr int kConfigVersion = 1;
// Size limits (docs/config.md): far above any model of the paper (d 512, 8 layers, feed-forward 1024,
// window 60), low enough that a typo (d_model 1e9) is an error naming the key, not an allocation failure.
inline constexpr int64_t kMaxWindow = 1024;           // frames; attention memory grows with window^2
inline constexpr int64_t kMaxModelWidth = 4096;       // d_model, embedding_dim, sequence.hidden
inline constexpr int64_t kMaxFeedforward = 16384;
inline constexpr int64_t kMaxLayers = 64;             // transformer or LSTM layers
inline constexpr int64_t kMaxHeads = 64;
inline constexpr double kMaxParameters = 268435456;   // 2^28, estimated over all three models (paper: ~6e7)

// One transformer stack: the full motion encoder and decoder ("prior") or the sparse encoder ("sparse").
// Paper: 8 post-norm layers, d 512, 4 heads, feed-forward 1024, GELU, dropout 0.1 (docs/design.md).
struct TransformerConfig {
    int64_t d_model = 512;
    int64_t layers = 8;
    int64_t heads = 4;
    int64_t feedforward = 1024;
    double dropout = 0.1;  // after the positional encoding, on attention weights, after each sub-layer, in FF
    nn::Activation activation = nn::Activation::gelu;

    // The nn layer configuration (post-norm, PyTorch's LayerNorm eps).
    nn::TransformerLayerConfig layer() const {
        nn::TransformerLayerConfig c;
        c.d_model = d_model;
        c.nhead = heads;
        c.dim_feedforward = feedforward;
        c.dropout = dropout;
        c.activation = activation;
        c.norm_first = false;
        c.layer_norm_eps = 1e-5;
        return c;
    }
};

// The LSTM sequence model. Paper: 3 layers, hidden 128, dropout 0.2 between layers, with E_t.
struct SequenceConfig {
    int64_t hidden = 128;
    int64_t layers = 3;
    double dropout = 0.2;
    bool motion_embedding = true;  // false: the "No Motion Prior" ablation (input X_t only, 54 wide)
};

// The motion prior's kind: MotionCLIP's auto-encoder (one latent token; the paper's prior) or, for
// Table 4's "With a Different Motion Prior", an ACTOR-style VAE (mu and sigma tokens, z = mu + sigma eps
// while training the prior, mu everywhere else; loss.kl weighs its KL term).
enum class PriorType { motionclip, actor_vae };
inline const char* prior_type_name(PriorType t) { return t == PriorType::actor_vae ? "actor_vae" : "motionclip"; }

// The AvatarPoser baseline (Table 1; Jiang et al. 2022, model/avatarposer.hpp): a linear embedding of X_t,
// a post-norm ReLU transformer encoder over the last `window` frames (no positional encoding) and two
// heads on the last token. Published sizes: d 256, 3 layers, 8 heads, feed-forward 2048 (PyTorch's
// default), dropout 0.1, window 40 ("AvatarPoser-60": 60), heads d -> 256 -> ReLU -> 6 | 126.
struct AvatarPoserConfig {
    int64_t d_model = 256;
    int64_t layers = 3;
    int64_t heads = 8;
    int64_t feedforward = 2048;
    double dropout = 0.1;
    int64_t window = 40;        // T: frame t is predicted from frames t-T+1..t
    int64_t head_hidden = 256;  // hidden width of both heads (fixed at 256 in the official code)

    nn::TransformerLayerConfig layer() const {
        nn::TransformerLayerConfig c;
        c.d_model = d_model;
        c.nhead = heads;
        c.dim_feedforward = feedforward;
        c.dropout = dropout;
        c.activation = nn::Activation::relu;  // nn.TransformerEncoderLayer's default
        c.norm_first = false;
        c.layer_norm_eps = 1e-5;
        return c;
    }
};

// The VAE-HMD baseline (Table 1; model/vae_hmd.hpp), as the paper's code builds it (VAEBasedNN): a pose
// VAE with a `latent`-dim latent and `hidden`-wide residual blocks, its decoder then frozen under an
// encoder of the last `window` frames of X. Defaults are the paper code's (latent 30, 256, 3 blocks, the
// 16-frame VAE-HMD; 60 for VAE-HMD-60, dropout 0.2 in every residual block, beta 1).
struct VaeHmdConfig {
    int64_t latent = 30;
    int64_t hidden = 256;  // the linear width; the window encoder's per-frame features are hidden / 2
    int64_t blocks = 3;    // residual blocks of the pose encoder and the decoder (the window encoder: blocks / 3)
    int64_t window = 16;   // frames the window encoder reads (1: a linear encoder of the last frame)
    double dropout = 0.2;
    double beta = 1.0;     // weight of the KL term
};

struct ModelConfig {
    PriorType prior_type = PriorType::motionclip;
    TransformerConfig prior;
    TransformerConfig sparse;
    int64_t embedding_dim = 64;  // E_t = Linear(d_model -> embedding_dim)(M*_t)
    SequenceConfig sequence;
    std::optional<AvatarPoserConfig> avatarposer;  // absent unless the config has model.avatarposer
    std::optional<VaeHmdConfig> vaehmd;  // absent unless the config has model.vaehmd
};

// Loss coefficients. Sequence stage (Eq. 15): rot, pos, vel, motion. Prior stage (Eq. 8): prior_rot,
// prior_pos, prior_vel (the reconstruction) + clip_text, clip_image (Eq. 9-10). Sparse stage: clip_text,
// clip_image (Eq. 11-13, for windows that carry CLIP targets), sparse_latent (cosine distance to the frozen
// full encoder's latent, for windows without CLIP targets) and sparse_recon (reconstruction through the
// frozen decoder, weighted by prior_rot / prior_pos / prior_vel inside). warmup: the first steps of every
// sequence-model window that the sequence losses skip.
struct LossConfig {
    double rot = 1.0;
    double pos = 1.0;
    double vel = 1.0;
    double motion = 0.1;
    double prior_rot = 1.0;
    double prior_pos = 1.0;
    double prior_vel = 0.0;
    double clip_text = 0.01;
    double clip_image = 0.01;
    double sparse_latent = 1.0;
    double sparse_recon = 0.0;
    double kl = 0.0;  // prior stage, prior_type actor_vae: weight of the KL term (ACTOR: 1e-5)
    int64_t warmup = 8;
};

struct Config {
    std::string format = kConfigFormat;
    int version = kConfigVersion;
    std::string name;  // default: the file name without directory and extension
    uint64_t seed = 1;
    body::BodyModel body = body::BodyModel::neutral;
    int64_t window = 60;  // T of the prior and the sparse encoder; S of the sequence model
    ModelConfig model;
    LossConfig loss;
    nlohmann::json train = nlohmann::json::object();  // the raw "train" part (train/train_config.hpp)
    std::string file;  // how messages name the file the config came from ("" when built in code)
};

// Rough parameter counts (attention 4 d^2 and feed-forward 2 d ff per layer, times per_layer_factor: the
// prior's encoder and its decoder of two attentions make 3; LSTM 8 h^2 per layer), only to refuse sizes
// before anything is allocated: here against kMaxParameters, in runtime::load_model_bundle against the
// values a file actually stores.
inline double rough_transformer_parameters(const TransformerConfig& t, double per_layer_factor) {
    const double d = static_cast<double>(t.d_model), ff = static_cast<double>(t.feedforward);
    return per_layer_factor * static_cast<double>(t.layers) * (4 * d * d + 2 * d * ff);
}
inline double rough_lstm_parameters(const SequenceConfig& s) {
    const double h = static_cast<double>(s.hidden);
    return 8 * h * h * static_cast<double>(s.layers);
}

namespace detail {

inline void check_positive(JsonObjectReader& r, const std::string& key, int64_t v) {
    if (v <= 0) r.fail_at(key, "must be a positive integer, got ", v);
}
inline void check_size(JsonObjectReader& r, const std::string& key, int64_t v, int64_t max) {
    check_positive(r, key, v);
    if (v > max) r.fail_at(key, v, " is more than the limit of ", max);
}
inline void check_dropout(JsonObjectReader& r, const std::string& key, double v) {
    if (!(v >= 0.0 && v < 1.0)) r.fail_at(key, "must be in [0, 1), got ", v);
}

// The transformer sizes both a TransformerConfig and an AvatarPoserConfig read: d_model, layers, heads,
// feedforward, dropout.
template <class C>
void parse_transformer_sizes(JsonObjectReader& r, C& c) {
    c.d_model = r.integer("d_model", c.d_model);
    check_size(r, "d_model", c.d_model, kMaxModelWidth);
    c.layers = r.integer("layers", c.layers);
    check_size(r, "layers", c.layers, kMaxLayers);
    c.heads = r.integer("heads", c.heads);
    check_size(r, "heads", c.heads, kMaxHeads);
    if (c.d_model % c.heads != 0) r.fail_at("heads", c.heads, " does not divide d_model ", c.d_model);
    c.feedforward = r.integer("feedforward", c.feedforward);
    check_size(r, "feedforward", c.feedforward, kMaxFeedforward);
    c.dropout = r.number("dropout", c.dropout);
    check_dropout(r, "dropout", c.dropout);
}

inline TransformerConfig parse_transformer(JsonObjectReader r) {
    TransformerConfig c;
    parse_transformer_sizes(r, c);
    const std::string act = r.text("activation", nn::activation_name(c.activation));
    if (act != "relu" && act != "gelu" && act != "gelu_tanh")
        r.fail_at("activation", "unknown activation '", act, "' (expected relu, gelu or gelu_tanh)");
    c.activation = nn::parse_activation(act);
    r.finish();
    return c;
}

inline SequenceConfig parse_sequence(JsonObjectReader r) {
    SequenceConfig c;
    c.hidden = r.integer("hidden", c.hidden);
    check_size(r, "hidden", c.hidden, kMaxModelWidth);
    c.layers = r.integer("layers", c.layers);
    check_size(r, "layers", c.layers, kMaxLayers);
    c.dropout = r.number("dropout", c.dropout);
    check_dropout(r, "dropout", c.dropout);
    c.motion_embedding = r.boolean("motion_embedding", c.motion_embedding);
    r.finish();
    return c;
}

inline AvatarPoserConfig parse_avatarposer(JsonObjectReader r) {
    AvatarPoserConfig c;
    parse_transformer_sizes(r, c);
    c.window = r.integer("window", c.window);
    if (c.window < 1 || c.window > kMaxWindow) r.fail_at("window", c.window, " must be in [1, ", kMaxWindow, "]");
    c.head_hidden = r.integer("head_hidden", c.head_hidden);
    check_size(r, "head_hidden", c.head_hidden, kMaxModelWidth);
    r.finish();
    return c;
}

inline VaeHmdConfig parse_vaehmd(JsonObjectReader r) {
    VaeHmdConfig c;
    c.latent = r.integer("latent", c.latent);
    check_size(r, "latent", c.latent, kMaxModelWidth);
    c.hidden = r.integer("hidden", c.hidden);
    check_size(r, "hidden", c.hidden, kMaxModelWidth);
    if (c.hidden % 8 != 0)
        r.fail_at("hidden", c.hidden, " must be a multiple of 8 (the window encoder's hidden / 2 features are pooled twice by 2)");
    c.blocks = r.integer("blocks", c.blocks);
    check_size(r, "blocks", c.blocks, kMaxLayers);
    c.window = r.integer("window", c.window);
    check_size(r, "window", c.window, kMaxWindow);
    c.dropout = r.number("dropout", c.dropout);
    check_dropout(r, "dropout", c.dropout);
    c.beta = r.number("beta", c.beta);
    if (!(c.beta >= 0.0) || !std::isfinite(c.beta)) r.fail_at("beta", "must be a finite number >= 0, got ", c.beta);
    r.finish();
    return c;
}

inline ModelConfig parse_model(JsonObjectReader r) {
    ModelConfig m;
    const std::string type = r.text("prior_type", prior_type_name(m.prior_type));
    if (type != "motionclip" && type != "actor_vae")
        r.fail_at("prior_type", "unknown prior type '", type, "' (expected motionclip or actor_vae)");
    m.prior_type = type == "actor_vae" ? PriorType::actor_vae : PriorType::motionclip;
    m.prior = parse_transformer(r.object("prior"));
    m.sparse = parse_transformer(r.object("sparse"));
    if (m.sparse.d_model != m.prior.d_model)
        fail(r.file(), ": ", r.key_path("sparse.d_model"), ": ", m.sparse.d_model, " must equal ",
             r.key_path("prior.d_model"), " ", m.prior.d_model, " (the sparse latent is matched to the prior's latent)");
    m.embedding_dim = r.integer("embedding_dim", m.embedding_dim);
    check_size(r, "embedding_dim", m.embedding_dim, kMaxModelWidth);
    m.sequence = parse_sequence(r.object("sequence"));
    if (r.has("avatarposer")) m.avatarposer = parse_avatarposer(r.object("avatarposer"));
    if (r.has("vaehmd")) m.vaehmd = parse_vaehmd(r.object("vaehmd"));
    double params = rough_transformer_parameters(m.prior, 3) + rough_transformer_parameters(m.sparse, 1) +
                    rough_lstm_parameters(m.sequence);
    if (m.avatarposer) {
        const AvatarPoserConfig& a = *m.avatarposer;
        TransformerConfig t;
        t.d_model = a.d_model;
        t.layers = a.layers;
        t.feedforward = a.feedforward;
        params += rough_transformer_parameters(t, 1) + static_cast<double>(a.head_hidden) * static_cast<double>(a.d_model + 132);
    }
    if (params > kMaxParameters)
        fail(r.file(), ": ", r.path().empty() ? std::string("model") : r.path(), ": the models would have about ", params,
             " parameters, more than the limit of ", kMaxParameters, " (reduce d_model, feedforward or layers)");
    r.finish();
    return m;
}

inline LossConfig parse_loss(JsonObjectReader r, int64_t window) {
    LossConfig c;
    auto coef = [&r](const char* key, double& v) {
        v = r.number(key, v);
        if (!(v >= 0.0) || !std::isfinite(v)) r.fail_at(key, "must be a finite coefficient >= 0, got ", v);
    };
    coef("rot", c.rot);
    coef("pos", c.pos);
    coef("vel", c.vel);
    coef("motion", c.motion);
    coef("prior_rot", c.prior_rot);
    coef("prior_pos", c.prior_pos);
    coef("prior_vel", c.prior_vel);
    coef("clip_text", c.clip_text);
    coef("clip_image", c.clip_image);
    coef("sparse_latent", c.sparse_latent);
    coef("sparse_recon", c.sparse_recon);
    coef("kl", c.kl);
    c.warmup = r.integer("warmup", c.warmup);
    if (c.warmup < 0 || c.warmup >= window)
        r.fail_at("warmup", c.warmup, " must be in [0, window) = [0, ", window, ") (some frames must count)");
    r.finish();
    return c;
}

inline std::string file_stem(const std::string& file) {
    std::string s = file;
    const size_t slash = s.find_last_of("/\\");
    if (slash != std::string::npos) s = s.substr(slash + 1);
    const size_t dot = s.find_last_of('.');
    if (dot != std::string::npos && dot > 0) s = s.substr(0, dot);
    return s;
}

}  // namespace detail

// Parses and validates a whole config object; `file` names it in messages (e.g. the path given).
inline Config parse_config(const nlohmann::json& j, const std::string& file) {
    if (!j.is_object()) fail(file, ": a config must be a JSON object, got ", JsonObjectReader::describe(j));
    JsonObjectReader r(j, file);
    Config c;
    c.file = file;
    c.format = r.text("format");
    if (c.format != kConfigFormat) r.fail_at("format", "must be \"", kConfigFormat, "\", got \"", c.format, "\"");
    const int64_t version = r.integer("version");
    if (version < 1 || version > kConfigVersion)
        r.fail_at("version", version, " is not supported (this build reads version ", kConfigVersion, ")");
    c.version = static_cast<int>(version);
    c.name = r.text("name", detail::file_stem(file));
    if (c.name.empty()) r.fail_at("name", "must not be empty");
    const int64_t seed = r.integer("seed", static_cast<int64_t>(c.seed));
    if (seed < 0) r.fail_at("seed", "must be >= 0, got ", seed);
    c.seed = static_cast<uint64_t>(seed);
    const std::string body = r.text("body", body::body_model_name(c.body));
    if (body != "neutral" && body != "male" && body != "female")
        r.fail_at("body", "unknown body '", body, "' (expected neutral, male or female)");
    c.body = body::parse_body_model(body);
    c.window = r.integer("window", c.window);
    if (c.window < 2 || c.window > kMaxWindow) r.fail_at("window", c.window, " must be in [2, ", kMaxWindow, "]");
    c.model = detail::parse_model(r.object("model"));
    c.loss = detail::parse_loss(r.object("loss"), c.window);
    if (c.loss.kl > 0 && c.model.prior_type != PriorType::actor_vae)
        fail(file, ": loss.kl: ", c.loss.kl, " needs model.prior_type \"actor_vae\" (the MotionCLIP prior has no KL term)");
    if (const nlohmann::json* t = r.raw("train")) {
        if (!t->is_object()) r.fail_at("train", "must be a JSON object, got ", JsonObjectReader::describe(*t));
        c.train = *t;
    }
    r.finish();
    return c;
}

// Reads and parses a config file (messages name `path` as given).
inline Config read_config(const std::string& path) {
    // Strict JSON (io/input_file.hpp): a duplicate key is an error, not "the last one wins".
    if (!std::ifstream(path)) fail(path, ": cannot open the config file");
    return parse_config(io::parse_json_strict(io::read_input_file(path, "config", io::kMaxConfigBytes), path), path);
}

// ---- back to JSON (stored in weights files and run directories; parse_config reads it back) --------

inline nlohmann::json to_json(const TransformerConfig& c) {
    return {{"d_model", c.d_model}, {"layers", c.layers},   {"heads", c.heads},
            {"feedforward", c.feedforward}, {"dropout", c.dropout}, {"activation", nn::activation_name(c.activation)}};
}
inline nlohmann::json to_json(const SequenceConfig& c) {
    return {{"hidden", c.hidden}, {"layers", c.layers}, {"dropout", c.dropout}, {"motion_embedding", c.motion_embedding}};
}
inline nlohmann::json to_json(const AvatarPoserConfig& c) {
    return {{"d_model", c.d_model},   {"layers", c.layers}, {"heads", c.heads},          {"feedforward", c.feedforward},
            {"dropout", c.dropout},   {"window", c.window}, {"head_hidden", c.head_hidden}};
}
inline nlohmann::json to_json(const VaeHmdConfig& c) {
    return {{"latent", c.latent}, {"hidden", c.hidden},   {"blocks", c.blocks},
            {"window", c.window}, {"dropout", c.dropout}, {"beta", c.beta}};
}
inline nlohmann::json to_json(const ModelConfig& m) {
    nlohmann::json j = {{"prior_type", prior_type_name(m.prior_type)},
                        {"prior", to_json(m.prior)},
                        {"sparse", to_json(m.sparse)},
                        {"embedding_dim", m.embedding_dim},
                        {"sequence", to_json(m.sequence)}};
    if (m.avatarposer) j["avatarposer"] = to_json(*m.avatarposer);  // only when the config has one
    if (m.vaehmd) j["vaehmd"] = to_json(*m.vaehmd);
    return j;
}
inline nlohmann::json to_json(const LossConfig& c) {
    return {{"rot", c.rot},
            {"pos", c.pos},
            {"vel", c.vel},
            {"motion", c.motion},
            {"prior_rot", c.prior_rot},
            {"prior_pos", c.prior_pos},
            {"prior_vel", c.prior_vel},
            {"clip_text", c.clip_text},
            {"clip_image", c.clip_image},
            {"sparse_latent", c.sparse_latent},
            {"sparse_recon", c.sparse_recon},
            {"kl", c.kl},
            {"warmup", c.warmup}};
}
// The whole config (train part included, as it was read).
inline nlohmann::json to_json(const Config& c) {
    return {{"format", c.format}, {"version", c.version},       {"name", c.name},
            {"seed", c.seed},     {"body", body::body_model_name(c.body)}, {"window", c.window},
            {"model", to_json(c.model)}, {"loss", to_json(c.loss)},      {"train", c.train}};
}

}  // namespace sparsepose::model
