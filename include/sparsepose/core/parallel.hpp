#pragma once
// Thread control. One setting drives both our own OpenMP regions and Eigen's GEMM threads.
//
//  - sparsepose::set_num_threads(n) sets it from code: omp_set_num_threads(n) and Eigen::setNbThreads(n).
//  - The environment variable SPARSEPOSE_NUM_THREADS (or else OMP_NUM_THREADS, whose first entry counts when
//    it is a list such as "2,1") sets the initial value, applied on the first num_threads() call (every
//    gemm makes one); the default is the number of cores. A value that is not a positive integer raises
//    sparsepose::Error naming the variable.
//  - Without OpenMP (SPARSEPOSE_USE_OPENMP=OFF) everything runs on one thread with the same results.
//  - Rule: one parallel region per layer or per batch, never one per tiny op (docs/design.md, Threads); open it
//    with `num_threads(sparsepose::num_threads())` so the setting holds on any calling thread.
//  - sparsepose::gemm splits its work itself (gemm.hpp) and never lets Eigen thread; Eigen::nbThreads() still
//    follows the setting for Eigen products written directly.
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <string>

#include "error.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif
#include <Eigen/Core>

namespace sparsepose {

namespace detail {
// The setting; 0 = not yet initialised. Atomic so that a first num_threads() racing from two threads is safe.
inline std::atomic<int>& thread_setting() {
    static std::atomic<int> n{0};
    return n;
}
inline int hardware_threads() {
#ifdef _OPENMP
    return omp_get_num_procs();
#else
    return 1;
#endif
}
// Parses a thread count from environment variable `name` (value `v`); for OMP_NUM_THREADS only the first
// entry of a comma-separated list counts. Throws sparsepose::Error naming the variable on anything else
// than a positive integer.
inline int parse_thread_count(const char* name, const char* v) {
    std::string text(v);
    if (std::string(name) == "OMP_NUM_THREADS") text = text.substr(0, text.find(','));
    const size_t b = text.find_first_not_of(" \t"), e = text.find_last_not_of(" \t");
    text = b == std::string::npos ? std::string() : text.substr(b, e - b + 1);
    errno = 0;
    char* end = nullptr;
    const long n = text.empty() ? 0 : std::strtol(text.c_str(), &end, 10);
    if (text.empty() || errno != 0 || end == nullptr || *end != '\0' || n < 1 || n > 4096)
        fail("environment variable ", name, "='", v, "' is not a thread count (a positive integer up to 4096)");
    return int(n);
}
inline int threads_from_environment() {
    for (const char* name : {"SPARSEPOSE_NUM_THREADS", "OMP_NUM_THREADS"}) {
        const char* v = std::getenv(name);
        if (v != nullptr && *v != '\0') return parse_thread_count(name, v);
    }
    return hardware_threads();
}
}  // namespace detail

inline void set_num_threads(int n) {
    if (n < 1) n = 1;
#ifndef _OPENMP
    n = 1;
#endif
    detail::thread_setting().store(n, std::memory_order_relaxed);
#ifdef _OPENMP
    omp_set_num_threads(n);
#endif
    Eigen::setNbThreads(n);
}

// The current setting (initialised from the environment on first use).
inline int num_threads() {
    int n = detail::thread_setting().load(std::memory_order_relaxed);
    if (n == 0) {
        set_num_threads(detail::threads_from_environment());
        n = detail::thread_setting().load(std::memory_order_relaxed);
    }
    return n;
}

inline bool openmp_enabled() {
#ifdef _OPENMP
    return true;
#else
    return false;
#endif
}

namespace detail {
// True on a thread while it runs a chunk of a WorkerPool job (core/thread_pool.hpp).
inline bool& in_pool_task() {
    static thread_local bool inside = false;
    return inside;
}
}  // namespace detail

// True when called from inside an OpenMP parallel region or a WorkerPool chunk (then nested work must
// stay serial).
inline bool in_parallel_region() {
    if (detail::in_pool_task()) return true;
#ifdef _OPENMP
    return omp_in_parallel() != 0;
#else
    return false;
#endif
}

}  // namespace sparsepose
