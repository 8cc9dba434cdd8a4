#pragma once
// The training progress display on stderr:
//   [prior] epoch 2/4  step 431/856 [#########.........]  total 0.412 rot 0.201 pos 0.098  3.2 steps/s  ETA 2m14s
// On a terminal the line is redrawn in place (at most 5 times a second); otherwise (a log file, a pipe)
// a plain line is printed at most every 10 s and at each epoch's end, so logs stay short.
// steps/s counts the steps of this process only (a resumed run does not inherit the old rate).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "../io/progress.hpp"

namespace sparsepose::train {

using io::format_duration;

class TrainProgress {
public:
    using Clock = std::chrono::steady_clock;

    // enabled = false: silent. start_step: steps already done (resume); total_steps: of the whole run.
    TrainProgress(bool enabled, std::string stage, int64_t start_step, int64_t total_steps, std::ostream& os = std::cerr)
        : line_(enabled, os), enabled_(enabled), stage_(std::move(stage)), start_step_(start_step), total_(total_steps),
          start_(Clock::now()), last_line_(start_) {}

    // After each optimizer step.
    void update(int64_t epoch, int64_t epochs, int64_t step, const std::vector<std::pair<std::string, double>>& terms,
                bool end_of_epoch = false) {
        if (!enabled_) return;
        const auto now = Clock::now();
        // Off a terminal: a line every 10 s, at each epoch's end and at the last step.
        const bool milestone = end_of_epoch || step == total_ || std::chrono::duration<double>(now - last_line_).count() >= 10.0;
        if (!line_.terminal() && !milestone) return;
        if (milestone) last_line_ = now;
        const double elapsed = std::chrono::duration<double>(now - start_).count();
        const double rate = elapsed > 0 ? static_cast<double>(step - start_step_) / elapsed : 0.0;
        std::ostringstream o;
        o << "[" << stage_ << "] epoch " << epoch + 1 << "/" << epochs << "  step " << step << "/" << total_ << " ";
        if (line_.terminal()) o << io::progress_bar(step, total_, 18) << " ";
        char buf[64];
        for (const auto& [name, v] : terms) {
            std::snprintf(buf, sizeof buf, " %s %.4g", name.c_str(), v);
            o << buf;
        }
        std::snprintf(buf, sizeof buf, "  %.2f steps/s", rate);
        o << buf;
        if (rate > 0) o << "  ETA " << format_duration(static_cast<double>(total_ - step) / rate);
        line_.show(o.str(), milestone);
    }

    // A message on its own line (validation results, notes).
    void message(const std::string& text) { line_.message(text); }
    void finish() { line_.finish(); }

private:
    io::Progress line_;
    bool enabled_;
    std::string stage_;
    int64_t start_step_, total_;
    Clock::time_point start_, last_line_;
};

}  // namespace sparsepose::train
