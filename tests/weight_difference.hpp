#pragma once
// How far trained weights a are from reference weights b (the data-parallel checks: N processes against
// one; tests/test_train_parallel.cpp with threads as processes, tests/mpi_train_check.cpp under mpirun):
//   global  ||a - b||_2 / ||b||_2 over every parameter
//   tensor  max over the tensors of max|a - b| / max|b|
// Both leave out the key third of every attention in_proj_bias: its gradient is zero in exact arithmetic
// (softmax ignores a constant added to all keys), so Adam, which divides by the gradient's size, walks it
// on rounding noise alone (values ~1e-4 after 21 steps) and two roundings walk it differently. (`global`
// included it until the layer-norm sums changed order on 2026-12-24: the tiny sparse stage's 2-process
// run then sat at 1.0e-4 of its 1-process run through that walk alone, its worst other tensor at 1.9e-7.)
// Files with different tensor names or sizes are infinitely far apart.
#include <algorithm>
#include <cmath>
#include <string>

#include <sparsepose/io/safetensors.hpp>

namespace sparsepose_test {

struct WeightDifference {
    double global = 0, tensor = 0;
};

inline WeightDifference weight_difference(const std::string& a_path, const std::string& b_path) {
    const auto a = sparsepose::io::SafetensorsFile::open(a_path), b = sparsepose::io::SafetensorsFile::open(b_path);
    constexpr WeightDifference apart{INFINITY, INFINITY};
    if (a.names() != b.names()) return apart;
    WeightDifference d;
    double num = 0, den = 0;
    for (const auto& name : b.names()) {
        const auto ta = a.tensor<double>(name), tb = b.tensor<double>(name);
        if (ta.numel() != tb.numel()) return apart;
        const bool in_proj_bias = name.size() >= 12 && name.compare(name.size() - 12, 12, "in_proj_bias") == 0;
        const int64_t e = tb.numel() / 3;
        double diff = 0, scale = 0;
        for (int64_t i = 0; i < tb.numel(); ++i) {
            const double x = ta.data()[i], y = tb.data()[i];
            if (in_proj_bias && i >= e && i < 2 * e) continue;
            num += (x - y) * (x - y);
            den += y * y;
            diff = std::max(diff, std::abs(x - y));
            scale = std::max(scale, std::abs(y));
        }
        if (scale > 0) d.tensor = std::max(d.tensor, diff / scale);
    }
    d.global = den > 0 ? std::sqrt(num / den) : std::sqrt(num);
    return d;
}

}  // namespace sparsepose_test
