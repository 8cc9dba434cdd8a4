#pragma once
// Fixture runners for the VAE-HMD baseline (model/vae_hmd.hpp, model/vae_hmd_losses.hpp); the cases are
// written by scripts/fixtures/vaehmd_fixture.py (PyTorch 1.13, float64) into tests/data/fixtures/torch/:
//   module "vaehmd.VaeHmdPose"  config {latent, hidden, blocks}: the pose VAE in eval mode, z = mu
//       (mu, logvar, recon) = model(input.pose)
//   module "vaehmd.VaeHmd"      config {latent, hidden, blocks, window}: the window encoder (conv blocks
//       included) and the decoder in eval mode, z = mu + exp(logvar / 2) input.eps (the --sample-z path)
//       (mu, logvar, recon) = model(input.x, eps = input.eps)
//   module "vaehmd.objective"   config {beta}: (pos, rot, kl, total) = vaehmd_objective of input.recon,
//       input.mu, input.logvar against input.truth, FK with input.rest_joints (must be our neutral body's)
// Parameters are `param.<our state_dict name>`; every output, grad.input and grad.param is compared.
#include <string>

#include "../body/skeleton.hpp"
#include "../model/vae_hmd.hpp"
#include "../model/vae_hmd_losses.hpp"
#include "fixture_registry.hpp"

namespace sparsepose::fixtures {

namespace detail {

inline model::VaeHmdConfig vaehmd_fixture_config(const Case& c, int64_t window) {
    model::VaeHmdConfig v;
    v.latent = c.config.at("latent").get<int64_t>();
    v.hidden = c.config.at("hidden").get<int64_t>();
    v.blocks = c.config.at("blocks").get<int64_t>();
    v.window = window;
    v.dropout = 0.0;
    return v;
}

template <class T, class M>
std::vector<Row> vaehmd_model_rows(const Case& c, Precision p, M& m, const Var<T>& input, const char* input_name,
                                   const Tensor<T>* eps) {
    load_params(c, m.store());
    m.set_training(false);
    const model::VaeHmdOutput<T> o = m.forward(input, eps);
    const std::vector<std::pair<std::string, Var<T>>> outs = {{"mu", o.mu}, {"logvar", o.logvar}, {"recon", o.recon}};
    std::vector<Row> rows;
    compare_outputs<T>(c, outs, p, rows);
    backward_upstream<T>(c, outs);
    rows.push_back(compare_input_grad(c, input_name, input, p));
    compare_param_grads(c, m.store(), p, rows);
    return rows;
}

}  // namespace detail

inline void add_vaehmd_fixture_runners(Registry& r) {
    r.add({"vaehmd.pose", [](const Case& c) { return c.module == "vaehmd.VaeHmdPose"; },
           [](const Case& c, Precision p) {
               return with_precision(p, [&](auto tag) {
                   using T = decltype(tag);
                   model::VaeHmdPose<T> m(detail::vaehmd_fixture_config(c, 1), 0);
                   return detail::vaehmd_model_rows<T>(c, p, m, input_var<T>(c, "pose"), "pose", nullptr);
               });
           }});
    r.add({"vaehmd.window", [](const Case& c) { return c.module == "vaehmd.VaeHmd"; },
           [](const Case& c, Precision p) {
               return with_precision(p, [&](auto tag) {
                   using T = decltype(tag);
                   model::VaeHmd<T> m(detail::vaehmd_fixture_config(c, c.config.at("window").get<int64_t>()), 0);
                   const Tensor<T> eps = c.tensor<T>("input.eps");
                   return detail::vaehmd_model_rows<T>(c, p, m, input_var<T>(c, "x"), "x", &eps);
               });
           }});
    r.add({"vaehmd.objective", [](const Case& c) { return c.module == "vaehmd.objective"; },
           [](const Case& c, Precision p) {
               return with_precision(p, [&](auto tag) {
                   using T = decltype(tag);
                   const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
                   const Tensor<double>& rest = c.ref("input.rest_joints");
                   for (int64_t i = 0; i < rest.numel(); ++i)
                       if (std::abs(rest[i] - sk.data()[i]) > 1e-12)
                           fail("fixture '", c.name, "': input.rest_joints are not the neutral body's rest joints");
                   model::VaeHmdOutput<T> o;
                   o.recon = input_var<T>(c, "recon");
                   o.mu = input_var<T>(c, "mu");
                   o.logvar = input_var<T>(c, "logvar");
                   const model::LossTerms<T> t =
                       model::vaehmd_objective(o, c.tensor<T>("input.truth"), sk, c.config.at("beta").get<double>());
                   std::vector<std::pair<std::string, Var<T>>> outs;
                   for (const char* k : {"pos", "rot", "kl"}) {
                       for (const auto& term : t.terms)
                           if (term.first == k) outs.emplace_back(k, reshape(term.second, Shape{1}));
                   }
                   outs.emplace_back("total", reshape(t.total, Shape{1}));
                   std::vector<Row> rows;
                   compare_outputs<T>(c, outs, p, rows);
                   backward_upstream<T>(c, outs);
                   for (const char* k : {"recon", "mu", "logvar"}) {
                       const Var<T>& leaf = std::string(k) == "recon" ? o.recon : std::string(k) == "mu" ? o.mu : o.logvar;
                       rows.push_back(compare_input_grad(c, k, leaf, p));
                   }
                   return rows;
               });
           }});
}

}  // namespace sparsepose::fixtures
