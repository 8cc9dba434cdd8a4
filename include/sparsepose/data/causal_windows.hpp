#pragma once
// The causal windows of consecutive frames of one sequence, as every causal predictor reads them (eval's
// predictors, the sparse encoder's per-frame latents): window b ends at frame first + b and covers frames
// first + b - L + 1 .. first + b; frames before 0 repeat frame 0 (the start padding of data/windows.hpp).
//
//   causal_windows(frames [N, F], first, count, L) -> [count, L, F]
#include <algorithm>
#include <cstdint>

#include "../core/error.hpp"
#include "../core/tensor.hpp"

namespace sparsepose::data {

template <class T>
Tensor<T> causal_windows(const Tensor<T>& frames, int64_t first, int64_t count, int64_t length) {
    if (frames.rank() != 2) fail("causal_windows: frames must be [N, F], got ", frames.shape().str());
    const int64_t n = frames.dim(0), F = frames.dim(1);
    if (length < 1) fail("causal_windows: window length ", length, " must be at least 1");
    if (first < 0 || count < 0 || first + count > n)
        fail("causal_windows: windows ending at frames ", first, " .. ", first + count - 1, " of a sequence of ", n);
    Tensor<T> out(Shape{count, length, F});
    for (int64_t b = 0; b < count; ++b)
        for (int64_t k = 0; k < length; ++k) {
            const int64_t t = std::max<int64_t>(first + b - (length - 1) + k, 0);  // padded by frame 0
            std::copy(frames.data() + t * F, frames.data() + (t + 1) * F, out.data() + (b * length + k) * F);
        }
    return out;
}

}  // namespace sparsepose::data
