#pragma once
// CollectiveWatchdog: a bound on how long a process may wait inside one collective operation of
// data-parallel training (train/mpi_communicator.hpp), because Open MPI 4's collectives have none: a
// process that is alive but stuck (a frozen network file system, a stopped container, a debugger) would
// otherwise leave every other process waiting in MPI_Allreduce for ever.
//
//   CollectiveWatchdog dog(rank, ranks, on_expiry);
//   dog.set_timeout(600);               // seconds; 0 (the default): no bound
//   dog.at_step(12);                    // what the message names
//   { auto w = dog.watch("MPI_Allreduce");  ... the blocking call ... }   // begin .. end of one wait
//
// A thread of its own wakes a few times per timeout (at most every second) and, when the current wait is
// older than the timeout, calls on_expiry(message) once. The message names the process, the collective,
// the step and the time waited. The MPI communicator's handler prints it and ends the process at once
// (std::_Exit): Open MPI's launcher then ends the others, as for a process that dies, so the job ends
// with the message instead of hanging, and the last checkpoint (written atomically) is resumable.
// The watchdog is MPI-free, so its timing logic is tested without a launcher (tests/test_train_parallel.cpp).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "../core/error.hpp"

namespace sparsepose::train {

class CollectiveWatchdog {
public:
    using Clock = std::chrono::steady_clock;

    CollectiveWatchdog(int rank, int ranks, std::function<void(const std::string&)> on_expiry)
        : rank_(rank), ranks_(ranks), on_expiry_(std::move(on_expiry)) {}
    ~CollectiveWatchdog() { stop(); }
    CollectiveWatchdog(const CollectiveWatchdog&) = delete;
    CollectiveWatchdog& operator=(const CollectiveWatchdog&) = delete;

    // Bounds every later wait (seconds > 0) or lifts the bound (0). Starts the thread the first time.
    void set_timeout(double seconds) {
        if (!(seconds >= 0) || seconds > 1e9)
            fail("collective timeout: ", seconds, " s is not a number of seconds >= 0");
        std::lock_guard<std::mutex> lock(mutex_);
        timeout_ = seconds;
        if (seconds > 0 && !thread_.joinable()) thread_ = std::thread([this] { run(); });
        wake_.notify_all();
    }
    double timeout() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return timeout_;
    }
    void at_step(int64_t step) { step_.store(step, std::memory_order_relaxed); }

    // One wait: watched from construction to destruction.
    class Watch {
    public:
        Watch(CollectiveWatchdog& dog, const char* what) : dog_(dog) { dog_.begin(what); }
        ~Watch() { dog_.end(); }
        Watch(const Watch&) = delete;
        Watch& operator=(const Watch&) = delete;

    private:
        CollectiveWatchdog& dog_;
    };
    Watch watch(const char* what) { return Watch(*this, what); }

private:
    void begin(const char* what) {
        std::lock_guard<std::mutex> lock(mutex_);
        what_ = what;
        started_ = Clock::now();
        waiting_ = true;
    }
    void end() {
        std::lock_guard<std::mutex> lock(mutex_);
        waiting_ = false;
    }
    void stop() {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            stopping_ = true;
            wake_.notify_all();
        }
        if (thread_.joinable()) thread_.join();
    }
    void run() {
        std::unique_lock<std::mutex> lock(mutex_);
        bool fired = false;
        while (!stopping_) {
            const double poll = timeout_ > 0 ? std::min(1.0, timeout_ / 4) : 1.0;
            wake_.wait_for(lock, std::chrono::duration<double>(poll));
            if (stopping_ || fired || timeout_ <= 0 || !waiting_) continue;
            const double waited = std::chrono::duration<double>(Clock::now() - started_).count();
            if (waited < timeout_) continue;
            char buf[512];
            std::snprintf(buf, sizeof buf,
                          "rank %d of %d waited %.0f s in %s after step %lld (the collective timeout is %g s): another "
                          "process is stuck or the network is down; ending the job (the last checkpoint is complete: "
                          "continue with --resume; a longer bound: --collective-timeout SECONDS)",
                          rank_, ranks_, waited, what_, static_cast<long long>(step_.load(std::memory_order_relaxed)),
                          timeout_);
            fired = true;  // once per watchdog
            const std::string message = buf;
            lock.unlock();
            on_expiry_(message);
            lock.lock();
        }
    }

    const int rank_, ranks_;
    std::function<void(const std::string&)> on_expiry_;
    mutable std::mutex mutex_;
    std::condition_variable wake_;
    std::thread thread_;
    double timeout_ = 0;
    bool waiting_ = false, stopping_ = false;
    const char* what_ = "";
    Clock::time_point started_{};
    std::atomic<int64_t> step_{0};
};

}  // namespace sparsepose::train
