#pragma once
// Motion Distance (the paper's Section 4.2, computed like Eq. 14 with a SECOND, separately trained full
// motion encoder): 1 - cos(enc(predicted window), enc(true window)) for the window of W = 60 frames
// ending at frame t. The encoder is supplied by the caller (it belongs to model/); the same latents are
// the features of the FID (fid.hpp).
//
//   rotations: [N, 22, 3, 3] local rotations of one sequence
//   window:    [W, 22, 3, 3] frames t-W+1 .. t; before the start of the sequence the first frame is
//              repeated (as the model's own windows are padded), so every frame has a window
//   windows:   [B, W, 22, 3, 3] for a batch encoder
//   latent:    [D] per window (any D >= 1, the same for every call)
//
// An encoder over 6D features ([W, 132], the full motion encoder's input) is wrapped by
// rot6d_window_encoder / rot6d_batch_encoder, which convert the matrices in the layout it was trained
// with (window_to_rot6d).
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../body/rotations.hpp"
#include "../core/tensor.hpp"
#include "joint_sets.hpp"

namespace sparsepose::eval {

using MotionEncoder = std::function<Eigen::VectorXd(const Tensor<double>& window)>;
using BatchMotionEncoder = std::function<RowMatrix<double>(const Tensor<double>& windows)>;

inline constexpr int kMotionWindow = 60;

// [..., 22, 3, 3] -> [..., 132]: per frame, the 22 joints' 6D vectors in `layout`, joint-major.
inline Tensor<double> window_to_rot6d(const Tensor<double>& rotations, body::Rot6dLayout layout = body::Rot6dLayout::columns) {
    const Shape& s = rotations.shape();
    if (s.rank() < 3 || s[-3] != kNumJoints || s[-2] != 3 || s[-1] != 3)
        fail("window_to_rot6d: rotations must be [..., 22, 3, 3], got ", s.str());
    std::vector<int64_t> dims = s.to_vector();
    dims.resize(dims.size() - 3);
    dims.push_back(kNumJoints * 6);
    Tensor<double> out{Shape(dims)};
    const int64_t mats = rotations.numel() / 9;
    for (int64_t i = 0; i < mats; ++i) body::matrix_to_rot6d(rotations.data() + i * 9, out.data() + i * 6, layout);
    return out;
}

// Adapters for an encoder that takes 6D windows: [W, 132] -> [D], or [B, W, 132] -> [B, D].
inline MotionEncoder rot6d_window_encoder(std::function<Eigen::VectorXd(const Tensor<double>&)> f,
                                          body::Rot6dLayout layout = body::Rot6dLayout::columns) {
    return [f = std::move(f), layout](const Tensor<double>& w) { return f(window_to_rot6d(w, layout)); };
}
inline BatchMotionEncoder rot6d_batch_encoder(std::function<RowMatrix<double>(const Tensor<double>&)> f,
                                              body::Rot6dLayout layout = body::Rot6dLayout::columns) {
    return [f = std::move(f), layout](const Tensor<double>& ws) { return f(window_to_rot6d(ws, layout)); };
}

// Copies the W frames ending at `end` into `dst` (W * 22 * 9 doubles), repeating frame 0 before the start.
inline void copy_window(const Tensor<double>& rotations, int64_t end, int window, double* dst) {
    const int64_t per_frame = kNumJoints * 9;
    for (int i = 0; i < window; ++i) {
        int64_t src = std::max<int64_t>(0, end - (window - 1) + i);
        std::memcpy(dst + i * per_frame, rotations.data() + src * per_frame, sizeof(double) * static_cast<size_t>(per_frame));
    }
}

inline Tensor<double> motion_window(const Tensor<double>& rotations, int64_t end, int window = kMotionWindow) {
    if (rotations.rank() != 4 || rotations.dim(1) != kNumJoints || rotations.dim(2) != 3 || rotations.dim(3) != 3)
        fail("motion_window: rotations must be [N, 22, 3, 3], got ", rotations.shape().str());
    if (window < 1) fail("motion_window: window must be >= 1, got ", window);
    if (end < 0 || end >= rotations.dim(0))
        fail("motion_window: end frame ", end, " is outside the sequence of ", rotations.dim(0), " frames");
    Tensor<double> w(Shape{window, kNumJoints, 3, 3});
    copy_window(rotations, end, window, w.data());
    return w;
}

// 1 - cos(a, b). A zero or non-finite latent is an error (the cosine is undefined), never a silent NaN.
inline double cosine_distance(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    if (a.size() != b.size() || a.size() == 0)
        fail("cosine_distance: latents have sizes ", a.size(), " and ", b.size());
    if (!a.allFinite() || !b.allFinite()) fail("cosine_distance: a latent has a non-finite value");
    double na = a.norm(), nb = b.norm();
    if (!(na > 0.0) || !(nb > 0.0)) fail("cosine_distance: a latent is the zero vector (norms ", na, " and ", nb, ")");
    double c = a.dot(b) / (na * nb);
    return 1.0 - std::min(1.0, std::max(-1.0, c));
}

// Encodes the windows ending at each frame in `ends`. Uses `batch` when set, else `single`.
// Every latent must be finite and of one size; the message names the encoder's output and the frame.
inline std::vector<Eigen::VectorXd> encode_windows(const Tensor<double>& rotations, const std::vector<int64_t>& ends,
                                                   int window, const MotionEncoder& single,
                                                   const BatchMotionEncoder& batch) {
    if (!single && !batch) fail("encode_windows: no motion encoder given");
    std::vector<Eigen::VectorXd> out;
    if (ends.empty()) return out;
    if (rotations.rank() != 4 || rotations.dim(1) != kNumJoints || rotations.dim(2) != 3 || rotations.dim(3) != 3)
        fail("encode_windows: rotations must be [N, 22, 3, 3], got ", rotations.shape().str());
    if (window < 1) fail("encode_windows: window must be >= 1, got ", window);
    for (int64_t e : ends)
        if (e < 0 || e >= rotations.dim(0))
            fail("encode_windows: end frame ", e, " is outside the sequence of ", rotations.dim(0), " frames");
    if (batch) {
        const int64_t b = static_cast<int64_t>(ends.size());
        Tensor<double> ws(Shape{b, window, kNumJoints, 3, 3});
        for (int64_t i = 0; i < b; ++i)
            copy_window(rotations, ends[static_cast<size_t>(i)], window, ws.data() + i * window * kNumJoints * 9);
        RowMatrix<double> z = batch(ws);
        if (z.rows() != b || z.cols() < 1)
            fail("encode_windows: the batch encoder returned [", z.rows(), ", ", z.cols(), "] for ", b, " windows");
        for (int64_t i = 0; i < b; ++i) out.emplace_back(z.row(i).transpose());
    } else {
        for (int64_t e : ends) out.push_back(single(motion_window(rotations, e, window)));
    }
    for (size_t i = 0; i < out.size(); ++i) {
        if (out[i].size() < 1 || out[i].size() != out[0].size())
            fail("encode_windows: the encoder returned a latent of size ", out[i].size(), " for the window ending at frame ",
                 ends[i], " (first latent: ", out[0].size(), ")");
        if (!out[i].allFinite())
            fail("encode_windows: the encoder returned a non-finite latent for the window ending at frame ", ends[i]);
    }
    return out;
}

}  // namespace sparsepose::eval
