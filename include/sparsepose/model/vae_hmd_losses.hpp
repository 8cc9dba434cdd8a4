#pragma once
// The VAE-HMD baseline's losses (model/vae_hmd.hpp), as the paper's code defines them (its VAEHMD_POS and
// VAEHMD_ROT terms and VAEBasedNN.compute_loss; docs/vaehmd.md):
//
//   vaehmd_position_loss  p_hat, p [B, 22, 3]       -> []  mean over b of sum over joints and xyz of
//                                                         (p_hat - p)^2   (VAEHMD_POS, weighted 1 / 0.02^2)
//   vaehmd_rotation_loss  G_hat, G [B, 22, 3, 3]    -> []  mean over b of sum over the 22 joints of the
//                                                         geodesic angle acos((tr(G_hat G^T) - 1) / 2),
//                                                         acos continued linearly beyond +-(1 - 1e-4)
//                                                         (pytorch3d so3_relative_angle; VAEHMD_ROT,
//                                                         weighted 1 / 0.1^2)
//   vaehmd_objective      recon + beta KL:  2500 pos + 100 rot + beta kl_loss(mu, logvar)
//                         terms: pos, rot, kl (kl only when beta > 0)
// Positions and global rotations are the FK of the 6D pose (body/forward_kinematics_6d: Gram-Schmidt,
// zero translation, pelvis at J_0), computed once for both terms. The reference detaches the third
// Gram-Schmidt column; here the gradient flows through it (the exact derivative of the same value).
#include "../body/forward_kinematics.hpp"
#include "../core/ops.hpp"
#include "losses.hpp"
#include "vae_hmd.hpp"

namespace sparsepose::model {

inline constexpr double kVaeHmdPosWeight = 2500.0;  // 1 / 0.02^2 (the reference's VAEHMD_POS multiplier)
inline constexpr double kVaeHmdRotWeight = 100.0;   // 1 / 0.1^2  (VAEHMD_ROT)
inline constexpr double kVaeHmdAcosBound = 1.0 - 1e-4;  // so3_relative_angle's eps

// op: vaehmd_position_loss
// pred, truth: [B, J, 3] joint positions  ->  []  mean_b sum_{j, xyz} (pred - truth)^2
template <class T>
Var<T> vaehmd_position_loss(const Var<T>& pred, const Var<T>& truth) {
    detail::check_pair("vaehmd_position_loss", pred, truth);
    if (pred.rank() != 3 || pred.dim(2) != 3 || pred.dim(0) < 1)
        fail("vaehmd_position_loss: needs positions [B, J, 3], got ", pred.shape().str());
    const Var<T> d = sub(pred, truth);
    // the mean over the windows of every process of a data-parallel run (core/data_parallel.hpp)
    const auto windows = static_cast<T>(global_count(static_cast<double>(pred.dim(0))));
    return scale(sum_all(mul(d, d)), T(1) / windows);
}

// op: vaehmd_rotation_loss
// pred, truth: [B, J, 3, 3] global rotation matrices  ->  []  mean_b sum_j angle(pred_bj, truth_bj)
template <class T>
Var<T> vaehmd_rotation_loss(const Var<T>& pred, const Var<T>& truth) {
    detail::check_pair("vaehmd_rotation_loss", pred, truth);
    if (pred.rank() != 4 || pred.dim(2) != 3 || pred.dim(3) != 3 || pred.dim(0) < 1)
        fail("vaehmd_rotation_loss: needs rotations [B, J, 3, 3], got ", pred.shape().str());
    const int64_t B = pred.dim(0), J = pred.dim(1);
    // tr(A B^T) = sum of the element-wise product
    const Var<T> tr = sum(reshape(mul(pred, truth), Shape{B, J, 9}), 2);  // [B, J]
    const Var<T> cos = scale(sub(tr, Var<T>::constant(Tensor<T>::full(Shape{1}, T(1)))), T(0.5));
    const auto windows = static_cast<T>(global_count(static_cast<double>(B)));  // as in vaehmd_position_loss
    return scale(sum_all(acos_linear(cos, T(kVaeHmdAcosBound))), T(1) / windows);
}

// op: vaehmd_objective
// out: a VAE-HMD forward pass (recon [B, 132], mu, logvar [B, L])  truth: [B, 132] the true 6D pose
// (phase 1: the encoded pose itself; phase 2: the last frame of the window)
template <class T>
LossTerms<T> vaehmd_objective(const VaeHmdOutput<T>& out, const Tensor<T>& truth, const body::Skeleton& skeleton,
                              double beta) {
    if (truth.rank() != 2 || truth.dim(1) != kPoseDim || truth.dim(0) != out.recon.dim(0))
        fail("vaehmd_objective: truth must be [B, 132] matching the prediction ", out.recon.shape().str(), ", got ",
             truth.shape().str());
    const int64_t B = truth.dim(0);
    const Shape joints6{B, body::kNumJoints, 6};
    const body::FkResult<T> fp = body::forward_kinematics_6d(reshape(out.recon, joints6), Var<T>(), skeleton);
    body::FkResult<T> ft;
    {
        NoGradGuard no_grad;
        ft = body::forward_kinematics_6d(Var<T>::constant(truth.reshape(joints6)), Var<T>(), skeleton);
    }
    LossTerms<T> terms;
    terms.prediction = out.recon;
    terms.latent = out.mu;
    terms.push("pos", kVaeHmdPosWeight, vaehmd_position_loss(fp.positions, Var<T>::constant(ft.positions.value())));
    terms.push("rot", kVaeHmdRotWeight, vaehmd_rotation_loss(fp.rotations, Var<T>::constant(ft.rotations.value())));
    if (beta > 0) terms.push("kl", beta, kl_loss(out.mu, out.logvar));
    return terms;
}

}  // namespace sparsepose::model
