// nn layers: PyTorch fixture parity (every output and gradient), fused kernels against their plain
// references, masks, dropout, error paths.
// Expected numbers: the PyTorch 1.13 fixtures in tests/data/fixtures/torch (see its README), the plain
// reference implementations attention_ref / lstm_ref, and hand derivations noted per test.
#include <doctest/doctest.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/io/weights.hpp>
#include <sparsepose/nn/lstm.hpp>
#include <sparsepose/nn/multihead_attention.hpp>
#include <sparsepose/nn/positional_encoding.hpp>
#include <sparsepose/nn/transformer_decoder.hpp>
#include <sparsepose/nn/transformer_encoder.hpp>
#include <tuple>

#include <sparsepose/testing/fixtures_layer_cases.hpp>
#include "test_util.hpp"

namespace test_nn {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::nn;

namespace {

std::string fixture_dir() {
    return (test_data_dir() / "fixtures" / "torch").string();
}

const char* kLayerCases[] = {"linear", "linear_f32", "layer_norm", "mha_self", "mha_self_key_padding", "mha_self_causal",
                             "mha_cross_mem1", "mha_cross_mem", "encoder_layer_post_gelu", "encoder_layer_pre_relu",
                             "decoder_layer_post_gelu_mem1", "decoder_layer_post_gelu_mem", "encoder_stack3_post_gelu",
                             "lstm", "lstm_zero_state", "positional_encoding"};

// tol applies to F64 files; an F32 file's references are rounded to float, so 1e-4 holds there.
template <class T>
double check_case(const std::string& name, double tol) {
    auto f = io::SafetensorsFile::open(fixture_dir() + "/" + name + ".safetensors");
    if (f.metadata_or("dtype", "F64") == "F32") tol = std::max(tol, 1e-4);
    auto rows = fixtures::run_layer_case<T>(f);
    double worst = 0;
    CHECK_MESSAGE(rows.size() >= 2, name);
    for (const auto& r : rows) {
        CHECK_MESSAGE(r.error <= tol, name << " " << r.name << " error " << r.error << " " << r.problem);
        worst = std::max(worst, r.error);
    }
    return worst;
}

}  // namespace

TEST_CASE("layer fixtures match PyTorch in double (1e-9) and float (1e-4), at 1 and 2 threads") {
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        for (const char* c : kLayerCases) {
            const double ed = check_case<double>(c, 1e-9);
            const double ef = check_case<float>(c, 1e-4);
            if (threads == 2) MESSAGE(std::string(c) << ": worst error double " << ed << ", float " << ef);
        }
    }
}

namespace {

template <class T>
Tensor<T> rnd(const Shape& s, uint64_t seed, double lo = -1.0, double hi = 1.0) {
    Rng r(seed);
    Tensor<T> t(s);
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<T>(r.uniform(lo, hi));
    return t;
}

template <class T>
double max_abs_diff(const Tensor<T>& a, const Tensor<T>& b) {
    REQUIRE(a.shape() == b.shape());
    double m = 0;
    for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::fabs(double(a[i]) - double(b[i])));
    return m;
}

template <class T>
bool bit_equal(const Tensor<T>& a, const Tensor<T>& b) {
    return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), sizeof(T) * size_t(a.numel())) == 0;
}

template <class T>
Tensor<T> mask01(const Shape& s, std::initializer_list<int64_t> ones) {
    Tensor<T> m(s);
    for (int64_t i : ones) m[i] = T(1);
    return m;
}

}  // namespace

TEST_CASE_TEMPLATE("fused attention equals the plain reference, with every mask kind", T, double, float) {
    const double tol = std::is_same<T, double>::value ? 1e-13 : 2e-6;
    struct Shp {
        int64_t B, Tq, Tk, E, H;
    };
    for (Shp s : {Shp{1, 1, 1, 4, 1}, Shp{2, 3, 5, 8, 2}, Shp{3, 7, 1, 12, 3}, Shp{2, 61, 61, 64, 4}}) {
        const Tensor<T> q = rnd<T>(Shape{s.B, s.Tq, s.E}, 1), k = rnd<T>(Shape{s.B, s.Tk, s.E}, 2),
                        v = rnd<T>(Shape{s.B, s.Tk, s.E}, 3);
        std::vector<AttentionMask<T>> masks(5);
        masks[1].key_padding = Tensor<T>(Shape{s.B, s.Tk});
        masks[1].key_padding[s.B * s.Tk - 1] = T(1);
        masks[2].causal = true;
        masks[3].attn = rnd<T>(Shape{s.Tq, s.Tk}, 4, -3.0, 1.0);
        masks[3].additive = true;
        masks[4].attn = Tensor<T>(Shape{s.Tq, s.Tk});
        masks[4].attn[0] = T(1);
        for (size_t mi = 0; mi < masks.size(); ++mi) {
            if (masks[mi].causal && s.Tq > s.Tk) continue;
            NoGradGuard ng;
            Tensor<T> fused = attention(Var<T>::constant(q), Var<T>::constant(k), Var<T>::constant(v), s.H, masks[mi]).value();
            Tensor<T> ref = attention_ref(q, k, v, s.H, masks[mi]);
            CHECK_MESSAGE(max_abs_diff(fused, ref) <= tol, "shape B" << s.B << " Tq" << s.Tq << " Tk" << s.Tk << " mask " << mi);
        }
    }
}

TEST_CASE("attention: packed q|k|v and k|v layouts give the same numbers as separate tensors") {
    const int64_t B = 2, T = 5, E = 8;
    const Tensor<double> qkv = rnd<double>(Shape{B, T, 3 * E}, 7);
    Tensor<double> q(Shape{B, T, E}), k(Shape{B, T, E}), v(Shape{B, T, E}), kv(Shape{B, T, 2 * E});
    for (int64_t r = 0; r < B * T; ++r)
        for (int64_t c = 0; c < E; ++c) {
            q[r * E + c] = qkv[r * 3 * E + c];
            k[r * E + c] = kv[r * 2 * E + c] = qkv[r * 3 * E + E + c];
            v[r * E + c] = kv[r * 2 * E + E + c] = qkv[r * 3 * E + 2 * E + c];
        }
    NoGradGuard ng;
    auto C = [](const Tensor<double>& t) { return Var<double>::constant(t); };
    Tensor<double> a = attention(C(q), C(k), C(v), 2).value();
    CHECK(bit_equal(a, attention_qkv(C(qkv), 2).value()));
    CHECK(bit_equal(a, attention_q_kv(C(q), C(kv), 2).value()));
}

TEST_CASE("attention: a fully masked query row gives zeros (not NaN), zero gradient, and is counted") {
    // Hand derivation: with every key of batch 1 masked the weights are defined as 0, so out[1] = 0 and
    // nothing flows back into q[1], k[1], v[1]; batch 0 is untouched.
    const Tensor<double> q = rnd<double>(Shape{2, 3, 4}, 1), k = rnd<double>(Shape{2, 2, 4}, 2), v = rnd<double>(Shape{2, 2, 4}, 3);
    AttentionMask<double> m;
    m.key_padding = mask01<double>(Shape{2, 2}, {2, 3});
    Var<double> qv = Var<double>::leaf(q.clone()), kv = Var<double>::leaf(k.clone()), vv = Var<double>::leaf(v.clone());
    reset_fully_masked_rows();
    Var<double> out = attention(qv, kv, vv, 2, m);
    CHECK(fully_masked_rows() == 3);  // the 3 queries of batch 1
    for (int64_t i = 0; i < out.numel(); ++i) CHECK(std::isfinite(out.value()[i]));
    for (int64_t i = 12; i < 24; ++i) CHECK(out.value()[i] == 0.0);
    backward(out, Tensor<double>::full(out.shape(), 1.0));
    for (int64_t i = 12; i < 24; ++i) CHECK(qv.grad()[i] == 0.0);
    for (int64_t i = 8; i < 16; ++i) {
        CHECK(kv.grad()[i] == 0.0);
        CHECK(vv.grad()[i] == 0.0);
    }
    // Batch 0 gets exactly the unmasked result.
    NoGradGuard ng;
    Tensor<double> ref = attention_ref(q, k, v, 2);
    for (int64_t i = 0; i < 12; ++i) CHECK(out.value()[i] == doctest::Approx(ref[i]).epsilon(1e-14));
}

TEST_CASE("attention: bad masks and shapes are errors naming the op and shapes") {
    auto C = [](const Tensor<double>& t) { return Var<double>::constant(t); };
    const Tensor<double> q = rnd<double>(Shape{2, 3, 4}, 1), k = rnd<double>(Shape{2, 5, 4}, 2);
    AttentionMask<double> m;
    m.key_padding = Tensor<double>(Shape{2, 3});
    CHECK_THROWS_WITH_AS(attention(C(q), C(k), C(k), 2, m), doctest::Contains("key_padding mask must be [B, T_key] = [2, 5], got [2, 3]"), Error);
    AttentionMask<double> a;
    a.attn = Tensor<double>(Shape{5, 3});
    CHECK_THROWS_WITH_AS(attention(C(q), C(k), C(k), 2, a), doctest::Contains("attention mask must be [T_query, T_key] = [3, 5]"), Error);
    AttentionMask<double> n;
    n.attn = Tensor<double>(Shape{3, 5});
    n.additive = true;
    n.attn[6] = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_WITH_AS(attention(C(q), C(k), C(k), 2, n), doctest::Contains("attention mask value nan at [1, 1]"), Error);
    n.attn[6] = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH_AS(attention(C(q), C(k), C(k), 2, n), doctest::Contains("-inf only"), Error);
    CHECK_THROWS_WITH_AS(attention(C(q), C(k), C(k), 3), doctest::Contains("not divisible by the number of heads 3"), Error);
    CHECK_THROWS_WITH_AS(attention(C(q), C(rnd<double>(Shape{1, 5, 4}, 3)), C(k), 2), doctest::Contains("attention: needs q [B, Tq, E]"), Error);
    CHECK_THROWS_WITH_AS(attention_qkv(C(q), 2), doctest::Contains("attention_qkv: needs qkv [B, T, 3E], got [2, 3, 4]"), Error);
    CHECK_THROWS_WITH_AS(attention_q_kv(C(q), C(k), 2), doctest::Contains("attention_q_kv: needs q [B, Tq, E] and kv [B, Tk, 2E]"), Error);
}

TEST_CASE("attention and lstm give bit-identical results and gradients at 1 and 2 threads") {
    auto run_att = [](int threads) {
        set_num_threads(threads);
        Var<float> qkv = Var<float>::leaf(rnd<float>(Shape{3, 61, 192}, 9));
        Var<float> y = attention_qkv(qkv, 4);
        backward(y, rnd<float>(y.shape(), 10));
        return std::make_pair(y.value().clone(), qkv.grad().clone());
    };
    auto a1 = run_att(1), a2 = run_att(2);
    CHECK(bit_equal(a1.first, a2.first));
    CHECK(bit_equal(a1.second, a2.second));
    for (int64_t B : {int64_t(1), int64_t(4)}) {  // unit split (batch 1) and batch split
        auto run_lstm = [B](int threads) {
            set_num_threads(threads);
            ParameterStore<float> store;
            LstmConfig c;
            c.input_size = 7;
            c.hidden_size = 64;
            c.num_layers = 2;
            LSTM<float> m(store, "", c);
            store.finalize();
            store.zero_grad();
            Var<float> x = Var<float>::leaf(rnd<float>(Shape{B, 9, 7}, 11));
            LstmResult<float> r = m.forward(x);
            backward(r.y, rnd<float>(r.y.shape(), 12));
            return std::make_tuple(r.y.value().clone(), x.grad().clone(), store.grads().clone());
        };
        auto l1 = run_lstm(1), l2 = run_lstm(2);
        CHECK(bit_equal(std::get<0>(l1), std::get<0>(l2)));
        CHECK(bit_equal(std::get<1>(l1), std::get<1>(l2)));
        CHECK(bit_equal(std::get<2>(l1), std::get<2>(l2)));
    }
    set_num_threads(2);
}

TEST_CASE_TEMPLATE("fused LSTM equals the plain reference (y, h_n, c_n), with and without initial state", T, double, float) {
    const double tol = std::is_same<T, double>::value ? 1e-13 : 3e-6;
    struct Cfg {
        int64_t B, T_, I, H, L;
        bool state;
    };
    for (Cfg c : {Cfg{1, 1, 1, 1, 1, false}, Cfg{2, 5, 3, 4, 3, true}, Cfg{1, 7, 5, 64, 2, true}, Cfg{5, 4, 6, 48, 2, false}}) {
        std::vector<std::vector<Tensor<T>>> w;
        std::vector<LstmWeights<T>> lw;
        for (int64_t l = 0; l < c.L; ++l) {
            const uint64_t s = 100 + 10 * uint64_t(l);
            w.push_back({rnd<T>(Shape{4 * c.H, l == 0 ? c.I : c.H}, s, -0.5, 0.5), rnd<T>(Shape{4 * c.H, c.H}, s + 1, -0.5, 0.5),
                         rnd<T>(Shape{4 * c.H}, s + 2, -0.5, 0.5), rnd<T>(Shape{4 * c.H}, s + 3, -0.5, 0.5)});
            lw.push_back({Var<T>::constant(w.back()[0]), Var<T>::constant(w.back()[1]), Var<T>::constant(w.back()[2]),
                          Var<T>::constant(w.back()[3])});
        }
        const Tensor<T> x = rnd<T>(Shape{c.B, c.T_, c.I}, 1);
        Tensor<T> h0, c0;
        if (c.state) {
            h0 = rnd<T>(Shape{c.L, c.B, c.H}, 2);
            c0 = rnd<T>(Shape{c.L, c.B, c.H}, 3);
        }
        Tensor<T> y, hn, cn;
        lstm_ref(x, h0, c0, w, y, hn, cn);
        for (bool grad : {false, true}) {  // the no-grad path (reused buffers) and the recording path
            Var<T> xv = grad ? Var<T>::leaf(x.clone()) : Var<T>::constant(x);
            LstmResult<T> r = lstm(xv, c.state ? Var<T>::constant(h0) : Var<T>(), c.state ? Var<T>::constant(c0) : Var<T>(), lw);
            CHECK(max_abs_diff(r.y.value(), y) <= tol);
            CHECK(max_abs_diff(r.h_n.value(), hn) <= tol);
            CHECK(max_abs_diff(r.c_n.value(), cn) <= tol);
            CHECK(r.y.requires_grad() == grad);
            Tape<T>::active().clear();
        }
    }
}

TEST_CASE("LSTM: inference records nothing; bad shapes and configs are errors") {
    ParameterStore<float> store;
    LstmConfig c;
    c.input_size = 3;
    c.hidden_size = 4;
    c.num_layers = 2;
    LSTM<float> m(store, "seq.", c);
    store.finalize();
    CHECK(store.contains("seq.weight_ih_l0"));
    CHECK(store.get("seq.weight_ih_l1").shape() == Shape{16, 4});
    CHECK(store.get("seq.bias_hh_l1").shape() == Shape{16});
    // PyTorch init: U(-1/sqrt(H), 1/sqrt(H)) = U(-0.5, 0.5) here.
    for (const auto& p : store.entries())
        for (int64_t i = 0; i < p.value.numel(); ++i) CHECK(std::fabs(p.value[i]) <= 0.5f);
    const size_t before = Tape<float>::active().size();
    {
        NoGradGuard ng;
        LstmResult<float> r = m.forward(Var<float>::constant(rnd<float>(Shape{2, 3, 3}, 1)));
        CHECK_FALSE(r.y.requires_grad());
    }
    CHECK(Tape<float>::active().size() == before);
    auto C = [](const Tensor<float>& t) { return Var<float>::constant(t); };
    CHECK_THROWS_WITH_AS(m.forward(C(rnd<float>(Shape{2, 3, 5}, 1))), doctest::Contains("LSTM 'seq.': input must be [B, T, 3]"), Error);
    CHECK_THROWS_WITH_AS(m.forward(C(rnd<float>(Shape{2, 3, 3}, 1)), C(rnd<float>(Shape{1, 2, 4}, 2))),
                         doctest::Contains("h0 must be [num_layers, B, H] = [2, 2, 4], got [1, 2, 4]"), Error);
    CHECK_THROWS_WITH_AS(m.forward(C(Tensor<float>(Shape{2, 0, 3}))), doctest::Contains("lstm: empty input [2, 0, 3]"), Error);
    std::vector<LstmWeights<float>> bad{{C(Tensor<float>(Shape{16, 3})), C(Tensor<float>(Shape{16, 5})), Var<float>(), Var<float>()}};
    CHECK_THROWS_WITH_AS(lstm(C(rnd<float>(Shape{2, 3, 3}, 1)), Var<float>(), Var<float>(), bad),
                         doctest::Contains("weight_hh_l0 must be [4H, H], got [16, 5]"), Error);
    bad[0].w_hh = C(Tensor<float>(Shape{16, 4}));
    bad[0].w_ih = C(Tensor<float>(Shape{16, 2}));
    CHECK_THROWS_WITH_AS(lstm(C(rnd<float>(Shape{2, 3, 3}, 1)), Var<float>(), Var<float>(), bad),
                         doctest::Contains("weight_ih_l0 must be [4H, I] = [16, 3]"), Error);
    c.dropout = 1.0;
    ParameterStore<float> s2;
    CHECK_THROWS_WITH_AS(LSTM<float>(s2, "", c), doctest::Contains("dropout must be in [0, 1)"), Error);
}

TEST_CASE("LSTM dropout: only in training, between layers, deterministic for a seed") {
    ParameterStore<double> store;
    LstmConfig c;
    c.input_size = 3;
    c.hidden_size = 8;
    c.num_layers = 3;
    c.dropout = 0.5;
    LSTM<double> m(store, "", c);
    store.finalize();
    const Var<double> x = Var<double>::constant(rnd<double>(Shape{2, 6, 3}, 1));
    NoGradGuard ng;
    store.set_training(false);
    Tensor<double> eval1 = m.forward(x).y.value().clone();
    Tensor<double> eval2 = m.forward(x).y.value().clone();
    CHECK(bit_equal(eval1, eval2));
    store.set_training(true);
    store.rng().reseed(5);
    LstmResult<double> t1 = m.forward(x);
    store.rng().reseed(5);
    LstmResult<double> t2 = m.forward(x);
    CHECK(bit_equal(t1.y.value(), t2.y.value()));
    CHECK(max_abs_diff(t1.y.value(), eval1) > 1e-3);
    // Layer 0's final state does not see any dropout (dropout acts on the outputs between layers).
    for (int64_t i = 0; i < 16; ++i) CHECK(t1.h_n.value()[i] == doctest::Approx(m.forward(x).h_n.value()[i]).epsilon(1e-15));
}

TEST_CASE("positional encoding: the table by hand, odd widths, and errors") {
    // pe[p, 2i] = sin(p / 10000^(2i/D)), pe[p, 2i+1] = cos(p / 10000^(2i/D)); D = 4: frequencies 1, 1/100.
    Tensor<double> pe = sinusoidal_table<double>(3, 4);
    CHECK(pe.at({0, 0}) == 0.0);
    CHECK(pe.at({0, 1}) == 1.0);
    CHECK(pe.at({1, 0}) == doctest::Approx(std::sin(1.0)).epsilon(1e-15));
    CHECK(pe.at({1, 1}) == doctest::Approx(std::cos(1.0)).epsilon(1e-15));
    CHECK(pe.at({2, 2}) == doctest::Approx(std::sin(0.02)).epsilon(1e-15));
    CHECK(pe.at({2, 3}) == doctest::Approx(std::cos(0.02)).epsilon(1e-15));
    Tensor<double> odd = sinusoidal_table<double>(2, 3);
    CHECK(odd.at({1, 2}) == doctest::Approx(std::sin(std::pow(10000.0, -2.0 / 3.0))).epsilon(1e-15));
    SinusoidalPositionalEncoding<float> enc(5, 4);
    CHECK(enc.rows(2).shape() == Shape{2, 4});
    CHECK_THROWS_WITH_AS(enc.forward(Var<float>::constant(Tensor<float>(Shape{1, 6, 4}))),
                         doctest::Contains("T <= max_len"), Error);
    CHECK_THROWS_WITH_AS(enc.rows(6), doctest::Contains("6 positions requested, max_len is 5"), Error);
    // [T, D] input works too and adds the same rows.
    Var<float> y = enc.forward(Var<float>::constant(Tensor<float>(Shape{3, 4})));
    CHECK(y.value().at({2, 1}) == doctest::Approx(std::cos(2.0)).epsilon(1e-6));
}

TEST_CASE("decoder / cross attention over a 1-token memory equals attending to that token repeated") {
    // Softmax over identical keys is uniform, and the values are identical, so the result is the same.
    ParameterStore<double> store;
    TransformerLayerConfig cfg;
    cfg.d_model = 8;
    cfg.nhead = 2;
    cfg.dim_feedforward = 16;
    cfg.dropout = 0.0;
    TransformerDecoderLayer<double> dec(store, "", cfg);
    store.finalize();
    const Tensor<double> tgt = rnd<double>(Shape{2, 5, 8}, 1), mem = rnd<double>(Shape{2, 1, 8}, 2);
    Tensor<double> rep(Shape{2, 3, 8});
    for (int64_t b = 0; b < 2; ++b)
        for (int64_t t = 0; t < 3; ++t)
            for (int64_t c = 0; c < 8; ++c) rep.at({b, t, c}) = mem.at({b, 0, c});
    NoGradGuard ng;
    Tensor<double> a = dec.forward(Var<double>::constant(tgt), Var<double>::constant(mem)).value();
    Tensor<double> b = dec.forward(Var<double>::constant(tgt), Var<double>::constant(rep)).value();
    CHECK(max_abs_diff(a, b) < 1e-13);
    // The module's shortcut for a 1-token memory (Note [memory of length 1]) against the general path,
    // which an all-zero key padding mask forces.
    ParameterStore<double> s2;
    MultiheadAttention<double> mha(s2, "", 8, 2);
    s2.finalize();
    AttentionMask<double> none;
    none.key_padding = Tensor<double>(Shape{2, 1});
    Tensor<double> fast = mha.cross_attention(Var<double>::constant(tgt), Var<double>::constant(mem)).value();
    Tensor<double> general = mha.cross_attention(Var<double>::constant(tgt), Var<double>::constant(mem), none).value();
    CHECK(max_abs_diff(fast, general) < 1e-14);
}

TEST_CASE("cross attention over a 1-token memory with attention dropout: the shortcut equals the attention op") {
    // In training the shortcut (Note [memory of length 1]) draws the attention op's keep mask itself; with
    // the generator in the same state both paths must drop the same (batch, head, query) weights. Expected
    // values: the general path (the fused attention op, forced by an all-zero key padding mask), which the
    // PyTorch fixture cases (testing/fixtures_layer_cases.hpp) check.
    ParameterStore<double> store;
    MultiheadAttention<double> mha(store, "", 8, 2, 0.4);
    store.finalize();
    store.set_training(true);
    const Tensor<double> tgt = rnd<double>(Shape{3, 5, 8}, 3), mem = rnd<double>(Shape{3, 1, 8}, 4);
    AttentionMask<double> none;
    none.key_padding = Tensor<double>(Shape{3, 1});
    auto run = [&](bool general) {
        store.zero_grad();
        store.rng().reseed(99);
        Var<double> q = Var<double>::leaf(tgt.clone()), m = Var<double>::leaf(mem.clone());
        Var<double> out = general ? mha.cross_attention(q, m, none) : mha.cross_attention(q, m);
        backward(sum_all(mul(out, out)));
        // The shortcut never reads the query: no gradient buffer at all (zeros), the general path's is 0.
        std::vector<Tensor<double>> grads = {m.grad().clone(),
                                             q.grad().defined() ? q.grad().clone() : Tensor<double>(tgt.shape())};
        for (const auto& e : store.entries()) grads.push_back(e.grad.clone());
        return std::make_pair(out.value().clone(), grads);
    };
    const auto fast = run(false), general = run(true);
    CHECK(max_abs_diff(fast.first, general.first) < 1e-14);
    REQUIRE(fast.second.size() == general.second.size());
    for (size_t i = 0; i < fast.second.size(); ++i) {
        INFO("gradient ", i);
        CHECK(max_abs_diff(fast.second[i], general.second[i]) < 1e-12);
    }
    CHECK(fast.second[1].array().abs().maxCoeff() == 0.0);  // the query gets no gradient
    // Dropout did act: the training output differs from the eval one.
    store.set_training(false);
    NoGradGuard ng;
    Tensor<double> eval = mha.cross_attention(Var<double>::constant(tgt), Var<double>::constant(mem)).value();
    CHECK(max_abs_diff(eval, fast.first) > 1e-3);
}

TEST_CASE("module parameter names and shapes follow PyTorch's state_dict") {
    ParameterStore<float> store;
    TransformerLayerConfig cfg;
    cfg.d_model = 16;
    cfg.nhead = 4;
    cfg.dim_feedforward = 32;
    TransformerEncoder<float> enc(store, "enc.", cfg, 2, true);
    TransformerDecoder<float> dec(store, "dec.", cfg, 1);
    store.finalize();
    const std::vector<std::pair<std::string, Shape>> expect = {
        {"enc.layers.0.self_attn.in_proj_weight", {48, 16}}, {"enc.layers.0.self_attn.in_proj_bias", {48}},
        {"enc.layers.0.self_attn.out_proj.weight", {16, 16}}, {"enc.layers.0.self_attn.out_proj.bias", {16}},
        {"enc.layers.0.linear1.weight", {32, 16}},            {"enc.layers.0.linear1.bias", {32}},
        {"enc.layers.0.linear2.weight", {16, 32}},            {"enc.layers.0.linear2.bias", {16}},
        {"enc.layers.0.norm1.weight", {16}},                  {"enc.layers.0.norm1.bias", {16}},
        {"enc.layers.0.norm2.weight", {16}},                  {"enc.layers.0.norm2.bias", {16}}};
    for (size_t i = 0; i < expect.size(); ++i) {
        CHECK(store.entries()[i].name == expect[i].first);  // and in PyTorch's order
        CHECK(store.entries()[i].shape() == expect[i].second);
    }
    CHECK(store.contains("enc.layers.1.norm2.bias"));
    CHECK(store.contains("enc.norm.weight"));
    CHECK(store.contains("dec.layers.0.multihead_attn.in_proj_weight"));
    CHECK(store.contains("dec.layers.0.norm3.bias"));
    CHECK_FALSE(store.contains("dec.norm.weight"));
    CHECK(store.size() == 12 * 2 + 2 + 18);
    // Initial values: LayerNorm 1 / 0, attention biases 0, Linear within 1/sqrt(in).
    CHECK(store.get("enc.layers.0.norm1.weight").value[3] == 1.0f);
    CHECK(store.get("enc.layers.0.self_attn.in_proj_bias").value[5] == 0.0f);
    CHECK(store.get("enc.layers.0.self_attn.out_proj.bias").value[5] == 0.0f);
    const auto& w2 = store.get("enc.layers.0.linear2.weight").value;
    for (int64_t i = 0; i < w2.numel(); ++i) CHECK(std::fabs(w2[i]) <= 1.0f / std::sqrt(32.0f));
    // Bad configs.
    TransformerLayerConfig bad = cfg;
    bad.nhead = 5;
    CHECK_THROWS_WITH_AS(TransformerEncoderLayer<float>(store, "x.", bad), doctest::Contains("d_model 16 must be a positive multiple of nhead 5"), Error);
    CHECK_THROWS_WITH_AS(parse_activation("swish"), doctest::Contains("unknown activation 'swish'"), Error);
    CHECK_THROWS_WITH_AS(enc.forward(Var<float>::constant(Tensor<float>(Shape{2, 3, 8}))),
                         doctest::Contains("TransformerEncoderLayer 'enc.layers.0.': input must be [B, T, 16], got [2, 3, 8]"), Error);
}

TEST_CASE("dropout in a transformer layer: identity in eval, seeded and different in training") {
    ParameterStore<float> store;
    TransformerLayerConfig cfg;
    cfg.d_model = 16;
    cfg.nhead = 2;
    cfg.dim_feedforward = 32;
    cfg.dropout = 0.3;
    TransformerEncoderLayer<float> layer(store, "", cfg);
    store.finalize();
    const Var<float> x = Var<float>::constant(rnd<float>(Shape{2, 7, 16}, 3));
    NoGradGuard ng;
    store.set_training(false);
    Tensor<float> e = layer.forward(x).value().clone();
    store.set_training(true);
    store.rng().reseed(1);
    Tensor<float> t1 = layer.forward(x).value().clone();
    store.rng().reseed(1);
    Tensor<float> t2 = layer.forward(x).value().clone();
    CHECK(bit_equal(t1, t2));
    CHECK(max_abs_diff(t1, e) > 1e-2);
    // The same layer with dropout 0 in training equals eval.
    ParameterStore<float> s0;
    cfg.dropout = 0.0;
    TransformerEncoderLayer<float> l0(s0, "", cfg);
    s0.finalize();
    s0.values().copy_from(store.values());
    s0.set_training(true);
    CHECK(bit_equal(l0.forward(x).value(), e));
}

TEST_CASE("a whole transformer + LSTM model saves and loads back exactly, and computes the same") {
    // Two models built with different seeds; loading the first's file into the second makes them equal.
    auto build = [](ParameterStore<float>& s, uint64_t seed, std::unique_ptr<TransformerEncoder<float>>& enc,
                    std::unique_ptr<LSTM<float>>& seq) {
        s.rng().reseed(seed);
        TransformerLayerConfig cfg;
        cfg.d_model = 16;
        cfg.nhead = 4;
        cfg.dim_feedforward = 24;
        cfg.activation = Activation::gelu;
        enc = std::make_unique<TransformerEncoder<float>>(s, "encoder.", cfg, 2, true);
        LstmConfig lc;
        lc.input_size = 16;
        lc.hidden_size = 8;
        lc.num_layers = 2;
        seq = std::make_unique<LSTM<float>>(s, "lstm.", lc);
        s.finalize();
        s.set_training(false);
    };
    ParameterStore<float> a, b;
    std::unique_ptr<TransformerEncoder<float>> ea, eb;
    std::unique_ptr<LSTM<float>> la, lb;
    build(a, 1, ea, la);
    build(b, 2, eb, lb);
    CHECK_FALSE(bit_equal(a.values(), b.values()));
    const std::string path = (std::filesystem::temp_directory_path() / "sparsepose_test_nn_roundtrip.safetensors").string();
    io::save_weights(path, a, nlohmann::json{{"d_model", 16}});
    io::load_weights(path, b);
    std::filesystem::remove(path);
    CHECK(bit_equal(a.values(), b.values()));
    const Var<float> x = Var<float>::constant(rnd<float>(Shape{2, 5, 16}, 4));
    NoGradGuard ng;
    CHECK(bit_equal(la->forward(ea->forward(x)).y.value(), lb->forward(eb->forward(x)).y.value()));
}

TEST_CASE("inference under NoGradGuard records nothing on the tape; with grad mode the same layers record") {
    ParameterStore<float> store;
    TransformerLayerConfig cfg;
    cfg.d_model = 8;
    cfg.nhead = 2;
    cfg.dim_feedforward = 16;
    TransformerEncoder<float> enc(store, "", cfg, 2);
    TransformerDecoder<float> dec(store, "dec.", cfg, 1);
    store.finalize();
    store.set_training(false);
    Tape<float>::active().clear();
    const Var<float> x = Var<float>::constant(rnd<float>(Shape{1, 4, 8}, 1));
    const Var<float> mem = Var<float>::constant(rnd<float>(Shape{1, 1, 8}, 2));
    Tensor<float> a, b;
    {
        NoGradGuard ng;
        a = dec.forward(x, enc.forward(x)).value();
        CHECK(Tape<float>::active().size() == 0);
        dec.forward(x, mem);
        CHECK(Tape<float>::active().size() == 0);
    }
    b = dec.forward(x, enc.forward(x)).value();
    CHECK(Tape<float>::active().size() > 0);
    CHECK(bit_equal(a, b));
    Tape<float>::active().clear();
}

// Expected values: the same layer's full forward (and its gradients), restricted to the first (forward_first)
// or the last (forward_last) rows.
TEST_CASE("transformer encoder forward_first / forward_last equal those rows of forward, values and gradients") {
    for (bool last : {false, true})
    for (bool norm_first : {false, true})
        for (bool padded : {false, true}) {
            CAPTURE(last);
            CAPTURE(norm_first);
            CAPTURE(padded);
            ParameterStore<double> store;
            TransformerLayerConfig cfg;
            cfg.d_model = 16;
            cfg.nhead = 4;
            cfg.dim_feedforward = 24;
            cfg.norm_first = norm_first;
            TransformerEncoder<double> enc(store, "", cfg, 2);
            store.finalize();
            store.set_training(false);
            AttentionMask<double> mask;
            if (padded) {
                mask.key_padding = Tensor<double>(Shape{2, 9});
                mask.key_padding[8] = 1.0;  // batch 0: the last key is padding
                mask.key_padding[9 + 7] = 1.0;
            }
            const Tensor<double> x0 = rnd<double>(Shape{2, 9, 16}, 21);
            const Tensor<double> up = rnd<double>(Shape{2, 2, 16}, 22);
            auto run = [&](bool first) {
                store.zero_grad();
                Var<double> x = Var<double>::leaf(x0.clone());
                Var<double> y = first ? (last ? enc.forward_last(x, 2, mask) : enc.forward_first(x, 2, mask))
                                      : slice(enc.forward(x, mask), 1, last ? 7 : 0, last ? 9 : 2);
                backward(y, up);
                return std::make_tuple(y.value().clone(), x.grad().clone(), store.grads().clone());
            };
            auto a = run(true), b = run(false);
            CHECK(std::get<0>(a).shape() == Shape{2, 2, 16});
            CHECK(max_abs_diff(std::get<0>(a), std::get<0>(b)) < 1e-12);
            CHECK(max_abs_diff(std::get<1>(a), std::get<1>(b)) < 1e-12);
            CHECK(max_abs_diff(std::get<2>(a), std::get<2>(b)) < 1e-12);
            CHECK(std::get<2>(a).array().abs().maxCoeff() > 1e-3);  // the gradients are not trivially zero
        }
    ParameterStore<float> store;
    TransformerLayerConfig cfg;
    cfg.d_model = 8;
    cfg.nhead = 2;
    cfg.dim_feedforward = 8;
    TransformerEncoderLayer<float> layer(store, "l.", cfg);
    store.finalize();
    const Var<float> x = Var<float>::constant(rnd<float>(Shape{1, 3, 8}, 1));
    CHECK_THROWS_WITH_AS(layer.forward_first(x, 4), doctest::Contains("forward_first needs 1 <= rows <= T = 3, got 4"), Error);
    AttentionMask<float> causal;
    causal.causal = true;
    CHECK_THROWS_WITH_AS(layer.forward_first(x, 1, causal), doctest::Contains("key padding mask only"), Error);
    CHECK_THROWS_WITH_AS(layer.forward_last(x, 0), doctest::Contains("forward_last needs 1 <= rows <= T = 3, got 0"), Error);
    CHECK_THROWS_WITH_AS(layer.forward_last(x, 1, causal), doctest::Contains("key padding mask only"), Error);
}
}  // namespace test_nn
