#pragma once
// The paper's Tables 1 and 4 from evaluated runs: one row per method, each row the mean over its seeds
// (independently trained runs) with the spread, max - min over the seeds, beside it.
//
//   PaperTableRow {label, seeds}: seeds = the ModelResults of one method's runs (one per seed)
//   column value of a row = mean over the seeds whose value is available; spread = max - min of those
//     (0 with one seed; n/a when no seed has the value)
//   columns (the paper's Tables 1 and 4): MPJPE, Legs MPJPE, Global MPJPE (cm), MPJVE (cm/s), Motion
//     Distance, FID (both on the latents of the evaluation's motion encoder), then the network-free
//     FID_k and FID_g (kinetic and geometric features, docs/metrics.md), which the paper does not have.
// With two seeds, the spread is the whole disagreement of the two runs: a difference between two rows
// smaller than their spreads is not a result.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "evaluate.hpp"
#include "report.hpp"

namespace sparsepose::eval {

struct PaperTableRow {
    std::string key;    // the demo's row name ("ours", "avatarposer", ...)
    std::string label;  // the paper's row label ("Ours", "AvatarPoser", ...)
    std::vector<const ModelResult*> seeds;
};

// Mean and spread (max - min) over the seeds of one value.
struct SeedStatistic {
    std::optional<double> mean, spread;
    int count = 0;  // seeds with the value
};

inline SeedStatistic seed_statistic(const std::vector<std::optional<double>>& values) {
    SeedStatistic s;
    double sum = 0, lo = 0, hi = 0;
    for (const auto& v : values) {
        if (!v) continue;
        if (s.count == 0) lo = hi = *v;
        lo = std::min(lo, *v);
        hi = std::max(hi, *v);
        sum += *v;
        ++s.count;
    }
    if (s.count > 0) {
        s.mean = sum / s.count;
        s.spread = hi - lo;
    }
    return s;
}

// One column of the paper tables: its heading, JSON key and how to read it from a result.
struct PaperColumn {
    const char* head;
    const char* key;
    std::optional<double> (*get)(const ModelResult&, bool full_history);
};

inline const std::vector<PaperColumn>& paper_columns() {
    static const std::vector<PaperColumn> cols = {
        {"MPJPE", "mpjpe_cm", [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::mpjpe]; }},
        {"Legs", "legs_mpjpe_cm", [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::legs_mpjpe]; }},
        {"Global", "global_mpjpe_cm",
         [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::global_mpjpe]; }},
        {"MPJVE", "mpjve_cm_s", [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::mpjve]; }},
        {"MotionDist", "motion_distance",
         [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::motion_distance]; }},
        {"FID", "fid", [](const ModelResult& r, bool f) { return (f ? r.full_history : r.all)[Metric::fid]; }},
        // The feature FIDs are over every 60-frame window (each has a full history): the same in both views.
        {"FID_k", "fid_k", [](const ModelResult& r, bool) { return r.kinetic.fid; }},
        {"FID_g", "fid_g", [](const ModelResult& r, bool) { return r.geometric.fid; }},
    };
    return cols;
}

inline SeedStatistic row_statistic(const PaperTableRow& row, const PaperColumn& col, bool full_history) {
    std::vector<std::optional<double>> v;
    for (const ModelResult* r : row.seeds) v.push_back(col.get(*r, full_history));
    return seed_statistic(v);
}

// A table value: two decimals from 1 up, three significant digits below (Motion Distance is ~0.02).
inline std::string format_table_value(double v) {
    char buf[64];
    if (v == 0.0 || std::abs(v) >= 1.0)
        std::snprintf(buf, sizeof buf, "%.2f", v);
    else
        std::snprintf(buf, sizeof buf, "%.3g", v);
    return buf;
}

// "7.25 +-0.30": the mean and the seeds' spread (max - min); one seed: the value alone.
inline std::string format_seed_statistic(const SeedStatistic& s, int seeds) {
    if (!s.mean) return "n/a";
    std::string t = format_table_value(*s.mean);
    if (seeds > 1 && s.spread) t += " +-" + format_table_value(*s.spread);
    return t;
}

inline void print_paper_table(std::ostream& os, const std::string& title, const std::vector<PaperTableRow>& rows,
                              bool full_history) {
    const auto& cols = paper_columns();
    size_t seeds_max = 1;
    for (const auto& r : rows) seeds_max = std::max(seeds_max, r.seeds.size());
    // Cells first, then each column as wide as its widest cell (two spaces apart).
    std::vector<std::vector<std::string>> cells(rows.size(), std::vector<std::string>(cols.size() + 2));
    std::vector<size_t> width(cols.size() + 2);
    width[0] = 6;
    width[1] = 5;
    for (size_t c = 0; c < cols.size(); ++c) width[c + 2] = std::string(cols[c].head).size();
    for (size_t i = 0; i < rows.size(); ++i) {
        cells[i][0] = rows[i].label;
        cells[i][1] = std::to_string(rows[i].seeds.size());
        for (size_t c = 0; c < cols.size(); ++c)
            cells[i][c + 2] = format_seed_statistic(row_statistic(rows[i], cols[c], full_history),
                                                    static_cast<int>(rows[i].seeds.size()));
        for (size_t c = 0; c < cells[i].size(); ++c) width[c] = std::max(width[c], cells[i][c].size());
    }
    os << title << " (" << (full_history ? "frames with a full 60-frame history" : "every frame")
       << "; mean over seeds" << (seeds_max > 1 ? " +-(max - min)" : "") << "):\n";
    os << std::left << std::setw(static_cast<int>(width[0])) << "method" << std::right << "  "
       << std::setw(static_cast<int>(width[1])) << "seeds";
    for (size_t c = 0; c < cols.size(); ++c) os << "  " << std::setw(static_cast<int>(width[c + 2])) << cols[c].head;
    os << "\n";
    for (size_t i = 0; i < rows.size(); ++i) {
        os << std::left << std::setw(static_cast<int>(width[0])) << cells[i][0] << std::right;
        for (size_t c = 1; c < cells[i].size(); ++c) os << "  " << std::setw(static_cast<int>(width[c])) << cells[i][c];
        os << "\n";
    }
}

// {"rows": [{"row", "label", "seeds": [names], "every_frame": {key: {"mean", "spread", "values"}}, "full_history": ...}]}
inline nlohmann::json paper_table_json(const std::vector<PaperTableRow>& rows) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& r : rows) {
        nlohmann::json j = {{"row", r.key}, {"label", r.label}};
        j["seeds"] = nlohmann::json::array();
        for (const ModelResult* m : r.seeds) j["seeds"].push_back(m->name);
        for (const bool f : {false, true}) {
            nlohmann::json cols = nlohmann::json::object();
            for (const auto& c : paper_columns()) {
                const SeedStatistic s = row_statistic(r, c, f);
                nlohmann::json values = nlohmann::json::array();
                for (const ModelResult* m : r.seeds) {
                    const auto v = c.get(*m, f);
                    values.push_back(v ? nlohmann::json(*v) : nlohmann::json());
                }
                cols[c.key] = {{"mean", s.mean ? nlohmann::json(*s.mean) : nlohmann::json()},
                               {"spread", s.spread ? nlohmann::json(*s.spread) : nlohmann::json()},
                               {"values", values}};
            }
            j[f ? "full_history" : "every_frame"] = cols;
        }
        out.push_back(j);
    }
    return {{"rows", out}};
}

}  // namespace sparsepose::eval
