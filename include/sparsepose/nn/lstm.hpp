#pragma once
// nn::LSTM: PyTorch's nn.LSTM with batch_first = True, over the fused whole-stack op (lstm_op.hpp).
//
// Shapes: x [B, T, input_size], optional h0, c0 [num_layers, B, hidden]
//   -> y [B, T, hidden] (every step of the last layer), h_n, c_n [num_layers, B, hidden]
// Parameters (state_dict names, per layer k): weight_ih_l<k> [4H, I_k] (I_0 = input_size, else H),
//   weight_hh_l<k> [4H, H], bias_ih_l<k> [4H], bias_hh_l<k> [4H] (unless bias = false); gate rows in
//   blocks of H in the order i, f, g, o.
// Init (PyTorch): every parameter ~ U(-1/sqrt(H), 1/sqrt(H)), drawn from the store's rng in the order above.
// Dropout (training mode only): on the outputs of every layer except the last.
#include <cmath>
#include <vector>

#include "../core/init.hpp"
#include "lstm_op.hpp"
#include "parameter_store.hpp"

namespace sparsepose::nn {

struct LstmConfig {
    int64_t input_size = 0;
    int64_t hidden_size = 0;
    int64_t num_layers = 1;
    bool bias = true;
    double dropout = 0.0;
};

template <class T>
class LSTM : public Module<T> {
public:
    LSTM(ParameterStore<T>& store, const std::string& prefix, const LstmConfig& cfg) : Module<T>(store, prefix), cfg_(cfg) {
        if (cfg.input_size <= 0 || cfg.hidden_size <= 0 || cfg.num_layers <= 0)
            fail("LSTM '", prefix, "': input_size, hidden_size and num_layers must be > 0, got ", cfg.input_size, ", ",
                 cfg.hidden_size, ", ", cfg.num_layers);
        if (!(cfg.dropout >= 0.0 && cfg.dropout < 1.0))
            fail("LSTM '", prefix, "': dropout must be in [0, 1), got ", cfg.dropout);
        const int64_t H = cfg.hidden_size;
        const double bound = 1.0 / std::sqrt(static_cast<double>(H));
        for (int64_t k = 0; k < cfg.num_layers; ++k) {
            const std::string s = "_l" + std::to_string(k);
            Layer l;
            l.w_ih = &this->add_parameter("weight_ih" + s, Shape{4 * H, k == 0 ? cfg.input_size : H});
            l.w_hh = &this->add_parameter("weight_hh" + s, Shape{4 * H, H});
            if (cfg.bias) {
                l.b_ih = &this->add_parameter("bias_ih" + s, Shape{4 * H});
                l.b_hh = &this->add_parameter("bias_hh" + s, Shape{4 * H});
            }
            for (Parameter<T>* p : {l.w_ih, l.w_hh, l.b_ih, l.b_hh})
                if (p) init::uniform(p->value, store.rng(), -bound, bound);
            layers_.push_back(l);
        }
    }

    // x: [B, T, input_size]; h0, c0: [num_layers, B, H] or undefined (zeros).
    LstmResult<T> forward(const Var<T>& x, const Var<T>& h0 = Var<T>(), const Var<T>& c0 = Var<T>()) const {
        if (x.rank() != 3 || x.dim(2) != cfg_.input_size)
            fail("LSTM '", this->prefix(), "': input must be [B, T, ", cfg_.input_size, "] (batch first), got ",
                 x.shape().str());
        const std::vector<LstmWeights<T>> w = weights();
        const bool drop = cfg_.dropout > 0.0 && this->training();
        return lstm(x, h0, c0, w, drop ? cfg_.dropout : 0.0, drop ? &this->store().rng() : nullptr);
    }

    // Typed view of every layer's weights (the op's input, and the runtime's).
    std::vector<LstmWeights<T>> weights() const {
        std::vector<LstmWeights<T>> w;
        w.reserve(layers_.size());
        for (const Layer& l : layers_)
            w.push_back(LstmWeights<T>{l.w_ih->var(), l.w_hh->var(), l.b_ih ? l.b_ih->var() : Var<T>(),
                                       l.b_hh ? l.b_hh->var() : Var<T>()});
        return w;
    }

    const LstmConfig& config() const { return cfg_; }

private:
    struct Layer {
        Parameter<T>* w_ih = nullptr;
        Parameter<T>* w_hh = nullptr;
        Parameter<T>* b_ih = nullptr;
        Parameter<T>* b_hh = nullptr;
    };
    LstmConfig cfg_;
    std::vector<Layer> layers_;
};

}  // namespace sparsepose::nn
