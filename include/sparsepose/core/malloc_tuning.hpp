#pragma once
// Process-wide allocator settings for training (the `sparsepose` tool calls this once at the start of
// main(); a program that trains with the library should do the same). Inference does not need it: the
// tracker allocates nothing per frame.
//
// Why: every op allocates its output Tensor (zero-filled, core/tensor.hpp). With glibc's defaults,
// blocks above the (dynamic) mmap threshold come from mmap and go back to the kernel on free, and the
// heap top is trimmed, so the next step's same-sized buffers page-fault again: on a small-model training
// step of configs/small.json that was ~75 % of the CPU time (page faults + memset of fresh pages).
// Keeping freed memory in the heap makes the buffers of one step the (cache-warm) buffers of the next:
// measured 6.1 -> 1.6 CPU seconds for 12 prior steps (`sparsepose train`, 1 thread). A paper-size
// prior step touches ~4 GB of activations and gradients, so a finite trim threshold still re-faults them
// every step (2 s of system time per step with a 1 GB threshold).
//   M_MMAP_THRESHOLD 32 MB (glibc's maximum for mallopt): only larger blocks are mmapped
//   M_TRIM_THRESHOLD -1: the heap top is never returned to the kernel (mallopt(3): -1 disables trimming);
//                    the process keeps its peak heap until it exits
//   M_TOP_PAD 64 MB: the heap grows in large steps
// Other C libraries: a no-op. The numbers do not change results, only speed.
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace sparsepose {

inline void tune_malloc_for_training() {
#if defined(__GLIBC__) && defined(M_MMAP_THRESHOLD)
    mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
    mallopt(M_TRIM_THRESHOLD, -1);
    mallopt(M_TOP_PAD, 64 * 1024 * 1024);
#endif
}

}  // namespace sparsepose
