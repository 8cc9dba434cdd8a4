#pragma once
// nn::MultiheadAttention: PyTorch's nn.MultiheadAttention with batch_first = True, over the fused
// attention op (attention_op.hpp).
//
// Shapes: query [B, Tq, E], key and value [B, Tk, E]  ->  [B, Tq, E]     (E = embed_dim, d = E / heads)
// Parameters (state_dict names): `in_proj_weight` [3E, E] (rows q | k | v), `in_proj_bias` [3E],
//   `out_proj.weight` [E, E], `out_proj.bias` [E].
// Init (PyTorch's _reset_parameters): in_proj_weight Xavier uniform, in_proj_bias 0, out_proj.weight
//   nn.Linear's default, out_proj.bias 0.
// Computation: q = query W_q^T + b_q, k = key W_k^T + b_k, v = value W_v^T + b_v; per head
//   softmax(q k^T / sqrt(d) + mask) v (attention dropout in training); out = concat(heads) W_o^T + b_o.
// The projections are arranged to do the least work: self attention (query, key and value the same Var)
// is one GEMM with the whole in_proj into [B, T, 3E]; cross attention (key and value the same Var, e.g. a
// decoder's memory) is one GEMM for q and one for k | v, with views of the weight rows (no copies).
// A 1-token memory without masks takes an exact shortcut (Note [memory of length 1]).
// Masks: see AttentionMask (key padding [B, Tk], boolean or additive [Tq, Tk], causal) and
// Note [fully masked rows] in attention_op.hpp.
#include <algorithm>
#include <vector>

#include "../core/init.hpp"
#include "../core/ops.hpp"
#include "attention_op.hpp"
#include "linear.hpp"
#include "parameter_rows.hpp"

namespace sparsepose::nn {

// Typed view of a MultiheadAttention's weights for kernels on plain buffers (see LinearWeights).
template <class T>
struct MultiheadAttentionWeights {
    const T* in_proj_weight = nullptr;  // [3E, E], rows q | k | v
    const T* in_proj_bias = nullptr;    // [3E]
    LinearWeights<T> out_proj;          // [E, E], [E]
    int64_t embed_dim = 0, heads = 1;
    std::string name;                   // state_dict name of in_proj_weight
};

template <class T>
class MultiheadAttention : public Module<T> {
public:
    MultiheadAttention(ParameterStore<T>& store, const std::string& prefix, int64_t embed_dim, int64_t num_heads,
                       double dropout = 0.0)
        : Module<T>(store, prefix),
          e_(embed_dim),
          heads_(num_heads),
          dropout_(dropout),
          in_w_(&this->add_parameter("in_proj_weight", Shape{3 * embed_dim, embed_dim})),
          in_b_(&this->add_parameter("in_proj_bias", Shape{3 * embed_dim})),
          out_proj_(store, this->child("out_proj"), embed_dim, embed_dim) {
        if (embed_dim <= 0 || num_heads <= 0 || embed_dim % num_heads != 0)
            fail("MultiheadAttention '", prefix, "': embed_dim ", embed_dim, " must be a positive multiple of num_heads ",
                 num_heads);
        if (!(dropout >= 0.0 && dropout < 1.0))
            fail("MultiheadAttention '", prefix, "': dropout must be in [0, 1), got ", dropout);
        // PyTorch creates out_proj before drawing in_proj_weight; the order of draws here is ours.
        init::xavier_uniform(in_w_->value, store.rng());
        in_b_->value.set_zero();
        out_proj_.bias().value.set_zero();
    }

    // query [B, Tq, E], key / value [B, Tk, E] -> [B, Tq, E]
    Var<T> forward(const Var<T>& query, const Var<T>& key, const Var<T>& value,
                   const AttentionMask<T>& mask = AttentionMask<T>()) const {
        check_input("query", query);
        check_input("key", key);
        check_input("value", value);
        if (key.shape() != value.shape() || key.dim(0) != query.dim(0))
            fail("MultiheadAttention '", this->prefix(), "': key ", key.shape().str(), " and value ",
                 value.shape().str(), " must be [B, Tk, E] with the batch of query ", query.shape().str());
        const AttentionDropout drop = attention_dropout();
        Var<T> heads_out;
        if (key.node() == value.node() && key.dim(1) == 1 && mask.empty()) {
            // Note [memory of length 1]: softmax over a single key is exactly 1, so every query's output is
            // that key's value: out[b, i] = out_proj(v[b, 0]) for all i, and the query gets no gradient
            // (PyTorch's is exactly 0 too). Skip the q projection and the attention; project the one memory
            // token and repeat it. (The paper's decoder attends to a 1-token memory in every layer: in a
            // paper-size prior step this saves 8 [1952 x 512 x 512] products and their two backward ones.)
            Var<T> v = linear(key, parameter_rows(*in_w_, 2 * e_, 3 * e_), parameter_rows(*in_b_, 2 * e_, 3 * e_));
            const int64_t B = query.dim(0), Tq = query.dim(1);
            if (!drop.active())
                return index_select(out_proj_.forward(v), 1, std::vector<int64_t>(static_cast<size_t>(Tq), 0));
            // Attention dropout drops or scales the one weight of each (batch, head, query): the head's output
            // row is keep[b, h, i] * v[b, 0, head h]. keep is drawn by the attention op's own draw_keep
            // ([B, heads, Tq, 1] in order, the same generator), so both paths give the same values.
            Tensor<T> keep = Tensor<T>::uninitialized(Shape{B, Tq, e_});  // every element filled below
            const int64_t d = e_ / heads_;
            std::vector<T> w(static_cast<size_t>(B * heads_ * Tq));
            drop.draw_keep(int64_t(w.size()), w.data());
            for (int64_t x = 0; x < int64_t(w.size()); ++x) {
                const int64_t b = x / (heads_ * Tq), h = (x / Tq) % heads_, i = x % Tq;
                std::fill_n(keep.data() + (b * Tq + i) * e_ + h * d, d, w[static_cast<size_t>(x)]);
            }
            Var<T> repeated = index_select(v, 1, std::vector<int64_t>(static_cast<size_t>(Tq), 0));  // [B, Tq, E]
            return out_proj_.forward(mul(repeated, Var<T>::constant(keep)));
        }
        if (query.node() == key.node() && key.node() == value.node()) {
            Var<T> qkv = linear(query, in_w_->var(), in_b_->var());  // [B, T, 3E]
            heads_out = attention_qkv(qkv, heads_, mask, drop);
        } else if (key.node() == value.node()) {
            Var<T> q = linear(query, parameter_rows(*in_w_, 0, e_), parameter_rows(*in_b_, 0, e_));
            Var<T> kv = linear(key, parameter_rows(*in_w_, e_, 3 * e_), parameter_rows(*in_b_, e_, 3 * e_));
            heads_out = attention_q_kv(q, kv, heads_, mask, drop);
        } else {
            Var<T> q = linear(query, parameter_rows(*in_w_, 0, e_), parameter_rows(*in_b_, 0, e_));
            Var<T> k = linear(key, parameter_rows(*in_w_, e_, 2 * e_), parameter_rows(*in_b_, e_, 2 * e_));
            Var<T> v = linear(value, parameter_rows(*in_w_, 2 * e_, 3 * e_), parameter_rows(*in_b_, 2 * e_, 3 * e_));
            heads_out = attention(q, k, v, heads_, mask, drop);
        }
        return out_proj_.forward(heads_out);
    }

    // Self attention: x [B, T, E] -> [B, T, E]
    Var<T> self_attention(const Var<T>& x, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        return forward(x, x, x, mask);
    }
    // Cross attention: x [B, Tq, E] attends to memory [B, Tk, E] (any Tk >= 1).
    Var<T> cross_attention(const Var<T>& x, const Var<T>& memory, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        return forward(x, memory, memory, mask);
    }

    MultiheadAttentionWeights<T> weights() const {
        return MultiheadAttentionWeights<T>{in_w_->value.data(), in_b_->value.data(), out_proj_.weights(), e_, heads_,
                                            in_w_->name};
    }

    int64_t embed_dim() const { return e_; }
    int64_t num_heads() const { return heads_; }
    double dropout() const { return dropout_; }

private:
    void check_input(const char* what, const Var<T>& v) const {
        if (v.rank() != 3 || v.dim(2) != e_)
            fail("MultiheadAttention '", this->prefix(), "': ", what, " must be [B, T, ", e_, "] (batch first), got ",
                 v.shape().str());
    }
    AttentionDropout attention_dropout() const {
        AttentionDropout d;
        if (dropout_ > 0.0 && this->training()) {
            d.p = dropout_;
            d.rng = &this->store().rng();
        }
        return d;
    }

    int64_t e_, heads_;
    double dropout_;
    Parameter<T>* in_w_;
    Parameter<T>* in_b_;
    Linear<T> out_proj_;
};

}  // namespace sparsepose::nn
