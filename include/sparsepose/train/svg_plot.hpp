#pragma once
// Loss curves as a self-contained SVG file (no dependencies): RUN_DIR/curves.svg.
//
// Layout: one panel per loss term of the log (train/logger.hpp), "total" first, in a grid of up to three
// columns. In each panel: the training term against the optimizer step (solid; the steps are averaged
// in at most kMaxBins bins so a long run stays a small file) and the validation term at the step of each
// validation (dashed, with dots). The y axis is logarithmic when every value of the panel is > 0 and
// they span more than a factor of 20, linear otherwise. Non-finite values are skipped.
//
//   LinePanel: one panel's data; render_panels(): the SVG text; write_curves_svg(log, path).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "checkpoint.hpp"  // write_text_atomic

namespace sparsepose::train {

struct PlotSeries {
    std::string label;
    std::string color;
    bool dashed = false;
    bool dots = false;
    std::vector<std::pair<double, double>> points;  // (x, y), x ascending
};

struct LinePanel {
    std::string title;
    std::string x_label = "step";
    std::vector<PlotSeries> series;
};

namespace detail {

inline std::string svg_escape(const std::string& s) {
    std::string o;
    for (char c : s) {
        if (c == '&') o += "&amp;";
        else if (c == '<') o += "&lt;";
        else if (c == '>') o += "&gt;";
        else if (c == '"') o += "&quot;";
        else o += c;
    }
    return o;
}

inline std::string fmt_number(double v) {
    char buf[32];
    const double a = std::fabs(v);
    if (v == 0) return "0";
    if (a >= 1e4 || a < 1e-3) std::snprintf(buf, sizeof buf, "%.0e", v);
    else std::snprintf(buf, sizeof buf, "%.4g", v);
    return buf;
}

// About `count` round tick values covering [lo, hi].
inline std::vector<double> nice_ticks(double lo, double hi, int count) {
    std::vector<double> t;
    if (!(hi > lo)) {
        t.push_back(lo);
        return t;
    }
    const double raw = (hi - lo) / std::max(count, 1);
    const double mag = std::pow(10.0, std::floor(std::log10(raw)));
    double step = mag;
    for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
        if (m * mag >= raw) {
            step = m * mag;
            break;
        }
    for (double v = std::ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) t.push_back(std::fabs(v) < step * 1e-9 ? 0 : v);
    return t;
}

}  // namespace detail

// The SVG text of a grid of panels.
inline std::string render_panels(const std::vector<LinePanel>& panels, const std::string& title) {
    const int cols = static_cast<int>(std::min<size_t>(3, std::max<size_t>(1, panels.size())));
    const int rows = static_cast<int>((panels.size() + static_cast<size_t>(cols) - 1) / static_cast<size_t>(cols));
    const double pw = 380, ph = 260, top = 40;
    const double W = cols * pw, H = top + std::max(rows, 1) * ph;
    std::ostringstream s;
    s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W << " "
      << H << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
    s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    s << "<text x=\"" << W / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">" << detail::svg_escape(title)
      << "</text>\n";
    for (size_t p = 0; p < panels.size(); ++p) {
        const LinePanel& panel = panels[p];
        const double ox = static_cast<double>(p % static_cast<size_t>(cols)) * pw;
        const double oy = top + static_cast<double>(p / static_cast<size_t>(cols)) * ph;
        const double l = ox + 62, r = ox + pw - 14, t = oy + 24, b = oy + ph - 42;
        double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
        bool positive = true;
        for (const auto& se : panel.series)
            for (const auto& [x, y] : se.points) {
                if (!std::isfinite(x) || !std::isfinite(y)) continue;
                xmin = std::min(xmin, x), xmax = std::max(xmax, x);
                ymin = std::min(ymin, y), ymax = std::max(ymax, y);
                if (y <= 0) positive = false;
            }
        s << "<text x=\"" << (l + r) / 2 << "\" y=\"" << oy + 16 << "\" text-anchor=\"middle\" font-size=\"13\">"
          << detail::svg_escape(panel.title) << "</text>\n";
        s << "<rect x=\"" << l << "\" y=\"" << t << "\" width=\"" << r - l << "\" height=\"" << b - t
          << "\" fill=\"none\" stroke=\"#888\"/>\n";
        if (xmin > xmax) {
            s << "<text x=\"" << (l + r) / 2 << "\" y=\"" << (t + b) / 2 << "\" text-anchor=\"middle\">no data</text>\n";
            continue;
        }
        if (xmax == xmin) xmax = xmin + 1;
        const bool logy = positive && ymax / ymin > 20;
        auto fy = [&](double y) { return logy ? std::log10(y) : y; };
        double ylo = fy(ymin), yhi = fy(ymax);
        if (yhi == ylo) {
            yhi += logy ? 0.5 : (std::fabs(yhi) > 0 ? 0.1 * std::fabs(yhi) : 1.0);
            ylo -= logy ? 0.5 : (std::fabs(ylo) > 0 ? 0.1 * std::fabs(ylo) : 1.0);
        }
        const double pad = 0.05 * (yhi - ylo);
        ylo -= pad, yhi += pad;
        auto X = [&](double x) { return l + (x - xmin) / (xmax - xmin) * (r - l); };
        auto Y = [&](double y) { return b - (fy(y) - ylo) / (yhi - ylo) * (b - t); };
        // Axes: ticks and grid.
        for (double xv : detail::nice_ticks(xmin, xmax, 5)) {
            s << "<line x1=\"" << X(xv) << "\" y1=\"" << t << "\" x2=\"" << X(xv) << "\" y2=\"" << b
              << "\" stroke=\"#eee\"/><text x=\"" << X(xv) << "\" y=\"" << b + 14 << "\" text-anchor=\"middle\">"
              << detail::fmt_number(xv) << "</text>\n";
        }
        std::vector<double> yt;
        if (logy) {
            for (double e = std::ceil(ylo); e <= yhi; e += 1) yt.push_back(std::pow(10.0, e));
            if (yt.size() < 2)
                for (double m : {2.0, 5.0})
                    for (double e = std::floor(ylo); e <= yhi; e += 1)
                        if (std::log10(m * std::pow(10.0, e)) >= ylo && std::log10(m * std::pow(10.0, e)) <= yhi)
                            yt.push_back(m * std::pow(10.0, e));
        } else {
            yt = detail::nice_ticks(ylo, yhi, 5);
        }
        for (double yv : yt) {
            if (fy(yv) < ylo || fy(yv) > yhi) continue;
            s << "<line x1=\"" << l << "\" y1=\"" << Y(yv) << "\" x2=\"" << r << "\" y2=\"" << Y(yv)
              << "\" stroke=\"#eee\"/><text x=\"" << l - 4 << "\" y=\"" << Y(yv) + 4 << "\" text-anchor=\"end\">"
              << detail::fmt_number(yv) << "</text>\n";
        }
        s << "<text x=\"" << (l + r) / 2 << "\" y=\"" << b + 30 << "\" text-anchor=\"middle\">"
          << detail::svg_escape(panel.x_label) << (logy ? "  (log y)" : "") << "</text>\n";
        // Series and legend.
        double ly = t + 12;
        for (const auto& se : panel.series) {
            std::ostringstream path;
            int n = 0;
            for (const auto& [x, y] : se.points) {
                if (!std::isfinite(x) || !std::isfinite(y) || (logy && y <= 0)) continue;
                path << (n++ ? " L" : "M") << X(x) << " " << Y(y);
            }
            if (n == 0) continue;
            s << "<path d=\"" << path.str() << "\" fill=\"none\" stroke=\"" << se.color << "\" stroke-width=\"1.5\""
              << (se.dashed ? " stroke-dasharray=\"5,3\"" : "") << "/>\n";
            if (se.dots)
                for (const auto& [x, y] : se.points)
                    if (std::isfinite(x) && std::isfinite(y) && !(logy && y <= 0))
                        s << "<circle cx=\"" << X(x) << "\" cy=\"" << Y(y) << "\" r=\"2.5\" fill=\"" << se.color << "\"/>\n";
            s << "<line x1=\"" << r - 110 << "\" y1=\"" << ly - 4 << "\" x2=\"" << r - 92 << "\" y2=\"" << ly - 4
              << "\" stroke=\"" << se.color << "\" stroke-width=\"2\"" << (se.dashed ? " stroke-dasharray=\"4,2\"" : "")
              << "/><text x=\"" << r - 88 << "\" y=\"" << ly << "\">" << detail::svg_escape(se.label) << "</text>\n";
            ly += 14;
        }
    }
    s << "</svg>\n";
    return s.str();
}

inline constexpr size_t kMaxBins = 400;

// Panels of a training log: one per loss term, train (binned means) and validation.
inline std::vector<LinePanel> curves_from_log(const std::vector<nlohmann::json>& log) {
    std::vector<std::string> terms;
    std::map<std::string, std::vector<std::pair<double, double>>> train, val;
    for (const auto& r : log) {
        if (!r.is_object() || !r.contains("loss") || !r["loss"].is_object() || !r.contains("step")) continue;
        const std::string kind = r.value("kind", std::string());
        const double step = r["step"].get<double>();
        for (auto it = r["loss"].begin(); it != r["loss"].end(); ++it) {
            if (!it.value().is_number()) continue;
            if (std::find(terms.begin(), terms.end(), it.key()) == terms.end()) terms.push_back(it.key());
            (kind == "validation" ? val : train)[it.key()].emplace_back(step, it.value().get<double>());
        }
    }
    std::stable_sort(terms.begin(), terms.end(), [](const std::string& a, const std::string& b) {
        return (a == "total") > (b == "total");
    });
    std::vector<LinePanel> panels;
    for (const auto& term : terms) {
        LinePanel p;
        p.title = term;
        PlotSeries tr{"train", "#1f77b4", false, false, {}};
        const auto& pts = train[term];
        const size_t per = std::max<size_t>(1, (pts.size() + kMaxBins - 1) / kMaxBins);
        for (size_t i = 0; i < pts.size(); i += per) {
            double sx = 0, sy = 0;
            size_t n = 0;
            for (size_t k = i; k < std::min(pts.size(), i + per); ++k)
                if (std::isfinite(pts[k].second)) sx += pts[k].first, sy += pts[k].second, ++n;
            if (n) tr.points.emplace_back(sx / static_cast<double>(n), sy / static_cast<double>(n));
        }
        p.series.push_back(tr);
        if (!val[term].empty()) p.series.push_back(PlotSeries{"validation", "#d62728", true, true, val[term]});
        panels.push_back(p);
    }
    return panels;
}

// Writes RUN_DIR/curves.svg (or any path) from a log (atomically).
inline void write_curves_svg(const std::vector<nlohmann::json>& log, const std::string& path, const std::string& title) {
    write_text_atomic(path, render_panels(curves_from_log(log), title));
}

}  // namespace sparsepose::train
