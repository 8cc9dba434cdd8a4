#pragma once
// The losses of the three stages, as differentiable functions of Vars (each composed of gradient-checked
// ops, each with its own rows in the gradient-check table, model/gradcheck_cases.hpp).
//
// Shapes and legend (B windows, T frames, J joints, D latent width):
//   pose / 6D   [B, T, 6J]   J joints in 6D (canonical columns layout); J = 22 (132 values) for poses
//   positions   [B, T, J, 3]
//   mask        [B, T]       per-frame weight (1 = the frame counts, 0 = it does not; any finite w >= 0)
//   latents     [B, D]       row weight [B] (optional: undefined = all 1)
// "Mean over the counted frames" = sum_{b,t} w_bt f_bt / sum_{b,t} w_bt, where f_bt is already averaged over
// joints. An empty selection (sum of weights 0, e.g. a velocity over a window with one counted frame)
// gives 0 with a zero gradient, never NaN.
//
//   rotation_loss        mean over (b, t, j) of ||pred_j - true_j||_2 (the L2 norm of each joint's 6-vector;
//                        the paper's L_rot, Eq. 15; raw network output, not Gram-Schmidt, against the true 6D)
//   joint_position_loss  mean over (b, t, j) of ||p_hat_j - p_j||_2                       (L_pos)
//   joint_velocity_loss  the same on frame differences p_t - p_{t-1} (per frame, not per second); a pair
//                        counts with weight w_t w_{t-1} (both frames counted)             (L_vel)
//   l1_loss              mean over every element of |pred - truth| (PyTorch's nn.L1Loss(), reduction mean;
//                        AvatarPoser's loss terms)
//   position_loss        joint_position_loss of FK(pred 6D) vs FK(true 6D): body/forward_kinematics_6d with
//                        zero translation (root-relative positions, pelvis at J_0), the rest joints given
//   velocity_loss        joint_velocity_loss of the same FK positions
//   cosine_loss          weighted mean over rows of 1 - cos(a_b, b_b)  (cos as F.cosine_similarity, eps 1e-8)
//   clip_loss            Eq. 9-10, 12-13: 1 - cos(c, M) for CLIP targets c (constants) and latents M
//   latent_matching_loss 1 - cos(M*, M) with M the frozen full encoder's latent (a constant): the sparse
//                        encoder's loss when no CLIP targets exist
//   kl_loss              KL(N(mu, sigma^2) || N(0, I)) of the VAE prior's latent (Table 4's ACTOR prior)
//   motion_loss          Eq. 14: 1 - cos(E(GS(pred)), E(GS(true))) with E the frozen full motion encoder and
//                        GS the Gram-Schmidt normalisation of the 6D (rot6d -> matrix -> rot6d); gradients
//                        flow through E to pred, E's parameters must be frozen and its store in eval mode
//
// Objectives (what a training step runs; each returns LossTerms: the weighted total and every unweighted
// term by name, in a fixed order; a term is computed and listed only when its coefficient is > 0 and, for
// the CLIP terms, when the batch carries targets of that kind):
//   prior_objective     Eq. 8: prior_rot L_rot + prior_pos L_pos + prior_vel L_vel (recon of the input
//                       window through encoder and decoder) + clip_text L_text + clip_image L_image
//                       (+ kl kl_loss for the VAE prior, prior_type actor_vae)
//                       terms: rot, pos, vel, clip_text, clip_image, kl
//   sparse_objective    sparse_latent (1 - cos(M*, M_full)) over the windows WITHOUT CLIP targets (M_full:
//                       the frozen prior's encoder on the true motion of the window)
//                       + sparse_recon (prior_rot L_rot + prior_pos L_pos + prior_vel L_vel) of the frozen
//                       decoder's reconstruction from M*
//                       + clip_text L*_text + clip_image L*_image (Eq. 11-13, windows with CLIP targets)
//                       terms: latent, recon_rot, recon_pos, recon_vel, clip_text, clip_image
//   sequence_objective  Eq. 15: rot L_rot + pos L_pos + vel L_vel + motion L_mo; the first `warmup` steps
//                       of every window and its padded frames do not count (sequence_loss_mask); L_mo is
//                       over the last min(S, encoder window) frames of the window (one motion window per
//                       training window at S = T = 60)
//                       terms: rot, pos, vel, motion
//   avatarposer_objective  AvatarPoser's official loss (models/model_avatarposer.py optimize_parameters,
//                       G_lossfn_type "l1"): 0.02 L1(root 6D) + L1(joints 1..21 6D) + L1(FK joint positions),
//                       on the last frame of each window (the frame the model predicts); raw outputs against
//                       the true 6D; positions: pose_positions (zero translation, root orientation applied,
//                       pelvis at J_0), i.e. ROOT-RELATIVE, as the official fk_module (body_model(pose_body,
//                       root_orient).Jtr, no trans). The official Jtr has SMPL-H's 52 joints (hands at
//                       zero pose); ours has the 22 body joints.
//                       terms: root, rot, pos
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "../body/forward_kinematics.hpp"
#include "../body/rotation_ops.hpp"
#include "../core/data_parallel.hpp"
#include "../core/ops.hpp"
#include "avatarposer.hpp"
#include "clip_targets.hpp"
#include "config.hpp"
#include "motion_encoder.hpp"
#include "motion_prior.hpp"
#include "sequence_model.hpp"
#include "sparse_encoder.hpp"

namespace sparsepose::model {

namespace detail {

inline std::string shapes_str(const Shape& a, const Shape& b) { return a.str() + " and " + b.str(); }

// A mask / weight must have `expected` shape and finite values >= 0.
template <class T>
void check_weight(const char* op, const char* what, const Tensor<T>& w, const Shape& expected) {
    if (!w.defined()) fail(op, ": the ", what, " is undefined (expected ", expected.str(), ")");
    if (w.shape() != expected) fail(op, ": the ", what, " must be ", expected.str(), ", got ", w.shape().str());
    for (int64_t i = 0; i < w.numel(); ++i)
        if (!(w[i] >= T(0)) || !std::isfinite(w[i]))
            fail(op, ": ", what, " element ", i, " is ", w[i], " (weights must be finite and >= 0)");
}

// sum(w * x) / sum(w) over all elements (x and w of one shape); 0 with a zero gradient when sum(w) == 0.
template <class T>
Var<T> weighted_mean(const Var<T>& x, const Tensor<T>& w) {
    double total = 0;
    for (int64_t i = 0; i < w.numel(); ++i) total += static_cast<double>(w[i]);
    total = global_count(total);  // the sum over every process of a data-parallel run (core/data_parallel.hpp)
    const Var<T> s = sum_all(mul(x, Var<T>::constant(w)));
    return scale(s, static_cast<T>(total > 0 ? 1.0 / total : 1.0));
}

template <class T>
void check_pair(const char* op, const Var<T>& pred, const Var<T>& truth) {
    if (pred.shape() != truth.shape())
        fail(op, ": prediction and truth must have the same shape, got ", shapes_str(pred.shape(), truth.shape()));
}

}  // namespace detail

// ---- masks -------------------------------------------------------------------------------------------

// All frames count: [B, T] of ones.
template <class T>
Tensor<T> all_frames(int64_t B, int64_t frames) {
    return Tensor<T>::full(Shape{B, frames}, T(1));
}

// The sequence losses' frame weights: `real` [B, S] (1 = a real frame, 0 = start padding; data/windows.hpp)
// with the first `warmup` steps of every window set to 0.
template <class T>
Tensor<T> sequence_loss_mask(const Tensor<T>& real, int64_t warmup) {
    if (real.rank() != 2) fail("sequence_loss_mask: real must be [B, S], got ", real.shape().str());
    if (warmup < 0) fail("sequence_loss_mask: warmup must be >= 0, got ", warmup);
    detail::check_weight("sequence_loss_mask", "real-frame mask", real, real.shape());
    Tensor<T> m = real.clone();
    const int64_t B = real.dim(0), S = real.dim(1);
    for (int64_t b = 0; b < B; ++b)
        for (int64_t t = 0; t < std::min(warmup, S); ++t) m[b * S + t] = T(0);
    return m;
}

// ---- pose losses ---------------------------------------------------------------------------------------

// op: rotation_loss
// pred, truth: [B, T, 6J]  mask: [B, T]  ->  []   (Eq. 15's L_rot)
template <class T>
Var<T> rotation_loss(const Var<T>& pred, const Var<T>& truth, const Tensor<T>& mask) {
    detail::check_pair("rotation_loss", pred, truth);
    if (pred.rank() != 3 || pred.dim(2) % 6 != 0 || pred.dim(2) == 0)
        fail("rotation_loss: needs 6D poses [B, T, 6J], got ", pred.shape().str());
    const int64_t B = pred.dim(0), Tn = pred.dim(1), J = pred.dim(2) / 6;
    detail::check_weight("rotation_loss", "mask", mask, Shape{B, Tn});
    const Var<T> d = reshape(sub(pred, truth), Shape{B, Tn, J, 6});
    return detail::weighted_mean(mean(l2_norm_rows(d), 2), mask);
}

// op: joint_position_loss
// pred, truth: [B, T, J, 3]  mask: [B, T]  ->  []   (Eq. 15's L_pos on given positions)
template <class T>
Var<T> joint_position_loss(const Var<T>& pred, const Var<T>& truth, const Tensor<T>& mask) {
    detail::check_pair("joint_position_loss", pred, truth);
    if (pred.rank() != 4 || pred.dim(3) != 3 || pred.dim(2) < 1)
        fail("joint_position_loss: needs positions [B, T, J, 3], got ", pred.shape().str());
    detail::check_weight("joint_position_loss", "mask", mask, Shape{pred.dim(0), pred.dim(1)});
    return detail::weighted_mean(mean(l2_norm_rows(sub(pred, truth)), 2), mask);
}

// op: joint_velocity_loss
// pred, truth: [B, T, J, 3] with T >= 2  mask: [B, T]  ->  []   (Eq. 15's L_vel on given positions)
//   per pair (t-1, t): mean_j ||(p_hat_t - p_hat_{t-1}) - (p_t - p_{t-1})||_2, weight w_t w_{t-1}
template <class T>
Var<T> joint_velocity_loss(const Var<T>& pred, const Var<T>& truth, const Tensor<T>& mask) {
    detail::check_pair("joint_velocity_loss", pred, truth);
    if (pred.rank() != 4 || pred.dim(3) != 3 || pred.dim(2) < 1 || pred.dim(1) < 2)
        fail("joint_velocity_loss: needs positions [B, T, J, 3] with T >= 2, got ", pred.shape().str());
    const int64_t B = pred.dim(0), Tn = pred.dim(1);
    detail::check_weight("joint_velocity_loss", "mask", mask, Shape{B, Tn});
    Tensor<T> pair(Shape{B, Tn - 1});
    for (int64_t b = 0; b < B; ++b)
        for (int64_t t = 1; t < Tn; ++t) pair[b * (Tn - 1) + t - 1] = mask[b * Tn + t] * mask[b * Tn + t - 1];
    const Var<T> dv = sub(sub(slice(pred, 1, 1, Tn), slice(pred, 1, 0, Tn - 1)),
                          sub(slice(truth, 1, 1, Tn), slice(truth, 1, 0, Tn - 1)));
    return detail::weighted_mean(mean(l2_norm_rows(dv), 2), pair);
}

// op: l1_loss
// pred, truth: any one shape with at least one element  ->  []   mean |pred - truth| (nn.L1Loss())
// Under data-parallel training the mean is over the elements of every process (core/data_parallel.hpp):
// the sum of this process's, divided by the global count. One process keeps mean_all's own arithmetic.
template <class T>
Var<T> l1_loss(const Var<T>& pred, const Var<T>& truth) {
    detail::check_pair("l1_loss", pred, truth);
    if (pred.numel() < 1) fail("l1_loss: needs at least one element, got ", pred.shape().str());
    const Var<T> a = abs(sub(pred, truth));
    const double local = static_cast<double>(a.numel()), total = global_count(local);
    if (total == local) return mean_all(a);
    return scale(sum_all(a), static_cast<T>(1.0 / total));
}

// FK positions of 6D poses: x [B, T, 132] -> [B, T, 22, 3], zero translation (root-relative, pelvis at J_0).
template <class T>
Var<T> pose_positions(const Var<T>& x, const body::Skeleton& skeleton) {
    if (x.rank() != 3 || x.dim(2) != kPoseDim)
        fail("pose_positions: needs 6D poses [B, T, 132], got ", x.shape().str());
    return body::forward_kinematics_6d(reshape(x, Shape{x.dim(0), x.dim(1), body::kNumJoints, 6}), Var<T>(), skeleton)
        .positions;
}

// op: position_loss
// pred, truth: [B, T, 132] 6D poses  mask: [B, T]  ->  []   (L_pos through FK)
template <class T>
Var<T> position_loss(const Var<T>& pred, const Var<T>& truth, const Tensor<T>& mask, const body::Skeleton& skeleton) {
    detail::check_pair("position_loss", pred, truth);
    return joint_position_loss(pose_positions(pred, skeleton), pose_positions(truth, skeleton), mask);
}

// op: velocity_loss
// pred, truth: [B, T, 132] 6D poses with T >= 2  mask: [B, T]  ->  []   (L_vel through FK)
template <class T>
Var<T> velocity_loss(const Var<T>& pred, const Var<T>& truth, const Tensor<T>& mask, const body::Skeleton& skeleton) {
    detail::check_pair("velocity_loss", pred, truth);
    return joint_velocity_loss(pose_positions(pred, skeleton), pose_positions(truth, skeleton), mask);
}

// ---- latent losses -------------------------------------------------------------------------------------

// op: cosine_loss
// a, b: [B, D]  weight: [B] or undefined (all 1)  ->  []   weighted mean of 1 - cos(a_b, b_b)
template <class T>
Var<T> cosine_loss(const Var<T>& a, const Var<T>& b, const Tensor<T>& weight = Tensor<T>()) {
    if (a.rank() != 2 || a.shape() != b.shape() || a.dim(0) < 1)
        fail("cosine_loss: needs two [B, D] latents of one shape, got ", detail::shapes_str(a.shape(), b.shape()));
    const int64_t B = a.dim(0);
    const Tensor<T> w = weight.defined() ? weight : Tensor<T>::full(Shape{B}, T(1));
    detail::check_weight("cosine_loss", "row weight", w, Shape{B});
    const Var<T> one_minus = sub(Var<T>::constant(Tensor<T>::full(Shape{B}, T(1))), cosine_similarity(a, b));
    return detail::weighted_mean(one_minus, w);
}

// op: clip_loss
// latent: [B, D]  targets: [B, D] CLIP embeddings (constants)  weight: [B] (1 = the row has a target)  ->  []
// Eq. 9-10 (M of the full encoder) and Eq. 12-13 (M* of the sparse encoder): 1 - cos(CLIP(.), M).
template <class T>
Var<T> clip_loss(const Var<T>& latent, const Tensor<T>& targets, const Tensor<T>& weight) {
    if (!targets.defined() || targets.shape() != latent.shape())
        fail("clip_loss: CLIP targets ", targets.defined() ? targets.shape().str() : std::string("(undefined)"),
             " must match the latents ", latent.shape().str(), " (the embeddings' width must be the prior's d_model)");
    return cosine_loss(Var<T>::constant(targets), latent, weight);
}

// op: latent_matching_loss
// sparse_latent: [B, D] (M*)  full_latent: [B, D] (M of the frozen full encoder, a constant)  weight: [B]
// -> []   1 - cos(M*, M) averaged over the weighted rows
template <class T>
Var<T> latent_matching_loss(const Var<T>& sparse_latent, const Tensor<T>& full_latent,
                            const Tensor<T>& weight = Tensor<T>()) {
    if (!full_latent.defined() || full_latent.shape() != sparse_latent.shape())
        fail("latent_matching_loss: the full latent ",
             full_latent.defined() ? full_latent.shape().str() : std::string("(undefined)"),
             " must match the sparse latent ", sparse_latent.shape().str());
    return cosine_loss(sparse_latent, Var<T>::constant(full_latent), weight);
}

// 6D poses [B, T, 6J] -> the same after Gram-Schmidt (rot6d -> rotation matrix -> rot6d, columns layout).
template <class T>
Var<T> normalize_rot6d(const Var<T>& x) {
    if (x.rank() != 3 || x.dim(2) % 6 != 0 || x.dim(2) == 0)
        fail("normalize_rot6d: needs 6D poses [B, T, 6J], got ", x.shape().str());
    const Shape s = x.shape();
    const Var<T> R = body::rot6d_to_matrix(reshape(x, Shape{s[0], s[1], s[2] / 6, 6}));
    return reshape(body::matrix_to_rot6d(R), s);
}

// op: motion_loss
// encoder: the frozen full motion encoder (I = 132; store in eval mode)
// pred, truth: [B, T, 132] with T <= encoder window  weight: [B] or undefined  ->  []   (Eq. 14)
template <class T>
Var<T> motion_loss(const MotionEncoder<T>& encoder, const Var<T>& pred, const Var<T>& truth,
                   const Tensor<T>& weight = Tensor<T>()) {
    detail::check_pair("motion_loss", pred, truth);
    if (encoder.input_dim() != kPoseDim)
        fail("motion_loss: needs the full motion encoder (input 132), got an encoder with input ", encoder.input_dim());
    if (encoder.training())
        fail("motion_loss: the frozen full motion encoder's store is in training mode (dropout would be active); "
             "call set_training(false) on it");
    return cosine_loss(encoder.forward(normalize_rot6d(pred)), encoder.forward(normalize_rot6d(truth)), weight);
}

// op: kl_loss
// mu, logvar: [B, D]  ->  []   KL(N(mu, exp(logvar)) || N(0, I)) of a VAE latent (ACTOR's prior, Table 4):
//   mean over b of -1/2 sum_d (1 + logvar_bd - mu_bd^2 - exp(logvar_bd))
// (summed over the latent dimensions, averaged over the windows, so its weight loss.kl does not depend on
// the batch size)
template <class T>
Var<T> kl_loss(const Var<T>& mu, const Var<T>& logvar) {
    if (mu.rank() != 2 || mu.shape() != logvar.shape() || mu.dim(0) < 1)
        fail("kl_loss: needs mu and logvar [B, D] of one shape, got ", detail::shapes_str(mu.shape(), logvar.shape()));
    const Var<T> one = Var<T>::constant(Tensor<T>::full(mu.shape(), T(1)));
    const Var<T> inner = sub(add(one, logvar), add(mul(mu, mu), exp(logvar)));  // [B, D]
    return scale(detail::weighted_mean(sum(inner, 1), Tensor<T>::full(Shape{mu.dim(0)}, T(1))), T(-0.5));
}

// ---- objectives ----------------------------------------------------------------------------------------

template <class T>
struct LossTerms {
    Var<T> total;                                       // [] the weighted sum: run backward() on it
    std::vector<std::pair<std::string, Var<T>>> terms;  // every computed term, unweighted, in a fixed order
    Var<T> prediction;  // prior: recon [B, T, 132]; sparse: M* [B, D]; sequence: poses [B, S, 132]
    Var<T> latent;      // prior: M [B, D]; sparse: M* [B, D]; sequence: undefined

    // Appends `term` (unweighted) and adds coef * term to the total.
    void push(const std::string& name, double coef, const Var<T>& term) {
        terms.emplace_back(name, term);
        const Var<T> w = scale(term, static_cast<T>(coef));
        total = total.defined() ? sparsepose::add(total, w) : w;
    }
    bool has(const std::string& name) const {
        for (const auto& t : terms)
            if (t.first == name) return true;
        return false;
    }
    double value(const std::string& name) const {
        for (const auto& t : terms)
            if (t.first == name) return static_cast<double>(t.second.value()[0]);
        fail("LossTerms: no term named '", name, "'");
    }
    double total_value() const { return static_cast<double>(total.value()[0]); }
    // name -> value, plus "total".
    std::map<std::string, double> values() const {
        std::map<std::string, double> m;
        for (const auto& t : terms) m[t.first] = static_cast<double>(t.second.value()[0]);
        m["total"] = total_value();
        return m;
    }
};

namespace detail {

// Reconstruction terms of a predicted 6D window against the truth (FK computed once for pos and vel).
template <class T>
void add_reconstruction_terms(LossTerms<T>& out, const std::string& prefix, const Var<T>& pred, const Var<T>& truth,
                              const Tensor<T>& mask, const body::Skeleton& skeleton, double w_rot, double w_pos,
                              double w_vel, double outer = 1.0) {
    if (w_rot > 0) out.push(prefix + "rot", outer * w_rot, rotation_loss(pred, truth, mask));
    if (w_pos > 0 || w_vel > 0) {
        detail::check_pair("reconstruction loss", pred, truth);
        const Var<T> ph = pose_positions(pred, skeleton);
        const Var<T> pt = pose_positions(truth, skeleton);
        if (w_pos > 0) out.push(prefix + "pos", outer * w_pos, joint_position_loss(ph, pt, mask));
        if (w_vel > 0) out.push(prefix + "vel", outer * w_vel, joint_velocity_loss(ph, pt, mask));
    }
}

template <class T>
void add_clip_terms(LossTerms<T>& out, const Var<T>& latent, const ClipBatch<T>* clip, const LossConfig& loss) {
    if (!clip) return;
    if (clip->has_text() && loss.clip_text > 0)
        out.push("clip_text", loss.clip_text, clip_loss(latent, clip->text, clip->text_weight));
    if (clip->has_image() && loss.clip_image > 0)
        out.push("clip_image", loss.clip_image, clip_loss(latent, clip->image, clip->image_weight));
}

inline void check_motion(const char* op, const Shape& s, int64_t window) {
    if (s.rank() != 3 || s[2] != kPoseDim || s[0] < 1 || s[1] < 2 || s[1] > window)
        fail(op, ": the motion must be [B, T, 132] with 2 <= T <= window ", window, ", got ", s.str());
}

template <class T>
void finish_terms(const LossTerms<T>& out, const char* op) {
    if (!out.total.defined())
        fail(op, ": every loss coefficient of this stage is 0 (or no CLIP targets were given): nothing to train");
}

}  // namespace detail

// op: prior_objective
// motion: [B, T, 132] (the window; also the reconstruction target)  mask: [B, T]  clip: optional targets
template <class T>
LossTerms<T> prior_objective(const MotionPrior<T>& prior, const Var<T>& motion, const Tensor<T>& mask,
                             const body::Skeleton& skeleton, const LossConfig& loss,
                             const ClipBatch<T>* clip = nullptr) {
    detail::check_motion("prior_objective", motion.shape(), prior.window());
    const PriorOutput<T> o = prior.forward(motion);
    LossTerms<T> out;
    out.prediction = o.recon;
    out.latent = o.latent;
    detail::add_reconstruction_terms(out, "", o.recon, motion, mask, skeleton, loss.prior_rot, loss.prior_pos,
                                     loss.prior_vel);
    detail::add_clip_terms(out, o.latent, clip, loss);
    if (o.logvar.defined() && loss.kl > 0) out.push("kl", loss.kl, kl_loss(o.latent, o.logvar));
    detail::finish_terms(out, "prior_objective");
    return out;
}

// op: sparse_objective
// sparse: [B, T, 54] raw sparse motion signals  motion: [B, T, 132] the true motion of the same windows
// prior: the frozen motion prior (parameters frozen, store in eval mode)  mask: [B, T] (reconstruction)
template <class T>
LossTerms<T> sparse_objective(const SparseMotionEncoder<T>& encoder, const MotionPrior<T>& prior, const Var<T>& sparse,
                              const Tensor<T>& motion, const Tensor<T>& mask, const body::Skeleton& skeleton,
                              const LossConfig& loss, const ClipBatch<T>* clip = nullptr) {
    detail::check_motion("sparse_objective", motion.shape(), prior.window());
    if (sparse.rank() != 3 || sparse.dim(0) != motion.dim(0) || sparse.dim(1) != motion.dim(1) ||
        sparse.dim(2) != kSparseDim)
        fail("sparse_objective: sparse signals must be [B, T, 54] matching the motion ", motion.shape().str(), ", got ",
             sparse.shape().str());
    if (encoder.d_model() != prior.d_model())
        fail("sparse_objective: the sparse encoder's latent (", encoder.d_model(), ") and the prior's (", prior.d_model(),
             ") differ");
    if (prior.training())
        fail("sparse_objective: the frozen motion prior's store is in training mode; call set_training(false) on it");
    const int64_t B = motion.dim(0);
    const Var<T> m = encoder.forward(sparse);
    LossTerms<T> out;
    out.prediction = m;
    out.latent = m;
    if (loss.sparse_latent > 0) {
        Tensor<T> full;
        {
            NoGradGuard no_grad;
            full = prior.encode(Var<T>::constant(motion)).value();
        }
        Tensor<T> w = Tensor<T>::full(Shape{B}, T(1));  // windows without CLIP targets
        if (clip) {
            for (int64_t b = 0; b < B; ++b) {
                const bool text = clip->has_text() && loss.clip_text > 0 && clip->text_weight[b] > T(0);
                const bool image = clip->has_image() && loss.clip_image > 0 && clip->image_weight[b] > T(0);
                if (text || image) w[b] = T(0);
            }
        }
        out.push("latent", loss.sparse_latent, latent_matching_loss(m, full, w));
    }
    if (loss.sparse_recon > 0) {
        const Var<T> recon = prior.decode(m, motion.dim(1));
        detail::add_reconstruction_terms(out, "recon_", recon, Var<T>::constant(motion), mask, skeleton, loss.prior_rot,
                                         loss.prior_pos, loss.prior_vel, loss.sparse_recon);
    }
    detail::add_clip_terms(out, m, clip, loss);
    detail::finish_terms(out, "sparse_objective");
    return out;
}

// op: sequence_objective
// x: [B, S, 54] normalized sparse signals  latents: [B, S, D] (undefined for No Motion Prior)
// truth: [B, S, 132] true local 6D  real: [B, S] (1 = real frame, 0 = padding)
// motion_encoder: the frozen full motion encoder (needed when loss.motion > 0; nullptr otherwise)
// Model: SequenceModel<T>, or anything with its forward(x, latents) (the finetuning run's layers).
template <class T, class Model>
LossTerms<T> sequence_objective(const Model& model,
                                const typename std::common_type<MotionEncoder<T>>::type* motion_encoder, const Var<T>& x,
                                const Var<T>& latents, const Tensor<T>& truth, const Tensor<T>& real,
                                const body::Skeleton& skeleton, const LossConfig& loss) {
    if (truth.rank() != 3 || truth.dim(2) != kPoseDim || truth.dim(0) != x.dim(0) || x.rank() != 3 ||
        truth.dim(1) != x.dim(1) || truth.dim(1) < 2)
        fail("sequence_objective: truth must be [B, S, 132] with S >= 2 matching x ", x.shape().str(), ", got ",
             truth.shape().str());
    const Var<T> pred = model.forward(x, latents);
    const Var<T> target = Var<T>::constant(truth);
    const Tensor<T> mask = sequence_loss_mask(real, loss.warmup);
    LossTerms<T> out;
    out.prediction = pred;
    detail::add_reconstruction_terms(out, "", pred, target, mask, skeleton, loss.rot, loss.pos, loss.vel);
    if (loss.motion > 0) {
        if (!motion_encoder)
            fail("sequence_objective: loss.motion = ", loss.motion, " needs the frozen full motion encoder (got none)");
        const int64_t S = x.dim(1), W = std::min(S, motion_encoder->window());
        out.push("motion", loss.motion,
                 motion_loss(*motion_encoder, slice(pred, 1, S - W, S), slice(target, 1, S - W, S)));
    }
    detail::finish_terms(out, "sequence_objective");
    return out;
}

// AvatarPoser's weight of the root (global orientation) term (the official 0.02).
inline constexpr double kAvatarPoserRootWeight = 0.02;

// op: avatarposer_objective
// x: [B, T, 54] normalized sparse signals of the windows  truth: [B, 132] true local 6D of each window's
// last frame  ->  0.02 L1(root) + L1(rot) + L1(pos) (see the top)
template <class T>
LossTerms<T> avatarposer_objective(const AvatarPoser<T>& model, const Var<T>& x, const Tensor<T>& truth,
                                   const body::Skeleton& skeleton) {
    if (truth.rank() != 2 || truth.dim(1) != kPoseDim || x.rank() != 3 || truth.dim(0) != x.dim(0))
        fail("avatarposer_objective: truth must be [B, 132] matching x ", x.shape().str(), ", got ", truth.shape().str());
    const int64_t B = truth.dim(0);
    const Var<T> pred = model.forward(x);  // [B, 132]
    const Var<T> target = Var<T>::constant(truth);
    LossTerms<T> out;
    out.prediction = pred;
    out.push("root", kAvatarPoserRootWeight, l1_loss(slice(pred, 1, 0, kRootDim), slice(target, 1, 0, kRootDim)));
    out.push("rot", 1.0, l1_loss(slice(pred, 1, kRootDim, kPoseDim), slice(target, 1, kRootDim, kPoseDim)));
    const Shape one_frame{B, 1, kPoseDim};
    out.push("pos", 1.0, l1_loss(pose_positions(reshape(pred, one_frame), skeleton),
                                 pose_positions(reshape(target, one_frame), skeleton)));
    return out;
}

}  // namespace sparsepose::model
