#pragma once
// Integers read from JSON files we did not write, checked. nlohmann::json's get<int64_t>() / get<int>() of a
// number that is stored as a float (1e300, or an integer too long for 64 bits, which the parser keeps as a
// double) converts it unchecked: undefined behaviour, found by fuzzing the checkpoint manifest. These read
// only JSON integers, within [lo, hi], and name the file and field otherwise.
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "../core/error.hpp"

namespace sparsepose::io {

// v must be a JSON integer in [lo, hi]; `what` names the file and field ("FILE: 'threads'").
inline int64_t json_integer(const nlohmann::json& v, const std::string& what,
                            int64_t lo = std::numeric_limits<int64_t>::min(),
                            int64_t hi = std::numeric_limits<int64_t>::max()) {
    int64_t x = 0;
    if (v.is_number_unsigned()) {
        const uint64_t u = v.get<uint64_t>();
        if (u > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
            fail(what, " is ", u, ", beyond the largest allowed value ", hi);
        x = static_cast<int64_t>(u);
    } else if (v.is_number_integer()) {
        x = v.get<int64_t>();
    } else {
        std::string s = v.dump();
        if (s.size() > 40) s = s.substr(0, 37) + "...";
        fail(what, " must be an integer, got ", s);
    }
    if (x < lo || x > hi) fail(what, " is ", x, ", outside ", lo, " .. ", hi);
    return x;
}

// v must be a non-negative JSON integer (any 64-bit unsigned value).
inline uint64_t json_unsigned(const nlohmann::json& v, const std::string& what) {
    if (v.is_number_unsigned()) return v.get<uint64_t>();
    if (v.is_number_integer() && v.get<int64_t>() >= 0) return static_cast<uint64_t>(v.get<int64_t>());
    std::string s = v.dump();
    if (s.size() > 40) s = s.substr(0, 37) + "...";
    fail(what, " must be a non-negative integer, got ", s);
}

}  // namespace sparsepose::io
