#pragma once
// runtime::TrackerBatch: N independent trackers (one server tracking N users) whose model frames run
// together, in one step of an N-stream StreamingPipeline (pipeline.hpp): every weight product then has N
// times the rows, which the packed GEMM runs at a higher share of the CPU's peak than N single frames
// (bench_tracker --streams N measures it).
//
//   runtime::TrackerBatch batch("model.safetensors", 8, opt);   // 8 users, the same options each
//   batch.push(times, heads, lefts, rights);                     // arrays of 8, once per server tick
//   const runtime::BodyPose& p = batch.pose(3);                  // user 3's newest pose
//
// Each stream behaves exactly as its own runtime::Tracker (tracker.hpp) fed the same pushes: its own
// clock, device checks, holds, resampling to 30 fps and calibration, and its own model history (equal to
// a single Tracker within float rounding; bit for bit on the AVX kernel paths, tests/test_runtime_tracker.cpp).
// A stream with nothing new this tick is given its previous time (rejected: time_rejected, nothing runs).
// When the streams' pushes need different numbers of 30 fps ticks, the step runs as many rounds as the
// largest, each round stepping only the streams that still have a tick. Steady state allocates nothing.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "model_bundle.hpp"
#include "pipeline.hpp"
#include "tracker.hpp"

namespace sparsepose::runtime {

class TrackerBatch {
public:
    TrackerBatch(const std::string& model_path, int64_t streams, const TrackerOptions& options = {})
        : TrackerBatch(load_model_bundle(model_path), streams, options) {}
    TrackerBatch(const ModelBundle& bundle, int64_t streams, const TrackerOptions& options = {})
        : pipeline_(bundle, streams, options.precision) {
        const int64_t N = pipeline_.streams();
        trackers_.reserve(static_cast<size_t>(N));
        for (int64_t n = 0; n < N; ++n)
            trackers_.emplace_back(new Tracker(bundle, options, &pipeline_, n));
        x_.assign(static_cast<size_t>(N * data::kSparseSignalSize), 0.0f);
        active_.assign(static_cast<size_t>(N), 0);
        ticks_.assign(static_cast<size_t>(N), 0);
    }
    TrackerBatch(const TrackerBatch&) = delete;  // the trackers refer to the pipeline member
    TrackerBatch& operator=(const TrackerBatch&) = delete;

    int64_t streams() const { return pipeline_.streams(); }

    // One push per stream: times[n] and the three device poses of stream n (arrays of streams()).
    void push(const double* times, const DevicePose* heads, const DevicePose* lefts, const DevicePose* rights) {
        if (!times || !heads || !lefts || !rights)
            fail("TrackerBatch::push: null ", !times ? "times" : !heads ? "heads" : !lefts ? "lefts" : "rights",
                 " (need arrays of ", streams(), ")");
        const int64_t N = streams(), F = data::kSparseSignalSize;
        int64_t rounds = 0;
        for (int64_t n = 0; n < N; ++n) {
            ticks_[static_cast<size_t>(n)] = trackers_[static_cast<size_t>(n)]->begin_push(times[n], heads[n], lefts[n], rights[n]);
            rounds = std::max(rounds, ticks_[static_cast<size_t>(n)]);
        }
        for (int64_t r = 0; r < rounds; ++r) {
            for (int64_t n = 0; n < N; ++n) {
                const bool act = r < ticks_[static_cast<size_t>(n)];
                active_[static_cast<size_t>(n)] = act ? 1 : 0;
                if (act) trackers_[static_cast<size_t>(n)]->tick_input(r, x_.data() + n * F);
                // an idle stream keeps its last input row: finite, and ignored by the step
            }
            const float* y = pipeline_.step(x_.data(), active_.data());
            for (int64_t n = 0; n < N; ++n)
                if (active_[static_cast<size_t>(n)]) trackers_[static_cast<size_t>(n)]->tick_output(r, y + n * model::kPoseDim);
        }
        for (int64_t n = 0; n < N; ++n) trackers_[static_cast<size_t>(n)]->finish_push();
    }

    // Stream n's tracker: its pose, options, reset() and calibrate() (push() through the batch only).
    Tracker& stream(int64_t n) { return *trackers_[checked(n)]; }
    const BodyPose& pose(int64_t n) const { return trackers_[checked(n)]->pose(); }

private:
    size_t checked(int64_t n) const {
        if (n < 0 || n >= streams()) fail("TrackerBatch: stream ", n, " is not in 0 .. ", streams() - 1);
        return static_cast<size_t>(n);
    }

    StreamingPipeline pipeline_;
    std::vector<std::unique_ptr<Tracker>> trackers_;
    std::vector<float> x_;        // [N, 54] the step's inputs
    std::vector<uint8_t> active_; // [N] the streams stepped this round
    std::vector<int64_t> ticks_;  // [N] ticks of this push per stream
};

}  // namespace sparsepose::runtime
