#pragma once
// The one place where a loss needs to know about data-parallel training: the normalizer of a weighted
// mean (model/losses.hpp detail::weighted_mean: sum(w x) / sum(w)).
//
// When one global batch is split over N processes (train/trainer.hpp), each computes sum(w x) over its
// own windows; for the gradients summed over processes to be the gradient of the one-process loss, every
// process must divide by the GLOBAL sum(w) (the counted frames of all N shards), not its own. While a
// CountReducer is installed (CountReducerGuard, by the training loop only), global_count(local) asks it
// for the sum of `local` over the processes (a collective: every process calls it in the same order,
// because every process computes the same loss terms). Without one (every single-process run, inference,
// the tests), global_count(local) is `local`.
#include <cstdint>

namespace sparsepose {

class CountReducer {
public:
    virtual ~CountReducer() = default;
    // The sum of `local` over every process of the run (all processes call this in the same order).
    virtual double sum_count(double local) = 0;
};

namespace detail {
inline CountReducer*& installed_count_reducer() {
    thread_local CountReducer* r = nullptr;  // per thread: a process computes its share on one thread
    return r;
}
}  // namespace detail

inline double global_count(double local) {
    CountReducer* r = detail::installed_count_reducer();
    return r ? r->sum_count(local) : local;
}

// Installs `r` (may be null) for its lifetime, restoring the previous one after.
class CountReducerGuard {
public:
    explicit CountReducerGuard(CountReducer* r) : prev_(detail::installed_count_reducer()) {
        detail::installed_count_reducer() = r;
    }
    ~CountReducerGuard() { detail::installed_count_reducer() = prev_; }
    CountReducerGuard(const CountReducerGuard&) = delete;
    CountReducerGuard& operator=(const CountReducerGuard&) = delete;

private:
    CountReducer* prev_;
};

}  // namespace sparsepose
