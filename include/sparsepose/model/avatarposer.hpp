#pragma once
// AvatarPoser (Jiang et al., ECCV 2022; the paper's Table 1 baseline "AvatarPoser" at T = 40 and
// "AvatarPoser-60" at T = 60), built as its official code builds it (eth-siplab/AvatarPoser,
// models/network.py, models/model_avatarposer.py), on the input and output format every
// model of this project shares (the paper: "all models share the input and output format"):
//
//   x      = normalized sparse signals X of frames t-T+1..t (Eq. 4-7)    [B, T, 54]
//   h      = x W_e^T + b_e                      linear_embedding           [B, T, d]
//   h      = TransformerEncoder(h)              post-norm, ReLU, no positional encoding, no mask, no
//                                               final norm (nn.TransformerEncoder of
//                                               nn.TransformerEncoderLayer(d, nhead) defaults)
//   z      = h[:, T - 1]                        the last token             [B, d]
//   root   = stabilizer(z)                      Linear(d, H) ReLU Linear(H, 6)     [B, 6]
//   joints = joint_rotation_decoder(z)          Linear(d, H) ReLU Linear(H, 126)   [B, 126]
//   out    = [root | joints]                    22 local rotations in 6D   [B, 132]
// (H = head_hidden, 256 in the official code.) Joint 0 of `out` is the global root orientation, joints
// 1..21 the local rotations: our pose format (model/motion_decoder.hpp), so eval's FK with the dataset body
// and head alignment apply unchanged. 6D layout: our canonical columns layout, which is AvatarPoser's own
// ([col0, col1], utils_transform.matrot2sixd).
//
// Parameters (the official state_dict names, so an AvatarPoser state_dict of the same sizes loads as is):
//   linear_embedding.{weight [d, 54], bias [d]}
//   transformer_encoder.layers.<i>.{self_attn.in_proj_weight, ..., norm2.bias}  (nn/transformer_encoder.hpp)
//   stabilizer.0.{weight [H, d], bias [H]}, stabilizer.2.{weight [6, H], bias [6]}
//   joint_rotation_decoder.0.{weight [H, d], bias [H]}, joint_rotation_decoder.2.{weight [126, H], bias [126]}
// Published size (d 256, 3 layers, 8 heads, ff 2048, H 256): 4,124,804 parameters (tests check the count).
// Init: as the official training (models/select_model.py init_weights with the options' init_type
// "kaiming_normal", init_gain 0.2): PyTorch's defaults, then every Linear module's weight (the embedding,
// attention out_proj, linear1/linear2, the four head layers) redrawn as 0.2 clamp(N(0, 2 / fan_in), -1, 1);
// biases, in_proj_weight (a parameter of the attention, not a Linear module) and the norms keep the
// defaults. Draw order: the defaults as listed, then the redraws in the same order.
// Dropout 0.1 (training mode only): on the attention weights, after each sub-layer, inside the feed-forward.
// The last layer computes the last position only (TransformerEncoder::forward_last: exact, since a
// position's output depends on its own query alone).
#include <algorithm>
#include <memory>
#include <string>

#include "../core/init.hpp"
#include "../core/ops.hpp"
#include "../nn/linear.hpp"
#include "../nn/transformer_encoder.hpp"
#include "config.hpp"
#include "model_base.hpp"
#include "motion_decoder.hpp"  // kPoseDim
#include "sparse_encoder.hpp"  // kSparseDim

namespace sparsepose::model {

inline constexpr int64_t kRootDim = 6;                  // the stabilizer's output: the root orientation in 6D
inline constexpr int64_t kJointsDim = kPoseDim - kRootDim;  // 126: joints 1..21 in 6D

template <class T>
class AvatarPoser : public ModelBase<T> {
public:
    static constexpr const char* kKind = "avatarposer";

    AvatarPoser(const AvatarPoserConfig& c, uint64_t seed)
        : ModelBase<T>(kKind, seed),
          cfg_(c),
          embedding_(this->store(), "linear_embedding.", kSparseDim, c.d_model),
          encoder_(this->store(), "transformer_encoder.", c.layer(), c.layers),
          stab1_(this->store(), "stabilizer.0.", c.d_model, c.head_hidden),
          stab2_(this->store(), "stabilizer.2.", c.head_hidden, kRootDim),
          dec1_(this->store(), "joint_rotation_decoder.0.", c.d_model, c.head_hidden),
          dec2_(this->store(), "joint_rotation_decoder.2.", c.head_hidden, kJointsDim) {
        const std::string suffix = ".weight";
        for (auto& p : this->store().entries()) {
            const bool linear_weight = p.value.rank() == 2 && p.name.size() > suffix.size() &&
                                       p.name.compare(p.name.size() - suffix.size(), suffix.size(), suffix) == 0;
            if (!linear_weight) continue;
            init::kaiming_normal(p.value, this->store().rng());  // a = 0, fan_in: the ReLU gain sqrt(2)
            for (int64_t i = 0; i < p.value.numel(); ++i)
                p.value[i] = static_cast<T>(0.2 * std::clamp(static_cast<double>(p.value[i]), -1.0, 1.0));
        }
        this->finish_construction();
    }
    // From a run config (its model.avatarposer block; an error naming the file when it has none).
    explicit AvatarPoser(const Config& c) : AvatarPoser(require_config(c), c.seed) {}

    // The model.avatarposer block of a config, or an error naming the file.
    static const AvatarPoserConfig& require_config(const Config& c) {
        if (!c.model.avatarposer)
            fail(c.file.empty() ? std::string("the config") : c.file,
                 ": model.avatarposer is missing (the AvatarPoser baseline's sizes: {\"d_model\", \"layers\", \"heads\", "
                 "\"feedforward\", \"dropout\", \"window\"}; configs/small.json has one)");
        return *c.model.avatarposer;
    }

    // x: [B, T', 54] normalized signals, any T' >= 1 (the model has no positional encoding; T' = window in
    // training and evaluation) -> [B, 132] raw 6D of the window's last frame
    Var<T> forward(const Var<T>& x) const {
        if (x.rank() != 3 || x.dim(2) != kSparseDim || x.dim(0) < 1 || x.dim(1) < 1)
            fail("AvatarPoser: x must be [B, T, 54], got ", x.shape().str());
        const int64_t B = x.dim(0);
        const Var<T> h = encoder_.forward_last(embedding_.forward(x), 1);  // [B, 1, d]
        const Var<T> z = reshape(h, Shape{B, cfg_.d_model});
        const Var<T> root = stab2_.forward(relu(stab1_.forward(z)));
        const Var<T> joints = dec2_.forward(relu(dec1_.forward(z)));
        return concat(std::vector<Var<T>>{root, joints}, 1);
    }

    // Inference (no recording, eval mode for the call): x [B, T', 54] -> [B, 132].
    Tensor<T> infer(const Tensor<T>& x) const {
        NoGradGuard no_grad;
        TrainingModeGuard<T> eval(this->store(), false);
        return forward(Var<T>::constant(x)).value();
    }

    const AvatarPoserConfig& config() const { return cfg_; }
    int64_t window() const { return cfg_.window; }

private:
    AvatarPoserConfig cfg_;
    nn::Linear<T> embedding_;
    nn::TransformerEncoder<T> encoder_;
    nn::Linear<T> stab1_, stab2_, dec1_, dec2_;
};

}  // namespace sparsepose::model
