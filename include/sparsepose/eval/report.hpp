#pragma once
// MetricsReport: the finalized metrics of one model over one set of frames, under the JSON keys of the
// eval command (units in the names; docs/metrics.md). A metric that is not available (no frame counted,
// no motion encoder, too few windows for the FID, no foot contact) is std::nullopt and null in JSON.
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"

namespace sparsepose::eval {

enum class Metric : int {
    mpjpe,           // mpjpe_cm: the paper's MPJPE, pelvis-relative, 22 joints
    legs_mpjpe,       // legs_mpjpe_cm: pelvis-relative, the legs joint set
    global_mpjpe,     // global_mpjpe_cm: head-aligned, 22 joints
    mpjve,           // mpjve_cm_s
    mpjre,           // mpjre_deg
    jitter,          // jitter: predicted jerk, 10^2 m/s^3
    hand_pe,          // hand_pe_cm: head-aligned, wrists 20, 21
    upper_pe,         // upper_pe_cm: head-aligned, upper-body set
    lower_pe,         // lower_pe_cm: head-aligned, lower-body set
    root_pe,          // root_pe_cm: head-aligned, pelvis
    motion_distance,  // motion_distance: 1 - cos, dimensionless
    fid,             // fid: squared latent units
    foot_sliding,     // foot_sliding_cm: cm per frame of contact
};
inline constexpr int kNumMetrics = 13;

inline const char* metric_key(Metric m) {
    static const char* const keys[kNumMetrics] = {
        "mpjpe_cm",    "legs_mpjpe_cm", "global_mpjpe_cm", "mpjve_cm_s",      "mpjre_deg", "jitter",         "hand_pe_cm",
        "upper_pe_cm", "lower_pe_cm",   "root_pe_cm",      "motion_distance", "fid",       "foot_sliding_cm"};
    int i = static_cast<int>(m);
    if (i < 0 || i >= kNumMetrics) fail("metric_key: unknown metric ", i);
    return keys[i];
}

inline Metric metric_from_key(const std::string& key) {
    for (int i = 0; i < kNumMetrics; ++i)
        if (key == metric_key(static_cast<Metric>(i))) return static_cast<Metric>(i);
    std::string known;
    for (int i = 0; i < kNumMetrics; ++i) known += std::string(i ? ", " : "") + metric_key(static_cast<Metric>(i));
    fail("metric_from_key: unknown metric key \"", key, "\" (known: ", known, ")");
}

// Shortest of %.15g / %.17g that reads back to the same double (finite values only).
inline std::string format_json_number(double v) {
    if (!std::isfinite(v)) fail("format_json_number: non-finite value ", v, " has no JSON form");
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.15g", v);
    if (std::strtod(buf, nullptr) != v) std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

struct MetricsReport {
    int64_t frames = 0;  // frames counted (the mask's true entries)
    std::array<std::optional<double>, kNumMetrics> values{};
    // Reference values of the ground truth itself (not part of the JSON keys): the jitter and the foot
    // sliding of the true motion, by the same definitions.
    std::optional<double> jitter_gt;
    std::optional<double> foot_sliding_gt_cm;

    std::optional<double>& operator[](Metric m) { return values[static_cast<size_t>(index(m))]; }
    const std::optional<double>& operator[](Metric m) const { return values[static_cast<size_t>(index(m))]; }
    const std::optional<double>& at(const std::string& key) const { return (*this)[metric_from_key(key)]; }

    // (key, value) in the fixed key order.
    std::vector<std::pair<std::string, std::optional<double>>> entries() const {
        std::vector<std::pair<std::string, std::optional<double>>> e;
        for (int i = 0; i < kNumMetrics; ++i) e.emplace_back(metric_key(static_cast<Metric>(i)), values[static_cast<size_t>(i)]);
        return e;
    }

    // {"mpjpe_cm": 7.25, ..., "fid": null, ...}: the "metrics" / "full_history" object of the eval JSON.
    std::string to_json() const {
        std::string s = "{";
        for (int i = 0; i < kNumMetrics; ++i) {
            if (i) s += ", ";
            s += "\"";
            s += metric_key(static_cast<Metric>(i));
            s += "\": ";
            const auto& v = values[static_cast<size_t>(i)];
            s += v ? format_json_number(*v) : "null";
        }
        return s + "}";
    }

private:
    static int index(Metric m) {
        int i = static_cast<int>(m);
        if (i < 0 || i >= kNumMetrics) fail("MetricsReport: unknown metric ", i);
        return i;
    }
};

// A table cell: "n/a", or the value with `decimals` decimals; values below 0.01 in magnitude (motion
// distance, FID) in scientific notation with `decimals` decimals, e.g. 5.12e-03.
inline std::string format_metric(const std::optional<double>& v, int decimals = 2) {
    if (!v) return "n/a";
    char buf[64];
    if (*v != 0.0 && std::abs(*v) < 0.01)
        std::snprintf(buf, sizeof buf, "%.*e", decimals, *v);
    else
        std::snprintf(buf, sizeof buf, "%.*f", decimals, *v);
    return buf;
}

}  // namespace sparsepose::eval
