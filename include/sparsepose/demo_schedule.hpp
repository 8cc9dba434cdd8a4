#pragma once
// Runs a list of jobs with dependencies on up to `jobs` threads at once: the demo's training runs, where a
// seed's sparse encoder needs that seed's prior, but the rows and seeds are otherwise independent.
//
// List scheduling: a free thread takes, among the jobs whose dependencies have all finished, the one with
// the largest cost (the expected run time, in any unit), the first in list order on ties (the list is in
// dependency order, so some job is always ready). Long jobs thus start as early as their dependencies allow
// instead of last (in `--rows all` the With Finetuned Motion Prior runs take 10-20 x any other run).
// jobs = 1 runs the list in order on the calling thread. Each job's result does not depend on which thread ran it or on what ran beside it
// (the demo's runs share no state: each has its own tape, generator and files), so the demo's tables are
// the same bytes at any --jobs.
//
// Errors: the first job that throws stops new jobs from starting; the ones already running finish, then
// that first error is rethrown on the calling thread.
#include <algorithm>
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace sparsepose::demo {

struct ScheduledJob {
    std::string name;
    std::vector<size_t> needs;  // indices of earlier jobs that must finish first
    double cost = 1.0;          // expected run time, any unit (see above)
};

// run(i) runs job i; it is called from up to `jobs` threads at once, never twice for one i.
inline void run_scheduled(const std::vector<ScheduledJob>& list, int jobs, const std::function<void(size_t)>& run) {
    for (size_t i = 0; i < list.size(); ++i)
        for (size_t d : list[i].needs)
            if (d >= i) throw std::logic_error("run_scheduled: job " + list[i].name + " needs a later job");
    if (jobs <= 1 || list.size() <= 1) {
        for (size_t i = 0; i < list.size(); ++i) run(i);
        return;
    }
    enum class State { waiting, running, done };
    std::vector<State> state(list.size(), State::waiting);
    std::mutex m;
    std::condition_variable changed;
    std::exception_ptr first_error;
    size_t started = 0;
    auto ready = [&](size_t i) {
        if (state[i] != State::waiting) return false;
        for (size_t d : list[i].needs)
            if (state[d] != State::done) return false;
        return true;
    };
    auto worker = [&] {
        std::unique_lock<std::mutex> lock(m);
        for (;;) {
            size_t pick = list.size();
            changed.wait(lock, [&] {
                if (first_error || started == list.size()) return true;
                for (size_t i = 0; i < list.size(); ++i)
                    if (ready(i) && (pick == list.size() || list[i].cost > list[pick].cost)) pick = i;
                return pick != list.size();
            });
            if (pick == list.size()) return;  // an error, or every job taken
            state[pick] = State::running;
            ++started;
            lock.unlock();
            std::exception_ptr error;
            try {
                run(pick);
            } catch (...) {
                error = std::current_exception();
            }
            lock.lock();
            state[pick] = State::done;
            if (error && !first_error) first_error = error;
            changed.notify_all();
        }
    };
    std::vector<std::thread> threads;
    const size_t n = std::min<size_t>(static_cast<size_t>(jobs), list.size());
    for (size_t t = 1; t < n; ++t) threads.emplace_back(worker);
    worker();
    for (auto& t : threads) t.join();
    if (first_error) std::rethrow_exception(first_error);
}

}  // namespace sparsepose::demo
