#pragma once
// The one gradient-check table: every op, layer, loss and model joins it here.
// `sparsepose gradcheck` and tests/test_gradcheck_table.cpp both run exactly this list.
#include <vector>

#include "core/gradcheck_cases.hpp"
#include "body/gradcheck_cases.hpp"
#include "nn/gradcheck_cases.hpp"
#include "model/gradcheck_cases.hpp"
#include "model/vae_hmd_gradcheck_cases.hpp"

namespace sparsepose {

inline std::vector<GradcheckCase> gradcheck_table() {
    std::vector<GradcheckCase> table;
    add_core_gradcheck_cases(table);
    body::add_body_gradcheck_cases(table);
    nn::add_nn_gradcheck_cases(table);
    model::add_model_gradcheck_cases(table);
    model::add_vaehmd_gradcheck_cases(table);
    return table;
}

}  // namespace sparsepose
