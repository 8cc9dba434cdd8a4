#pragma once
// Foot sliding: how far a foot that stands on the floor moves horizontally (docs/metrics.md).
//
//   positions: [N, 22, 3] world meters (the head-aligned prediction, or the truth for its reference value)
//   truth:     [N, 22, 3] world meters, used only for the floor height
//   result:    FrameSums with, for each frame t >= 1, sum = horizontal displacement in cm of every foot
//              joint (10, 11) in contact at t-1 AND t, count = the number of such feet (0, 1 or 2)
//
// Floor height = the minimum over all frames of the sequence of the TRUE foot joints' height (the
// grounding of the paper's code; exactly 0 for grounded data). A foot is in contact in a frame when its
// height above the floor is below contact_height_m (default 2.5 cm; at or below the floor counts as
// contact). foot_sliding_cm = total sum / total count: the mean slide per frame of contact, in cm per
// frame at the data's frame rate (x fps for cm/s). With no contact at all it is not available.
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "joint_sets.hpp"
#include "per_joint.hpp"

namespace sparsepose::eval {

struct FootSlidingOptions {
    double contact_height_m = 0.025;  // contact when height above the floor < this
    int up_axis = 1;                  // internal frame: Y up; the horizontal plane is the other two axes
};

inline void check_foot_sliding_options(const FootSlidingOptions& o) {
    if (!(o.contact_height_m > 0.0) || !std::isfinite(o.contact_height_m))
        fail("foot_sliding: contact_height_m must be positive and finite, got ", o.contact_height_m);
    if (o.up_axis < 0 || o.up_axis > 2) fail("foot_sliding: up_axis must be 0, 1 or 2, got ", o.up_axis);
}

// Minimum over frames of the true foot joints' (10, 11) height.  truth: [N, 22, 3]
inline double floor_height(const Tensor<double>& truth, int up_axis = 1) {
    if (truth.rank() != 3 || truth.dim(1) != kNumJoints || truth.dim(2) != 3 || truth.dim(0) == 0)
        fail("floor_height: positions must be [N >= 1, 22, 3], got ", truth.shape().str());
    double lo = std::numeric_limits<double>::infinity();
    for (int64_t t = 0; t < truth.dim(0); ++t)
        for (int j : foot_joints()) lo = std::min(lo, truth[(t * kNumJoints + j) * 3 + up_axis]);
    return lo;
}

inline FrameSums foot_sliding_sums(const Tensor<double>& positions, const Tensor<double>& truth,
                                   const FootSlidingOptions& options = {}) {
    check_foot_sliding_options(options);
    detail::check_same_positions("foot_sliding_sums", positions, truth);
    const double floor = floor_height(truth, options.up_axis);
    const int a0 = options.up_axis == 0 ? 1 : 0;
    const int a1 = options.up_axis == 2 ? 1 : 2;
    auto at = [&](int64_t t, int j, int k) { return positions[(t * kNumJoints + j) * 3 + k]; };
    auto contact = [&](int64_t t, int j) { return at(t, j, options.up_axis) - floor < options.contact_height_m; };
    FrameSums out(positions.dim(0));
    for (int64_t t = 1; t < positions.dim(0); ++t)
        for (int j : foot_joints()) {
            if (!contact(t - 1, j) || !contact(t, j)) continue;
            out.sum[static_cast<size_t>(t)] += std::hypot(at(t, j, a0) - at(t - 1, j, a0), at(t, j, a1) - at(t - 1, j, a1)) * kCmPerMeter;
            out.count[static_cast<size_t>(t)] += 1.0;
        }
    return out;
}

}  // namespace sparsepose::eval
