// Data-parallel training without MPI (the MPI runs themselves: tests/mpi_train_check.cpp, label "mpi"):
// batch-keyed random draws (core/rng.hpp) give every window the same numbers however the batch is split;
// the global normalizer hook (core/data_parallel.hpp); the launcher detection and the message of a tool
// built without MPI (train/mpi_launch.hpp); and the whole training loop with 2 and 3 "processes" as
// threads of this test (a Communicator over shared memory) against one process: the same weights within
// 1e-4 relative (the reference is our own one-process trainer: the claim is that sharding changes only
// rounding), the uneven split of a batch of 8 over 3, and the errors naming a rank.
#include <doctest/doctest.h>

#include <condition_variable>
#include <functional>
#include <cstring>
#include <mutex>
#include <sparsepose/core/data_parallel.hpp>
#include <sparsepose/core/ops/dropout.hpp>
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/train/collective_watchdog.hpp>
#include <sparsepose/train/communicator.hpp>
#include <sparsepose/train/mpi_launch.hpp>
#include <sparsepose/train/train.hpp>
#include <thread>

#include "test_util.hpp"
#include "train_test_util.hpp"
#include "weight_difference.hpp"

namespace test_train_parallel {
using namespace sparsepose;
using namespace sparsepose::train;
using namespace train_test;

namespace {

// N "processes" as threads: every collective is a rendezvous of all N (a generation-counted barrier);
// sums run in rank order, in the element type (as an all-reduce of floats does).
class ThreadGroup {
public:
    explicit ThreadGroup(int n) : n_(n), slots_(static_cast<size_t>(n)) {}
    int size() const { return n_; }
    std::vector<std::string> exchange(int rank, std::string bytes) {
        std::unique_lock<std::mutex> l(m_);
        slots_[static_cast<size_t>(rank)] = std::move(bytes);
        const uint64_t gen = gen_;
        if (++arrived_ == n_) {
            result_ = slots_;
            arrived_ = 0;
            ++gen_;
            cv_.notify_all();
        } else {
            cv_.wait(l, [&] { return gen_ != gen; });
        }
        return result_;
    }

private:
    int n_;
    std::mutex m_;
    std::condition_variable cv_;
    int arrived_ = 0;
    uint64_t gen_ = 0;
    std::vector<std::string> slots_, result_;
};

class ThreadCommunicator final : public Communicator {
public:
    ThreadCommunicator(ThreadGroup& g, int rank) : g_(g), rank_(rank) {}
    int rank() const override { return rank_; }
    int size() const override { return g_.size(); }
    void sum(float* x, int64_t n) override { reduce(x, n); }
    void sum(double* x, int64_t n) override { reduce(x, n); }
    std::vector<uint64_t> all_gather(uint64_t v) override {
        std::vector<uint64_t> out;
        for (const std::string& s : g_.exchange(rank_, std::string(reinterpret_cast<const char*>(&v), sizeof v))) {
            uint64_t x;
            std::memcpy(&x, s.data(), sizeof x);
            out.push_back(x);
        }
        return out;
    }
    std::string name() const override { return "threads"; }

private:
    template <class T>
    void reduce(T* x, int64_t n) {
        const auto all = g_.exchange(rank_, std::string(reinterpret_cast<const char*>(x), static_cast<size_t>(n) * sizeof(T)));
        for (int64_t i = 0; i < n; ++i) {
            T acc = 0;
            for (const std::string& s : all) {
                T v;
                std::memcpy(&v, s.data() + i * static_cast<int64_t>(sizeof(T)), sizeof(T));
                acc += v;
            }
            x[i] = acc;
        }
    }
    ThreadGroup& g_;
    int rank_;
};

using sparsepose_test::weight_difference;

// Runs `o` as `n` thread-processes (out_dir shared; rank 0 writes). Returns each rank's error ("" = none).
std::vector<std::string> run_threads(int n, const TrainOptions& o, const std::function<void(TrainOptions&, int)>& edit = {}) {
    ThreadGroup group(n);
    std::vector<std::string> errors(static_cast<size_t>(n));
    std::vector<std::thread> threads;
    std::vector<std::ostringstream> logs(static_cast<size_t>(n));
    for (int r = 0; r < n; ++r)
        threads.emplace_back([&, r] {
            ThreadCommunicator comm(group, r);
            TrainOptions mine = o;
            mine.comm = &comm;
            mine.out = &logs[static_cast<size_t>(r)];
            if (edit) edit(mine, r);
            try {
                run(mine);
            } catch (const std::exception& e) {
                errors[static_cast<size_t>(r)] = e.what();
            }
        });
    for (auto& t : threads) t.join();
    return errors;
}

}  // namespace

TEST_CASE("rng: batch-keyed draws do not depend on how the batch is split") {
    // 4 windows of 6 numbers in one process, or 2 + 2 in two: the same numbers per window.
    Rng whole, a, b;
    whole.set_batch_key({77, 0, 4});
    a.set_batch_key({77, 0, 2});
    b.set_batch_key({77, 2, 2});
    for (int call = 0; call < 3; ++call) {  // successive draws (layers) differ, and still agree
        std::vector<double> w(24), s(24);
        whole.draw_each(24, [&](int64_t i, Rng& g) { w[static_cast<size_t>(i)] = g.uniform(); });
        a.draw_each(12, [&](int64_t i, Rng& g) { s[static_cast<size_t>(i)] = g.uniform(); });
        b.draw_each(12, [&](int64_t i, Rng& g) { s[static_cast<size_t>(12 + i)] = g.uniform(); });
        CHECK(w == s);
        CHECK(w[0] != w[6]);  // windows draw different numbers
    }
    // Not batch-major (n not a multiple of the windows): an error, not a silent mix-up.
    CHECK(sparsepose_test::has(sparsepose_test::error_of([&] { whole.draw_each(10, [](int64_t, Rng&) {}); }),
                               "does not split into 4 windows"));
    // Unkeyed: the generator's own stream, as before (the draws of a plain loop).
    Rng plain(5), ref(5);
    std::vector<double> p(5);
    plain.draw_each(5, [&](int64_t i, Rng& g) { p[static_cast<size_t>(i)] = g.uniform(); });
    for (double x : p) CHECK(x == ref.uniform());
    whole.clear_batch_key();
    CHECK_FALSE(whole.batch_keyed());
}

TEST_CASE("rng: draw_ranges_parallel draws what draw_each draws, at any thread count") {
    // Expected numbers: draw_each on a second generator with the same key, serially. The draw is large
    // enough (8 windows x 8192) for the windows to be spread over threads when there are 2.
    const int before = num_threads();
    const int64_t windows = 8, per = 8192, n = windows * per;
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        Rng serial, parallel;
        serial.set_batch_key({31, 3, windows});
        parallel.set_batch_key({31, 3, windows});
        for (int call = 0; call < 2; ++call) {  // successive calls stay in step
            std::vector<double> s(static_cast<size_t>(n)), p(static_cast<size_t>(n), -1.0);
            serial.draw_each(n, [&](int64_t i, Rng& g) { s[static_cast<size_t>(i)] = g.uniform(); });
            parallel.draw_ranges_parallel(n, [&](int64_t b, int64_t e, Rng& g) {
                for (int64_t i = b; i < e; ++i) p[static_cast<size_t>(i)] = g.uniform();
            });
            CHECK(s == p);
        }
        CHECK(sparsepose_test::has(
            sparsepose_test::error_of([&] { parallel.draw_ranges_parallel(n + 1, [](int64_t, int64_t, Rng&) {}); }),
            "does not split into 8 windows"));
        // Unkeyed: the generator's own serial stream.
        Rng plain(5), ref(5);
        std::vector<double> p(static_cast<size_t>(n));
        plain.draw_ranges_parallel(n, [&](int64_t b, int64_t e, Rng& g) {
            for (int64_t i = b; i < e; ++i) p[static_cast<size_t>(i)] = g.uniform();
        });
        bool same = true;
        for (double x : p) same = same && x == ref.uniform();
        CHECK(same);
    }
    set_num_threads(before);
}

TEST_CASE("rng: dropout masks of a split batch equal the whole batch's") {
    Tensor<float> x = Tensor<float>::full(Shape{4, 3, 5}, 1.0f), half = Tensor<float>::full(Shape{2, 3, 5}, 1.0f);
    Rng whole, a, b;
    whole.set_batch_key({9, 0, 4});
    a.set_batch_key({9, 0, 2});
    b.set_batch_key({9, 2, 2});
    const Tensor<float> w = dropout(Var<float>::constant(x), 0.5, true, whole).value();
    const Tensor<float> s0 = dropout(Var<float>::constant(half), 0.5, true, a).value();
    const Tensor<float> s1 = dropout(Var<float>::constant(half), 0.5, true, b).value();
    for (int64_t i = 0; i < 30; ++i) {
        CHECK(w[i] == s0[i]);
        CHECK(w[30 + i] == s1[i]);
    }
}

TEST_CASE("data parallel: the normalizer hook and the launcher detection") {
    struct Twice final : CountReducer {
        double sum_count(double local) override { return 2 * local; }
    } twice;
    CHECK(global_count(3.0) == 3.0);
    {
        CountReducerGuard g(&twice);
        CHECK(global_count(3.0) == 6.0);
    }
    CHECK(global_count(3.0) == 3.0);

    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_SIZE", "PMI_RANK"}) unsetenv(v);
    CHECK_FALSE(detect_mpi_launch().launched);
    setenv("OMPI_COMM_WORLD_SIZE", "4", 1);
    setenv("OMPI_COMM_WORLD_RANK", "3", 1);
    const MpiLaunch l = detect_mpi_launch();
    unsetenv("OMPI_COMM_WORLD_SIZE");
    unsetenv("OMPI_COMM_WORLD_RANK");
    CHECK(l.launched);
    CHECK(l.size == 4);
    CHECK(l.rank == 3);
    const std::string msg = mpi_not_built_message(l);
    CHECK(sparsepose_test::has(msg, "built without MPI"));
    CHECK(sparsepose_test::has(msg, "-DSPARSEPOSE_USE_MPI=ON"));
    CHECK(sparsepose_test::has(msg, "4 process(es), this is rank 3"));
}

TEST_CASE("data parallel: shares of a batch, and processes that compute different loss terms") {
    // The uneven split: [count r / N, count (r + 1) / N); a batch smaller than N is computed whole.
    CHECK(sparsepose::train::detail::shard_of(8, 0, 3) == std::pair<int64_t, int64_t>{0, 2});
    CHECK(sparsepose::train::detail::shard_of(8, 1, 3) == std::pair<int64_t, int64_t>{2, 5});
    CHECK(sparsepose::train::detail::shard_of(8, 2, 3) == std::pair<int64_t, int64_t>{5, 8});
    CHECK(sparsepose::train::detail::shard_of(2, 1, 3) == std::pair<int64_t, int64_t>{0, 2});
    CHECK(sparsepose::train::detail::shard_of(5, 0, 1) == std::pair<int64_t, int64_t>{0, 5});
    // Rank 0 normalizes two terms, rank 1 one: both stop with the error (neither waits forever).
    ThreadGroup group(2);
    std::string errors[2];
    std::thread t1([&] {
        ThreadCommunicator comm(group, 1);
        sparsepose::train::detail::ShardReducer r(comm, "test step");
        try {
            CHECK(r.sum_count(3.0) == 5.0);  // 2 + 3: the normalizers of both processes
            r.finish();
        } catch (const std::exception& e) {
            errors[1] = e.what();
        }
    });
    {
        ThreadCommunicator comm(group, 0);
        sparsepose::train::detail::ShardReducer r(comm, "test step");
        try {
            CHECK(r.sum_count(2.0) == 5.0);
            r.sum_count(1.0);
            r.finish();
        } catch (const std::exception& e) {
            errors[0] = e.what();
        }
    }
    t1.join();
    CHECK(sparsepose_test::has(errors[0], "test step: the processes computed different loss terms (rank 0 is at loss normalizer #2)"));
    CHECK(sparsepose_test::has(errors[1], "(rank 1 is at the end of its forward pass)"));
}

TEST_CASE("data parallel: 2 and 3 processes (threads) train the weights of one process") {
    const std::string dir = tmp_dir("parallel");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg", [](nlohmann::json& j) { j["train"]["prior"]["epochs"] = 3; });
    std::ostringstream log;
    TrainOptions o = options(Stage::prior, cfg, data, dir + "/one", log);
    o.threads = 1;
    const TrainResult one = run(o);
    REQUIRE(one.loop.finished);
    for (const int n : {2, 3}) {  // 3: the global batch 8 split 2 + 3 + 3; the last batch of 3: 1 + 1 + 1
        CAPTURE(n);
        o.out_dir = dir + "/n" + std::to_string(n);
        const auto errors = run_threads(n, o);
        for (const auto& e : errors) CHECK(e == "");
        const auto d = weight_difference(o.out_dir + "/model.safetensors", dir + "/one/model.safetensors");
        MESSAGE("prior, ", n, " thread-processes vs 1 after ", one.loop.steps, " steps: relative difference ", d.global,
                " (L2), ", d.tensor, " (worst tensor)");
        CHECK(d.global <= 1e-4);
        CHECK(d.tensor <= 1e-4);
        CHECK(d.global > 0);  // the shards' sums round differently: exactly 0 would mean no sharding happened
        CHECK(read_log(o.out_dir + "/log.jsonl").size() == read_log(dir + "/one/log.jsonl").size());
    }
    // Reruns with the same number of processes are bit-identical.
    o.out_dir = dir + "/n2b";
    run_threads(2, o);
    CHECK(read_bytes(dir + "/n2b/model.safetensors") == read_bytes(dir + "/n2/model.safetensors"));

    // A rank with another config: every rank fails at start, naming rank 1; nothing was written.
    const std::string other = tiny_config(dir, "other", [](nlohmann::json& j) { j["seed"] = 7; });
    o.out_dir = dir + "/mismatch";
    const auto errors = run_threads(2, o, [&](TrainOptions& t, int r) {
        if (r == 1) t.config_path = other;
    });
    CHECK(sparsepose_test::has(errors[0], "rank 1 of 2 differs from rank 0 in the config"));
    CHECK(!fs::exists(dir + "/mismatch/log.jsonl"));
    // A rank whose weights diverge: the checksum names it and the step.
    o.out_dir = dir + "/diverge";
    o.checksum_every = 2;
    o.fault.rank = 1;
    o.fault.step = 1;
    o.fault.perturb = true;
    const auto div = run_threads(2, o);
    CHECK(sparsepose_test::has(div[0], "the parameters of rank 1 differ from rank 0's after step 2"));
}

}  // namespace test_train_parallel

namespace test_train_parallel {
using namespace sparsepose;
using namespace sparsepose::train;

// The watchdog behind --collective-timeout (train/collective_watchdog.hpp). Its expiry handler records the
// message here instead of ending the process. The bounds are long against the waits they must not catch
// (a 10 ms wait under a 30 s bound) and the waits that must be caught are polled for up to 30 s, so a
// slow machine changes nothing.
TEST_CASE("collective watchdog: a wait longer than the bound fires once with rank, collective and step") {
    std::mutex m;
    std::vector<std::string> fired;
    CollectiveWatchdog dog(1, 4, [&](const std::string& msg) {
        std::lock_guard<std::mutex> l(m);
        fired.push_back(msg);
    });
    auto count = [&]() {
        std::lock_guard<std::mutex> l(m);
        return fired.size();
    };
    {  // no bound set: nothing is watched, however long
        auto w = dog.watch("MPI_Allreduce");
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    dog.set_timeout(30);
    for (int i = 0; i < 5; ++i) {  // short waits under a long bound
        auto w = dog.watch("MPI_Allreduce");
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    CHECK(count() == 0);
    dog.set_timeout(0.2);
    dog.at_step(17);
    {
        auto w = dog.watch("MPI_Allgather");
        for (int i = 0; i < 3000 && count() == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
        std::this_thread::sleep_for(std::chrono::milliseconds(500));  // a second expiry would come now
    }
    REQUIRE(count() == 1);
    CHECK(fired[0].find("rank 1 of 4 waited") != std::string::npos);
    CHECK(fired[0].find("in MPI_Allgather after step 17") != std::string::npos);
    CHECK(fired[0].find("the collective timeout is 0.2 s") != std::string::npos);
    CHECK(fired[0].find("--resume") != std::string::npos);
    CHECK_THROWS_WITH_AS(dog.set_timeout(-1), doctest::Contains("collective timeout: -1 s"), Error);
    CHECK_THROWS_WITH_AS(dog.set_timeout(std::nan("")), doctest::Contains("is not a number of seconds"), Error);
}

}  // namespace test_train_parallel
