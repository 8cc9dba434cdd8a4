#pragma once
// Run-time choice of the kernel path: which instruction set the fast kernels (packed_gemm.hpp) use.
//
// One build runs everywhere: the AVX-512 and AVX2 microkernels are compiled with function-level target
// attributes (__attribute__((target(...)))), never with a global -march, and are only called after cpuid
// (GCC / clang's __builtin_cpu_supports) said the CPU has the instructions. So a library built on an
// AVX-512 machine still runs on an AVX2-only one (and on any other ISA through the portable path).
//
//   KernelPath::avx512    AVX-512F + BW + VL + FMA (16 floats per register, 32 registers)
//   KernelPath::avx2      AVX2 + FMA (8 floats per register, 16 registers)
//   KernelPath::portable  Eigen's GEMM on the unpacked weights (whatever ISA the translation unit targets)
//
// The default is the best path the CPU has. SPARSEPOSE_KERNEL=avx512|avx2|portable (read on first use)
// or set_kernel_path() force one, so the tests can run every path on one machine. Asking for a path
// the CPU lacks raises sparsepose::Error naming the missing instruction set; an unknown value names the
// variable and the accepted values.
#include <atomic>
#include <cstdlib>
#include <string>

#include "../error.hpp"

#if (defined(__GNUC__) || defined(__clang__)) && (defined(__x86_64__) || defined(__i386__))
#define SPARSEPOSE_X86_KERNELS 1
#include <cpuid.h>
#include <immintrin.h>
#else
#define SPARSEPOSE_X86_KERNELS 0
#endif

namespace sparsepose::kernels {

enum class KernelPath { portable = 0, avx2 = 1, avx512 = 2 };

inline const char* kernel_path_name(KernelPath p) {
    switch (p) {
        case KernelPath::avx512: return "avx512";
        case KernelPath::avx2: return "avx2";
        case KernelPath::portable: return "portable";
    }
    return "?";
}

// What the CPU we run on supports (cpuid, asked once).
struct CpuFeatures {
    bool avx2_fma = false;     // AVX2 and FMA3
    bool avx512 = false;       // AVX-512 F, BW, VL (and FMA)
    bool avx512_bf16 = false;  // AVX512_BF16 (vdpbf16ps)
};

inline const CpuFeatures& cpu_features() {
    static const CpuFeatures f = [] {
        CpuFeatures c;
#if SPARSEPOSE_X86_KERNELS
        __builtin_cpu_init();
        c.avx2_fma = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
        c.avx512 = c.avx2_fma && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                   __builtin_cpu_supports("avx512vl");
        // AVX512_BF16: CPUID leaf 7 subleaf 1, EAX bit 5 (asked directly: not every compiler's
        // __builtin_cpu_supports knows the name). It uses the zmm state, which the avx512 check above
        // already found enabled by the OS.
        unsigned a = 0, b = 0, cx = 0, d = 0;
        c.avx512_bf16 = c.avx512 && __get_cpuid_count(7, 1, &a, &b, &cx, &d) && (a & (1u << 5)) != 0;
#endif
        return c;
    }();
    return f;
}

inline bool cpu_supports(KernelPath p) {
    const CpuFeatures& f = cpu_features();
    switch (p) {
        case KernelPath::avx512: return SPARSEPOSE_X86_KERNELS && f.avx512;
        case KernelPath::avx2: return SPARSEPOSE_X86_KERNELS && f.avx2_fma;
        case KernelPath::portable: return true;
    }
    return false;
}

inline KernelPath best_kernel_path() {
    if (cpu_supports(KernelPath::avx512)) return KernelPath::avx512;
    if (cpu_supports(KernelPath::avx2)) return KernelPath::avx2;
    return KernelPath::portable;
}

// The instruction sets a path needs, for error messages.
inline const char* kernel_path_requirement(KernelPath p) {
    switch (p) {
        case KernelPath::avx512: return "AVX-512F, AVX-512BW, AVX-512VL and FMA";
        case KernelPath::avx2: return "AVX2 and FMA";
        case KernelPath::portable: return "nothing";
    }
    return "?";
}

// Parses "avx512" / "avx2" / "portable" (what = where the text came from, for the error).
inline KernelPath parse_kernel_path(const std::string& text, const std::string& what) {
    if (text == "avx512") return KernelPath::avx512;
    if (text == "avx2") return KernelPath::avx2;
    if (text == "portable") return KernelPath::portable;
    fail(what, "='", text, "' is not a kernel path (use avx512, avx2 or portable)");
}

inline void require_kernel_path(KernelPath p, const std::string& what) {
    if (!cpu_supports(p))
        fail(what, ": kernel path '", kernel_path_name(p), "' needs ", kernel_path_requirement(p),
             ", which this CPU does not have", SPARSEPOSE_X86_KERNELS ? "" : " (not an x86 build)",
             "; the best path here is '", kernel_path_name(best_kernel_path()), "'");
}

// bf16 weight products (Precision::bf16, bf16.hpp) run on the AVX-512 path with AVX512_BF16.
inline bool cpu_supports_bf16() { return SPARSEPOSE_X86_KERNELS && cpu_features().avx512_bf16; }

// Throws unless bf16 products can run here: the CPU needs AVX512_BF16 (vdpbf16ps), and the kernel path in use
// (`path`) must be avx512. `what` names the flag / option that asked for bf16.
inline void require_bf16(KernelPath path, const std::string& what) {
    if (!cpu_supports_bf16())
        fail(what, ": precision 'bf16' needs the AVX512_BF16 instructions (vdpbf16ps), which this CPU does not have",
             SPARSEPOSE_X86_KERNELS ? "" : " (not an x86 build)", "; use fp32");
    if (path != KernelPath::avx512)
        fail(what, ": precision 'bf16' runs on the avx512 kernel path, but the path in use is '", kernel_path_name(path),
             "' (SPARSEPOSE_KERNEL / set_kernel_path); use fp32 there");
}

namespace detail {
inline std::atomic<int>& kernel_path_setting() {
    static std::atomic<int> p{-1};  // -1: not yet initialised
    return p;
}
inline KernelPath kernel_path_from_environment() {
    const char* v = std::getenv("SPARSEPOSE_KERNEL");
    if (v == nullptr || *v == '\0') return best_kernel_path();
    const KernelPath p = parse_kernel_path(v, "environment variable SPARSEPOSE_KERNEL");
    require_kernel_path(p, "environment variable SPARSEPOSE_KERNEL");
    return p;
}
}  // namespace detail

// Forces a path for every later kernel call (throws when the CPU lacks it).
inline void set_kernel_path(KernelPath p) {
    require_kernel_path(p, "set_kernel_path");
    detail::kernel_path_setting().store(int(p), std::memory_order_relaxed);
}

// The path in use (from SPARSEPOSE_KERNEL on first use, else the best the CPU has).
inline KernelPath kernel_path() {
    int p = detail::kernel_path_setting().load(std::memory_order_relaxed);
    if (p < 0) {
        p = int(detail::kernel_path_from_environment());
        detail::kernel_path_setting().store(p, std::memory_order_relaxed);
    }
    return KernelPath(p);
}

}  // namespace sparsepose::kernels
