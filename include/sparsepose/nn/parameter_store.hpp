#pragma once
// ParameterStore<T>: every parameter of a model in one flat buffer, its gradients in a second and
// (for the optimizer) its moments in more buffers of the same layout.
//
// Note [parameter lifecycle]:
//   1. Modules are constructed against a store and call add(name, shape) for each parameter; they keep
//      the returned Parameter* (addresses are stable: parameters live in a std::deque).
//   2. Initialisers write parameter values (Parameter::value) right away.
//   3. finalize() allocates the flat value and gradient buffers, copies the values in, and rebinds every
//      Parameter's `value` and `grad` to views of them. Later add() calls are an error.
//   After that zero_grad() is one memset, the optimizer is one loop over values()/grads(), and saving is
//   one pass over entries(). Names follow PyTorch's state_dict() ("layers.2.self_attn.in_proj_weight").
#include <deque>
#include <map>
#include <string>
#include <vector>

#include "../core/rng.hpp"
#include "../core/tape.hpp"

namespace sparsepose::nn {

template <class T>
struct Parameter {
    std::string name;
    Tensor<T> value;  // [shape]; a view of the store's flat buffer after finalize()
    Tensor<T> grad;   // same shape; a view of the flat gradient buffer after finalize()
    int64_t offset = 0;  // element offset in the flat buffers
    bool trainable = true;

    // The parameter as a graph leaf: accumulates into `grad` when it is trainable and grad mode is on.
    Var<T> var() const {
        if (trainable && grad_enabled() && grad.defined()) return Var<T>::leaf(value, grad);
        return Var<T>::constant(value);
    }
    const Shape& shape() const { return value.shape(); }
};

template <class T>
class ParameterStore {
public:
    ParameterStore() = default;
    ParameterStore(const ParameterStore&) = delete;
    ParameterStore& operator=(const ParameterStore&) = delete;

    // Declares a parameter (zero-initialised). Names must be unique.
    Parameter<T>& add(const std::string& name, const Shape& shape) {
        if (finalized_) fail("ParameterStore: add('", name, "') after finalize()");
        if (index_.count(name)) fail("ParameterStore: duplicate parameter name '", name, "'");
        params_.push_back(Parameter<T>{name, Tensor<T>(shape), Tensor<T>(), 0, true});
        index_[name] = params_.size() - 1;
        return params_.back();
    }

    // Allocates the flat buffers and rebinds every parameter to views of them (values are kept).
    void finalize() {
        if (finalized_) return;
        int64_t total = 0;
        for (auto& p : params_) {
            p.offset = total;
            total += p.value.numel();
        }
        values_ = Tensor<T>(Shape{total});
        grads_ = Tensor<T>(Shape{total});
        for (auto& p : params_) {
            Tensor<T> v = Tensor<T>::view(values_.data() + p.offset, p.value.shape());
            v.copy_from(p.value);
            p.value = v;
            p.grad = Tensor<T>::view(grads_.data() + p.offset, p.value.shape());
        }
        finalized_ = true;
    }
    bool finalized() const { return finalized_; }

    Parameter<T>& get(const std::string& name) {
        auto it = index_.find(name);
        if (it == index_.end()) fail("ParameterStore: no parameter named '", name, "'");
        return params_[it->second];
    }
    const Parameter<T>& get(const std::string& name) const {
        auto it = index_.find(name);
        if (it == index_.end()) fail("ParameterStore: no parameter named '", name, "'");
        return params_[it->second];
    }
    bool contains(const std::string& name) const { return index_.count(name) != 0; }
    std::deque<Parameter<T>>& entries() { return params_; }
    const std::deque<Parameter<T>>& entries() const { return params_; }
    size_t size() const { return params_.size(); }
    int64_t numel() const {
        int64_t n = 0;
        for (const auto& p : params_) n += p.value.numel();
        return n;
    }

    // Flat buffers (valid after finalize()).
    Tensor<T>& values() { return require_final(values_); }
    Tensor<T>& grads() { return require_final(grads_); }
    const Tensor<T>& values() const { return require_final(values_); }
    const Tensor<T>& grads() const { return require_final(grads_); }

    void zero_grad() { require_final(grads_).set_zero(); }

    // Freezes (or unfreezes) every parameter whose name starts with `prefix` ("" = all).
    void set_trainable(const std::string& prefix, bool trainable) {
        for (auto& p : params_)
            if (p.name.compare(0, prefix.size(), prefix) == 0) p.trainable = trainable;
    }

    // Train / eval mode (dropout is active only in training mode).
    bool training() const { return training_; }
    void set_training(bool on) { training_ = on; }

    // The model's generator: parameter initialisation draws from it at module construction, dropout in
    // training. Reseed it before building a model for a reproducible init; save state() with checkpoints.
    Rng& rng() { return rng_; }

private:
    Tensor<T>& require_final(Tensor<T>& t) {
        if (!finalized_) fail("ParameterStore: finalize() has not been called");
        return t;
    }
    const Tensor<T>& require_final(const Tensor<T>& t) const {
        if (!finalized_) fail("ParameterStore: finalize() has not been called");
        return t;
    }

    std::deque<Parameter<T>> params_;
    std::map<std::string, size_t> index_;
    Tensor<T> values_, grads_;
    bool finalized_ = false;
    bool training_ = true;
    Rng rng_{0x5eed};
};

// Base of every layer: a store and a name prefix ("layers.2.") for its parameters.
template <class T>
class Module {
public:
    Module(ParameterStore<T>& store, std::string prefix) : store_(&store), prefix_(std::move(prefix)) {}
    virtual ~Module() = default;

    ParameterStore<T>& store() const { return *store_; }
    const std::string& prefix() const { return prefix_; }
    bool training() const { return store_->training(); }

protected:
    Parameter<T>& add_parameter(const std::string& name, const Shape& shape) { return store_->add(prefix_ + name, shape); }
    // Prefix for a child module: child("self_attn") == prefix() + "self_attn.".
    std::string child(const std::string& name) const { return prefix_ + name + "."; }

private:
    ParameterStore<T>* store_;
    std::string prefix_;
};

}  // namespace sparsepose::nn
