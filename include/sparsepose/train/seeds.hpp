#pragma once
// Random streams of a training run, all derived from the config's one seed, so that a run is
// reproducible (for a given thread count) and the streams do not depend on one another:
//
//   derive_seed(seed, "init/prior")      parameter initialisation of the trained model (then, in the same
//                                        store generator, its dropout draws)
//   derive_seed(seed, "augment/STAGE")   yaw / offset / yaw-copy draws, one generator for the run
//   epoch_order(seed, STAGE, epoch, n)   the epoch's permutation of the n training windows
//                                        (a pure function of its arguments: a resumed run recomputes it)
//
// derive_seed = splitmix64 finalizer of (seed XOR FNV-1a(tag) + index * golden ratio).
#include <cstdint>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "../core/rng.hpp"

namespace sparsepose::train {

inline uint64_t derive_seed(uint64_t seed, const std::string& tag, uint64_t index = 0) {
    uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a 64
    for (unsigned char ch : tag) {
        h ^= ch;
        h *= 0x100000001b3ULL;
    }
    uint64_t z = (seed ^ h) + index * 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

// Fisher-Yates shuffle of 0..n-1 from Rng(derive_seed(seed, "order/STAGE", epoch)).
inline std::vector<int64_t> epoch_order(uint64_t seed, const std::string& stage, int64_t epoch, int64_t n) {
    std::vector<int64_t> order(static_cast<size_t>(n));
    std::iota(order.begin(), order.end(), int64_t(0));
    Rng rng(derive_seed(seed, "order/" + stage, static_cast<uint64_t>(epoch)));
    for (int64_t i = n - 1; i > 0; --i) {
        const auto j = static_cast<int64_t>(rng.below(static_cast<uint64_t>(i + 1)));
        std::swap(order[static_cast<size_t>(i)], order[static_cast<size_t>(j)]);
    }
    return order;
}

}  // namespace sparsepose::train
