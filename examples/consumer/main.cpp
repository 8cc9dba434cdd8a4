// Builds against find_package(sparsepose): one linear layer's forward and backward.
#include <iostream>
#include <sparsepose/sparsepose.hpp>

int main() {
    using namespace sparsepose;
    auto x = Var<float>::leaf(Tensor<float>::from(Shape{1, 2}, {1.0f, 2.0f}));
    auto w = Var<float>::leaf(Tensor<float>::from(Shape{1, 2}, {3.0f, 4.0f}));
    auto y = sum_all(linear(x, w));
    backward(y);
    std::cout << "sparsepose " << version_string() << ": y = " << y.value()[0] << ", dy/dw = [" << w.grad()[0]
              << ", " << w.grad()[1] << "]\n";
    return (y.value()[0] == 11.0f && w.grad()[1] == 2.0f) ? 0 : 1;
}
