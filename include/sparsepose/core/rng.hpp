#pragma once
// Rng: a small, deterministic, seedable generator (splitmix64 seeding + xoshiro256**), identical on every
// platform and compiler (std::normal_distribution is not), so seeded runs reproduce everywhere.
// Its whole state is four 64-bit words, which checkpoints save and restore.
//
// Batch-keyed draws (data-parallel training, train/trainer.hpp): while a BatchKey is set, draw_each()
// does not draw from the generator's own stream. It splits the n numbers of one draw (one dropout mask,
// one attention keep mask, one reparameterization noise) into `rows` equal contiguous chunks, one per
// window of the batch (every tensor that is drawn for is batch-major: [B, ...]), and chunk r comes from
// a fresh Rng(mix(key, call, first + r)), `call` counting the draws since the key was set. So window w's
// masks depend on (key, w) only, not on which other windows share its process: a global batch split over
// N processes draws exactly what one process draws for the whole batch. The windows' chunks are also
// independent of each other, so draw_ranges_parallel() draws them on several threads with the same
// result.
#include <array>
#include <cmath>
#include <cstdint>

#include "error.hpp"
#include "parallel.hpp"

namespace sparsepose {

class Rng {
public:
    explicit Rng(uint64_t seed = 0x5eed) { reseed(seed); }

    void reseed(uint64_t seed) {
        uint64_t x = seed;
        for (auto& s : state_) {
            // splitmix64
            x += 0x9e3779b97f4a7c15ULL;
            uint64_t z = x;
            z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
            z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
            s = z ^ (z >> 31);
        }
        has_spare_ = false;
    }

    uint64_t next_u64() {
        const uint64_t result = rotl(state_[1] * 5, 7) * 9;
        const uint64_t t = state_[1] << 17;
        state_[2] ^= state_[0];
        state_[3] ^= state_[1];
        state_[1] ^= state_[2];
        state_[0] ^= state_[3];
        state_[2] ^= t;
        state_[3] = rotl(state_[3], 45);
        return result;
    }
    // Uniform in [0, 1) with 53 random bits.
    double uniform() { return static_cast<double>(next_u64() >> 11) * (1.0 / 9007199254740992.0); }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
    // Uniform integer in [0, n).
    uint64_t below(uint64_t n) { return n == 0 ? 0 : next_u64() % n; }
    // Standard normal (Marsaglia polar method, deterministic).
    double normal() {
        if (has_spare_) {
            has_spare_ = false;
            return spare_;
        }
        double u, v, s;
        do {
            u = uniform(-1.0, 1.0);
            v = uniform(-1.0, 1.0);
            s = u * u + v * v;
        } while (s >= 1.0 || s == 0.0);
        double m = std::sqrt(-2.0 * std::log(s) / s);
        spare_ = v * m;
        has_spare_ = true;
        return u * m;
    }
    double normal(double mean, double stddev) { return mean + stddev * normal(); }

    // Batch-keyed mode (see the top of the file). first: the global index of this process's first
    // window; rows: how many windows this process holds (the leading dimension of every drawn tensor).
    struct BatchKey {
        uint64_t key = 0;
        int64_t first = 0;
        int64_t rows = 0;
    };
    void set_batch_key(const BatchKey& k) {
        if (k.rows < 1) fail("Rng::set_batch_key: rows must be >= 1, got ", k.rows);
        batch_key_ = k;
        keyed_ = true;
        calls_ = 0;
    }
    void clear_batch_key() { keyed_ = false; }
    bool batch_keyed() const { return keyed_; }

    // Calls f(i, g) for i = 0 .. n-1 in order, g the generator element i draws from: *this normally, the
    // chunk's own generator in batch-keyed mode (n must then be a multiple of rows).
    template <class F>
    void draw_each(int64_t n, F&& f) {
        if (!keyed_) {
            for (int64_t i = 0; i < n; ++i) f(i, *this);
            return;
        }
        if (n % batch_key_.rows != 0)
            fail("Rng: a batch-keyed draw of ", n, " numbers does not split into ", batch_key_.rows,
                 " windows (the drawn tensor must be batch-major [B, ...])");
        const int64_t per = n / batch_key_.rows;
        const uint64_t call = calls_++;
        for (int64_t r = 0; r < batch_key_.rows; ++r) {
            Rng g(mix(batch_key_.key, call, static_cast<uint64_t>(batch_key_.first + r)));
            for (int64_t j = 0; j < per; ++j) f(r * per + j, g);
        }
    }

    // The numbers of draw_each, handed out as ranges: f(begin, end, g) must draw exactly one number per
    // element of [begin, end) from g, in order (a tight loop or a block-wise one, which may vectorize what
    // it does with the numbers). Unkeyed, a small draw, one thread or inside a parallel region: one range,
    // serially, from *this. Batch-keyed: one range per window, the windows spread over num_threads()
    // threads (each window has its own generator, so which thread draws it changes nothing). f must be
    // safe to call concurrently for disjoint ranges (it writes its own elements only).
    template <class F>
    void draw_ranges_parallel(int64_t n, F&& f) {
        if (!keyed_) {
            f(int64_t(0), n, *this);
            return;
        }
        if (n % batch_key_.rows != 0)
            fail("Rng: a batch-keyed draw of ", n, " numbers does not split into ", batch_key_.rows,
                 " windows (the drawn tensor must be batch-major [B, ...])");
        const int64_t per = n / batch_key_.rows, rows = batch_key_.rows;
        const uint64_t call = calls_++;
        const BatchKey k = batch_key_;
        auto window = [&](int64_t r) {
            Rng g(mix(k.key, call, static_cast<uint64_t>(k.first + r)));
            f(r * per, (r + 1) * per, g);
        };
        const int threads = num_threads();
        if (rows < 2 || threads < 2 || n < kParallelDrawMin || in_parallel_region()) {
            for (int64_t r = 0; r < rows; ++r) window(r);
            return;
        }
#ifdef _OPENMP
#pragma omp parallel for num_threads(threads) schedule(static)
#endif
        for (int64_t r = 0; r < rows; ++r) window(r);
    }

    // Full state, for checkpoints.
    struct State {
        std::array<uint64_t, 4> words;
        bool has_spare;
        double spare;
    };
    State state() const { return State{state_, has_spare_, spare_}; }
    void set_state(const State& s) {
        state_ = s.words;
        has_spare_ = s.has_spare;
        spare_ = s.spare;
    }

private:
    // Below this many numbers a draw stays on one thread (a parallel region costs more than it saves).
    static constexpr int64_t kParallelDrawMin = int64_t(1) << 15;
    static uint64_t mix(uint64_t key, uint64_t call, uint64_t window) {
        uint64_t z = key ^ (call * 0xd1b54a32d192ed03ULL) ^ (window * 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        return z ^ (z >> 31);
    }
    static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
    std::array<uint64_t, 4> state_{};
    bool has_spare_ = false;
    double spare_ = 0.0;
    BatchKey batch_key_{};
    bool keyed_ = false;
    uint64_t calls_ = 0;
};

}  // namespace sparsepose
