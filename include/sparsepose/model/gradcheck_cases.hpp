#pragma once
// The model rows of the gradient-check table (gradcheck_table.hpp), in double:
//  - every loss of losses.hpp at a tiny shape and at a shape past the thresholds where its kernels split
//    work over threads (l2_norm_rows / mul / sum at 65536 elements, FK at 64 frames, the 6D <-> matrix
//    ops at 2048 matrices);
//  - whole tiny models (d 8, 1-2 layers, T 6-8 frames) and the three stage objectives, with every
//    trainable parameter and every differentiable data input as check inputs: a few sampled coordinates
//    per tensor plus random directions over all of them at once (the whole-graph check; the large
//    threaded objective rows check directions only, to stay fast under the sanitizers). Frozen models
//    (the prior inside the sparse and sequence objectives) are constants.
// Model rows build the models in make_inputs (a fresh model per run); the check perturbs the store's own
// memory (inputs are views of the flat value buffer, gradients land in the flat gradient buffer). Rows in
// training mode reseed the store's rng before every evaluation, so every evaluation draws the same
// dropout masks.
#include <memory>
#include <tuple>
#include <vector>

#include "../core/gradcheck.hpp"
#include "losses.hpp"

namespace sparsepose::model {

namespace detail {

using GcInputs = std::vector<GradcheckInput>;
using GcVars = std::vector<Var<double>>;

inline GradcheckCase model_case(std::string op, std::string label, std::function<GcInputs(Rng&)> make, GradcheckFn fn,
                                int max_coords, int directions, double atol = GradcheckOptions{}.atol) {
    GradcheckOptions o;
    o.max_coords = max_coords;
    o.directions = directions;
    o.atol = atol;
    return GradcheckCase{std::move(op), std::move(label), std::move(make), std::move(fn), o};
}

// Random parameter values (LayerNorm weights near 1); when `as_inputs`, the trainable ones join `in`.
inline void randomize_parameters(nn::ParameterStore<double>& store, Rng& rng, GcInputs* in) {
    for (auto& p : store.entries()) {
        const bool ln_weight = p.value.rank() == 1 && p.name.size() >= 6 &&
                               p.name.compare(p.name.size() - 6, 6, "weight") == 0;
        for (int64_t i = 0; i < p.value.numel(); ++i) p.value[i] = ln_weight ? rng.uniform(0.5, 1.5) : rng.uniform(-0.6, 0.6);
        if (in && p.trainable) in->emplace_back(p.name, p.value, p.grad);
    }
}

// A tiny model configuration: d 8, 2 heads, feed-forward 16; sequence hidden 6, embedding 4.
inline ModelConfig tiny_model(int64_t layers, double dropout, bool motion_embedding = true, int64_t d = 8) {
    ModelConfig m;
    m.prior = TransformerConfig{d, layers, 2, 2 * d, dropout, nn::Activation::gelu};
    m.sparse = m.prior;
    m.embedding_dim = 4;
    m.sequence = SequenceConfig{6, 2, dropout, motion_embedding};
    return m;
}

// Random 6D poses whose two columns are well conditioned (|a1|, |u| far from 0): rotations, scaled and
// perturbed.
inline Tensor<double> random_poses(Rng& r, const Shape& s) {
    Tensor<double> x(s);
    const int64_t n = x.numel() / 6;
    for (int64_t i = 0; i < n; ++i) {
        double* v = x.data() + 6 * i;
        for (int k = 0; k < 6; ++k) v[k] = r.uniform(-0.4, 0.4);
        v[0] += 1.0 + r.uniform(0.0, 0.5);  // a1 ~ e_x, a2 ~ e_y: far from degenerate
        v[4] += 1.0 + r.uniform(0.0, 0.5);
    }
    return x;
}

// [B, T] mask with a few zeros.
inline Tensor<double> some_frames(int64_t B, int64_t T) {
    Tensor<double> m = Tensor<double>::full(Shape{B, T}, 1.0);
    m[0] = 0.0;
    if (B * T > 3) m[B * T - 2] = 0.0;
    if (B * T > 5) m[T + 1] = 0.5;
    return m;
}

template <class M>
struct Holder {
    std::unique_ptr<M> model;
    std::unique_ptr<MotionPrior<double>> frozen;  // the frozen prior of the sparse / sequence rows
};

inline std::unique_ptr<MotionPrior<double>> frozen_prior(const ModelConfig& m, int64_t window, Rng& rng) {
    auto p = std::make_unique<MotionPrior<double>>(m, window, 17);
    randomize_parameters(p->store(), rng, nullptr);
    p->freeze();
    p->set_training(false);
    return p;
}

}  // namespace detail

// Whole-model rows reduce hundreds of outputs to one scalar of magnitude ~10, whose rounding (~1e-14)
// divided by the step (1e-6) puts ~1e-8 of noise on every numerical derivative. Gradients that are
// structurally zero (the key bias of attention: softmax ignores a per-query constant) see only that noise:
// at -O1 (the sanitizer build) it measured 1.02e-8, above the default atol 1e-8. These rows allow 1e-7;
// their real gradients are O(0.1..10) and must still meet rtol 1e-6.
inline constexpr double kWholeModelAtol = 1e-7;

// Direction-only rows over many inputs: the direction has norm ~sqrt(#inputs), so the central difference's
// truncation error (measured: it scales as h^2) needs a smaller relative step than the default 1e-6.
inline constexpr double kDirectionEps = 2.5e-7;

inline void add_model_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using detail::GcInputs;
    using detail::GcVars;
    using detail::model_case;
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);

    // ---- pose losses ----
    using MakeFn = std::function<GcInputs(Rng&)>;
    auto pose_pair = [](Shape s) -> MakeFn {
        return [s](Rng& r) { return GcInputs{{"pred", detail::random_poses(r, s)}, {"truth", detail::random_poses(r, s)}}; };
    };
    auto pos_pair = [](Shape s) -> MakeFn {
        return [s](Rng& r) { return GcInputs{{"pred", random_tensor(r, s)}, {"truth", random_tensor(r, s)}}; };
    };
    struct PoseLoss {
        const char* op;
        bool six_d;  // inputs are 6D poses [B, T, 132] (else positions [B, T, J, 3])
        std::function<Var<double>(const GcVars&, const Tensor<double>&)> fn;
    };
    const std::vector<PoseLoss> pose_losses = {
        {"rotation_loss", true, [](const GcVars& v, const Tensor<double>& m) { return rotation_loss(v[0], v[1], m); }},
        {"joint_position_loss", false,
         [](const GcVars& v, const Tensor<double>& m) { return joint_position_loss(v[0], v[1], m); }},
        {"joint_velocity_loss", false,
         [](const GcVars& v, const Tensor<double>& m) { return joint_velocity_loss(v[0], v[1], m); }},
        {"position_loss", true,
         [sk](const GcVars& v, const Tensor<double>& m) { return position_loss(v[0], v[1], m, sk); }},
        {"velocity_loss", true,
         [sk](const GcVars& v, const Tensor<double>& m) { return velocity_loss(v[0], v[1], m, sk); }},
    };
    for (const PoseLoss& L : pose_losses) {
        // tiny: B 2, T 3 (rotation_loss also with 2 joints); large: past 65536 elements and 64 FK frames
        const int64_t tb = 2, tt = 3, lb = 16, lt = 64;  // tiny and large batch / frames
        const Shape tiny = L.six_d ? Shape{tb, tt, kPoseDim} : Shape{tb, tt, 4, 3};
        // rotation_loss: 67584 elements (l2_norm_rows, mul); the FK losses: 96 frames, 2112 rotations
        const Shape large = L.op == std::string("rotation_loss") ? Shape{8, lt, kPoseDim}
                            : L.six_d                            ? Shape{2, 48, kPoseDim}
                                                                 : Shape{lb, lt, 22, 3};
        const Tensor<double> tm = detail::some_frames(tb, tt), lm = detail::some_frames(large[0], large[1]);
        auto fn = L.fn;
        table.push_back(model_case(L.op, "tiny " + tiny.str() + " with masked frames", L.six_d ? pose_pair(tiny) : pos_pair(tiny),
                                   [fn, tm](const GcVars& v) { return fn(v, tm); }, 48, 2));
        table.push_back(model_case(L.op, "large threaded " + large.str(), L.six_d ? pose_pair(large) : pos_pair(large),
                                   [fn, lm](const GcVars& v) { return fn(v, lm); }, 8, 2));
    }
    {
        const Tensor<double> m = detail::some_frames(2, 3);
        table.push_back(model_case("rotation_loss", "2 joints [2, 3, 12]", pose_pair(Shape{2, 3, 12}),
                                   [m](const GcVars& v) { return rotation_loss(v[0], v[1], m); }, 48, 2));
        const Tensor<double> none(Shape{2, 3});  // nothing counts: the loss is 0 with a zero gradient
        table.push_back(model_case("rotation_loss", "empty mask gives 0", pose_pair(Shape{2, 3, 12}),
                                   [none](const GcVars& v) { return rotation_loss(v[0], v[1], none); }, 12, 1));
    }

    // ---- L1 (AvatarPoser's loss terms) ----
    table.push_back(model_case("l1_loss", "tiny [2, 3, 5]", pos_pair(Shape{2, 3, 5}),
                               [](const GcVars& v) { return l1_loss(v[0], v[1]); }, 30, 2));
    table.push_back(model_case("l1_loss", "large threaded [16, 64, 66]", pos_pair(Shape{16, 64, 66}),
                               [](const GcVars& v) { return l1_loss(v[0], v[1]); }, 8, 2));

    // ---- latent losses ----
    auto latents = [](int64_t B, int64_t D) {
        return [=](Rng& r) { return GcInputs{{"a", random_tensor(r, Shape{B, D})}, {"b", random_tensor(r, Shape{B, D})}}; };
    };
    auto one_latent = [](int64_t B, int64_t D) {
        return [=](Rng& r) { return GcInputs{{"latent", random_tensor(r, Shape{B, D})}}; };
    };
    auto weights = [](int64_t B) {
        Tensor<double> w = Tensor<double>::full(Shape{B}, 1.0);
        w[0] = 0.0;
        if (B > 2) w[2] = 0.25;
        return w;
    };
    for (auto [B, D, label] : {std::tuple<int64_t, int64_t, const char*>{3, 5, "tiny [3, 5]"},
                               std::tuple<int64_t, int64_t, const char*>{128, 520, "large threaded [128, 520]"}}) {
        const Tensor<double> w = weights(B);
        const int coords = B > 10 ? 12 : 48;
        table.push_back(model_case("cosine_loss", std::string(label) + ", row weights", latents(B, D),
                                   [w](const GcVars& v) { return cosine_loss(v[0], v[1], w); }, coords, 2));
        Rng tr(5);
        const Tensor<double> targets = random_tensor(tr, Shape{B, D});
        table.push_back(model_case("clip_loss", label, one_latent(B, D),
                                   [targets, w](const GcVars& v) { return clip_loss(v[0], targets, w); }, coords, 2));
        table.push_back(model_case("latent_matching_loss", label, one_latent(B, D),
                                   [targets](const GcVars& v) { return latent_matching_loss(v[0], targets); }, coords, 2));
    }
    table.push_back(model_case("cosine_loss", "no weight [2, 4]", latents(2, 4),
                               [](const GcVars& v) { return cosine_loss(v[0], v[1]); }, 48, 2));

    // ---- motion loss through a frozen encoder ----
    auto motion_case = [&table](const char* label, int64_t B, int64_t T, int coords) {
        auto enc = std::make_shared<std::unique_ptr<MotionPrior<double>>>();
        auto make = [enc, B, T](Rng& r) {
            *enc = detail::frozen_prior(detail::tiny_model(1, 0.1), T, r);
            return GcInputs{{"pred", detail::random_poses(r, Shape{B, T, kPoseDim})},
                            {"truth", detail::random_poses(r, Shape{B, T, kPoseDim})}};
        };
        table.push_back(model_case("motion_loss", label, make,
                                   [enc](const GcVars& v) { return motion_loss((*enc)->encoder(), v[0], v[1]); }, coords, 3));
    };
    motion_case("tiny B 2 T 6, d 8, 1 layer", 2, 6, 24);
    motion_case("large threaded B 2 T 60 (2640 rotations)", 2, 60, 6);

    // ---- whole models along random directions ----
    using PriorH = detail::Holder<MotionPrior<double>>;
    auto prior_forward = [&table](const char* label, int64_t layers, double dropout, bool training) {
        auto h = std::make_shared<PriorH>();
        auto make = [h, layers, dropout, training](Rng& r) {
            h->model = std::make_unique<MotionPrior<double>>(detail::tiny_model(layers, dropout), 6, 3);
            h->model->set_training(training);
            GcInputs in{{"motion", detail::random_poses(r, Shape{2, 6, kPoseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h](const GcVars& v) {
            h->model->store().rng().reseed(99);
            const PriorOutput<double> o = h->model->forward(v[0]);
            return concat(std::vector<Var<double>>{reshape(o.latent, Shape{o.latent.numel()}),
                                                   reshape(o.recon, Shape{o.recon.numel()})},
                          0);
        };
        table.push_back(model_case("model.MotionPrior", label, make, fn, 3, 4, kWholeModelAtol));
    };
    prior_forward("encode + decode, 2 layers each, d 8, T 6", 2, 0.0, false);
    prior_forward("1 layer, dropout 0.2 (training)", 1, 0.2, true);

    // ---- the ACTOR-style VAE prior (Table 4): KL term, mu / sigma tokens, reparameterized z ----
    table.push_back(model_case("kl_loss", "mu, logvar [3, 5]",
                               [](Rng& r) { return GcInputs{{"mu", random_tensor(r, Shape{3, 5})}, {"logvar", random_tensor(r, Shape{3, 5})}}; },
                               [](const GcVars& v) { return kl_loss(v[0], v[1]); }, 15, 3));
    auto vae_prior = [&table, sk](const char* label, bool training, bool objective) {
        auto h = std::make_shared<PriorH>();
        auto make = [h, training](Rng& r) {
            ModelConfig m = detail::tiny_model(1, training ? 0.1 : 0.0);
            m.prior_type = PriorType::actor_vae;
            h->model = std::make_unique<MotionPrior<double>>(m, 6, 3);
            h->model->set_training(training);
            GcInputs in{{"motion", detail::random_poses(r, Shape{2, 6, kPoseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, sk, objective](const GcVars& v) {
            h->model->store().rng().reseed(99);  // the same dropout masks and eps in every evaluation
            if (objective) {
                LossConfig l;
                l.kl = 0.3;  // large enough to matter in the check
                return prior_objective(*h->model, v[0], detail::some_frames(2, 6), sk, l).total;
            }
            const PriorOutput<double> o = h->model->forward(v[0]);
            return concat(std::vector<Var<double>>{reshape(o.latent, Shape{o.latent.numel()}),
                                                   reshape(o.logvar, Shape{o.logvar.numel()}),
                                                   reshape(o.recon, Shape{o.recon.numel()})},
                          0);
        };
        table.push_back(model_case(objective ? "prior_objective" : "model.MotionPrior", label, make, fn, 3, 4, kWholeModelAtol));
    };
    vae_prior("actor_vae: mu + sigma tokens, z = mu + sigma eps (training, dropout 0.1), d 8, T 6", true, false);
    vae_prior("actor_vae eval mode (decodes mu)", false, false);
    vae_prior("actor_vae + KL 0.3 (training), B 2, T 6", true, true);

    using SparseH = detail::Holder<SparseMotionEncoder<double>>;
    {
        auto h = std::make_shared<SparseH>();
        auto make = [h](Rng& r) {
            h->model = std::make_unique<SparseMotionEncoder<double>>(detail::tiny_model(2, 0.0), 7, 3);
            h->model->set_training(false);
            GcInputs in{{"sparse", random_tensor(r, Shape{2, 7, kSparseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        table.push_back(model_case("model.SparseMotionEncoder", "2 layers, d 8, T 7", make,
                                   [h](const GcVars& v) { return h->model->forward(v[0]); }, 3, 4, kWholeModelAtol));
    }
    using SeqH = detail::Holder<SequenceModel<double>>;
    for (bool with_e : {true, false}) {
        auto h = std::make_shared<SeqH>();
        auto make = [h, with_e](Rng& r) {
            h->model = std::make_unique<SequenceModel<double>>(detail::tiny_model(1, 0.2, with_e), 3);
            h->model->set_training(true);
            GcInputs in{{"x", random_tensor(r, Shape{2, 6, kSparseDim})}};
            if (with_e) in.push_back({"latents", random_tensor(r, Shape{2, 6, 8})});
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, with_e](const GcVars& v) {
            h->model->store().rng().reseed(99);
            return h->model->forward(v[0], with_e ? v[1] : Var<double>());
        };
        table.push_back(model_case("model.SequenceModel",
                                   with_e ? "with motion embedding, LSTM 2 layers H 6, dropout 0.2 (training), S 6"
                                          : "No Motion Prior ablation, dropout 0.2 (training), S 6",
                                   make, fn, 4, 4, kWholeModelAtol));
    }

    // ---- the AvatarPoser baseline: model (training, dropout) and its objective ----
    using ApH = detail::Holder<AvatarPoser<double>>;
    auto avatarposer = [&table, sk](const char* label, bool objective, double dropout, int64_t layers) {
        auto h = std::make_shared<ApH>();
        auto truth = std::make_shared<Tensor<double>>();
        auto make = [h, truth, dropout, layers](Rng& r) {
            AvatarPoserConfig c;
            c.d_model = 8;
            c.layers = layers;
            c.heads = 2;
            c.feedforward = 16;
            c.dropout = dropout;
            c.window = 5;
            c.head_hidden = 6;
            h->model = std::make_unique<AvatarPoser<double>>(c, 3);
            h->model->set_training(dropout > 0);
            *truth = detail::random_poses(r, Shape{2, kPoseDim});
            GcInputs in{{"x", random_tensor(r, Shape{2, 5, kSparseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, truth, sk, objective](const GcVars& v) {
            h->model->store().rng().reseed(99);
            return objective ? avatarposer_objective(*h->model, v[0], *truth, sk).total : h->model->forward(v[0]);
        };
        table.push_back(model_case(objective ? "avatarposer_objective" : "model.AvatarPoser", label, make, fn, 4, 4,
                                   kWholeModelAtol));
    };
    avatarposer("d 8, 2 layers, 2 heads, ff 16, heads 6, T 5, dropout 0.2 (training)", false, 0.2, 2);
    avatarposer("0.02 L1 root + L1 joints + L1 FK positions, 1 layer, eval mode, B 2, T 5", true, 0.0, 1);

    // ---- stage objectives (model + loss composition) ----
    LossConfig all;  // every term on, so every path is checked
    all.prior_vel = 0.5;
    all.sparse_recon = 0.7;
    all.warmup = 2;
    auto clip_of = [](int64_t B, int64_t D, uint64_t seed) {
        Rng r(seed);
        auto c = std::make_shared<ClipBatch<double>>();
        c->text = random_tensor(r, Shape{B, D});
        c->image = random_tensor(r, Shape{B, D});
        c->text_weight = Tensor<double>::full(Shape{B}, 1.0);
        c->image_weight = Tensor<double>::full(Shape{B}, 1.0);
        c->text_weight[B - 1] = 0.0;  // the last window has no targets: it takes the latent-matching loss
        c->image_weight[B - 1] = 0.0;
        return c;
    };
    auto prior_obj = [&table, sk, all, clip_of](const char* label, int64_t B, int64_t T, double dropout, bool training,
                                                int coords) {
        auto h = std::make_shared<PriorH>();
        auto clip = clip_of(B, 8, 4);
        auto make = [h, B, T, dropout, training](Rng& r) {
            h->model = std::make_unique<MotionPrior<double>>(detail::tiny_model(1, dropout), T, 3);
            h->model->set_training(training);
            GcInputs in{{"motion", detail::random_poses(r, Shape{B, T, kPoseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, sk, all, clip, B, T](const GcVars& v) {
            h->model->store().rng().reseed(99);
            return prior_objective(*h->model, v[0], detail::some_frames(B, T), sk, all, clip.get()).total;
        };
        table.push_back(model_case("prior_objective", label, make, fn, coords, 4));
        if (coords == 0) table.back().options.eps = kDirectionEps;
    };
    prior_obj("Eq. 8 recon rot + pos + vel + CLIP text/image, d 8, T 6, B 3", 3, 6, 0.0, false, 3);
    prior_obj("dropout 0.1 (training), B 2", 2, 6, 0.1, true, 2);
    prior_obj("large threaded B 4 T 32 (FK 128 frames, 2816 rotations), directions only", 4, 32, 0.0, false, 0);

    auto sparse_obj = [&table, sk, all, clip_of](const char* label, int64_t B, int64_t T, bool with_clip, int coords) {
        auto h = std::make_shared<SparseH>();
        auto clip = with_clip ? clip_of(B, 8, 6) : nullptr;
        auto motion = std::make_shared<Tensor<double>>();
        auto make = [h, motion, B, T](Rng& r) {
            const ModelConfig m = detail::tiny_model(1, 0.0);
            h->model = std::make_unique<SparseMotionEncoder<double>>(m, T, 3);
            h->model->set_training(false);
            h->frozen = detail::frozen_prior(m, T, r);
            *motion = detail::random_poses(r, Shape{B, T, kPoseDim});
            GcInputs in{{"sparse", random_tensor(r, Shape{B, T, kSparseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, motion, sk, all, clip, B, T](const GcVars& v) {
            return sparse_objective(*h->model, *h->frozen, v[0], *motion, detail::some_frames(B, T), sk, all, clip.get())
                .total;
        };
        table.push_back(model_case("sparse_objective", label, make, fn, coords, 4));
        if (coords == 0) table.back().options.eps = kDirectionEps;
    };
    sparse_obj("latent matching + recon through the frozen decoder, d 8, T 6, B 2", 2, 6, false, 3);
    sparse_obj("with CLIP targets (Eq. 11-13) on 2 of 3 windows", 3, 6, true, 3);
    sparse_obj("large threaded B 4 T 32, directions only", 4, 32, false, 0);

    auto seq_obj = [&table, sk, all](const char* label, int64_t B, int64_t S, bool with_e, bool training, int coords) {
        auto h = std::make_shared<SeqH>();
        auto truth = std::make_shared<Tensor<double>>();
        auto make = [h, truth, B, S, with_e, training](Rng& r) {
            const ModelConfig m = detail::tiny_model(1, 0.2, with_e);
            h->model = std::make_unique<SequenceModel<double>>(m, 3);
            h->model->set_training(training);
            h->frozen = detail::frozen_prior(m, S, r);
            *truth = detail::random_poses(r, Shape{B, S, kPoseDim});
            GcInputs in{{"x", random_tensor(r, Shape{B, S, kSparseDim})}};
            if (with_e) in.push_back({"latents", random_tensor(r, Shape{B, S, 8})});
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, truth, sk, all, B, S, with_e](const GcVars& v) {
            h->model->store().rng().reseed(99);
            Tensor<double> real = Tensor<double>::full(Shape{B, S}, 1.0);
            for (int64_t t = 0; t < 3; ++t) real[t] = 0.0;  // window 0 starts with 3 padded frames
            return sequence_objective(*h->model, &h->frozen->encoder(), v[0], with_e ? v[1] : Var<double>(), *truth, real,
                                      sk, all)
                .total;
        };
        table.push_back(model_case("sequence_objective", label, make, fn, coords, 4));
        if (coords == 0) table.back().options.eps = kDirectionEps;
    };
    seq_obj("Eq. 15 rot + pos + vel + motion loss (frozen encoder), warm-up 2, S 8, B 2", 2, 8, true, false, 3);
    seq_obj("No Motion Prior, dropout 0.2 (training)", 2, 8, false, true, 3);
    seq_obj("large threaded B 4 S 32, directions only", 4, 32, true, false, 0);
}

}  // namespace sparsepose::model
