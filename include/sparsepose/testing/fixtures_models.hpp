#pragma once
// Fixture runners for whole models (the registry of fixture_registry.hpp):
//   module "sparsepose.AvatarPoser" (tests/data/fixtures/make_avatarposer_fixture.py): model::AvatarPoser
//   with the case's `param.*` (its names are the official state_dict names, ours too: no mapping), eval
//   mode, on `input.x` [B, T, 54]; outputs `pose` [B, 132] and, against `input.truth` [B, 132], the terms of
//   model::avatarposer_objective `root`, `rot`, `pos` and its total `loss`; gradients of every parameter
//   and of `input.x`. `input.rest_joints` [22, 3] must be the config body's rest joints (checked).
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../model/avatarposer.hpp"
#include "../model/losses.hpp"
#include "fixture_registry.hpp"

namespace sparsepose::fixtures {

inline void add_model_fixture_runners(Registry& r) {
    r.add({"avatarposer", [](const Case& c) { return c.module == "sparsepose.AvatarPoser"; },
           [](const Case& c, Precision p) {
               return with_precision(p, [&](auto zero) {
                   using T = decltype(zero);
                   model::AvatarPoserConfig a;
                   a.d_model = c.cfg<int64_t>("d_model");
                   a.layers = c.cfg<int64_t>("layers");
                   a.heads = c.cfg<int64_t>("heads");
                   a.feedforward = c.cfg<int64_t>("feedforward");
                   a.window = c.cfg<int64_t>("window");
                   a.head_hidden = c.cfg<int64_t>("head_hidden");
                   a.dropout = 0.0;
                   const body::Skeleton sk = body::Skeleton::make(body::parse_body_model(c.cfg<std::string>("body")));
                   const Tensor<double>& rest = c.ref("input.rest_joints");
                   if (rest.shape() != Shape{22, 3}) fail("fixture '", c.name, "': input.rest_joints must be [22, 3]");
                   for (int64_t i = 0; i < 66; ++i)
                       if (std::abs(rest[i] - sk.rest_joints()[static_cast<size_t>(i)]) > 1e-12)
                           fail("fixture '", c.name, "': input.rest_joints differ from the ", c.cfg<std::string>("body"),
                                " body's at element ", i);
                   model::AvatarPoser<T> m(a, 0);
                   load_params(c, m.store());
                   m.set_training(false);
                   const Var<T> x = input_var<T>(c, "x");
                   const model::LossTerms<T> t = model::avatarposer_objective(m, x, c.tensor<T>("input.truth"), sk);
                   std::vector<std::pair<std::string, Var<T>>> outs = {{"pose", t.prediction}};
                   for (const auto& [name, v] : t.terms) outs.emplace_back(name, v);
                   outs.emplace_back("loss", t.total);
                   backward_upstream(c, outs);
                   std::vector<Row> rows;
                   compare_outputs(c, outs, p, rows);
                   compare_param_grads(c, m.store(), p, rows);
                   rows.push_back(compare_input_grad(c, "x", x, p));
                   return rows;
               });
           }});
}

}  // namespace sparsepose::fixtures
