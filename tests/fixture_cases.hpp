#pragma once
// Runs PyTorch fixture cases (tests/data/fixtures/torch/NAME.safetensors) through a registry of runners
// (testing/fixture_registry.hpp, the same runners as `sparsepose fixtures`), in double and in float, and
// checks every output and gradient row against the case's tolerance. Returns the number of rows checked,
// so a caller can check that none was skipped.
#include <doctest/doctest.h>

#include <filesystem>
#include <initializer_list>
#include <sparsepose/testing/fixture_registry.hpp>
#include <string>

#include "test_util.hpp"

namespace sparsepose_test {

inline int check_torch_fixture_cases(const sparsepose::fixtures::Registry& reg, std::initializer_list<const char*> names) {
    namespace fixtures = sparsepose::fixtures;
    const std::filesystem::path dir = test_data_dir() / "fixtures" / "torch";
    int rows = 0;
    for (const char* name : names) {
        const std::filesystem::path path = dir / (std::string(name) + ".safetensors");
        REQUIRE_MESSAGE(std::filesystem::exists(path), path.string());
        const fixtures::Case c = fixtures::load_case(path.string());
        for (fixtures::Precision p : {fixtures::Precision::Double, fixtures::Precision::Float}) {
            for (const fixtures::Row& r : fixtures::run_case(reg, c, p)) {
                ++rows;
                CHECK_MESSAGE(r.pass, name << " " << r.tensor << " " << fixtures::precision_name(p) << ": error "
                                           << r.error << " " << r.note);
            }
        }
    }
    return rows;
}

}  // namespace sparsepose_test
