// WorkerPool (core/thread_pool.hpp): every chunk runs once, and the stall rule. Expected behaviour from
// the rule written at the top of core/thread_pool.hpp; the stall is simulated by a worker chunk that
// sleeps far longer than the threshold (the caller's own chunks take microseconds).
#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include <sparsepose/core/thread_pool.hpp>

using namespace sparsepose;

namespace {

// Jobs until the worker has run a chunk of one: chunk 0 (on the caller) waits 2 ms, time for the worker
// to wake and claim chunk 1, which then takes `worker_ms`. Returns whether a worker ran a chunk.
bool job_with_worker_chunk(WorkerPool& pool, std::chrono::milliseconds worker_ms) {
    const std::thread::id caller = std::this_thread::get_id();
    for (int attempt = 0; attempt < 100; ++attempt) {
        std::atomic<int> on_worker{0};
        pool.run(8, 2, [&](int64_t i) {
            if (std::this_thread::get_id() == caller) {
                if (i == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));
            } else {
                on_worker.fetch_add(1);
                std::this_thread::sleep_for(worker_ms);
            }
        });
        if (on_worker.load() > 0) return true;
    }
    return false;
}

}  // namespace

TEST_CASE("WorkerPool: every chunk runs exactly once, on the caller and the worker") {
    WorkerPool& pool = WorkerPool::instance();
    pool.reset_stall_state();
    for (int64_t n : {1, 2, 7, 64, 1000}) {
        std::vector<std::atomic<int>> runs(static_cast<size_t>(n));
        for (auto& r : runs) r.store(0);
        pool.run(n, 2, [&](int64_t i) { runs[static_cast<size_t>(i)].fetch_add(1); });
        for (int64_t i = 0; i < n; ++i) CHECK(runs[static_cast<size_t>(i)].load() == 1);
    }
}

TEST_CASE("WorkerPool: the caller claims chunks from the front, the worker from the back; likely_next_chunk") {
    // The rule at the top of core/thread_pool.hpp: the caller runs 0, 1, 2, ... and the worker n - 1, n - 2,
    // ... until they meet, and likely_next_chunk(i) is the next chunk in the running thread's direction.
    WorkerPool& pool = WorkerPool::instance();
    pool.reset_stall_state();
    const std::thread::id caller = std::this_thread::get_id();
    CHECK(likely_next_chunk(5) == 6);  // outside a job: the next one
    bool worker_ran = false;
    for (int attempt = 0; attempt < 100 && !worker_ran; ++attempt) {
        const int64_t n = 40;
        std::vector<int> on_caller(static_cast<size_t>(n), -1), hint_ok(static_cast<size_t>(n), 0);
        std::vector<int64_t> caller_order, worker_order;
        std::mutex m;
        pool.run(n, 2, [&](int64_t i) {
            const bool mine = std::this_thread::get_id() == caller;
            on_caller[static_cast<size_t>(i)] = mine ? 1 : 0;
            hint_ok[static_cast<size_t>(i)] = likely_next_chunk(i) == (mine ? i + 1 : i - 1);
            {
                std::lock_guard<std::mutex> lock(m);
                (mine ? caller_order : worker_order).push_back(i);
            }
            std::this_thread::sleep_for(std::chrono::microseconds(200));  // time for the worker to wake
        });
        for (int64_t i = 0; i < n; ++i) CHECK(hint_ok[static_cast<size_t>(i)] == 1);
        // The caller's chunks are 0 .. c-1 in order, the worker's n-1 down to c.
        const int64_t c = static_cast<int64_t>(caller_order.size());
        for (int64_t j = 0; j < c; ++j) CHECK(caller_order[static_cast<size_t>(j)] == j);
        for (size_t j = 0; j < worker_order.size(); ++j) CHECK(worker_order[j] == n - 1 - static_cast<int64_t>(j));
        CHECK(c + static_cast<int64_t>(worker_order.size()) == n);
        worker_ran = !worker_order.empty();
    }
    CHECK(worker_ran);
    // Past 65534 chunks a job is claimed from the front only: still every chunk exactly once.
    const int64_t big = 70000;
    std::vector<std::atomic<int>> runs(static_cast<size_t>(big));
    for (auto& r : runs) r.store(0);
    pool.run(big, 2, [&](int64_t i) { runs[static_cast<size_t>(i)].fetch_add(1); });
    int64_t once = 0;
    for (auto& r : runs) once += r.load() == 1;
    CHECK(once == big);
    pool.reset_stall_state();
}

TEST_CASE("WorkerPool: after a stall (a worker late inside its chunk) the next jobs run on the caller alone") {
    WorkerPool& pool = WorkerPool::instance();
    pool.reset_stall_state();
    const std::thread::id caller = std::this_thread::get_id();
    const WorkerPool::Stats before = pool.stats();
    // The worker's chunk takes 30 ms: the caller waits ~28 ms for it, far above kStallFactor x its own
    // mean chunk (2 ms over 7 chunks) + 500 us.
    REQUIRE(job_with_worker_chunk(pool, std::chrono::milliseconds(30)));
    CHECK(pool.stats().stalls == before.stalls + 1);

    // The next kSoloJobsMin jobs: every chunk on the calling thread, every chunk still run once.
    std::atomic<int64_t> off_caller{0}, chunks{0};
    for (int64_t j = 0; j < WorkerPool::kSoloJobsMin; ++j)
        pool.run(16, 2, [&](int64_t) {
            chunks.fetch_add(1);
            if (std::this_thread::get_id() != caller) off_caller.fetch_add(1);
        });
    CHECK(off_caller.load() == 0);
    CHECK(chunks.load() == 16 * WorkerPool::kSoloJobsMin);
    CHECK(pool.stats().solo_jobs == before.solo_jobs + WorkerPool::kSoloJobsMin);

    // Then the worker is probed again: it runs chunks, and a quick one is no stall.
    CHECK(job_with_worker_chunk(pool, std::chrono::milliseconds(0)));
    CHECK(pool.stats().solo_jobs == before.solo_jobs + WorkerPool::kSoloJobsMin);
    pool.reset_stall_state();
}

TEST_CASE("WorkerPool: a caller task runs once, on the calling thread, while the worker starts on the chunks") {
    WorkerPool& pool = WorkerPool::instance();
    pool.reset_stall_state();
    const std::thread::id caller = std::this_thread::get_id();
    bool overlapped = false;
    for (int attempt = 0; attempt < 100 && !overlapped; ++attempt) {
        std::vector<std::atomic<int>> runs(8);
        for (auto& r : runs) r.store(0);
        std::atomic<int> on_worker{0};
        int calls = 0;
        bool on_caller = true;
        pool.run(
            8, 2,
            [&](int64_t i) {
                runs[static_cast<size_t>(i)].fetch_add(1);
                if (std::this_thread::get_id() != caller) on_worker.fetch_add(1);
            },
            [&] {
                ++calls;
                on_caller = on_caller && std::this_thread::get_id() == caller;
                // The worker claims chunks while the caller is busy here (wait up to 20 ms for one).
                const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(20);
                while (on_worker.load() == 0 && std::chrono::steady_clock::now() < until) std::this_thread::yield();
                overlapped = on_worker.load() > 0;
            });
        CHECK(calls == 1);
        CHECK(on_caller);
        for (auto& r : runs) CHECK(r.load() == 1);
    }
    CHECK(overlapped);
    // Serially (one thread): the caller task first, then the chunks in order.
    std::vector<int> order;
    parallel_chunks_beside(3, 1, [&] { order.push_back(-1); }, [&](int64_t i) { order.push_back(int(i)); });
    CHECK(order == std::vector<int>{-1, 0, 1, 2});
    pool.reset_stall_state();
}
