#pragma once
// The nn rows of the gradient-check table (gradcheck_table.hpp): the fused ops (attention, lstm,
// positional encoding), each at a tiny shape and at a shape past its threading / blocking thresholds,
// and every layer as a whole module (all parameters and inputs checked together).
//
// Module rows build the module in a fresh double store; the store's parameter values and gradients are
// the check's inputs (views), so the harness perturbs the very memory the module reads and its initial
// non-zero gradients sit in the store's flat gradient buffer. Rows with dropout reseed the store's rng
// at the start of every evaluation, so each evaluation draws the same masks.
#include <memory>
#include <vector>

#include "../core/gradcheck.hpp"
#include "../core/ops.hpp"
#include "lstm.hpp"
#include "positional_encoding.hpp"
#include "transformer_decoder.hpp"
#include "transformer_encoder.hpp"

namespace sparsepose::nn {

namespace detail {

using GcInputs = std::vector<GradcheckInput>;
using GcVars = std::vector<Var<double>>;

inline GradcheckCase nn_case(std::string op, std::string label, std::function<GcInputs(Rng&)> make, GradcheckFn fn,
                             int max_coords = 48, int directions = 2) {
    GradcheckOptions o;
    o.max_coords = max_coords;
    o.directions = directions;
    return GradcheckCase{std::move(op), std::move(label), std::move(make), std::move(fn), o};
}

// A 0 / 1 tensor with `ones` set at the given flat indices.
inline Tensor<double> mask_tensor(const Shape& s, const std::vector<int64_t>& ones) {
    Tensor<double> m(s);
    for (int64_t i : ones) m[i] = 1.0;
    return m;
}

// Flattens and concatenates the outputs into one vector (multi-output ops).
inline Var<double> flat_concat(const std::vector<Var<double>>& vs) {
    std::vector<Var<double>> flat;
    for (const auto& v : vs) flat.push_back(reshape(v, Shape{v.numel()}));
    return concat(flat, 0);
}

// A module in its own store, shared by make_inputs and fn of one row.
template <class M>
struct ModuleHolder {
    std::unique_ptr<ParameterStore<double>> store;
    std::unique_ptr<M> module;
};

// Random parameter values (LayerNorm weights near 1), then the parameters as check inputs (views).
inline void add_parameter_inputs(ParameterStore<double>& store, Rng& rng, GcInputs& in) {
    for (auto& p : store.entries()) {
        const bool ln_weight = p.name.size() >= 6 && p.name.compare(p.name.size() - 6, 6, "weight") == 0 &&
                               p.value.rank() == 1;
        for (int64_t i = 0; i < p.value.numel(); ++i)
            p.value[i] = ln_weight ? rng.uniform(0.5, 1.5) : rng.uniform(-0.6, 0.6);
        in.emplace_back(p.name, p.value, p.grad);
    }
}

// A module row: `build(store)` makes the module; `inputs(rng)` the data inputs; `fn(module, vars)` the output.
template <class M, class Build, class MakeData, class Fn>
GradcheckCase module_case(std::string op, std::string label, Build build, MakeData data, Fn fn, int max_coords,
                          int directions = 3, bool training = false) {
    auto holder = std::make_shared<ModuleHolder<M>>();
    auto make = [holder, build, data, training](Rng& rng) {
        holder->store = std::make_unique<ParameterStore<double>>();
        holder->module = build(*holder->store);
        holder->store->finalize();
        holder->store->set_training(training);
        GcInputs in = data(rng);
        add_parameter_inputs(*holder->store, rng, in);
        return in;
    };
    GradcheckFn f = [holder, fn](const GcVars& v) {
        holder->store->rng().reseed(99);  // the same dropout masks in every evaluation
        return fn(*holder->module, v);
    };
    return nn_case(std::move(op), std::move(label), make, f, max_coords, directions);
}

inline TransformerLayerConfig small_layer(Activation act, bool norm_first, double dropout = 0.0) {
    TransformerLayerConfig c;
    c.d_model = 8;
    c.nhead = 2;
    c.dim_feedforward = 16;
    c.dropout = dropout;
    c.activation = act;
    c.norm_first = norm_first;
    c.layer_norm_eps = 1e-5;
    return c;
}

}  // namespace detail

inline void add_nn_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using detail::GcInputs;
    using detail::GcVars;
    using detail::nn_case;

    // ---- attention ops ----
    auto qkv_in = [](int64_t B, int64_t Tq, int64_t Tk, int64_t E) {
        return [=](Rng& r) {
            return GcInputs{{"q", random_tensor(r, Shape{B, Tq, E})},
                            {"k", random_tensor(r, Shape{B, Tk, E})},
                            {"v", random_tensor(r, Shape{B, Tk, E})}};
        };
    };
    auto att = [](int64_t heads, AttentionMask<double> mask, double drop_p = 0.0) {
        return [=](const GcVars& v) {
            Rng rng(5);
            AttentionDropout d;
            if (drop_p > 0) d = AttentionDropout{drop_p, &rng};
            return attention(v[0], v[1], v[2], heads, mask, d);
        };
    };
    table.push_back(nn_case("attention", "tiny q [2, 3, 4] kv [2, 5, 4], 2 heads", qkv_in(2, 3, 5, 4), att(2, {})));
    {
        AttentionMask<double> m;
        m.key_padding = detail::mask_tensor(Shape{2, 5}, {0, 8, 9});
        m.attn = detail::mask_tensor(Shape{3, 5}, {1, 7});
        table.push_back(nn_case("attention", "key padding + boolean mask", qkv_in(2, 3, 5, 4), att(2, m)));
    }
    {
        AttentionMask<double> m;
        m.additive = true;
        m.attn = Tensor<double>(Shape{3, 5});
        Rng r(11);
        for (int64_t i = 0; i < m.attn.numel(); ++i) m.attn[i] = r.uniform(-2.0, 1.0);
        m.attn[4] = -std::numeric_limits<double>::infinity();
        table.push_back(nn_case("attention", "additive float mask with -inf", qkv_in(2, 3, 5, 4), att(2, m)));
    }
    {
        AttentionMask<double> m;
        m.causal = true;
        table.push_back(nn_case("attention", "causal [2, 4, 4]", qkv_in(2, 4, 4, 4), att(2, m)));
        AttentionMask<double> full;
        full.key_padding = detail::mask_tensor(Shape{2, 5}, {5, 6, 7, 8, 9});  // batch 1: every key masked
        table.push_back(nn_case("attention", "fully masked rows give zero", qkv_in(2, 3, 5, 4), att(2, full)));
    }
    table.push_back(nn_case("attention", "attention dropout p 0.3", qkv_in(2, 3, 5, 4), att(2, {}, 0.3)));
    table.push_back(nn_case("attention", "memory length 1", qkv_in(2, 3, 1, 4), att(2, {})));
    table.push_back(
        nn_case("attention", "large threaded [2, 61, 64], 4 heads", qkv_in(2, 61, 61, 64), att(4, {}), 12, 2));

    auto packed_in = [](int64_t B, int64_t T, int64_t W) {
        return [=](Rng& r) { return GcInputs{{"qkv", random_tensor(r, Shape{B, T, W})}}; };
    };
    table.push_back(nn_case("attention_qkv", "tiny [2, 4, 12], 2 heads", packed_in(2, 4, 12),
                            [](const GcVars& v) { return attention_qkv(v[0], 2); }));
    {
        AttentionMask<double> m;
        m.key_padding = detail::mask_tensor(Shape{2, 4}, {3, 6});
        m.causal = true;
        table.push_back(nn_case("attention_qkv", "key padding + causal", packed_in(2, 4, 12),
                                [m](const GcVars& v) { return attention_qkv(v[0], 2, m); }));
    }
    table.push_back(nn_case("attention_qkv", "large threaded [2, 61, 192], 4 heads", packed_in(2, 61, 192),
                            [](const GcVars& v) { return attention_qkv(v[0], 4); }, 16, 2));
    auto q_kv_in = [](int64_t B, int64_t Tq, int64_t Tk, int64_t E) {
        return [=](Rng& r) {
            return GcInputs{{"q", random_tensor(r, Shape{B, Tq, E})}, {"kv", random_tensor(r, Shape{B, Tk, 2 * E})}};
        };
    };
    table.push_back(nn_case("attention_q_kv", "memory length 1 [2, 3, 4]", q_kv_in(2, 3, 1, 4),
                            [](const GcVars& v) { return attention_q_kv(v[0], v[1], 2); }));
    table.push_back(nn_case("attention_q_kv", "memory length 5 [2, 3, 4]", q_kv_in(2, 3, 5, 4),
                            [](const GcVars& v) { return attention_q_kv(v[0], v[1], 2); }));
    table.push_back(nn_case("attention_q_kv", "large threaded q [2, 60, 64] memory 9", q_kv_in(2, 60, 9, 64),
                            [](const GcVars& v) { return attention_q_kv(v[0], v[1], 4); }, 16, 2));
    // Intermediates (not leaves) as inputs: their gradient buffers are fresh, so the backward writes them
    // whole instead of adding to zeros; a Var passed as q, k and v at once shares its blocks, which must
    // still add up; an intermediate whose gradient another op has started is added to.
    table.push_back(nn_case("attention", "separate intermediates (buffers written whole)", qkv_in(2, 3, 5, 4),
                            [](const GcVars& v) {
                                return attention(scale(v[0], 1.5), scale(v[1], 0.5), scale(v[2], 2.0), 2);
                            }));
    table.push_back(nn_case("attention", "one intermediate as q, k and v (shared blocks add up)",
                            [](Rng& r) { return GcInputs{{"x", random_tensor(r, Shape{2, 4, 4})}}; },
                            [](const GcVars& v) {
                                const Var<double> x = scale(v[0], 1.5);
                                return attention(x, x, x, 2);
                            }));
    table.push_back(nn_case("attention_qkv", "an intermediate (buffer written whole)", packed_in(2, 4, 12),
                            [](const GcVars& v) { return attention_qkv(scale(v[0], 1.5), 2); }));
    table.push_back(nn_case("attention_qkv", "an intermediate another op used later (added to)", packed_in(2, 4, 12),
                            [](const GcVars& v) {
                                const Var<double> x = scale(v[0], 1.5);
                                const Var<double> a = attention_qkv(x, 2);
                                return mul(a, slice(x, 2, 4, 8));  // slice's backward runs first
                            }));
    table.push_back(nn_case("attention_q_kv", "intermediates (buffers written whole)", q_kv_in(2, 3, 5, 4),
                            [](const GcVars& v) { return attention_q_kv(scale(v[0], 1.5), scale(v[1], 0.5), 2); }));

    // ---- the fused LSTM op ----
    // inputs: x, h0, c0, then w_ih, w_hh, b_ih, b_hh per layer
    auto lstm_in = [](int64_t B, int64_t T, int64_t I, int64_t H, int64_t L, bool state) {
        return [=](Rng& r) {
            GcInputs in{{"x", random_tensor(r, Shape{B, T, I})}};
            if (state) {
                in.push_back({"h0", random_tensor(r, Shape{L, B, H}, -0.5, 0.5)});
                in.push_back({"c0", random_tensor(r, Shape{L, B, H}, -0.5, 0.5)});
            }
            for (int64_t l = 0; l < L; ++l) {
                const std::string s = "_l" + std::to_string(l);
                in.push_back({"weight_ih" + s, random_tensor(r, Shape{4 * H, l == 0 ? I : H}, -0.6, 0.6)});
                in.push_back({"weight_hh" + s, random_tensor(r, Shape{4 * H, H}, -0.6, 0.6)});
                in.push_back({"bias_ih" + s, random_tensor(r, Shape{4 * H}, -0.3, 0.3)});
                in.push_back({"bias_hh" + s, random_tensor(r, Shape{4 * H}, -0.3, 0.3)});
            }
            return in;
        };
    };
    // which: 0 = y, h_n and c_n together; 1 = h_n only; 2 = c_n only
    auto lstm_fn = [](bool state, double drop_p, int which = 0) {
        return [=](const GcVars& v) {
            const size_t w0 = state ? 3 : 1;
            std::vector<LstmWeights<double>> layers;
            for (size_t k = w0; k + 3 < v.size(); k += 4)
                layers.push_back(LstmWeights<double>{v[k], v[k + 1], v[k + 2], v[k + 3]});
            Rng rng(3);
            LstmResult<double> r = lstm(v[0], state ? v[1] : Var<double>(), state ? v[2] : Var<double>(), layers,
                                        drop_p, drop_p > 0 ? &rng : nullptr);
            if (which == 1) return r.h_n;
            if (which == 2) return r.c_n;
            return detail::flat_concat({r.y, r.h_n, r.c_n});
        };
    };
    table.push_back(nn_case("lstm", "tiny I 3 H 4 T 3 B 2, 2 layers, h0 c0", lstm_in(2, 3, 3, 4, 2, true), lstm_fn(true, 0)));
    table.push_back(nn_case("lstm", "3 layers, zero state", lstm_in(2, 3, 3, 4, 3, false), lstm_fn(false, 0)));
    table.push_back(nn_case("lstm", "3 layers, dropout 0.4 between layers", lstm_in(2, 3, 3, 4, 3, true),
                            lstm_fn(true, 0.4)));
    table.push_back(nn_case("lstm", "only h_n used", lstm_in(2, 3, 3, 4, 2, true), lstm_fn(true, 0, 1)));
    table.push_back(nn_case("lstm", "only c_n used", lstm_in(2, 3, 3, 4, 2, true), lstm_fn(true, 0, 2)));
    table.push_back(nn_case("lstm", "one step, one layer", lstm_in(3, 1, 2, 3, 1, true), lstm_fn(true, 0)));
    table.push_back(nn_case("lstm", "large unit-split threads B 1 H 64 T 4", lstm_in(1, 4, 5, 64, 2, true),
                            lstm_fn(true, 0), 16, 2));
    table.push_back(nn_case("lstm", "large batch-split threads B 4 H 48 T 4", lstm_in(4, 4, 5, 48, 2, true),
                            lstm_fn(true, 0), 16, 2));

    // ---- positional encoding ----
    {
        const Tensor<double> tab = sinusoidal_table<double>(70, 8);
        table.push_back(nn_case("add_positional_encoding", "tiny [2, 3, 8]",
                                [](Rng& r) { return GcInputs{{"x", random_tensor(r, Shape{2, 3, 8})}}; },
                                [tab](const GcVars& v) { return add_positional_encoding(v[0], tab); }));
        const Tensor<double> big = sinusoidal_table<double>(61, 512);
        table.push_back(nn_case("add_positional_encoding", "large [4, 61, 512]",
                                [](Rng& r) { return GcInputs{{"x", random_tensor(r, Shape{4, 61, 512})}}; },
                                [big](const GcVars& v) { return add_positional_encoding(v[0], big); }, 8));
    }

    // ---- modules ----
    using detail::module_case;
    auto data1 = [](const char* name, Shape s) { return [=](Rng& r) { return GcInputs{{name, random_tensor(r, s)}}; }; };
    auto data2 = [](const char* a, Shape sa, const char* b, Shape sb) {
        return [=](Rng& r) { return GcInputs{{a, random_tensor(r, sa)}, {b, random_tensor(r, sb)}}; };
    };

    table.push_back(module_case<Linear<double>>(
        "nn.Linear", "[2, 3, 5] -> 4", [](ParameterStore<double>& s) { return std::make_unique<Linear<double>>(s, "", 5, 4); },
        data1("x", {2, 3, 5}), [](const Linear<double>& m, const GcVars& v) { return m.forward(v[0]); }, 48));
    table.push_back(module_case<LayerNorm<double>>(
        "nn.LayerNorm", "[2, 3, 8]", [](ParameterStore<double>& s) { return std::make_unique<LayerNorm<double>>(s, "", 8); },
        data1("x", {2, 3, 8}), [](const LayerNorm<double>& m, const GcVars& v) { return m.forward(v[0]); }, 48));

    using MHA = MultiheadAttention<double>;
    auto mha = [](ParameterStore<double>& s) { return std::make_unique<MHA>(s, "", 8, 2); };
    table.push_back(module_case<MHA>("nn.MultiheadAttention", "self [2, 4, 8], 2 heads", mha, data1("x", {2, 4, 8}),
                                     [](const MHA& m, const GcVars& v) { return m.self_attention(v[0]); }, 24));
    table.push_back(module_case<MHA>("nn.MultiheadAttention", "cross, memory length 1", mha,
                                     data2("x", {2, 4, 8}, "memory", {2, 1, 8}),
                                     [](const MHA& m, const GcVars& v) { return m.cross_attention(v[0], v[1]); }, 24));
    table.push_back(module_case<MHA>(
        "nn.MultiheadAttention", "separate query, key, value + key padding", mha,
        [](Rng& r) {
            return GcInputs{{"query", random_tensor(r, Shape{2, 4, 8})},
                            {"key", random_tensor(r, Shape{2, 3, 8})},
                            {"value", random_tensor(r, Shape{2, 3, 8})}};
        },
        [](const MHA& m, const GcVars& v) {
            AttentionMask<double> mk;
            mk.key_padding = detail::mask_tensor(Shape{2, 3}, {2, 3});
            return m.forward(v[0], v[1], v[2], mk);
        },
        24));
    table.push_back(module_case<MHA>(
        "nn.MultiheadAttention", "self, attention dropout 0.25 (training)",
        [](ParameterStore<double>& s) { return std::make_unique<MHA>(s, "", 8, 2, 0.25); }, data1("x", {2, 4, 8}),
        [](const MHA& m, const GcVars& v) { return m.self_attention(v[0]); }, 24, 3, true));

    using Enc = TransformerEncoderLayer<double>;
    auto enc = [](Activation a, bool nf, double p = 0.0) {
        return [=](ParameterStore<double>& s) { return std::make_unique<Enc>(s, "", detail::small_layer(a, nf, p)); };
    };
    auto enc_fn = [](const Enc& m, const GcVars& v) { return m.forward(v[0]); };
    table.push_back(module_case<Enc>("nn.TransformerEncoderLayer", "post-norm GELU d 8, 2 heads, T 4",
                                     enc(Activation::gelu, false), data1("x", {2, 4, 8}), enc_fn, 12));
    table.push_back(module_case<Enc>("nn.TransformerEncoderLayer", "pre-norm ReLU", enc(Activation::relu, true),
                                     data1("x", {2, 4, 8}), enc_fn, 12));
    table.push_back(module_case<Enc>("nn.TransformerEncoderLayer", "post-norm gelu_tanh, dropout 0.2 (training)",
                                     enc(Activation::gelu_tanh, false, 0.2), data1("x", {2, 4, 8}), enc_fn, 12, 3, true));
    table.push_back(module_case<Enc>(
        "nn.TransformerEncoderLayer", "causal + key padding masks", enc(Activation::gelu, false), data1("x", {2, 4, 8}),
        [](const Enc& m, const GcVars& v) {
            AttentionMask<double> mk;
            mk.causal = true;
            mk.key_padding = detail::mask_tensor(Shape{2, 4}, {7});
            return m.forward(v[0], mk);
        },
        12));

    using Dec = TransformerDecoderLayer<double>;
    auto dec = [](Activation a, bool nf) {
        return [=](ParameterStore<double>& s) { return std::make_unique<Dec>(s, "", detail::small_layer(a, nf)); };
    };
    auto dec_fn = [](const Dec& m, const GcVars& v) { return m.forward(v[0], v[1]); };
    table.push_back(module_case<Dec>("nn.TransformerDecoderLayer", "post-norm GELU, memory length 1",
                                     dec(Activation::gelu, false), data2("tgt", {2, 4, 8}, "memory", {2, 1, 8}), dec_fn,
                                     8));
    table.push_back(module_case<Dec>("nn.TransformerDecoderLayer", "pre-norm ReLU, memory length 3",
                                     dec(Activation::relu, true), data2("tgt", {2, 4, 8}, "memory", {2, 3, 8}), dec_fn, 8));

    using EncS = TransformerEncoder<double>;
    table.push_back(module_case<EncS>(
        "nn.TransformerEncoder", "2 post-norm layers + final norm",
        [](ParameterStore<double>& s) {
            return std::make_unique<EncS>(s, "", detail::small_layer(Activation::gelu, false), 2, true);
        },
        data1("x", {2, 4, 8}), [](const EncS& m, const GcVars& v) { return m.forward(v[0]); }, 6, 4));
    using DecS = TransformerDecoder<double>;
    table.push_back(module_case<DecS>(
        "nn.TransformerDecoder", "2 pre-norm layers + final norm, memory length 2",
        [](ParameterStore<double>& s) {
            return std::make_unique<DecS>(s, "", detail::small_layer(Activation::gelu, true), 2, true);
        },
        data2("tgt", {2, 3, 8}, "memory", {2, 2, 8}), [](const DecS& m, const GcVars& v) { return m.forward(v[0], v[1]); },
        6, 4));

    table.push_back(module_case<LSTM<double>>(
        "nn.LSTM", "3 layers I 3 H 4, h0 c0, dropout 0.2 (training)",
        [](ParameterStore<double>& s) {
            LstmConfig c;
            c.input_size = 3;
            c.hidden_size = 4;
            c.num_layers = 3;
            c.dropout = 0.2;
            return std::make_unique<LSTM<double>>(s, "", c);
        },
        [](Rng& r) {
            return GcInputs{{"x", random_tensor(r, Shape{2, 3, 3})},
                            {"h0", random_tensor(r, Shape{3, 2, 4}, -0.5, 0.5)},
                            {"c0", random_tensor(r, Shape{3, 2, 4}, -0.5, 0.5)}};
        },
        [](const LSTM<double>& m, const GcVars& v) {
            LstmResult<double> r = m.forward(v[0], v[1], v[2]);
            return detail::flat_concat({r.y, r.h_n, r.c_n});
        },
        24, 3, true));
}

}  // namespace sparsepose::nn
