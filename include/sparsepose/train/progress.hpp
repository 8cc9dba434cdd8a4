#pragma once
// The training progress display on stderr:
//   [prior] epoch 2/4  step 431/856 [#########.........]  total 0.412 rot 0.201 pos 0.098  3.2 steps/s  ETA 2m14s
// On a terminal the line is redrawn in place (at most 5 times a second); otherwise (a log file, a pipe)
// a plain line is printed at most every 10 s and at each epoch's end, so logs stay short.
// steps/s counts the steps of this process only (a resumed run does not inherit the old rate).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>
#if defined(_WIN32)
#include <io.h>
#define SPARSEPOSE_TRAIN_ISATTY(fd) _isatty(fd)
#else
#include <unistd.h>
#define SPARSEPOSE_TRAIN_ISATTY(fd) isatty(fd)
#endif

namespace sparsepose::train {

inline std::string format_duration(double seconds) {
    if (!(seconds >= 0) || seconds > 1e7) return "?";
    const auto s = static_cast<long long>(seconds + 0.5);
    char buf[32];
    if (s >= 3600) std::snprintf(buf, sizeof buf, "%lldh%02lldm", s / 3600, (s / 60) % 60);
    else if (s >= 60) std::snprintf(buf, sizeof buf, "%lldm%02llds", s / 60, s % 60);
    else std::snprintf(buf, sizeof buf, "%llds", s);
    return buf;
}

class TrainProgress {
public:
    using Clock = std::chrono::steady_clock;

    // enabled = false: silent. start_step: steps already done (resume); total_steps: of the whole run.
    TrainProgress(bool enabled, std::string stage, int64_t start_step, int64_t total_steps, std::ostream& os = std::cerr)
        : enabled_(enabled), tty_(SPARSEPOSE_TRAIN_ISATTY(2) != 0 && &os == &std::cerr), stage_(std::move(stage)),
          start_step_(start_step), total_(total_steps), os_(&os), start_(Clock::now()), last_(start_) {}

    // After each optimizer step.
    void update(int64_t epoch, int64_t epochs, int64_t step, const std::vector<std::pair<std::string, double>>& terms,
                bool end_of_epoch = false) {
        if (!enabled_) return;
        const auto now = Clock::now();
        const double since = std::chrono::duration<double>(now - last_).count();
        const bool due = tty_ ? since >= 0.2 : since >= 10.0;
        if (!due && !end_of_epoch && step != total_) return;
        last_ = now;
        const double elapsed = std::chrono::duration<double>(now - start_).count();
        const double rate = elapsed > 0 ? static_cast<double>(step - start_step_) / elapsed : 0.0;
        std::ostringstream o;
        o << "[" << stage_ << "] epoch " << epoch + 1 << "/" << epochs << "  step " << step << "/" << total_ << " ";
        if (tty_) {
            const int width = 18;
            const int filled = total_ > 0 ? static_cast<int>(width * step / total_) : 0;
            o << "[" << std::string(static_cast<size_t>(filled), '#') << std::string(static_cast<size_t>(width - filled), '.')
              << "] ";
        }
        char buf[64];
        for (const auto& [name, v] : terms) {
            std::snprintf(buf, sizeof buf, " %s %.4g", name.c_str(), v);
            o << buf;
        }
        std::snprintf(buf, sizeof buf, "  %.2f steps/s", rate);
        o << buf;
        if (rate > 0) o << "  ETA " << format_duration(static_cast<double>(total_ - step) / rate);
        if (tty_) {
            std::string line = o.str();
            if (line.size() > 160) line = line.substr(0, 160);
            *os_ << "\r" << line << "\033[K" << std::flush;
            dirty_ = true;
        } else {
            *os_ << o.str() << "\n" << std::flush;
        }
    }

    // A message on its own line (validation results, notes).
    void message(const std::string& text) {
        if (!enabled_) return;
        if (dirty_) *os_ << "\n";
        dirty_ = false;
        *os_ << text << "\n" << std::flush;
    }
    void finish() {
        if (enabled_ && dirty_) *os_ << "\n" << std::flush;
        dirty_ = false;
    }

private:
    bool enabled_, tty_;
    std::string stage_;
    int64_t start_step_, total_;
    std::ostream* os_;
    Clock::time_point start_, last_;
    bool dirty_ = false;
};

}  // namespace sparsepose::train
