#pragma once
// The allocation-counting harness of the zero-allocation tests (tests/test_runtime_no_alloc.cpp,
// tests/test_runtime_tracker_no_alloc.cpp, one program of one unit). Include it FIRST, in one TU only: it
// replaces the global operator new / delete (every form) with counting versions, and defines
// EIGEN_RUNTIME_NO_MALLOC with eigen_assert redirected to a counter, so Eigen's own heap allocations (which
// then check is_malloc_allowed) fail the test instead of aborting it.
//   g_counting          set to true around the steady-state steps; every operator new meanwhile counts
//   g_news              the count
//   g_eigen_violations  failed Eigen assertions (an Eigen heap allocation while disallowed), the first in
//   g_eigen_first       "file:line expression"
#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_news{0};
std::atomic<long> g_eigen_violations{0};
const char* g_eigen_first = "";  // the first failed Eigen assertion (file:line expression)
void eigen_failed(const char* what) {
    if (g_eigen_violations.fetch_add(1) == 0) g_eigen_first = what;
}
void* counted_alloc(std::size_t n) {
    if (g_counting.load(std::memory_order_relaxed)) g_news.fetch_add(1, std::memory_order_relaxed);
    void* p = std::malloc(n == 0 ? 1 : n);
    if (!p) throw std::bad_alloc();
    return p;
}
void* counted_aligned_alloc(std::size_t n, std::size_t align) {
    if (g_counting.load(std::memory_order_relaxed)) g_news.fetch_add(1, std::memory_order_relaxed);
    if (align < sizeof(void*)) align = sizeof(void*);
    const std::size_t size = (n + align - 1) / align * align;
    void* p = std::aligned_alloc(align, size == 0 ? align : size);
    if (!p) throw std::bad_alloc();
    return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
    try {
        return counted_alloc(n);
    } catch (...) {
        return nullptr;
    }
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
    try {
        return counted_alloc(n);
    } catch (...) {
        return nullptr;
    }
}
void* operator new(std::size_t n, std::align_val_t a) { return counted_aligned_alloc(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_aligned_alloc(n, static_cast<std::size_t>(a)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

#define EIGEN_RUNTIME_NO_MALLOC
#define SPARSEPOSE_STR2(x) #x
#define SPARSEPOSE_STR(x) SPARSEPOSE_STR2(x)
#define eigen_assert(x)                                              \
    do {                                                             \
        if (!(x)) eigen_failed(__FILE__ ":" SPARSEPOSE_STR(__LINE__) " " #x); \
    } while (0)


#include <Eigen/Core>

namespace {
// A steady-state window: from construction to stop() (or the end of the scope), every operator new and
// every Eigen heap allocation is counted (g_news, g_eigen_violations), both counters starting at 0.
struct AllocationWindow {
    AllocationWindow() {
        g_news = 0;
        g_eigen_violations = 0;
        Eigen::internal::set_is_malloc_allowed(false);
        g_counting = true;
    }
    void stop() {
        if (!open) return;
        g_counting = false;
        Eigen::internal::set_is_malloc_allowed(true);
        open = false;
    }
    ~AllocationWindow() { stop(); }
    AllocationWindow(const AllocationWindow&) = delete;
    AllocationWindow& operator=(const AllocationWindow&) = delete;
    bool open = true;
};
}  // namespace
