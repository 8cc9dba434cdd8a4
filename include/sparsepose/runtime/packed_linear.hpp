#pragma once
// PackedLinear: a linear layer's weight [out, in] packed once for kernels::gemm_packed (the microkernel's
// panel layout, core/kernels/), and its bias (or null). The runtime (StreamingPipeline, StreamingLstm) packs
// every weight it multiplies by when it is built, through pack_linear, which checks the layer's sizes.
#include <cstdint>

#include "../core/error.hpp"
#include "../core/kernels.hpp"
#include "../nn/linear.hpp"

namespace sparsepose::runtime {

struct PackedLinear {
    kernels::PackedWeights w;
    const float* b = nullptr;  // [out] or null; points into the model's own tensor (which must outlive this)
};

// Packs w ([out, in], its name in errors) into dst, in the given precision; a clear error when the layer
// is not in -> out.
inline void pack_linear(const nn::LinearWeights<float>& w, int64_t in, int64_t out, PackedLinear& dst,
                        kernels::Precision precision) {
    if (w.in != in || w.out != out)
        fail("StreamingPipeline: model tensor '", w.name, "' must be [", out, ", ", in, "], got [", w.out, ", ", w.in,
             "]");
    kernels::pack_weights(w.weight, out, in, in, dst.w, w.name, precision);
    dst.b = w.bias;
}

}  // namespace sparsepose::runtime
