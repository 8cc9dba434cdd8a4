#pragma once
// A Predictor (evaluate.hpp) that runs a sequence through the tracker's per-frame path,
// runtime::StreamingPipeline, frame by frame from a cold start: what `eval --precision bf16` uses, so that the
// bf16 weights are measured on the code the tracker runs. At fp32 it equals SequenceModelPredictor within
// float rounding (tests/test_eval.cpp); eval's fp32 default keeps SequenceModelPredictor (batched, faster).
#include <algorithm>
#include <cstdint>

#include "../runtime/pipeline.hpp"
#include "evaluate.hpp"

namespace sparsepose::eval {

// The pipeline is borrowed (it must outlive the predictor) and reset before every sequence.
inline Predictor pipeline_predictor(runtime::StreamingPipeline& pipeline) {
    if (pipeline.streams() != 1) fail("eval: pipeline_predictor needs a single-stream pipeline, got ", pipeline.streams());
    return [&pipeline](const EvalSequence& s) {
        const int64_t n = s.sparse.dim(0), F = data::kSparseDim;
        if (s.sparse.rank() != 2 || s.sparse.dim(1) != F || n < 1)
            fail("eval: sparse signals must be [N, 54] with N >= 1, got ", s.sparse.shape().str());
        pipeline.reset();
        Tensor<float> x6(Shape{n, model::kPoseDim});
        for (int64_t t = 0; t < n; ++t) {
            const float* y = pipeline.step(s.sparse.data() + t * F);
            std::copy(y, y + model::kPoseDim, x6.data() + t * model::kPoseDim);
        }
        return rot6d_to_rotations(x6.data(), n);
    };
}

}  // namespace sparsepose::eval
