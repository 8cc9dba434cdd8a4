// The umbrella header in two translation units of one program: a missing `inline` is a link error.
#include <doctest/doctest.h>

#include <sparsepose/sparsepose.hpp>

int two_tu_b_value();

TEST_CASE("umbrella header links from two translation units") {
    sparsepose::Tensor<float> t(sparsepose::Shape{2, 2});
    t.fill(1.5f);
    CHECK(t.array().sum() == doctest::Approx(6.0));
    CHECK(two_tu_b_value() == 7);
}
