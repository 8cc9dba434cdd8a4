#pragma once
// nn::Dropout: inverted dropout (the core op) that is active only while the store is in training mode,
// drawing its masks from the store's rng. No parameters.
//
// Shapes: x: any -> the same.  Eval mode or p = 0: returns x itself.
#include "../core/ops.hpp"
#include "parameter_store.hpp"

namespace sparsepose::nn {

template <class T>
class Dropout {
public:
    Dropout(ParameterStore<T>& store, double p) : store_(&store), p_(p) {
        if (!(p >= 0.0 && p < 1.0)) fail("Dropout: p must be in [0, 1), got ", p);
    }

    Var<T> forward(const Var<T>& x) const {
        if (p_ == 0.0 || !store_->training()) return x;
        return dropout(x, p_, true, store_->rng());
    }

    double p() const { return p_; }
    bool active() const { return p_ > 0.0 && store_->training(); }

private:
    ParameterStore<T>* store_;
    double p_;
};

}  // namespace sparsepose::nn
