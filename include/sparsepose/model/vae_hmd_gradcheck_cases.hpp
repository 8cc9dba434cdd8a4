#pragma once
// The VAE-HMD baseline's rows of the gradient-check table (gradcheck_table.hpp), in double: its layers
// (nn/residual_blocks.hpp: the linear and convolutional residual blocks, CoordConv1d, the pair pooling),
// its two losses and its objective (model/vae_hmd_losses.hpp), and both models whole (model/vae_hmd.hpp),
// in training mode (dropout, reparameterized z: the store's generator is reseeded before every evaluation,
// so every evaluation draws the same masks and eps). In the phase-2 rows the decoder is frozen (a constant).
#include <memory>
#include <vector>

#include "../core/gradcheck.hpp"
#include "../nn/gradcheck_cases.hpp"
#include "gradcheck_cases.hpp"
#include "vae_hmd_losses.hpp"

namespace sparsepose::model {

namespace detail {
// A tiny VAE-HMD: latent 3, hidden 8 (window-encoder features 4 -> 2 -> 1), `blocks` blocks, window W.
inline VaeHmdConfig tiny_vaehmd(int64_t window, double dropout, int64_t blocks = 2) {
    VaeHmdConfig c;
    c.latent = 3;
    c.hidden = 8;
    c.blocks = blocks;
    c.window = window;
    c.dropout = dropout;
    c.beta = 1.0;
    return c;
}
// What a model row of the table checks: the objective (phase 1 or 2) or every output, flattened.
inline Var<double> checked_output(const VaeHmdOutput<double>& o, const Tensor<double>& truth, const body::Skeleton& sk,
                                  bool objective) {
    if (objective) return vaehmd_objective(o, truth, sk, 1.0).total;
    return concat(std::vector<Var<double>>{reshape(o.mu, Shape{o.mu.numel()}), reshape(o.logvar, Shape{o.logvar.numel()}),
                                           reshape(o.recon, Shape{o.recon.numel()})},
                  0);
}
}  // namespace detail

// The objective is large (2500 x summed squared errors + 100 x summed angles: ~1e4 for random poses), so
// the rounding of one evaluation (~1e-12) over the default step (1e-6) puts ~1e-6 of noise on a
// numerical derivative; the objective rows take a 10x larger step (truncation error ~h^2, still far below).
inline constexpr double kObjectiveEps = 1e-5;

inline void add_vaehmd_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using detail::GcInputs;
    using detail::GcVars;
    using nn::detail::module_case;
    using nn::ParameterStore;
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    auto data1 = [](const char* name, Shape s) { return [=](Rng& r) { return GcInputs{{name, random_tensor(r, s)}}; }; };

    // ---- layers ----
    using LRB = nn::LinearResidualBlock<double>;
    table.push_back(module_case<LRB>(
        "nn.LinearResidualBlock", "[3, 8], dropout 0.2 (training)",
        [](ParameterStore<double>& s) { return std::make_unique<LRB>(s, "", 8, 0.2); }, data1("x", {3, 8}),
        [](const LRB& m, const GcVars& v) { return m.forward(v[0]); }, 24, 3, true));
    using CC = nn::CoordConv1d<double>;
    table.push_back(module_case<CC>(
        "nn.CoordConv1d", "[2, 4, 6]: 4 channels + the coordinate channel, kernel 3, padding 1",
        [](ParameterStore<double>& s) { return std::make_unique<CC>(s, "", 4); }, data1("x", {2, 4, 6}),
        [](const CC& m, const GcVars& v) { return m.forward(v[0]); }, 48));
    using CRB = nn::ConvResidualBlock<double>;
    table.push_back(module_case<CRB>(
        "nn.ConvResidualBlock", "[2, 3, 8], dropout 0.2 (training)",
        [](ParameterStore<double>& s) { return std::make_unique<CRB>(s, "", 3, 0.2); }, data1("x", {2, 3, 8}),
        [](const CRB& m, const GcVars& v) { return m.forward(v[0]); }, 24, 3, true));
    table.push_back(detail::model_case("nn.avg_pool_pairs", "[2, 3, 8] -> [2, 3, 4]",
                                       [](Rng& r) { return GcInputs{{"x", random_tensor(r, Shape{2, 3, 8})}}; },
                                       [](const GcVars& v) { return nn::avg_pool_pairs(v[0]); }, 24, 3));

    // ---- losses ----
    table.push_back(detail::model_case(
        "vaehmd_position_loss", "[3, 22, 3]",
        [](Rng& r) { return GcInputs{{"pred", random_tensor(r, Shape{3, 22, 3})}, {"truth", random_tensor(r, Shape{3, 22, 3})}}; },
        [](const GcVars& v) { return vaehmd_position_loss(v[0], v[1]); }, 24, 3));
    // Global rotations of random poses (FK of well-conditioned 6D, double): the angles are inside acos's range.
    auto rotations = [sk](Rng& r, int64_t B) {
        const Tensor<double> x6 = detail::random_poses(r, Shape{B, body::kNumJoints, 6});
        NoGradGuard no_grad;
        return body::forward_kinematics_6d(Var<double>::constant(x6), Var<double>(), sk).rotations.value();
    };
    table.push_back(detail::model_case(
        "vaehmd_rotation_loss", "random global rotations [2, 22, 3, 3]",
        [rotations](Rng& r) { return GcInputs{{"pred", rotations(r, 2)}, {"truth", rotations(r, 2)}}; },
        [](const GcVars& v) { return vaehmd_rotation_loss(v[0], v[1]); }, 24, 3));
    table.push_back(detail::model_case(
        "vaehmd_rotation_loss", "pred = 1.001 truth: cos > 1 - 1e-4, the linear continuation of acos",
        [rotations](Rng& r) {
            Tensor<double> t = rotations(r, 2);
            Tensor<double> p = t.clone();
            for (int64_t i = 0; i < p.numel(); ++i) p[i] *= 1.001;
            return GcInputs{{"pred", p}, {"truth", t}};
        },
        [](const GcVars& v) { return vaehmd_rotation_loss(v[0], v[1]); }, 24, 3));

    // ---- the two models and the objective ----
    using PoseH = detail::Holder<VaeHmdPose<double>>;
    auto pose_rows = [&table, sk](const char* label, bool objective) {
        auto h = std::make_shared<PoseH>();
        auto truth = std::make_shared<Tensor<double>>();
        auto make = [h, truth](Rng& r) {
            h->model = std::make_unique<VaeHmdPose<double>>(detail::tiny_vaehmd(1, 0.2), 3);
            h->model->set_training(true);
            *truth = detail::random_poses(r, Shape{3, kPoseDim});
            GcInputs in{{"pose", truth->clone()}};  // the target stays fixed while the input is perturbed
            detail::randomize_parameters(h->model->store(), r, &in);
            return in;
        };
        auto fn = [h, truth, sk, objective](const GcVars& v) {
            h->model->store().rng().reseed(99);
            return detail::checked_output(h->model->forward(v[0]), *truth, sk, objective);
        };
        table.push_back(detail::model_case(objective ? "vaehmd_objective" : "model.VaeHmdPose", label, make, fn, 3, 4,
                                           kWholeModelAtol));
        if (objective) table.back().options.eps = kObjectiveEps;
    };
    pose_rows("pose VAE, latent 3, hidden 8, 2 blocks, dropout 0.2 + z = mu + sigma eps (training), B 3", false);
    pose_rows("phase 1: 2500 pos + 100 rot + KL of the pose VAE (training), B 3", true);

    using WinH = detail::Holder<VaeHmd<double>>;
    auto window_rows = [&table, sk](const char* label, int64_t W, int64_t blocks, bool objective) {
        auto h = std::make_shared<WinH>();
        auto truth = std::make_shared<Tensor<double>>();
        auto make = [h, truth, W, blocks](Rng& r) {
            h->model = std::make_unique<VaeHmd<double>>(detail::tiny_vaehmd(W, 0.2, blocks), 3);
            h->model->freeze_decoder();
            h->model->set_training(true);
            *truth = detail::random_poses(r, Shape{2, kPoseDim});
            GcInputs in{{"x", random_tensor(r, Shape{2, W, kSparseDim})}};
            detail::randomize_parameters(h->model->store(), r, &in);  // trainable ones only: not the decoder
            return in;
        };
        auto fn = [h, truth, sk, objective](const GcVars& v) {
            h->model->store().rng().reseed(99);
            return detail::checked_output(h->model->forward(v[0]), *truth, sk, objective);
        };
        table.push_back(detail::model_case(objective ? "vaehmd_objective" : "model.VaeHmd", label, make, fn, 3, 4,
                                           kWholeModelAtol));
        if (objective) table.back().options.eps = kObjectiveEps;
    };
    window_rows("window 4: conv blocks, pools, LayerNorm, frozen decoder (training), B 2", 4, 2, false);
    window_rows("window 1: the linear encoder of one frame", 1, 2, false);
    window_rows("phase 2: window 4, 3 blocks, recon of the last frame + KL, frozen decoder (training)", 4, 3, true);
}

}  // namespace sparsepose::model
