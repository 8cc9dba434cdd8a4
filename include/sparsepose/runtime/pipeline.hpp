#pragma once
// StreamingPipeline: per-frame causal inference of a tracker model (runtime/model_bundle.hpp), the
// interface the Tracker uses. step() reproduces eval::SequenceModelPredictor::predict_6d frame by frame.
// (First version: delegates to ReferencePipeline; the allocation-free fast path replaces it.)
#include <cstdint>
#include <memory>

#include "reference_pipeline.hpp"

namespace sparsepose::runtime {

class StreamingPipeline {
public:
    explicit StreamingPipeline(const ModelBundle& bundle) : bundle_(bundle), ref_(std::make_unique<ReferencePipeline>(bundle)) {}
    // Forget history; the next step() is a cold start.
    void reset() { ref_->reset(); }
    // sparse_raw: the 54 raw sparse signals X_t of the newest 30 fps frame (paper layout, internal Y-up
    // frame, as data::sparse_signal_frame gives). Returns the 132 raw 6D values (22 joints x 6, canonical
    // columns layout) for this frame; valid until the next step() / reset().
    const float* step(const float* sparse_raw) { return ref_->step(sparse_raw); }
    int64_t frames_seen() const { return ref_->frames_seen(); }
    int64_t sequence_window() const { return ref_->sequence_window(); }
    int64_t encoder_window() const { return ref_->encoder_window(); }
    const body::Skeleton& skeleton() const { return bundle_.skeleton; }
    const model::ModelConfig& config() const { return bundle_.seq_config.model; }
    const ModelBundle& bundle() const { return bundle_; }

private:
    ModelBundle bundle_;
    std::unique_ptr<ReferencePipeline> ref_;
};

}  // namespace sparsepose::runtime
