#pragma once
// Sparse motion signals: what the headset and the two controllers give (paper Eq. 1), augmented with
// velocities and angular velocities (Eq. 2), and the global position normalization (Eq. 4-7).
//
// Input per frame t (Eq. 1): x_t = [g_t, r_t] for the tracked joints head (15), left wrist (20),
// right wrist (21), in that order: world positions g (3 each) and world rotations r (3x3 each, given
// here as matrices; r enters X_t as 6D). Taken from FK (global rotations and joint positions), or
// from a tracker.
//
// X_t (Eq. 2), 54 values, layout kPaperLayout below (the one place that defines it):
//   [ 0,  9)  g_t      positions           head xyz, left wrist xyz, right wrist xyz
//   [ 9, 18)  g'_t     velocities          g_t - g_{t-1} (per frame, not per second); 0 at the first frame
//   [18, 36)  r_t      rotations           6D (canonical columns layout, body/rotations.hpp) per joint
//   [36, 54)  r'_t     angular velocities  6D of r_{t-1}^T r_t (AvatarPoser's G_{t-1}^-1 G_t, the change
//                                          in the previous frame's joint frame); identity at the first frame
//
// AvatarPoser's 54 values (eth-siplab/AvatarPoser prepare_data.py), layout
// kAvatarPoserLayout: [ r (18) | r' (18) | g (9) | g' (9) ], the same quantities reordered, and its
// sequences start at frame 1 (frame 0 has no previous frame and is dropped), in the AMASS Z-up frame
// with the male body at beta = 0.
//
// Global position normalization (Eq. 4-7), applied only in front of the sequence model (docs/design.md):
//   gbar_t.xz = mean over the three joints of g_t.xz          (Eq. 5)
//   n_t^j.xz  = (g_t^j - gbar_t).xz,   n_t^j.y = g_t^j.y       (Eq. 6)
// replacing g_t by n_t (Eq. 7) in the position slot; velocities stay the differences of the raw g_t
// (the paper's text; the paper's code differences the normalized positions instead). y is up: this
// expects the internal Y-up frame (data/y_up.hpp).
#include <cstdint>

#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"

namespace sparsepose::data {

inline constexpr int kSparseSignalSize = 54;

// One field of a 54-value layout: values [offset, offset + width).
struct SignalField {
    const char* name;
    int offset;
    int width;
};
// The four fields of either layout, by kind.
enum class SignalKind { position = 0, velocity = 1, rotation = 2, angular_velocity = 3 };

// Paper Eq. 2 (the library's default), indexed by SignalKind.
inline constexpr SignalField kPaperLayout[4] = {
    {"position", 0, 9}, {"velocity", 9, 9}, {"rotation_6d", 18, 18}, {"angular_velocity_6d", 36, 18}};
// AvatarPoser / AGRoL input, indexed by SignalKind.
inline constexpr SignalField kAvatarPoserLayout[4] = {
    {"position", 36, 9}, {"velocity", 45, 9}, {"rotation_6d", 0, 18}, {"angular_velocity_6d", 18, 18}};

enum class SignalLayout { paper, avatarposer };

inline const SignalField* signal_fields(SignalLayout layout) {
    return layout == SignalLayout::avatarposer ? kAvatarPoserLayout : kPaperLayout;
}
inline int signal_offset(SignalLayout layout, SignalKind kind) { return signal_fields(layout)[static_cast<int>(kind)].offset; }

// The tracked inputs of one frame (Eq. 1): world positions and rotation matrices (row-major) of
// head, left wrist, right wrist.
template <class T>
struct TrackedFrame {
    T position[body::kNumTracked][3];
    T rotation[body::kNumTracked][9];
};

// Picks the tracked joints out of one FK frame: global rotations [22, 3, 3], positions [22, 3].
template <class T>
TrackedFrame<T> tracked_from_fk(const T* global_rotations, const T* positions) {
    TrackedFrame<T> f;
    for (int k = 0; k < body::kNumTracked; ++k) {
        const int j = body::kTrackedJoints[k];
        for (int a = 0; a < 3; ++a) f.position[k][a] = positions[3 * j + a];
        for (int a = 0; a < 9; ++a) f.rotation[k][a] = global_rotations[9 * j + a];
    }
    return f;
}

// X_t from the current frame and the previous one (nullptr at the first frame: velocity 0, angular
// velocity identity), written to out[54] in `layout`. This is the streaming form the tracker uses.
template <class T>
void sparse_signal_frame(const TrackedFrame<T>& cur, const TrackedFrame<T>* prev, SignalLayout layout, T* out) {
    const SignalField* f = signal_fields(layout);
    const int op = f[0].offset, ov = f[1].offset, orot = f[2].offset, oang = f[3].offset;
    for (int k = 0; k < body::kNumTracked; ++k) {
        for (int a = 0; a < 3; ++a) {
            out[op + 3 * k + a] = cur.position[k][a];
            out[ov + 3 * k + a] = prev ? cur.position[k][a] - prev->position[k][a] : T(0);
        }
        body::matrix_to_rot6d<T>(cur.rotation[k], out + orot + 6 * k);
        if (prev) {
            Eigen::Map<const body::Mat3<T>> Rp(prev->rotation[k]), Rc(cur.rotation[k]);
            const body::Mat3<T> W = Rp.transpose() * Rc;  // r_{t-1}^-1 r_t
            body::matrix_to_rot6d<T>(W.data(), out + oang + 6 * k);
        } else {
            const T I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
            body::matrix_to_rot6d<T>(I, out + oang + 6 * k);
        }
    }
}

// X for a whole sequence from FK outputs: global rotations [frames, 22, 3, 3] and positions
// [frames, 22, 3]. Paper layout: [frames, 54], frame 0 with zero velocities. AvatarPoser layout:
// [frames - 1, 54] for frames 1 .. frames-1, as its prepare_data.py (needs at least 2 frames).
template <class T>
Tensor<T> sparse_signals(const T* global_rotations, const T* positions, int64_t frames, SignalLayout layout) {
    const bool drop_first = layout == SignalLayout::avatarposer;
    if (frames < (drop_first ? 2 : 1))
        fail("sparse_signals: ", frames, " frames; the ", drop_first ? "AvatarPoser" : "paper", " layout needs at least ",
             drop_first ? 2 : 1);
    const int64_t rows = drop_first ? frames - 1 : frames;
    Tensor<T> X(Shape{rows, kSparseSignalSize});
    TrackedFrame<T> prev{}, cur{};
    for (int64_t t = 0; t < frames; ++t) {
        cur = tracked_from_fk<T>(global_rotations + 9 * body::kNumJoints * t, positions + 3 * body::kNumJoints * t);
        const int64_t row = drop_first ? t - 1 : t;
        if (row >= 0) sparse_signal_frame<T>(cur, t > 0 ? &prev : nullptr, layout, X.data() + kSparseSignalSize * row);
        prev = cur;
    }
    return X;
}

// Tensor form: rotations [frames, 22, 3, 3], positions [frames, 22, 3].
template <class T>
Tensor<T> sparse_signals(const Tensor<T>& global_rotations, const Tensor<T>& positions, SignalLayout layout) {
    const Shape& sr = global_rotations.shape();
    const Shape& sp = positions.shape();
    if (sr.rank() != 4 || sr[1] != body::kNumJoints || sr[2] != 3 || sr[3] != 3 || sp.rank() != 3 || sp[0] != sr[0] ||
        sp[1] != body::kNumJoints || sp[2] != 3)
        fail("sparse_signals: needs rotations [frames, 22, 3, 3] and positions [frames, 22, 3], got ", sr.str(), " and ",
             sp.str());
    return sparse_signals<T>(global_rotations.data(), positions.data(), sr[0], layout);
}

// Eq. 4-7 in place on X [rows, 54] of `layout`: per frame, subtracts the mean x and z of the three
// tracked positions from their x and z (y is kept). Velocities, rotations and angular velocities are
// left as they are.
template <class T>
void normalize_global_positions(T* X, int64_t rows, SignalLayout layout) {
    const int op = signal_offset(layout, SignalKind::position);
    for (int64_t t = 0; t < rows; ++t) {
        T* g = X + kSparseSignalSize * t + op;
        // Eq. 5: gbar.xz = (g_head + g_lhand + g_rhand).xz / 3
        const T mx = (g[0] + g[3] + g[6]) / T(3);
        const T mz = (g[2] + g[5] + g[8]) / T(3);
        // Eq. 6-7: n.xz = (g - gbar).xz, n.y = g.y
        for (int k = 0; k < body::kNumTracked; ++k) {
            g[3 * k + 0] -= mx;
            g[3 * k + 2] -= mz;
        }
    }
}

template <class T>
void normalize_global_positions(Tensor<T>& X, SignalLayout layout) {
    if (X.rank() < 1 || X.dim(-1) != kSparseSignalSize)
        fail("normalize_global_positions: needs [..., 54] sparse signals, got ", X.shape().str());
    normalize_global_positions<T>(X.data(), X.numel() / kSparseSignalSize, layout);
}

}  // namespace sparsepose::data
