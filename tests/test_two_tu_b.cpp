// The second translation unit of the two-unit check (test_two_tu_a.cpp): the umbrella header again.
#include <sparsepose/sparsepose.hpp>

int two_tu_b_value() {
    sparsepose::Tensor<double> t(sparsepose::Shape{7});
    t.fill(1.0);
    return static_cast<int>(t.array().sum());
}
