#pragma once
// all_finite(x, n): whether n floats / doubles are all finite (no inf, no NaN), by their exponent bits, so
// the loop is integer-only and vectorises (std::isfinite in a loop does not always). first_non_finite gives
// the index of the first offender (or n) for error messages.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace sparsepose {

template <class T>
bool all_finite(const T* x, int64_t n) {
    static_assert(std::is_same<T, float>::value || std::is_same<T, double>::value, "all_finite: float or double");
    using Bits = typename std::conditional<std::is_same<T, float>::value, uint32_t, uint64_t>::type;
    constexpr Bits exp_mask = std::is_same<T, float>::value ? Bits(0x7f800000u) : Bits(0x7ff0000000000000ull);
    Bits bad = 0;
    for (int64_t i = 0; i < n; ++i) {
        Bits b;
        std::memcpy(&b, x + i, sizeof(T));
        bad |= static_cast<Bits>((b & exp_mask) == exp_mask);
    }
    return bad == 0;
}

template <class T>
int64_t first_non_finite(const T* x, int64_t n) {
    for (int64_t i = 0; i < n; ++i)
        if (!std::isfinite(x[i])) return i;
    return n;
}

}  // namespace sparsepose
