#pragma once
// ModelBase<T>: what every trainable model of model/ shares: it OWNS its parameter store (one store per
// model, so a stage's optimizer sees exactly one model's parameters and a frozen model is a separate
// object), seeds the store's generator before the modules draw their initial values, and finalizes it.
//
//   class MotionPrior : public ModelBase<T> { ... }:
//     ModelBase(kind, seed) makes the store and reseeds its rng;
//     the derived constructor builds the modules against store();
//     finish_construction() finalizes the store (flat value / gradient buffers).
// Models are movable (the store and modules live on the heap), not copyable.
//
// TrainingModeGuard: RAII switch of a store's train / eval mode (eval: dropout off), restored on exit.
#include <memory>
#include <string>

#include "../nn/parameter_store.hpp"

namespace sparsepose::model {

template <class T>
class ModelBase {
public:
    ModelBase(const ModelBase&) = delete;
    ModelBase& operator=(const ModelBase&) = delete;
    ModelBase(ModelBase&&) noexcept = default;
    ModelBase& operator=(ModelBase&&) noexcept = default;
    virtual ~ModelBase() = default;

    nn::ParameterStore<T>& store() const { return *store_; }
    // The model's kind ("motion_prior", "sparse_encoder", "sequence_model"), stored in weights files.
    const std::string& kind() const { return kind_; }
    int64_t num_parameters() const { return store_->numel(); }
    bool training() const { return store_->training(); }
    void set_training(bool on) { store_->set_training(on); }
    // Freezes every parameter (frozen models of a stage: no gradient reaches them).
    void freeze() { store_->set_trainable("", false); }

protected:
    ModelBase(std::string kind, uint64_t seed) : store_(std::make_unique<nn::ParameterStore<T>>()), kind_(std::move(kind)) {
        store_->rng().reseed(seed);
    }
    void finish_construction() { store_->finalize(); }

private:
    std::unique_ptr<nn::ParameterStore<T>> store_;
    std::string kind_;
};

template <class T>
class TrainingModeGuard {
public:
    TrainingModeGuard(nn::ParameterStore<T>& store, bool training) : store_(&store), previous_(store.training()) {
        store.set_training(training);
    }
    ~TrainingModeGuard() { store_->set_training(previous_); }
    TrainingModeGuard(const TrainingModeGuard&) = delete;
    TrainingModeGuard& operator=(const TrainingModeGuard&) = delete;

private:
    nn::ParameterStore<T>* store_;
    bool previous_;
};

}  // namespace sparsepose::model
