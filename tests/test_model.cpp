// Models, losses, configs and CLIP targets of include/sparsepose/model/.
// Where expected numbers come from:
//  - parameter counts: derived by hand from the architecture (per-layer formulas below) and, at paper size,
//    from the authors' released code (the authors' MotionCLIP encoder 16,900,608 with a
//    150-wide input and two query tokens; sequence model 441,028, No Motion Prior 375,428);
//  - loss values: hand derivations on constructed inputs (stated next to each check);
//  - gradients: the gradient-check table (model/gradcheck_cases.hpp, run by test_gradcheck_table).
#include <doctest/doctest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sparsepose/model/clip_targets.hpp>
#include <sparsepose/io/safetensors_writer.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/model/losses.hpp>
#include <sparsepose/model/model_io.hpp>
#include <sparsepose/optim/adam.hpp>
#include <string>
#include "test_util.hpp"

namespace test_model {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::model;

namespace {

const std::string kSource = SPARSEPOSE_SOURCE_DIR;

nlohmann::json tiny_json() {
    return nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "t", "seed": 3, "window": 8,
      "model": {"prior": {"d_model": 8, "layers": 1, "heads": 2, "feedforward": 16},
                "sparse": {"d_model": 8, "layers": 2, "heads": 4, "feedforward": 12, "activation": "relu"},
                "embedding_dim": 4,
                "sequence": {"hidden": 6, "layers": 2}},
      "loss": {"warmup": 2}
    })");
}
Config tiny_config() { return parse_config(tiny_json(), "tiny-test.json"); }

std::string error_of(const nlohmann::json& j, const std::string& file = "x.json") {
    try {
        parse_config(j, file);
    } catch (const Error& e) {
        return e.what();
    }
    return "(no error)";
}

template <class T>
Tensor<T> random_t(Rng& r, const Shape& s, double lo = -1.0, double hi = 1.0) {
    Tensor<T> t(s);
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<T>(r.uniform(lo, hi));
    return t;
}

// Identity rotations in 6D (columns layout: R00 R10 R20 R01 R11 R21) = (1, 0, 0, 0, 1, 0) per joint.
template <class T>
Tensor<T> identity_poses(int64_t B, int64_t frames) {
    Tensor<T> x(Shape{B, frames, kPoseDim});
    for (int64_t i = 0; i < B * frames * 22; ++i) {
        x[6 * i] = T(1);
        x[6 * i + 4] = T(1);
    }
    return x;
}

// Random well-conditioned 6D poses (near identity).
template <class T>
Tensor<T> random_poses(Rng& r, int64_t B, int64_t frames) {
    Tensor<T> x = identity_poses<T>(B, frames);
    for (int64_t i = 0; i < x.numel(); ++i) x[i] += static_cast<T>(r.uniform(-0.5, 0.5));
    return x;
}

int64_t count(const nn::ParameterStore<float>& s, const std::string& prefix) {
    int64_t n = 0;
    for (const auto& p : s.entries())
        if (p.name.compare(0, prefix.size(), prefix) == 0) n += p.value.numel();
    return n;
}

// Hand-derived parameter counts (nn.Linear: out * (in + 1); LayerNorm: 2 d; attention: 4 d^2 + 4 d).
int64_t enc_layer(int64_t d, int64_t f) { return (4 * d * d + 4 * d) + (f * d + f) + (d * f + d) + 4 * d; }
int64_t dec_layer(int64_t d, int64_t f) { return 2 * (4 * d * d + 4 * d) + (f * d + f) + (d * f + d) + 6 * d; }
int64_t encoder_params(int64_t in, int64_t d, int64_t f, int64_t L) { return d * (in + 1) + d + L * enc_layer(d, f); }
int64_t decoder_params(int64_t d, int64_t f, int64_t L) { return L * dec_layer(d, f) + 132 * (d + 1); }
int64_t lstm_params(int64_t in, int64_t h, int64_t L) {
    int64_t n = 0;
    for (int64_t k = 0; k < L; ++k) n += 4 * h * ((k == 0 ? in : h) + h + 2);
    return n;
}

std::filesystem::path temp_dir(const std::string& tag) {
    auto p = std::filesystem::temp_directory_path() / ("sparsepose_test_model_" + tag + "_" + std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
    std::filesystem::create_directories(p);
    return p;
}

}  // namespace

// ---- config -------------------------------------------------------------------------------------------

TEST_CASE("config: the shipped configs parse; paper.json equals the built-in paper defaults") {
    const Config paper = read_config(kSource + "/configs/paper.json");
    Config defaults;
    defaults.model.avatarposer = AvatarPoserConfig{};  // paper.json has the baseline's block, at the published sizes
    defaults.model.vaehmd = VaeHmdConfig{};  // optional in a config; paper.json has the paper code's values
    CHECK(to_json(paper.model) == to_json(defaults.model));
    CHECK(to_json(paper.loss) == to_json(defaults.loss));
    CHECK(paper.window == 60);
    CHECK(paper.name == "paper");
    CHECK(paper.body == body::BodyModel::neutral);
    CHECK(paper.train.contains("sequence"));
    for (const char* name : {"small", "tiny"}) {
        const Config c = read_config(kSource + "/configs/" + name + ".json");
        CHECK(c.name == name);
        CHECK(c.model.sparse.d_model == c.model.prior.d_model);
        CHECK(c.model.prior.d_model % c.model.prior.heads == 0);
    }
    const Config small = read_config(kSource + "/configs/small.json");
    CHECK(small.model.prior.d_model == 64);
    CHECK(small.window == 60);
}

TEST_CASE("config: defaults for absent fields, the raw train part, and a JSON round trip") {
    const Config c = parse_config(nlohmann::json::parse(R"({"format": "sparsepose-config", "version": 1,
        "train": {"prior": {"epochs": 2}}})"),
                                  "dir/my_run.json");
    CHECK(c.name == "my_run");  // from the file name
    CHECK(c.seed == 1);
    CHECK(c.window == 60);
    CHECK(c.model.prior.d_model == 512);
    CHECK(c.model.sequence.motion_embedding);
    CHECK(c.loss.motion == doctest::Approx(0.1));
    CHECK(c.loss.clip_text == doctest::Approx(0.01));
    CHECK(c.train["prior"]["epochs"] == 2);

    const Config t = tiny_config();
    CHECK(t.model.sparse.activation == nn::Activation::relu);
    CHECK(t.model.prior.activation == nn::Activation::gelu);
    const Config back = parse_config(to_json(t), "round-trip");
    CHECK(to_json(back) == to_json(t));
}

TEST_CASE("config: errors name the file and the key path") {
    auto with = [](const std::string& pointer, const nlohmann::json& v) {
        nlohmann::json j = tiny_json();
        j[nlohmann::json::json_pointer(pointer)] = v;
        return j;
    };
    // impossible sizes
    nlohmann::json j = tiny_json();
    j["model"]["prior"]["d_model"] = 64;
    j["model"]["prior"]["heads"] = 3;
    CHECK(error_of(j, "small.json") == "small.json: model.prior.heads: 3 does not divide d_model 64");
    CHECK(error_of(with("/model/sparse/d_model", 12)).find("x.json: model.sparse.d_model: 12 must equal") == 0);
    CHECK(error_of(with("/window", 1)).find("x.json: window: 1 must be in [2,") == 0);
    CHECK(error_of(with("/loss/warmup", 8)).find("x.json: loss.warmup: 8 must be in [0, window)") == 0);
    CHECK(error_of(with("/model/prior/layers", 0)).find("x.json: model.prior.layers: must be a positive integer") == 0);
    CHECK(error_of(with("/model/sequence/dropout", 1.0)).find("x.json: model.sequence.dropout: must be in [0, 1)") == 0);
    CHECK(error_of(with("/loss/motion", -0.1)).find("x.json: loss.motion: must be a finite coefficient >= 0") == 0);
    CHECK(error_of(with("/embedding_dim", 4)).find("x.json: embedding_dim: unknown key") == 0);
    CHECK(error_of(with("/seed", -1)).find("x.json: seed: must be >= 0") == 0);
    // unknown keys at every level
    CHECK(error_of(with("/extra", 1)).find("x.json: extra: unknown key") == 0);
    CHECK(error_of(with("/model/prior/head", 2)).find("x.json: model.prior.head: unknown key (known keys of model.prior:") == 0);
    CHECK(error_of(with("/loss/rotation", 1.0)).find("x.json: loss.rotation: unknown key") == 0);
    CHECK(error_of(with("/model/sequence/hiden", 3)).find("x.json: model.sequence.hiden: unknown key") == 0);
    // wrong types
    CHECK(error_of(with("/model/prior/heads", "2")).find("x.json: model.prior.heads: must be an integer, got a JSON string") == 0);
    CHECK(error_of(with("/window", 8.0)).find("x.json: window: must be an integer") == 0);
    CHECK(error_of(with("/model/sequence/motion_embedding", 1)).find("x.json: model.sequence.motion_embedding: must be true or false") == 0);
    CHECK(error_of(with("/loss/rot", "1")).find("x.json: loss.rot: must be a number") == 0);
    CHECK(error_of(with("/model/prior", 5)).find("x.json: model.prior: must be a JSON object") == 0);
    CHECK(error_of(with("/train", nlohmann::json::array())).find("x.json: train: must be a JSON object") == 0);
    CHECK(error_of(with("/model/prior/activation", "swish")).find("x.json: model.prior.activation: unknown activation 'swish'") == 0);
    CHECK(error_of(with("/body", "robot")).find("x.json: body: unknown body 'robot'") == 0);
    // header fields
    CHECK(error_of(with("/format", "sparsepose-dataset")).find("x.json: format: must be \"sparsepose-config\"") == 0);
    CHECK(error_of(with("/version", 2)).find("x.json: version: 2 is not supported") == 0);
    nlohmann::json nf = tiny_json();
    nf.erase("format");
    CHECK(error_of(nf) == "x.json: format: missing (required)");
    CHECK(error_of(nlohmann::json::array()).find("x.json: a config must be a JSON object") == 0);
    // files
    CHECK_THROWS_WITH_AS(read_config("no/such/config.json"), doctest::Contains("no/such/config.json: cannot open"), Error);
    const auto dir = temp_dir("cfg");
    const std::string bad = (dir / "bad.json").string();
    std::ofstream(bad) << "{\"format\": ";
    CHECK_THROWS_WITH_AS(read_config(bad), doctest::Contains("bad.json: not valid JSON"), Error);
    std::filesystem::remove_all(dir);
}

// ---- parameters -----------------------------------------------------------------------------------------

TEST_CASE("models: parameter names, shapes and counts (tiny config, hand-derived formulas)") {
    const Config c = tiny_config();  // prior d 8 ff 16 1 layer; sparse d 8 ff 12 2 layers; E 4; LSTM H 6 x 2
    MotionPrior<float> prior(c);
    const auto& s = prior.store();
    CHECK(s.get("encoder.input.weight").shape() == Shape{8, 132});
    CHECK(s.get("encoder.input.bias").shape() == Shape{8});
    CHECK(s.get("encoder.latent_token").shape() == Shape{8});
    CHECK(s.get("encoder.encoder.layers.0.self_attn.in_proj_weight").shape() == Shape{24, 8});
    CHECK(s.get("encoder.encoder.layers.0.linear1.weight").shape() == Shape{16, 8});
    CHECK(s.get("encoder.encoder.layers.0.norm2.bias").shape() == Shape{8});
    CHECK(s.get("decoder.decoder.layers.0.multihead_attn.in_proj_weight").shape() == Shape{24, 8});
    CHECK(s.get("decoder.decoder.layers.0.norm3.weight").shape() == Shape{8});
    CHECK(s.get("decoder.output.weight").shape() == Shape{132, 8});
    CHECK(s.get("decoder.output.bias").shape() == Shape{132});
    CHECK_FALSE(s.contains("encoder.encoder.layers.1.norm1.weight"));
    CHECK(count(s, "encoder.") == encoder_params(132, 8, 16, 1));
    CHECK(count(s, "decoder.") == decoder_params(8, 16, 1));
    CHECK(prior.num_parameters() == encoder_params(132, 8, 16, 1) + decoder_params(8, 16, 1));

    SparseMotionEncoder<float> sparse(c);
    CHECK(sparse.store().get("input.weight").shape() == Shape{8, 54});
    CHECK(sparse.store().get("latent_token").shape() == Shape{8});
    CHECK(sparse.store().get("encoder.layers.1.linear2.weight").shape() == Shape{8, 12});
    CHECK(sparse.num_parameters() == encoder_params(54, 8, 12, 2));

    SequenceModel<float> seq(c);
    CHECK(seq.store().get("embedding.weight").shape() == Shape{4, 8});
    CHECK(seq.store().get("lstm.weight_ih_l0").shape() == Shape{24, 58});
    CHECK(seq.store().get("lstm.weight_hh_l1").shape() == Shape{24, 6});
    CHECK(seq.store().get("head.weight").shape() == Shape{132, 6});
    CHECK(seq.num_parameters() == 4 * 9 + lstm_params(58, 6, 2) + 132 * 7);

    Config nmp = c;
    nmp.model.sequence.motion_embedding = false;
    SequenceModel<float> ablation(nmp);
    CHECK_FALSE(ablation.store().contains("embedding.weight"));
    CHECK(ablation.store().get("lstm.weight_ih_l0").shape() == Shape{24, 54});
    CHECK(ablation.num_parameters() == lstm_params(54, 6, 2) + 132 * 7);
}

// The paper-size counts are in test_model_paper.cpp (a "long" test: it allocates 59 M parameters).

// ---- shapes and modes ----------------------------------------------------------------------------------

TEST_CASE("models: output shapes, partial windows and input errors") {
    const Config c = tiny_config();
    Rng r(1);
    MotionPrior<float> prior(c);
    prior.set_training(false);
    PriorOutput<float> o = prior.forward(Var<float>::constant(random_poses<float>(r, 3, 8)));
    CHECK(o.latent.shape() == Shape{3, 8});
    CHECK(o.recon.shape() == Shape{3, 8, 132});
    CHECK(prior.encode(Var<float>::constant(random_poses<float>(r, 2, 5))).shape() == Shape{2, 8});
    CHECK(prior.decode(o.latent, 3).shape() == Shape{3, 3, 132});
    CHECK_THROWS_WITH_AS(prior.encode(Var<float>::constant(random_poses<float>(r, 2, 9))),
                         doctest::Contains("1 <= T <= window 8"), Error);
    CHECK_THROWS_WITH_AS(prior.encode(Var<float>::constant(Tensor<float>(Shape{2, 4, 54}))),
                         doctest::Contains("input must be [B, T, 132]"), Error);
    CHECK_THROWS_WITH_AS(prior.decode(o.latent, 9), doctest::Contains("frames must be in [1, window 8]"), Error);
    CHECK_THROWS_WITH_AS(prior.decode(Var<float>::constant(Tensor<float>(Shape{3, 7})), 4),
                         doctest::Contains("latent must be [B, 8]"), Error);

    SparseMotionEncoder<float> sparse(c);
    CHECK(sparse.forward(Var<float>::constant(random_t<float>(r, Shape{4, 8, 54}))).shape() == Shape{4, 8});

    SequenceModel<float> seq(c);
    const Var<float> x = Var<float>::constant(random_t<float>(r, Shape{2, 5, 54}));
    const Var<float> m = Var<float>::constant(random_t<float>(r, Shape{2, 5, 8}));
    CHECK(seq.forward(x, m).shape() == Shape{2, 5, 132});
    CHECK_THROWS_WITH_AS(seq.forward(x), doctest::Contains("no latents were given"), Error);
    CHECK_THROWS_WITH_AS(seq.forward(x, Var<float>::constant(Tensor<float>(Shape{2, 4, 8}))),
                         doctest::Contains("latents must be [B, S, 8]"), Error);
    Config nmp = c;
    nmp.model.sequence.motion_embedding = false;
    SequenceModel<float> ablation(nmp);
    CHECK(ablation.forward(x).shape() == Shape{2, 5, 132});
    CHECK_THROWS_WITH_AS(ablation.forward(x, m), doctest::Contains("takes no latents"), Error);
}

TEST_CASE("models: eval mode is deterministic, training mode draws dropout, the seed fixes the init") {
    const Config c = tiny_config();  // dropout 0.1 (prior default) and 0.2 (LSTM default)
    Rng r(2);
    const Var<float> motion = Var<float>::constant(random_poses<float>(r, 2, 8));
    MotionPrior<float> prior(c);
    prior.set_training(false);
    const Tensor<float> a = prior.forward(motion).recon.value().clone();
    const Tensor<float> b = prior.forward(motion).recon.value().clone();
    CHECK((a.array() == b.array()).all());
    prior.set_training(true);
    const Tensor<float> d = prior.forward(motion).recon.value().clone();
    CHECK((a.array() - d.array()).abs().maxCoeff() > 1e-4f);

    SequenceModel<float> seq(c);
    seq.set_training(false);
    const Var<float> x = Var<float>::constant(random_t<float>(r, Shape{2, 6, 54}));
    const Var<float> m = Var<float>::constant(random_t<float>(r, Shape{2, 6, 8}));
    const Tensor<float> s1 = seq.forward(x, m).value().clone();
    CHECK((s1.array() == seq.forward(x, m).value().array()).all());
    seq.set_training(true);
    CHECK((s1.array() - seq.forward(x, m).value().array()).abs().maxCoeff() > 1e-5f);

    // the inference paths: eval mode for the call only, nothing recorded, the same values as forward in eval
    seq.set_training(true);
    const size_t tape_before = Tape<float>::active().size();
    const Tensor<float> inf = seq.infer(x.value(), m.value());
    CHECK(seq.training());
    CHECK(Tape<float>::active().size() == tape_before);
    CHECK((inf.array() == s1.array()).all());
    prior.set_training(true);
    const Tensor<float> lat = prior.encode_inference(motion.value());
    CHECK(prior.training());
    prior.set_training(false);
    CHECK((lat.array() == prior.encode(motion).value().array()).all());
    SparseMotionEncoder<float> enc(c);
    const Tensor<float> sig = random_t<float>(r, Shape{2, 8, 54});
    const Tensor<float> li = enc.infer(sig);
    CHECK(enc.training());
    enc.set_training(false);
    CHECK((li.array() == enc.forward(Var<float>::constant(sig)).value().array()).all());

    // the same seed gives the same parameters; another seed others
    MotionPrior<float> again(c);
    CHECK((again.store().values().array() == prior.store().values().array()).all());
    Config other = c;
    other.seed = 4;
    MotionPrior<float> different(other);
    CHECK((different.store().values().array() != prior.store().values().array()).any());
}

TEST_CASE("models: causal step outputs do not depend on later frames; sequence_latents pads with frame 0") {
    const Config c = tiny_config();
    Rng r(3);
    SequenceModel<float> seq(c);
    seq.set_training(false);
    Tensor<float> x = random_t<float>(r, Shape{1, 6, 54});
    Tensor<float> m = random_t<float>(r, Shape{1, 6, 8});
    const Tensor<float> full = seq.forward(Var<float>::constant(x), Var<float>::constant(m)).value().clone();
    for (int64_t k = 4 * 54; k < 6 * 54; ++k) x[k] += 1.0f;  // change frames 4 and 5 only
    const Tensor<float> changed = seq.forward(Var<float>::constant(x), Var<float>::constant(m)).value().clone();
    for (int64_t k = 0; k < 4 * 132; ++k) CHECK(changed[k] == full[k]);
    CHECK(std::fabs(changed[5 * 132] - full[5 * 132]) > 1e-6f);

    SparseMotionEncoder<float> enc(c);
    const Tensor<float> sig = random_t<float>(r, Shape{10, 54});
    const Tensor<float> lat = enc.sequence_latents(sig, 3);
    CHECK(lat.shape() == Shape{10, 8});
    CHECK(enc.training());  // restored after the eval-mode pass
    enc.set_training(false);
    auto window_at = [&](int64_t t) {  // frames t-7 .. t, frames before 0 repeat frame 0
        Tensor<float> w(Shape{1, 8, 54});
        for (int64_t k = 0; k < 8; ++k) {
            const int64_t src = std::max<int64_t>(t - 7 + k, 0);
            for (int64_t j = 0; j < 54; ++j) w[k * 54 + j] = sig[src * 54 + j];
        }
        return enc.forward(Var<float>::constant(w)).value();
    };
    for (int64_t t : {0, 3, 7, 9}) {
        const Tensor<float> e = window_at(t);
        for (int64_t j = 0; j < 8; ++j) CHECK(lat[t * 8 + j] == doctest::Approx(e[j]).epsilon(1e-5));
    }
}

TEST_CASE("models: float and double give the same outputs for the same parameters") {
    const Config c = tiny_config();
    MotionPrior<float> pf(c);
    MotionPrior<double> pd(c);
    pd.store().values().copy_from(pf.store().values().cast<double>());
    pf.set_training(false);
    pd.set_training(false);
    Rng r(4);
    const Tensor<float> x = random_poses<float>(r, 2, 8);
    const Tensor<float> yf = pf.forward(Var<float>::constant(x)).recon.value();
    const Tensor<double> yd = pd.forward(Var<double>::constant(x.cast<double>())).recon.value();
    CHECK((yf.cast<double>().array() - yd.array()).abs().maxCoeff() < 2e-5);
}

// ---- losses ----------------------------------------------------------------------------------------------

TEST_CASE("losses: values on constructed inputs (hand derivations)") {
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    // rotation_loss: one joint of one frame off by (3, 4, 0, 0, 0, 0): ||.|| = 5, mean over 22 joints = 5 / 22;
    // frames: [B 1, T 2], the other frame exact -> (5/22 + 0) / 2. With mask (1, 0): 5/22; (0, 1): 0.
    Tensor<double> t = identity_poses<double>(1, 2);
    Tensor<double> p = t.clone();
    p[6 * 3] += 3;
    p[6 * 3 + 1] += 4;
    const Var<double> P = Var<double>::constant(p), Tv = Var<double>::constant(t);
    CHECK(rotation_loss(P, Tv, all_frames<double>(1, 2)).value()[0] == doctest::Approx(5.0 / 44.0));
    CHECK(rotation_loss(P, Tv, Tensor<double>::from(Shape{1, 2}, {1, 0})).value()[0] == doctest::Approx(5.0 / 22.0));
    CHECK(rotation_loss(P, Tv, Tensor<double>::from(Shape{1, 2}, {0, 1})).value()[0] == 0.0);
    CHECK(rotation_loss(P, Tv, Tensor<double>(Shape{1, 2})).value()[0] == 0.0);  // nothing counts
    CHECK_THROWS_WITH_AS(rotation_loss(P, Tv, Tensor<double>::from(Shape{1, 2}, {1, -1})),
                         doctest::Contains("rotation_loss: mask element 1 is -1"), Error);
    CHECK_THROWS_WITH_AS(rotation_loss(P, Tv, Tensor<double>(Shape{2, 2})), doctest::Contains("must be [1, 2]"), Error);
    CHECK_THROWS_WITH_AS(rotation_loss(P, Var<double>::constant(Tensor<double>(Shape{1, 3, 132})), all_frames<double>(1, 2)),
                         doctest::Contains("same shape"), Error);

    // joint_position_loss / joint_velocity_loss: 2 joints, T 3; pred = truth + (0, 0, 1) on joint 1 at every
    // frame: L_pos = (0 + 1) / 2 = 0.5; a constant offset has zero velocity error: L_vel = 0.
    Tensor<double> q(Shape{1, 3, 2, 3});
    Rng r(5);
    for (int64_t i = 0; i < q.numel(); ++i) q[i] = r.uniform(-1, 1);
    Tensor<double> qp = q.clone();
    for (int64_t f = 0; f < 3; ++f) qp[f * 6 + 5] += 1.0;
    const Var<double> Q = Var<double>::constant(q), QP = Var<double>::constant(qp);
    CHECK(joint_position_loss(QP, Q, all_frames<double>(1, 3)).value()[0] == doctest::Approx(0.5));
    CHECK(joint_velocity_loss(QP, Q, all_frames<double>(1, 3)).value()[0] == doctest::Approx(0.0).epsilon(1e-12));
    // one frame jumps: frame 2 of joint 0 off by (2, 0, 0) -> pair (1, 2) error 2 on joint 0: (0 + 2/2) / 2 = 0.5;
    // with frame 1 masked out only pair... none counts (pairs need both frames) except (0, 1) -> excluded too -> 0.
    Tensor<double> qj = q.clone();
    qj[2 * 6 + 0] += 2.0;
    const Var<double> QJ = Var<double>::constant(qj);
    CHECK(joint_velocity_loss(QJ, Q, all_frames<double>(1, 3)).value()[0] == doctest::Approx(0.5));
    CHECK(joint_velocity_loss(QJ, Q, Tensor<double>::from(Shape{1, 3}, {1, 0, 1})).value()[0] == 0.0);

    // position_loss through FK: identical poses -> 0; a 90-degree turn of the root about +Y moves every
    // joint j to R (J_j - J_0) + J_0, so the error is mean_j ||(R - I)(J_j - J_0)|| (computed here directly).
    CHECK(position_loss(Tv, Tv, all_frames<double>(1, 2), sk).value()[0] == 0.0);
    Tensor<double> turned = t.clone();
    for (int64_t f = 0; f < 2; ++f) {  // R = [[0,0,1],[0,1,0],[-1,0,0]]: columns (0,0,-1), (0,1,0)
        double* v = turned.data() + f * 132;
        v[0] = 0;
        v[1] = 0;
        v[2] = -1;
        v[3] = 0;
        v[4] = 1;
        v[5] = 0;
    }
    double expect = 0;
    for (int j = 0; j < 22; ++j) {
        const double dx = sk.joint(j, 0) - sk.joint(0, 0), dz = sk.joint(j, 2) - sk.joint(0, 2);
        // (R - I) (dx, dy, dz) = (dz - dx, 0, -dx - dz)
        expect += std::sqrt((dz - dx) * (dz - dx) + (dx + dz) * (dx + dz)) / 22.0;
    }
    CHECK(position_loss(Var<double>::constant(turned), Tv, all_frames<double>(1, 2), sk).value()[0] ==
          doctest::Approx(expect).epsilon(1e-12));
    CHECK(velocity_loss(Var<double>::constant(turned), Tv, all_frames<double>(1, 2), sk).value()[0] ==
          doctest::Approx(0.0).epsilon(1e-12));  // the same error in both frames: no velocity error

    // cosine_loss: rows (1,0)/(0,1) -> 1, (1,1)/(2,2) -> 0, (1,0)/(-3,0) -> 2; weights (1, 1, 0) -> 0.5
    const Var<double> A = Var<double>::constant(Tensor<double>::from(Shape{3, 2}, {1, 0, 1, 1, 1, 0}));
    const Var<double> B = Var<double>::constant(Tensor<double>::from(Shape{3, 2}, {0, 1, 2, 2, -3, 0}));
    CHECK(cosine_loss(A, B).value()[0] == doctest::Approx(1.0));
    CHECK(cosine_loss(A, B, Tensor<double>::from(Shape{3}, {1, 1, 0})).value()[0] == doctest::Approx(0.5));
    CHECK(clip_loss(A, B.value(), Tensor<double>::from(Shape{3}, {0, 0, 1})).value()[0] == doctest::Approx(2.0));
    CHECK_THROWS_WITH_AS(clip_loss(A, Tensor<double>(Shape{3, 4}), Tensor<double>::full(Shape{3}, 1)),
                         doctest::Contains("must match the latents [3, 2]"), Error);

    // sequence_loss_mask: the first warm-up steps and the padded frames do not count
    const Tensor<double> real = Tensor<double>::from(Shape{2, 4}, {0, 1, 1, 1, 1, 1, 1, 1});
    const Tensor<double> m = sequence_loss_mask(real, 2);
    CHECK(std::vector<double>(m.data(), m.data() + 8) == std::vector<double>{0, 0, 1, 1, 0, 0, 1, 1});
}

TEST_CASE("losses: the motion loss is 0 for the true motion and invariant to the 6D scale (Gram-Schmidt)") {
    const Config c = tiny_config();
    MotionPrior<double> prior(c);
    prior.freeze();
    Rng r(6);
    const Tensor<double> truth = random_poses<double>(r, 2, 8);
    CHECK_THROWS_WITH_AS(motion_loss(prior.encoder(), Var<double>::constant(truth), Var<double>::constant(truth)),
                         doctest::Contains("training mode"), Error);
    prior.set_training(false);
    const Var<double> T = Var<double>::constant(truth);
    CHECK(motion_loss(prior.encoder(), T, T).value()[0] == doctest::Approx(0.0).epsilon(1e-12));
    Tensor<double> scaled = truth.clone();
    scaled.array() *= 2.5;  // both columns scaled: the same rotations after Gram-Schmidt
    CHECK(motion_loss(prior.encoder(), Var<double>::constant(scaled), T).value()[0] == doctest::Approx(0.0).epsilon(1e-12));
    const Tensor<double> other = random_poses<double>(r, 2, 8);
    const double l = motion_loss(prior.encoder(), Var<double>::constant(other), T).value()[0];
    CHECK(l > 1e-6);
    CHECK(l < 2.0);
}

TEST_CASE("objectives: terms, frozen parts receive no gradient, errors") {
    const Config c = tiny_config();
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    Rng r(7);
    const Tensor<float> motion = random_poses<float>(r, 2, 8);
    const Tensor<float> sparse_sig = random_t<float>(r, Shape{2, 8, 54});

    MotionPrior<float> prior(c);
    LossTerms<float> lp = prior_objective(prior, Var<float>::constant(motion), all_frames<float>(2, 8), sk, c.loss);
    CHECK(lp.has("rot"));
    CHECK(lp.has("pos"));
    CHECK_FALSE(lp.has("vel"));  // prior_vel = 0 by default
    CHECK_FALSE(lp.has("clip_text"));
    CHECK(lp.total_value() == doctest::Approx(lp.value("rot") + lp.value("pos")));
    CHECK(lp.prediction.shape() == Shape{2, 8, 132});
    backward(lp.total);
    CHECK(prior.store().grads().array().abs().maxCoeff() > 0);

    // the frozen prior in the sparse and sequence stages: no gradient reaches it
    prior.store().zero_grad();
    prior.freeze();
    prior.set_training(false);
    SparseMotionEncoder<float> enc(c);
    LossConfig lc = c.loss;
    lc.sparse_recon = 1.0;
    LossTerms<float> ls = sparse_objective(enc, prior, Var<float>::constant(sparse_sig), motion, all_frames<float>(2, 8),
                                           sk, lc);
    CHECK(ls.has("latent"));
    CHECK(ls.has("recon_rot"));
    CHECK(ls.has("recon_pos"));
    CHECK(ls.total_value() ==
          doctest::Approx(ls.value("latent") + ls.value("recon_rot") + ls.value("recon_pos")).epsilon(1e-5));
    backward(ls.total);
    CHECK(enc.store().grads().array().abs().maxCoeff() > 0);
    CHECK(prior.store().grads().array().abs().maxCoeff() == 0);

    SequenceModel<float> seq(c);
    const Var<float> x = Var<float>::constant(random_t<float>(r, Shape{2, 8, 54}));
    const Var<float> lat = Var<float>::constant(random_t<float>(r, Shape{2, 8, 8}));
    LossTerms<float> lq = sequence_objective(seq, &prior.encoder(), x, lat, motion, all_frames<float>(2, 8), sk, c.loss);
    for (const char* k : {"rot", "pos", "vel", "motion"}) CHECK(lq.has(k));
    CHECK(lq.total_value() == doctest::Approx(lq.value("rot") + lq.value("pos") + lq.value("vel") +
                                              0.1 * lq.value("motion"))
                                  .epsilon(1e-5));
    backward(lq.total);
    CHECK(seq.store().grads().array().abs().maxCoeff() > 0);
    CHECK(prior.store().grads().array().abs().maxCoeff() == 0);

    // the check above can fail: an unfrozen prior does receive the motion loss's gradient
    prior.store().set_trainable("", true);
    LossTerms<float> lq2 = sequence_objective(seq, &prior.encoder(), x, lat, motion, all_frames<float>(2, 8), sk, c.loss);
    backward(lq2.total);
    CHECK(prior.store().grads().array().abs().maxCoeff() > 0);
    prior.freeze();

    // warm-up: with every frame after the warm-up masked, the reconstruction terms vanish
    Tensor<float> real(Shape{2, 8});
    real[0] = 1;  // frame 0 of window 0 is real but inside the warm-up (2)
    LossConfig no_motion = c.loss;
    no_motion.motion = 0;
    LossTerms<float> lw = sequence_objective(seq, nullptr, x, lat, motion, real, sk, no_motion);
    CHECK(lw.value("rot") == 0.0);
    CHECK(lw.value("pos") == 0.0);

    // errors
    CHECK_THROWS_WITH_AS(sequence_objective(seq, nullptr, x, lat, motion, all_frames<float>(2, 8), sk, c.loss),
                         doctest::Contains("needs the frozen full motion encoder"), Error);
    LossConfig zero;
    zero.prior_rot = zero.prior_pos = zero.prior_vel = 0;
    CHECK_THROWS_WITH_AS(prior_objective(prior, Var<float>::constant(motion), all_frames<float>(2, 8), sk, zero),
                         doctest::Contains("nothing to train"), Error);
    prior.set_training(true);
    CHECK_THROWS_WITH_AS(sparse_objective(enc, prior, Var<float>::constant(sparse_sig), motion, all_frames<float>(2, 8),
                                          sk, lc),
                         doctest::Contains("training mode"), Error);
}

// ---- weights ----------------------------------------------------------------------------------------------

TEST_CASE("weights: save / load round trip of each model, wrong kind refused, stored config") {
    const Config c = tiny_config();
    Config other = c;
    other.seed = 99;
    const auto dir = temp_dir("weights");
    Rng r(8);
    const Tensor<float> motion = random_poses<float>(r, 2, 8);
    const Tensor<float> sig = random_t<float>(r, Shape{2, 8, 54});
    const Tensor<float> lat = random_t<float>(r, Shape{2, 8, 8});

    MotionPrior<float> prior(c);
    prior.set_training(false);
    const std::string pp = (dir / "prior.safetensors").string();
    save_model(pp, prior, c);
    MotionPrior<float> prior2(other);
    prior2.set_training(false);
    load_model(pp, prior2);
    CHECK((prior.forward(Var<float>::constant(motion)).recon.value().array() ==
           prior2.forward(Var<float>::constant(motion)).recon.value().array())
              .all());
    CHECK(to_json(weights_config(pp)) == to_json(c));

    SparseMotionEncoder<float> enc(c), enc2(other);
    const std::string sp = (dir / "sparse.safetensors").string();
    save_model(sp, enc, c);
    load_model(sp, enc2);
    CHECK((enc.store().values().array() == enc2.store().values().array()).all());

    SequenceModel<float> seq(c), seq2(other);
    seq.set_training(false);
    seq2.set_training(false);
    const std::string qp = (dir / "seq.safetensors").string();
    save_model(qp, seq, c);
    load_model(qp, seq2);
    CHECK((seq.forward(Var<float>::constant(sig), Var<float>::constant(lat)).value().array() ==
           seq2.forward(Var<float>::constant(sig), Var<float>::constant(lat)).value().array())
              .all());

    // a double model loads float weights (and the reverse) through the weights format
    MotionPrior<double> pd(other);
    load_model(pp, pd);
    CHECK(pd.store().values()[5] == static_cast<double>(prior.store().values()[5]));

    // wrong stage / wrong sizes: nothing is loaded
    const Tensor<float> before = seq2.store().values().clone();
    CHECK_THROWS_WITH_AS(load_model(pp, seq2), doctest::Contains("hold a motion_prior, expected a sequence_model"), Error);
    CHECK((seq2.store().values().array() == before.array()).all());
    Config nmp = c;
    nmp.model.sequence.motion_embedding = false;
    SequenceModel<float> ablation(nmp);
    CHECK_THROWS_WITH_AS(load_model(qp, ablation), doctest::Contains("do not match the model"), Error);
    std::filesystem::remove_all(dir);
}

// ---- CLIP targets -----------------------------------------------------------------------------------------

TEST_CASE("clip targets: the example file, lookups and batches") {
    const ClipTargets clip = ClipTargets::read(kSource + "/data/clip_example.safetensors");
    CHECK(clip.rows() == 12);
    CHECK(clip.dim() == 16);
    CHECK(clip.has_text());
    CHECK(clip.has_image());
    CHECK(clip.source().find("RANDOM unit vectors") != std::string::npos);
    CHECK(clip.source().find("NOT CLIP") != std::string::npos);
    for (int64_t i = 0; i < clip.rows(); ++i) {
        double n = 0;
        for (int64_t k = 0; k < 16; ++k) n += clip.text()[i * 16 + k] * clip.text()[i * 16 + k];
        CHECK(n == doctest::Approx(1.0).epsilon(1e-6));
    }
    CHECK_NOTHROW(clip.check_dim(read_config(kSource + "/configs/tiny.json").model.prior.d_model));
    CHECK_THROWS_WITH_AS(clip.check_dim(64), doctest::Contains("the embeddings are 16-d but the motion prior's latent is 64-d"),
                         Error);
    const ClipWindow w0 = clip.windows()[0];
    CHECK(clip.find(w0.sequence, w0.end) == 0);
    CHECK(clip.find(w0.sequence, w0.end + 1) == -1);
    const ClipBatch<double> b = clip.batch<double>({w0, {"no-such-sequence", 3}, clip.windows()[5]});
    CHECK(b.text.shape() == Shape{3, 16});
    CHECK(std::vector<double>(b.text_weight.data(), b.text_weight.data() + 3) == std::vector<double>{1, 0, 1});
    CHECK(b.image[2 * 16] == static_cast<double>(clip.image()[5 * 16]));  // batch row 2 = file row 5
    CHECK(b.text[16] == 0.0);
}

TEST_CASE("clip targets: writer round trip and every error path") {
    const auto dir = temp_dir("clip");
    const std::string path = (dir / "c.safetensors").string();
    Tensor<float> text = Tensor<float>::from(Shape{2, 3}, {1, 0, 0, 0, 2, 0});
    const std::vector<ClipWindow> windows = {{"a.npz", 5}, {"b.npz", 0}};
    write_clip_targets(path, windows, text, Tensor<float>(), "hand-made test vectors");
    const ClipTargets c = ClipTargets::read(path);
    CHECK(c.has_text());
    CHECK_FALSE(c.has_image());
    CHECK(c.find("b.npz", 0) == 1);
    CHECK(c.batch<float>({{"b.npz", 0}}).image.defined() == false);

    auto error_of_file = [&](const std::map<std::string, std::string>& meta, const std::vector<std::pair<std::string, Tensor<float>>>& ts) {
        io::SafetensorsWriter w;
        for (const auto& [k, v] : meta) w.set_metadata(k, v);
        for (const auto& [n, t] : ts) w.add(n, t);
        try {
            ClipTargets::from_file(io::SafetensorsFile::from_bytes(w.to_bytes(), "e.safetensors"));
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string("(no error)");
    };
    const std::map<std::string, std::string> good = {{"format", "sparsepose-clip"},
                                                      {"format_version", "1"},
                                                      {"source", "test"},
                                                      {"windows", R"([{"sequence":"a","end":1},{"sequence":"b","end":2}])"}};
    CHECK(error_of_file(good, {{"text", text}}) == "(no error)");
    auto with = [&](const std::string& k, const std::string& v) {
        auto m = good;
        if (v.empty()) m.erase(k); else m[k] = v;
        return m;
    };
    CHECK(error_of_file(with("format", "sparsepose"), {{"text", text}}).find("'format' must be 'sparsepose-clip'") != std::string::npos);
    CHECK(error_of_file(with("format_version", "2"), {{"text", text}}).find("'format_version' must be '1'") != std::string::npos);
    CHECK(error_of_file(with("source", ""), {{"text", text}}).find("'source'") != std::string::npos);
    CHECK(error_of_file(with("windows", ""), {{"text", text}}).find("'windows' is missing") != std::string::npos);
    CHECK(error_of_file(with("windows", "[1"), {{"text", text}}).find("'windows' is not valid JSON") != std::string::npos);
    CHECK(error_of_file(with("windows", R"([{"sequence":"a","end":1}])"), {{"text", text}})
              .find("lists 1 windows but the tensors have 2 rows") != std::string::npos);
    CHECK(error_of_file(with("windows", R"([{"sequence":"a","end":1},{"sequence":"a","end":1}])"), {{"text", text}})
              .find("repeats windows[0]") != std::string::npos);
    CHECK(error_of_file(with("windows", R"([{"sequence":"a","end":1},{"sequence":"b","end":"2"}])"), {{"text", text}})
              .find("windows[1] must be") != std::string::npos);
    CHECK(error_of_file(with("windows", R"([{"sequence":"a","end":1},{"sequence":"b","end":-2}])"), {{"text", text}})
              .find("end >= 0") != std::string::npos);
    CHECK(error_of_file(good, {}).find("neither a 'text' nor an 'image'") != std::string::npos);
    CHECK(error_of_file(good, {{"text", text}, {"other", text}}).find("unexpected tensor 'other'") != std::string::npos);
    CHECK(error_of_file(good, {{"text", text}, {"image", Tensor<float>(Shape{2, 4})}}).find("must have the same shape") !=
          std::string::npos);
    Tensor<float> zero_row = text.clone();
    zero_row[3] = zero_row[4] = zero_row[5] = 0;
    CHECK(error_of_file(good, {{"text", zero_row}}).find("row 1 is all zeros") != std::string::npos);
    Tensor<float> nan_row = text.clone();
    nan_row[2] = std::numeric_limits<float>::quiet_NaN();
    CHECK(error_of_file(good, {{"text", nan_row}}).find("row 0 element 2 is not finite") != std::string::npos);
    CHECK(error_of_file(good, {{"text", Tensor<float>(Shape{6})}}).find("must be [N, D]") != std::string::npos);
    CHECK_THROWS_WITH_AS(write_clip_targets(path, {{"a", 1}}, text, Tensor<float>(), "x"),
                         doctest::Contains("lists 1 windows but the tensors have 2 rows"), Error);
    std::filesystem::remove_all(dir);
}

TEST_CASE("clip targets: 10 training steps of the prior with the example file's CLIP terms") {
    // tiny.json's prior (d 16) against the example's 16-d targets; synthetic motion for the example's
    // windows (the test is about the CLIP terms' plumbing: lookup, batch, loss, gradient, optimizer).
    const Config c = read_config(kSource + "/configs/tiny.json");
    const ClipTargets clip = ClipTargets::read(kSource + "/data/clip_example.safetensors");
    clip.check_dim(c.model.prior.d_model);
    const body::Skeleton sk = body::Skeleton::make(c.body);
    std::vector<ClipWindow> batch_windows(clip.windows().begin(), clip.windows().begin() + 6);
    const ClipBatch<float> targets = clip.batch<float>(batch_windows);
    Rng r(9);
    const Tensor<float> motion = random_poses<float>(r, 6, c.window);
    MotionPrior<float> prior(c);
    prior.set_training(false);  // deterministic steps
    LossConfig loss = c.loss;
    loss.clip_text = loss.clip_image = 1.0;  // make the CLIP terms dominate so that they visibly decrease
    optim::Adam<float> opt(prior.store(), optim::adam_options(1e-2));
    double first_text = 0, last_text = 0;
    for (int step = 0; step < 10; ++step) {
        prior.store().zero_grad();
        LossTerms<float> lt = prior_objective(prior, Var<float>::constant(motion), all_frames<float>(6, c.window), sk,
                                              loss, &targets);
        REQUIRE(lt.has("clip_text"));
        REQUIRE(lt.has("clip_image"));
        if (step == 0) first_text = lt.value("clip_text");
        last_text = lt.value("clip_text");
        CHECK(std::isfinite(lt.total_value()));
        backward(lt.total);
        opt.step();
    }
    CHECK(last_text < first_text - 0.05);
}
}  // namespace test_model
