#pragma once
// Thread control. One setting drives both our own OpenMP regions and Eigen's GEMM threads.
//
//  - sparsepose::set_num_threads(n) sets it from code; the environment variable SPARSEPOSE_NUM_THREADS
//    (or else OMP_NUM_THREADS) sets the initial value; the default is the number of cores.
//  - Without OpenMP (SPARSEPOSE_USE_OPENMP=OFF) everything runs on one thread with the same results.
//  - Rule: one parallel region per layer or per batch, never one per tiny op (see engines.md 4.4).
#include <cstdlib>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif
#include <Eigen/Core>

namespace sparsepose {

namespace detail {
inline int& thread_setting() {
    static int n = 0;  // 0 = not yet initialised
    return n;
}
inline int hardware_threads() {
#ifdef _OPENMP
    return omp_get_num_procs();
#else
    return 1;
#endif
}
inline int threads_from_environment() {
    for (const char* name : {"SPARSEPOSE_NUM_THREADS", "OMP_NUM_THREADS"}) {
        if (const char* v = std::getenv(name)) {
            int n = std::atoi(v);
            if (n > 0) return n;
        }
    }
    return hardware_threads();
}
}  // namespace detail

inline void set_num_threads(int n) {
    if (n < 1) n = 1;
#ifndef _OPENMP
    n = 1;
#endif
    detail::thread_setting() = n;
#ifdef _OPENMP
    omp_set_num_threads(n);
#endif
    Eigen::setNbThreads(n);
}

inline int num_threads() {
    if (detail::thread_setting() == 0) set_num_threads(detail::threads_from_environment());
    return detail::thread_setting();
}

inline bool openmp_enabled() {
#ifdef _OPENMP
    return true;
#else
    return false;
#endif
}

// True when called from inside an OpenMP parallel region (then nested work must stay serial).
inline bool in_parallel_region() {
#ifdef _OPENMP
    return omp_in_parallel() != 0;
#else
    return false;
#endif
}

}  // namespace sparsepose
