#pragma once
// WorkerPool: the library's own threads for the per-frame kernels (kernels::gemm_packed, the runtime's
// row and head passes), built so that a frame never waits for a worker that is not running.
//
// Why not an OpenMP region: a region ends in a barrier that waits for EVERY thread of the team, so when
// the other core is busy (a game engine, a VR compositor) and the worker is descheduled, the frame waits a
// whole scheduler slice for it, and libgomp's spinning workers burn the busy core's time between regions
// (bench/README.md, the 2026-12-13 table: on a loaded machine the paper model's p50 went from 44 ms at
// 1 thread to 119 ms at 2, p90 from 49 to 528 ms).
//
// How a job runs: run(n, threads, fn) publishes n chunks; the calling thread and the workers CLAIM chunks
// one at a time from one shared word and run fn(chunk): the caller from the front (0, 1, 2, ...), the
// workers from the back (n - 1, n - 2, ...), until the two ends meet. So each thread's next chunk is
// known while it runs one (likely_next_chunk: the packed GEMM prefetches the weights of the column group
// it will compute next, kernels/panel_kernels.hpp), and with 2 threads each walks its part of the data in
// order. The caller does not wait for workers to show up:
// if a worker is asleep or descheduled, the caller simply claims every chunk itself. It only waits for
// chunks a worker has already claimed (one chunk: tens of microseconds of work). A job may carry a CALLER
// TASK (run's caller_task, parallel_chunks_beside): serial work of the caller's own (the tracker's LSTM
// steps that do not need the new frame), run right after the job is published while the workers start on
// the chunks; a worker never runs it, so it is never waited for.
// A worker descheduled in the middle of a chunk still holds that chunk up: with a busy loop on the other
// core the scheduler runs the worker in slices of milliseconds, and the caller's wait for its last chunk
// made the 2-thread frame up to 14 % slower than the 1-thread one (bench/README.md, --contend). So the pool
// watches those waits. A wait longer than kStallFactor x the caller's own mean chunk time plus
// kStallSlackMicroseconds is a STALL: the pool then runs the next jobs on the caller alone (the worker is
// not woken), kSoloJobsMin of them after a first stall, twice as many after each further one (up to
// kSoloJobsMax); every kCleanJobsToHalve jobs in a row in which the worker ran chunks without a stall
// halve that count again. On an idle machine stalls are rare (a hiccup of the host costs about one
// frame on one thread: 64 jobs, a paper-size frame being about 54); on a loaded one the frame runs as on
// 1 thread, with a probe of the worker every few hundred to few thousand jobs. Counts, not clocks, bound the solo
// stretch, so a frame reads the clock only when the caller has to wait. The slack is well above a chunk
// (microseconds to tens of them) and below a scheduler slice (milliseconds).
// Waiting: a worker spins for spin_microseconds() (default 100 us; SPARSEPOSE_SPIN_US or
// set_spin_microseconds) after its last chunk, so the next region of the same frame finds it awake, then
// sleeps on a condition variable (no CPU taken from other work between frames).
// Determinism: which thread runs a chunk never changes what the chunk computes, so results are
// independent of the thread count as long as each chunk's work is (the kernels' contract).
// fn must not throw. Nested calls (from inside a chunk) and calls while another thread's job is running
// run serially on the caller. Threads are started on first use (warm-up) and joined at exit.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "error.hpp"
#include "parallel.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define SPARSEPOSE_CPU_RELAX() _mm_pause()
#else
#define SPARSEPOSE_CPU_RELAX() ((void)0)
#endif

namespace sparsepose {

namespace detail {
inline std::atomic<int>& pool_spin_setting() {
    static std::atomic<int> us{-1};
    return us;
}
struct NoCallerTask {
    void operator()() const {}
};
// +1 on a thread running chunks claimed from the front of a job (the caller's; also every serial run and
// OpenMP range), -1 while it runs chunks claimed from the back (a worker's).
inline int& chunk_claim_direction() {
    static thread_local int direction = 1;
    return direction;
}
inline int parse_spin_us(const char* v) {
    char* end = nullptr;
    const long n = std::strtol(v, &end, 10);
    if (end == v || *end != '\0' || n < 0 || n > 1000000)
        fail("environment variable SPARSEPOSE_SPIN_US='", v, "' is not a spin time (an integer 0..1000000, microseconds)");
    return int(n);
}
}  // namespace detail

// How long an idle worker spins before it sleeps (microseconds).
inline int spin_microseconds() {
    int us = detail::pool_spin_setting().load(std::memory_order_relaxed);
    if (us < 0) {
        const char* v = std::getenv("SPARSEPOSE_SPIN_US");
        us = v != nullptr && *v != '\0' ? detail::parse_spin_us(v) : 100;
        detail::pool_spin_setting().store(us, std::memory_order_relaxed);
    }
    return us;
}
inline void set_spin_microseconds(int us) {
    if (us < 0 || us > 1000000) fail("set_spin_microseconds: ", us, " is not in 0..1000000");
    detail::pool_spin_setting().store(us, std::memory_order_relaxed);
}

class WorkerPool {
public:
    // The stall rule (top of the file).
    static constexpr double kStallFactor = 4.0;
    static constexpr int64_t kStallSlackMicroseconds = 500;
    static constexpr int64_t kCleanJobsToHalve = 64;
    static constexpr int64_t kSoloJobsMin = 64;
    static constexpr int64_t kSoloJobsMax = 8192;

    static WorkerPool& instance() {
        static WorkerPool pool;
        return pool;
    }

    // What the stall rule has seen (for tests and benchmarks): jobs that reached the pool (2 or more threads
    // and chunks), stalls among them, and jobs run solo because of a stall.
    struct Stats {
        int64_t jobs = 0;
        int64_t stalls = 0;
        int64_t solo_jobs = 0;
    };
    Stats stats() const {
        return {jobs_.load(std::memory_order_relaxed), stalls_.load(std::memory_order_relaxed),
                solo_done_.load(std::memory_order_relaxed)};
    }
    // Forgets the stall history (the next job may use the workers again). Waits for a running job to end.
    void reset_stall_state() {
        bool expected = false;
        while (!busy_.compare_exchange_weak(expected, true)) {
            expected = false;
            std::this_thread::yield();
        }
        solo_left_ = 0;
        solo_next_ = kSoloJobsMin;
        clean_ = 0;
        busy_.store(false, std::memory_order_release);
    }

    // fn(chunk) for every chunk in [0, n), on the calling thread and up to threads - 1 workers. caller_task
    // (optional): work of the calling thread's own, run right after the job is published, while the workers
    // start on the chunks; then the caller claims chunks too. Serially: caller_task first. (A worker never
    // holds it, so a descheduled worker cannot keep the frame waiting for it.)
    template <class Fn, class CallerTask = detail::NoCallerTask>
    void run(int64_t n, int threads, Fn&& fn, CallerTask&& caller_task = CallerTask()) {
        if (n <= 0) {
            caller_task();
            return;
        }
        bool expected = false;
        if (threads <= 1 || n == 1 || detail::in_pool_task() || !busy_.compare_exchange_strong(expected, true)) {
            caller_task();
            for (int64_t i = 0; i < n; ++i) fn(i);
            return;
        }
        // One writer (the thread holding busy_): load + store, no read-modify-write.
        jobs_.store(jobs_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
        if (solo_left_ > 0) {  // after a stall: this job on the caller alone
            --solo_left_;
            solo_done_.store(solo_done_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
            detail::in_pool_task() = true;  // products inside caller_task and fn stay on this thread
            caller_task();
            for (int64_t i = 0; i < n; ++i) fn(i);
            detail::in_pool_task() = false;
            busy_.store(false, std::memory_order_release);
            return;
        }
        ensure_workers(threads - 1);
        using F = std::remove_reference_t<Fn>;
        ctx_ = const_cast<void*>(static_cast<const void*>(&fn));
        call_ = [](void* c, int64_t i) { (*static_cast<F*>(c))(i); };
        // Release: a worker that reads this job's n (acquire) also sees the last job's word closed, so a claim
        // it computes from this n on that job's word fails.
        n_.store(n, std::memory_order_release);
        wanted_.store(threads - 1, std::memory_order_relaxed);
        done_.store(0, std::memory_order_relaxed);
        const uint32_t g = gen_.load(std::memory_order_relaxed) + 1;
        word_.store(uint64_t(g) << 32, std::memory_order_release);  // open: none claimed from either end
        gen_.store(g, std::memory_order_release);
        if (sleepers_.load(std::memory_order_acquire) > 0) {
            std::lock_guard<std::mutex> lock(mutex_);
            cv_.notify_all();
        }
        if (!std::is_same<std::decay_t<CallerTask>, detail::NoCallerTask>::value) {
            detail::in_pool_task() = true;  // its products run on this thread (the pool is this job's)
            caller_task();
            detail::in_pool_task() = false;
        }
        using Clock = std::chrono::steady_clock;
        const Clock::time_point start = Clock::now();  // after caller_task: the stall rule times chunks only
        const int64_t mine = work(g, false);
        // Wait for chunks claimed by workers (never for a worker that claimed none).
        bool stalled = false;
        if (done_.load(std::memory_order_acquire) < n) {
            const Clock::time_point waiting = Clock::now();
            const double chunk_us =
                mine > 0 ? std::chrono::duration<double, std::micro>(waiting - start).count() / double(mine) : 0.0;
            const double stall_us = kStallFactor * chunk_us + double(kStallSlackMicroseconds);
            for (int spins = 0; done_.load(std::memory_order_acquire) < n; ++spins) {
                if (spins < 4096)
                    SPARSEPOSE_CPU_RELAX();
                else
                    std::this_thread::yield();
            }
            stalled = std::chrono::duration<double, std::micro>(Clock::now() - waiting).count() > stall_us;
        }
        word_.store((uint64_t(g) << 32) | kClosed, std::memory_order_release);  // late workers claim nothing
        if (stalled) {
            stalls_.store(stalls_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
            solo_left_ = solo_next_;
            solo_next_ = std::min(2 * solo_next_, kSoloJobsMax);
            clean_ = 0;
        } else if (mine < n && ++clean_ >= kCleanJobsToHalve) {  // the workers ran chunks, without a stall
            solo_next_ = std::max(solo_next_ / 2, kSoloJobsMin);
            clean_ = 0;
        }
        busy_.store(false, std::memory_order_release);
    }

    int workers() const { return int(threads_.size()); }

    ~WorkerPool() {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            stop_.store(true);
            gen_.fetch_add(1, std::memory_order_release);
            cv_.notify_all();
        }
        for (auto& t : threads_) t.join();
    }

private:
    // The claim word: job generation (32 bits) | chunks claimed from the front (16) | from the back (16);
    // kClosed once the caller has seen every chunk done. A job of more chunks than kMaxTwoEndedChunks is
    // claimed from the front only (the front count then uses the low 32 bits).
    static constexpr uint64_t kClosed = 0xffffffffu;
    static constexpr int64_t kMaxTwoEndedChunks = 0xfffe;

    WorkerPool() = default;

    void ensure_workers(int count) {
        while (int(threads_.size()) < count) {
            const int index = int(threads_.size());
            threads_.emplace_back([this, index] { worker_loop(index); });
        }
    }

    // Claims and runs chunks of job g until none is left (or the job is no longer g): from the back when
    // from_back (a worker) and the job is two-ended, else from the front. Returns how many chunks this
    // thread ran.
    int64_t work(uint32_t g, bool from_back) {
        int64_t ran = 0;
        for (;;) {
            uint64_t w = word_.load(std::memory_order_acquire);
            if (uint32_t(w >> 32) != g) return ran;
            const uint64_t low = w & 0xffffffffu;
            if (low == kClosed) return ran;
            // Job g's n (stored before its word opened), or a later job's: then job g's word is closed or
            // reopened, and the claim below fails.
            const int64_t n = n_.load(std::memory_order_acquire);
            const bool two_ended = n <= kMaxTwoEndedChunks;
            const int64_t front = two_ended ? int64_t(low >> 16) : int64_t(low);
            const int64_t back = two_ended ? int64_t(low & 0xffffu) : 0;
            if (front + back >= n) return ran;
            const bool take_back = from_back && two_ended;
            if (!word_.compare_exchange_weak(w, w + (take_back || !two_ended ? 1 : uint64_t(1) << 16),
                                             std::memory_order_acq_rel))
                continue;
            // A successful claim of job g: the caller is still inside run() for g (it waits for this chunk),
            // so ctx_ / call_ are g's.
            detail::in_pool_task() = true;
            detail::chunk_claim_direction() = take_back ? -1 : 1;
            call_(ctx_, take_back ? n - 1 - back : front);
            detail::chunk_claim_direction() = 1;
            detail::in_pool_task() = false;
            done_.fetch_add(1, std::memory_order_release);
            ++ran;
        }
    }

    void worker_loop(int index) {
        uint32_t seen = gen_.load(std::memory_order_acquire);
        for (;;) {
            // Spin for a while for the next job, then sleep.
            const auto spin_until = std::chrono::steady_clock::now() + std::chrono::microseconds(spin_microseconds());
            uint32_t g = gen_.load(std::memory_order_acquire);
            for (int i = 0; g == seen; ++i) {
                SPARSEPOSE_CPU_RELAX();
                if ((i & 63) == 0 && std::chrono::steady_clock::now() >= spin_until) break;
                g = gen_.load(std::memory_order_acquire);
            }
            if (g == seen) {
                std::unique_lock<std::mutex> lock(mutex_);
                sleepers_.fetch_add(1, std::memory_order_acq_rel);
                cv_.wait(lock, [&] { return stop_.load() || gen_.load(std::memory_order_acquire) != seen; });
                sleepers_.fetch_sub(1, std::memory_order_acq_rel);
                g = gen_.load(std::memory_order_acquire);
            }
            if (stop_.load()) return;
            seen = g;
            if (index < wanted_.load(std::memory_order_relaxed)) work(g, true);
        }
    }

    std::vector<std::thread> threads_;
    std::atomic<bool> busy_{false};
    std::atomic<uint32_t> gen_{0};
    std::atomic<uint64_t> word_{kClosed};
    std::atomic<int64_t> done_{0};
    std::atomic<int> sleepers_{0};
    std::atomic<int64_t> n_{0};
    std::atomic<int> wanted_{0};
    void* ctx_ = nullptr;
    void (*call_)(void*, int64_t) = nullptr;
    std::mutex mutex_;
    std::condition_variable cv_;
    std::atomic<bool> stop_{false};
    // The stall rule's state: only read and written by the thread holding busy_.
    int64_t solo_left_ = 0;
    int64_t solo_next_ = kSoloJobsMin;
    int64_t clean_ = 0;  // jobs in a row in which the workers ran chunks without a stall
    std::atomic<int64_t> jobs_{0};
    std::atomic<int64_t> stalls_{0};
    std::atomic<int64_t> solo_done_{0};
};

}  // namespace sparsepose

namespace sparsepose {

// Which threads run the per-frame kernels' chunks: the WorkerPool (default) or one OpenMP region per call
// (kept for comparison: SPARSEPOSE_THREADING=openmp; bench/README.md has both measured).
enum class Threading { pool, openmp };

inline Threading threading() {
    static const Threading t = [] {
        const char* v = std::getenv("SPARSEPOSE_THREADING");
        if (v == nullptr || *v == '\0' || std::string(v) == "pool") return Threading::pool;
        if (std::string(v) == "openmp") return Threading::openmp;
        fail("environment variable SPARSEPOSE_THREADING='", v, "' is not a threading mode (use pool or openmp)");
    }();
    return t;
}

// fn(chunk) for chunk in [0, n) on up to `threads` threads (the caller included); serial inside a parallel
// region or a pool chunk. With OpenMP, thread t runs the contiguous range [n t / T, n (t + 1) / T).
// caller_task (optional, parallel_chunks_beside): the calling thread's own work, done while the other
// threads start on the chunks (WorkerPool::run); serially, first. With OpenMP: by thread 0 before its range.
template <class Fn, class CallerTask = detail::NoCallerTask>
void parallel_chunks(int64_t n, int threads, Fn&& fn, CallerTask&& caller_task = CallerTask()) {
    if (threads <= 1 || n <= 1 || in_parallel_region()) {
        caller_task();
        for (int64_t i = 0; i < n; ++i) fn(i);
        return;
    }
#ifdef _OPENMP
    if (threading() == Threading::openmp) {
#pragma omp parallel num_threads(threads)
        {
            const int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
            if (t == 0) caller_task();
            for (int64_t i = n * t / nt; i < n * (t + 1) / nt; ++i) fn(i);
        }
        return;
    }
#endif
    WorkerPool::instance().run(n, threads, fn, caller_task);
}

// The chunk the calling thread will most likely run after `chunk` in the current parallel_chunks job: the
// next one in its claim direction (the caller and serial / OpenMP runs: chunk + 1; a pool worker: chunk -
// 1). A hint for prefetching that chunk's data, nothing more: the other thread may claim it first, and the
// result may lie outside [0, n).
inline int64_t likely_next_chunk(int64_t chunk) { return chunk + detail::chunk_claim_direction(); }

// parallel_chunks with the calling thread's own work beside the chunks (see above).
template <class CallerTask, class Fn>
void parallel_chunks_beside(int64_t n, int threads, CallerTask&& caller_task, Fn&& fn) {
    parallel_chunks(n, threads, fn, caller_task);
}

}  // namespace sparsepose
