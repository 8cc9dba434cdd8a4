#pragma once
// The mean-pose baseline (the eval command's `--run baseline:mean-pose`): the mean training pose, placed
// in the world by the tracked headset alone.
//
//   fit(train sequences):
//     joints 1..21: R_j = GramSchmidt(mean over every training frame of the 6D of the local rotation j)
//     root (0):     the root orientation relative to the headset's heading,
//                   R_rel = GramSchmidt(mean of 6D(Y(head_t)^T R_root,t)),  Y(h) = heading of h (below)
//   predict(sparse [N, 54]) -> local rotations [N, 22, 3, 3]:
//     R_0,t = Y(head_t) R_rel, R_j,t = R_j;  positions are then head-aligned by the evaluation (the root is
//     placed so that the head joint sits at the tracked head).
//   Y(R) = rotation about +Y (up) by yaw = atan2(f.x, f.z), f = R e_z (the head frame's z axis; 0 when f
//   is vertical). A plain mean of the world root orientation would average headings away; relative to
//   the head's heading the mean is the body's typical orientation under the headset.
// Every frame's prediction depends on that frame's head rotation only (causal).
#include <cmath>
#include <string>
#include <vector>

#include "../body/rotations.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../data/dataset.hpp"
#include "../data/sparse_signals.hpp"

namespace sparsepose::model {

namespace detail {
// Heading rotation of a row-major 3x3 R (Y-up): rotation about +Y taking e_z to f.xz / |f.xz|.
inline Eigen::Matrix3d heading_rotation(const double* R) {
    const double fx = R[0 * 3 + 2], fz = R[2 * 3 + 2];
    const double yaw = (fx == 0.0 && fz == 0.0) ? 0.0 : std::atan2(fx, fz);
    const double c = std::cos(yaw), s = std::sin(yaw);
    Eigen::Matrix3d Y;
    Y << c, 0, s, 0, 1, 0, -s, 0, c;
    return Y;
}
// Heading rotation of the head in one raw sparse-signal row (paper layout: the head's 6D comes first).
inline Eigen::Matrix3d heading_rotation_of_head(const float* sparse_row) {
    const int off = data::signal_offset(data::SignalLayout::paper, data::SignalKind::rotation);
    double x[6], R[9];
    for (int k = 0; k < 6; ++k) x[k] = sparse_row[off + k];
    body::rot6d_to_matrix<double>(x, R, body::Rot6dLayout::columns);
    return heading_rotation(R);
}
}  // namespace detail

class MeanPoseBaseline {
public:
    static constexpr const char* kName = "baseline:mean-pose";

    // Fits the mean pose on sequences of a prepared dataset (their "rot6d" and "sparse" arrays).
    static MeanPoseBaseline fit(const std::vector<data::SequenceData>& train) {
        constexpr int J = body::kNumJoints;
        std::vector<double> sum(J * 6, 0.0);
        int64_t frames = 0;
        for (const auto& s : train) {
            const auto& r6 = s.array("rot6d");
            const auto& sp = s.array("sparse");
            const int64_t n = s.frames();
            if (static_cast<int64_t>(r6.size()) != n * J * 6 || static_cast<int64_t>(sp.size()) != n * data::kSparseDim)
                fail("mean-pose baseline: sequence '", s.record.name, "' has arrays that do not match its ", n, " frames");
            for (int64_t t = 0; t < n; ++t) {
                const float* x = r6.data() + t * J * 6;
                double R[9], x0[6], rel6[6];
                for (int k = 0; k < 6; ++k) x0[k] = x[k];
                body::rot6d_to_matrix<double>(x0, R, body::Rot6dLayout::columns);
                const Eigen::Matrix3d Y = detail::heading_rotation_of_head(sp.data() + t * data::kSparseDim);
                Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rel =
                    Y.transpose() * Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R);
                body::matrix_to_rot6d<double>(rel.data(), rel6, body::Rot6dLayout::columns);
                for (int k = 0; k < 6; ++k) sum[static_cast<size_t>(k)] += rel6[k];
                for (int i = 6; i < J * 6; ++i) sum[static_cast<size_t>(i)] += x[i];
            }
            frames += n;
        }
        if (frames == 0) fail("mean-pose baseline: no training frames to fit the mean pose on");
        MeanPoseBaseline b;
        b.frames_ = frames;
        for (int j = 0; j < J; ++j) {
            double m[6];
            for (int k = 0; k < 6; ++k) m[k] = sum[static_cast<size_t>(j * 6 + k)] / static_cast<double>(frames);
            body::rot6d_to_matrix<double>(m, b.mean_.data() + j * 9, body::Rot6dLayout::columns);  // Gram-Schmidt
        }
        return b;
    }

    // sparse [N, 54] raw signals (paper layout) -> local rotations [N, 22, 3, 3]
    Tensor<double> predict(const Tensor<float>& sparse) const {
        if (sparse.rank() != 2 || sparse.dim(1) != data::kSparseDim)
            fail("mean-pose baseline: sparse signals must be [N, 54], got ", sparse.shape().str());
        const int64_t n = sparse.dim(0);
        Tensor<double> out(Shape{n, 22, 3, 3});
        const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> rel(mean_.data());
        for (int64_t t = 0; t < n; ++t) {
            double* o = out.data() + t * 22 * 9;
            std::copy(mean_.begin(), mean_.end(), o);
            Eigen::Matrix<double, 3, 3, Eigen::RowMajor> root = detail::heading_rotation_of_head(sparse.data() + t * data::kSparseDim) * rel;
            std::copy(root.data(), root.data() + 9, o);
        }
        return out;
    }

    // The fitted rotations: joint 0 = root relative to the head's heading, 1..21 local. [22 * 9] row-major.
    const std::vector<double>& mean_rotations() const { return mean_; }
    int64_t fitted_frames() const { return frames_; }

private:
    std::vector<double> mean_ = std::vector<double>(22 * 9, 0.0);
    int64_t frames_ = 0;
};

}  // namespace sparsepose::model
