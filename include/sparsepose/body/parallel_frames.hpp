#pragma once
// for_each_frame(n, min_parallel, f): calls f(i) for i in [0, n), over the library's threads when n is at
// least `min_parallel` and we are not already inside a parallel region (one region per op, never
// nested). f may throw sparsepose::Error: the exception of the lowest failing index is rethrown after
// the loop (exceptions must not escape an OpenMP region), so errors are deterministic at any thread count.
#include <cstdint>
#include <exception>

#include "../core/parallel.hpp"

namespace sparsepose::body::detail {

template <class F>
void for_each_frame(int64_t n, int64_t min_parallel, F&& f) {
#ifdef _OPENMP
    if (n >= min_parallel && num_threads() > 1 && !in_parallel_region()) {
        std::exception_ptr error;
        int64_t error_index = n;
#pragma omp parallel for schedule(static) num_threads(num_threads())
        for (int64_t i = 0; i < n; ++i) {
            try {
                f(i);
            } catch (...) {
#pragma omp critical(sparsepose_for_each_frame)
                {
                    if (i < error_index) {
                        error_index = i;
                        error = std::current_exception();
                    }
                }
            }
        }
        if (error) std::rethrow_exception(error);
        return;
    }
#else
    (void)min_parallel;
#endif
    for (int64_t i = 0; i < n; ++i) f(i);
}

}  // namespace sparsepose::body::detail
