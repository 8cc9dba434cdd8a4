#pragma once
// The one progress display of the library and the tool: a status line on stderr.
//
// On a terminal the line is redrawn in place (at most 5 times a second, and always for a milestone);
// anywhere else (a log file, a pipe, CI) only milestones are printed, each on its own line, so logs stay
// short. The caller decides what a milestone is: every 10 % of a loop, an epoch's end, ten seconds.
//
//   io::Progress p(enabled);
//   for (i ...) p.show(io::progress_bar(i + 1, n, 30) + " " + name, io::crossed_tenth(i, i + 1, n));
//   p.finish();
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <string>
#include <utility>
#if defined(_WIN32)
#include <io.h>
#else
#include <unistd.h>
#endif

namespace sparsepose::io {

// True when the process's standard error is a terminal (the one isatty of the library).
inline bool stderr_is_terminal() {
#if defined(_WIN32)
    return _isatty(2) != 0;
#else
    return isatty(2) != 0;
#endif
}

// "[#########.........]" for done of total, `width` cells.
inline std::string progress_bar(int64_t done, int64_t total, int width) {
    const int filled = total > 0 ? static_cast<int>(width * std::min(done, total) / total) : 0;
    return "[" + std::string(static_cast<size_t>(filled), '#') + std::string(static_cast<size_t>(width - filled), '.') + "]";
}

// True when going from `before` to `after` of `total` crosses a multiple of 10 % (or reaches the end).
inline bool crossed_tenth(int64_t before, int64_t after, int64_t total) {
    if (total <= 0) return false;
    return after >= total || (10 * before) / total != (10 * after) / total;
}

// 2h05m, 3m07s, 12s; "?" for a negative or absurd value.
inline std::string format_duration(double seconds) {
    if (!(seconds >= 0) || seconds > 1e7) return "?";
    const auto s = static_cast<long long>(seconds + 0.5);
    char buf[32];
    if (s >= 3600) std::snprintf(buf, sizeof buf, "%lldh%02lldm", s / 3600, (s / 60) % 60);
    else if (s >= 60) std::snprintf(buf, sizeof buf, "%lldm%02llds", s / 60, s % 60);
    else std::snprintf(buf, sizeof buf, "%llds", s);
    return buf;
}

class Progress {
public:
    using Clock = std::chrono::steady_clock;

    // enabled = false: silent. Redraws in place only when `os` is std::cerr and stderr is a terminal.
    explicit Progress(bool enabled, std::ostream& os = std::cerr)
        : enabled_(enabled), terminal_(&os == &std::cerr && stderr_is_terminal()), os_(&os) {}

    bool terminal() const { return terminal_; }

    // The current state. On a terminal: redrawn when 0.2 s have passed or `milestone`; elsewhere: a line
    // when `milestone`.
    void show(const std::string& text, bool milestone) {
        if (!enabled_) return;
        if (terminal_) {
            const auto now = Clock::now();
            if (!milestone && dirty_ && std::chrono::duration<double>(now - last_draw_).count() < 0.2) return;
            last_draw_ = now;
            *os_ << "\r" << (text.size() > 160 ? text.substr(0, 160) : text) << "\033[K" << std::flush;
            dirty_ = true;
        } else if (milestone) {
            *os_ << text << "\n" << std::flush;
        }
    }

    // A message on its own line (validation results, notes), below the status line.
    void message(const std::string& text) {
        if (!enabled_) return;
        end_line();
        *os_ << text << "\n" << std::flush;
    }

    // Ends the redrawn line (call once at the end).
    void finish() {
        if (enabled_) end_line();
    }

private:
    void end_line() {
        if (dirty_) *os_ << "\n" << std::flush;
        dirty_ = false;
    }
    bool enabled_, terminal_;
    std::ostream* os_;
    Clock::time_point last_draw_{};
    bool dirty_ = false;
};

// Progress through a list of items (files, sequences), for the (done, total, name) callbacks of
// data::prepare_dataset and eval::evaluate:
//   prepare [#########.....................]  30% 120/398 files  CMU/01/01_01_poses.npz
// Off a terminal a line per 10 %.
class ItemProgress {
public:
    ItemProgress(bool enabled, std::string label, std::string unit, std::ostream& os = std::cerr)
        : line_(enabled, os), label_(std::move(label)), unit_(std::move(unit)) {}

    void update(int64_t done, int64_t total, const std::string& name) {
        if (total <= 0) return;
        const int percent = static_cast<int>(100 * std::min(done, total) / total);
        char pct[8];
        std::snprintf(pct, sizeof pct, "%3d%%", percent);
        const std::string item = name.size() > 50 ? "..." + name.substr(name.size() - 47) : name;
        line_.show(label_ + " " + progress_bar(done, total, 30) + " " + pct + " " + std::to_string(done) + "/" +
                       std::to_string(total) + " " + unit_ + (item.empty() ? "" : "  " + item),
                   crossed_tenth(last_, done, total));
        last_ = done;
    }
    void finish() { line_.finish(); }

private:
    Progress line_;
    std::string label_, unit_;
    int64_t last_ = 0;
};

}  // namespace sparsepose::io
