#pragma once
// Forward kinematics of the 22-joint SMPL body.
//
// Shapes:
//   local rotations  L: [..., 22, 3, 3]  (joint 0 = root orientation, in the world frame; the others
//                                          relative to their parent; row-major matrices)
//   translation      t: [..., 3]         (AMASS `trans`; may be absent = zero)
//   rest joints      J: [22, 3]          (Skeleton; constant, never differentiated)
//   -> global rotations G: [..., 22, 3, 3]   world positions p: [..., 22, 3]
//
// Recursion (SMPL's batch_rigid_transform, written without 4x4 matrices), parents before children:
//   G_0 = L_0                 p_0 = J_0 + t
//   G_i = G_par(i) L_i        p_i = p_par(i) + G_par(i) (J_i - J_par(i))
// so the pelvis sits at J[0] + t and the root orientation rotates the body about it (AMASS world
// positions = FK(J, pose) + trans).
//
// Three layers, each tested against the next:
//   forward_kinematics_ref(...)      plain 4x4 homogeneous transforms, double, one frame: the reference
//   forward_kinematics(ptrs, ...)    raw arrays, float or double, all frames (threads over frames); also
//   forward_kinematics_axis_angle    from AMASS-style axis-angle rows (exact Rodrigues)
//   forward_kinematics(Var, Var, ..) the fused differentiable op with a hand-written backward
//   forward_kinematics_6d(Var, ...)  6D input: rot6d_to_matrix (fused op) then the FK op
//
// Note [two outputs on one tape]: the op records two tape entries, rotations first, positions second.
// The positions entry runs first in the reverse sweep; by then every consumer of either output has
// run, so it backpropagates both gradients at once. The rotations entry then only works when the
// positions received no gradient (its node's grad is still undefined in this sweep).
#include <algorithm>
#include <array>
#include <memory>

#include "../core/tape.hpp"
#include "parallel_frames.hpp"
#include "rotation_ops.hpp"
#include "rotations.hpp"
#include "skeleton.hpp"

namespace sparsepose::body {

namespace detail {
inline constexpr int64_t kFkMinParallel = 64;  // frames per call before threads pay off
}

// ---- reference: 4x4 homogeneous transforms, double, one frame ---------------------------------------
// local [22*9], trans [3] (nullptr = 0), rest [22*3] -> global [22*9], joints [22*3].
inline void forward_kinematics_ref(const double* local, const double* trans, const double* rest, double* global,
                                   double* joints) {
    std::array<Eigen::Matrix4d, kNumJoints> T;
    for (int i = 0; i < kNumJoints; ++i) {
        const int p = tables::kParents[i];
        Eigen::Matrix4d A = Eigen::Matrix4d::Identity();
        A.topLeftCorner<3, 3>() = Eigen::Map<const Mat3<double>>(local + 9 * i);
        for (int k = 0; k < 3; ++k) A(k, 3) = rest[3 * i + k] - (p >= 0 ? rest[3 * p + k] : 0.0);
        T[static_cast<size_t>(i)] = p >= 0 ? Eigen::Matrix4d(T[static_cast<size_t>(p)] * A) : A;
    }
    for (int i = 0; i < kNumJoints; ++i) {
        const Eigen::Matrix4d& M = T[static_cast<size_t>(i)];
        Eigen::Map<Mat3<double>>(global + 9 * i) = M.topLeftCorner<3, 3>();
        for (int k = 0; k < 3; ++k) joints[3 * i + k] = M(k, 3) + (trans ? trans[k] : 0.0);
    }
}

// ---- plain FK over raw arrays ---------------------------------------------------------------------

// One frame. local [22*9], trans [3] or nullptr, rest [22*3] -> global [22*9] (nullptr: not written),
// joints [22*3]. Outputs must not alias the inputs.
template <class T>
void forward_kinematics_frame(const T* local, const T* trans, const T* rest, T* global, T* joints) {
    T scratch[9 * kNumJoints];
    T* G = global ? global : scratch;
    std::copy(local, local + 9, G);
    for (int k = 0; k < 3; ++k) joints[k] = rest[k] + (trans ? trans[k] : T(0));
    for (int i = 1; i < kNumJoints; ++i) {
        const int p = tables::kParents[i];
        Eigen::Map<const Mat3<T>> Gp(G + 9 * p);
        Eigen::Map<Mat3<T>>(G + 9 * i).noalias() = Gp * Eigen::Map<const Mat3<T>>(local + 9 * i);
        const Vec3<T> o(rest[3 * i] - rest[3 * p], rest[3 * i + 1] - rest[3 * p + 1], rest[3 * i + 2] - rest[3 * p + 2]);
        Eigen::Map<Vec3<T>>(joints + 3 * i) = Eigen::Map<const Vec3<T>>(joints + 3 * p) + Gp * o;
    }
}

// All frames. local [frames, 22, 3, 3], trans [frames, 3] or nullptr, rest [22, 3]
// -> global [frames, 22, 3, 3] (nullptr: not written), joints [frames, 22, 3].
template <class T>
void forward_kinematics(const T* local, const T* trans, int64_t frames, const T* rest, T* global, T* joints) {
    detail::for_each_frame(frames, detail::kFkMinParallel, [&](int64_t f) {
        forward_kinematics_frame<T>(local + 9 * kNumJoints * f, trans ? trans + 3 * f : nullptr, rest,
                                    global ? global + 9 * kNumJoints * f : nullptr, joints + 3 * kNumJoints * f);
    });
}

// From axis-angle rows: poses [frames, pose_stride] with joint j at columns 3j .. 3j+2 (AMASS SMPL+H
// rows have 156 columns, SMPL 72; only the first 66 are read), trans [frames, 3] or nullptr.
template <class T>
void forward_kinematics_axis_angle(const T* poses, int64_t pose_stride, const T* trans, int64_t frames, const T* rest,
                                   T* global, T* joints) {
    if (pose_stride < 3 * kNumJoints)
        fail("forward_kinematics_axis_angle: pose rows have ", pose_stride, " values; the 22-joint body needs ",
             3 * kNumJoints);
    detail::for_each_frame(frames, detail::kFkMinParallel, [&](int64_t f) {
        T local[9 * kNumJoints];
        const T* row = poses + pose_stride * f;
        for (int j = 0; j < kNumJoints; ++j) {
            for (int k = 0; k < 3; ++k)
                if (!std::isfinite(row[3 * j + k]))
                    fail("forward_kinematics_axis_angle: frame ", f, " joint ", j, " (", joint_name(j),
                         ") has a non-finite rotation");
            axis_angle_to_matrix<T>(row + 3 * j, local + 9 * j);
        }
        forward_kinematics_frame<T>(local, trans ? trans + 3 * f : nullptr, rest,
                                    global ? global + 9 * kNumJoints * f : nullptr, joints + 3 * kNumJoints * f);
    });
}

// ---- Tensor API (no autograd) -----------------------------------------------------------------------

template <class T>
struct FkTensors {
    Tensor<T> rotations;  // [..., 22, 3, 3]
    Tensor<T> positions;  // [..., 22, 3]
};

namespace detail {
// Validates L [..., 22, 3, 3] and t [..., 3] (t may be undefined); returns the frame count.
inline int64_t check_fk_shapes(const char* op, const Shape& sl, const Shape* st) {
    if (sl.rank() < 3 || sl[-1] != 3 || sl[-2] != 3 || sl[-3] != kNumJoints)
        fail(op, ": local rotations must be [..., 22, 3, 3], got ", sl.str());
    const int lead = sl.rank() - 3;
    if (st) {
        bool ok = st->rank() == lead + 1 && (*st)[-1] == 3;
        for (int i = 0; ok && i < lead; ++i) ok = (*st)[i] == sl[i];
        if (!ok) fail(op, ": translation must be [..., 3] with the leading dims of the rotations ", sl.str(), ", got ", st->str());
    }
    return sl.prod(0, lead);
}
inline Shape fk_positions_shape(const Shape& sl) { return sl.without(-1).with(-1, 3); }  // [..., 22, 3]

template <class T>
Tensor<T> rest_tensor(const Skeleton& skeleton) {
    return skeleton.tensor<T>();
}
}  // namespace detail

template <class T>
FkTensors<T> forward_kinematics(const Tensor<T>& local, const Tensor<T>& trans, const Skeleton& skeleton) {
    const Shape st = trans.defined() ? trans.shape() : Shape{};
    const int64_t frames = detail::check_fk_shapes("forward_kinematics", local.shape(), trans.defined() ? &st : nullptr);
    FkTensors<T> out{Tensor<T>(local.shape()), Tensor<T>(detail::fk_positions_shape(local.shape()))};
    const Tensor<T> rest = detail::rest_tensor<T>(skeleton);
    forward_kinematics<T>(local.data(), trans.defined() ? trans.data() : nullptr, frames, rest.data(),
                          out.rotations.data(), out.positions.data());
    return out;
}

// ---- the differentiable op -------------------------------------------------------------------------

template <class T>
struct FkResult {
    Var<T> rotations;  // [..., 22, 3, 3] global rotations
    Var<T> positions;  // [..., 22, 3] world joint positions
};

namespace detail {
// Backward of one frame. L [22*9], G [22*9] (forward output), rest [22*3];
// gG [22*9] or nullptr, gp [22*3] or nullptr (upstream); accumulates into gL [22*9] / gt [3] (nullable).
//   p_i = p_par + G_par o_i:  gp_par += gp_i,  gG_par += gp_i o_i^T
//   G_i = G_par L_i:          gG_par += gG_i L_i^T,  gL_i += G_par^T gG_i
//   G_0 = L_0, p_0 = J_0 + t: gL_0 += gG_0,  gt += gp_0
// Children are visited before parents (descending index), so gG_i, gp_i are complete when used.
template <class T>
void fk_backward_frame(const T* L, const T* G, const T* rest, const T* gG_in, const T* gp_in, T* gL, T* gt) {
    Mat3<T> gG[kNumJoints];
    Vec3<T> gp[kNumJoints];
    for (int i = 0; i < kNumJoints; ++i) {
        gG[i] = gG_in ? Mat3<T>(Eigen::Map<const Mat3<T>>(gG_in + 9 * i)) : Mat3<T>::Zero();
        gp[i] = gp_in ? Vec3<T>(Eigen::Map<const Vec3<T>>(gp_in + 3 * i)) : Vec3<T>::Zero();
    }
    for (int i = kNumJoints - 1; i >= 1; --i) {
        const int p = tables::kParents[i];
        Eigen::Map<const Mat3<T>> Gp(G + 9 * p), Li(L + 9 * i);
        const Vec3<T> o(rest[3 * i] - rest[3 * p], rest[3 * i + 1] - rest[3 * p + 1], rest[3 * i + 2] - rest[3 * p + 2]);
        gp[p] += gp[i];
        gG[p].noalias() += gp[i] * o.transpose();
        if (gL) Eigen::Map<Mat3<T>>(gL + 9 * i).noalias() += Gp.transpose() * gG[i];
        gG[p].noalias() += gG[i] * Li.transpose();
    }
    if (gL) Eigen::Map<Mat3<T>>(gL) += gG[0];
    if (gt) Eigen::Map<Vec3<T>>(gt) += gp[0];
}

template <class T>
struct FkSaved {
    Var<T> local;
    Var<T> trans;  // may be undefined
    Tensor<T> rest;
    Tensor<T> global;  // forward output (shared with the rotations Var's value)
    int64_t frames = 0;
    std::weak_ptr<Node<T>> rotations_node, positions_node;

    void backward(const Tensor<T>* gG, const Tensor<T>* gp) const {
        const bool want_l = local.requires_grad();
        const bool want_t = trans.defined() && trans.requires_grad();
        T* gL = want_l ? local.node()->grad_buffer().data() : nullptr;
        T* gt = want_t ? trans.node()->grad_buffer().data() : nullptr;
        const T* pL = local.value().data();
        const T* pG = global.data();
        const T* pr = rest.data();
        const T* pgG = gG ? gG->data() : nullptr;
        const T* pgp = gp ? gp->data() : nullptr;
        const int64_t R = 9 * kNumJoints, P = 3 * kNumJoints;
        for_each_frame(frames, kFkMinParallel, [&](int64_t f) {
            fk_backward_frame<T>(pL + R * f, pG + R * f, pr, pgG ? pgG + R * f : nullptr, pgp ? pgp + P * f : nullptr,
                                 gL ? gL + R * f : nullptr, gt ? gt + 3 * f : nullptr);
        });
    }
};
}  // namespace detail

// op: forward_kinematics
// local: [..., 22, 3, 3]  trans: [..., 3] (or an undefined Var: zero)  skeleton: rest joints (constant)
// -> {rotations [..., 22, 3, 3], positions [..., 22, 3]}. Fused forward and hand-written backward
// w.r.t. the local rotations and the translation; see Note [two outputs on one tape].
template <class T>
FkResult<T> forward_kinematics(const Var<T>& local, const Var<T>& trans, const Skeleton& skeleton) {
    const Shape st = trans.defined() ? trans.shape() : Shape{};
    const int64_t frames = detail::check_fk_shapes("forward_kinematics", local.shape(), trans.defined() ? &st : nullptr);
    auto saved = std::make_shared<detail::FkSaved<T>>();
    saved->local = local;
    saved->trans = trans;
    saved->rest = detail::rest_tensor<T>(skeleton);
    saved->frames = frames;
    Tensor<T> global(local.shape());
    Tensor<T> joints(detail::fk_positions_shape(local.shape()));
    forward_kinematics<T>(local.value().data(), trans.defined() ? trans.value().data() : nullptr, frames,
                          saved->rest.data(), global.data(), joints.data());
    saved->global = global;
    const bool record = trans.defined() ? needs_grad(local, trans) : needs_grad(local);
    if (!record) saved.reset();  // nothing to keep
    FkResult<T> out;
    out.rotations = make_result("forward_kinematics.rotations", std::move(global), record, [saved](const Tensor<T>& gG) {
        auto pos = saved->positions_node.lock();
        if (pos && pos->grad.defined()) return;  // the positions entry already backpropagated both outputs
        saved->backward(&gG, nullptr);
    });
    out.positions = make_result("forward_kinematics", std::move(joints), record, [saved](const Tensor<T>& gp) {
        auto rot = saved->rotations_node.lock();
        const Tensor<T>* gG = rot && rot->grad.defined() ? &rot->grad : nullptr;
        saved->backward(gG, &gp);
    });
    if (record) {
        saved->rotations_node = out.rotations.node_ptr();
        saved->positions_node = out.positions.node_ptr();
    }
    return out;
}

// FK from 6D local rotations x6: [..., 22, 6] (in `layout`): the fused rot6d_to_matrix op, then the
// FK op (both with hand-written backward).
template <class T>
FkResult<T> forward_kinematics_6d(const Var<T>& x6, const Var<T>& trans, const Skeleton& skeleton,
                                  Rot6dLayout layout = Rot6dLayout::columns) {
    if (x6.rank() < 2 || x6.dim(-1) != 6 || x6.dim(-2) != kNumJoints)
        fail("forward_kinematics_6d: 6D local rotations must be [..., 22, 6], got ", x6.shape().str());
    return forward_kinematics(rot6d_to_matrix(x6, layout), trans, skeleton);
}

}  // namespace sparsepose::body
