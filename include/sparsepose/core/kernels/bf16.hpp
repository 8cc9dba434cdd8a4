#pragma once
// bfloat16 ("brain float"): the top 16 bits of an IEEE binary32 (1 sign bit, the same 8 exponent bits, 7
// fraction bits), so it covers float32's range with about 3 significant decimal digits (the spacing
// between 1 and 2 is 2^-7 = 0.0078). The packed GEMM (packed_gemm.hpp) can keep weights in it and compute
// with AVX512_BF16's vdpbf16ps: products of bf16 pairs added into float32 accumulators.
//
// Precision: how a model's weights are kept for inference (runtime/pipeline.hpp, --precision fp32|bf16).
//   fp32  float32 everywhere (the default; equal to the training path within float rounding)
//   bf16  weight products in bf16 with float32 accumulation (activations are rounded to bf16 as they enter
//         a product); needs the AVX512_BF16 instructions (kernels/cpu.hpp), checked when a model is loaded
#include <cstdint>
#include <cstring>
#include <string>

#include "../error.hpp"

namespace sparsepose::kernels {

enum class Precision { fp32 = 0, bf16 = 1 };

inline const char* precision_name(Precision p) { return p == Precision::bf16 ? "bf16" : "fp32"; }

// Parses "fp32" / "bf16"; `what` names where the text came from (a flag, a field) for the error.
inline Precision parse_precision(const std::string& text, const std::string& what) {
    if (text == "fp32") return Precision::fp32;
    if (text == "bf16") return Precision::bf16;
    fail(what, "='", text, "' is not a precision (use fp32 or bf16)");
}

// float32 -> bfloat16, rounded to nearest, ties to even (what vcvtneps2bf16 does). A NaN stays a (quiet)
// NaN; values beyond bf16's largest finite value round to infinity, as in float32.
inline uint16_t float_to_bf16(float x) {
    uint32_t u;
    std::memcpy(&u, &x, 4);
    if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((u >> 16) | 0x0040u);  // NaN
    u += 0x7fffu + ((u >> 16) & 1u);
    return static_cast<uint16_t>(u >> 16);
}

inline float bf16_to_float_bits(uint16_t h) {
    const uint32_t u = static_cast<uint32_t>(h) << 16;
    float x;
    std::memcpy(&x, &u, 4);
    return x;
}

// x rounded to the nearest bf16 value, as a float (what the bf16 reference products use).
inline float round_to_bf16(float x) { return bf16_to_float_bits(float_to_bf16(x)); }

// Two consecutive values as one 32-bit bf16 pair (low half = the first), the unit vdpbf16ps multiplies.
inline uint32_t bf16_pair(float first, float second) {
    return static_cast<uint32_t>(float_to_bf16(first)) | (static_cast<uint32_t>(float_to_bf16(second)) << 16);
}

}  // namespace sparsepose::kernels
