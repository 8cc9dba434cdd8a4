#pragma once
// The tracker's warnings about its input (docs/tracker.md, "Warnings"): the TrackerWarning bits a push
// raises (BodyPose::warnings; C: SP_WARNING_*), their texts, and a tally over a stream of pushes for
// reports (`sparsepose track`, pose_recorder.hpp). Tracker::check_plausibility sets them.
#include <cstdint>
#include <string>

namespace sparsepose::runtime {

// Warnings of a push (bit flags, BodyPose::warnings): the input looks wrong, though it is used.
enum TrackerWarning : uint32_t {
    kWarningNone = 0,
    kWarningLowPushRate = 1u << 0,    // this push came more than 1 / limits.min_push_rate_hz after the previous one
    kWarningHeadBelowFloor = 1u << 1, // the head joint has been below the floor for over kHeadBelowFloorSeconds
    kWarningHeadTilted = 1u << 2,     // the head's up axis has been over kHeadTiltDegrees from vertical for over
                                      // kHeadTiltSeconds (a wrong --frame or device axes: Z-up data read as Y-up, ...)
    kWarningHeadJumps = 1u << 3,      // in the last whole second (kHeadJumpSeconds) more than half of the tracked
                                      // head's samples were rejected as jumps (kReasonJump): it moves faster than
                                      // limits.max_jump_m allows (a recording that teleports, units not meters)
};
// Counts the warnings of a stream of pushes (recorders, `sparsepose track`): how many pushes raised each
// bit and the time of the first one.
struct WarningTally {
    static constexpr int kBits = 4;
    int64_t count[kBits] = {0, 0, 0, 0};
    double first_time[kBits] = {0, 0, 0, 0};
    void add(uint32_t warnings, double t) {
        for (int b = 0; b < kBits; ++b)
            if (warnings & (1u << b)) {
                if (count[b]++ == 0) first_time[b] = t;
            }
    }
    bool any() const { return count[0] + count[1] + count[2] + count[3] > 0; }
};

inline constexpr double kHeadBelowFloorSeconds = 0.25;
inline constexpr double kHeadTiltDegrees = 60.0;
inline constexpr double kHeadTiltSeconds = 2.0;
inline constexpr double kHeadJumpSeconds = 1.0;

// One line per warning bit set in `w`.
inline std::string tracker_warning_text(uint32_t w) {
    std::string s;
    auto add = [&](const std::string& t) { s += (s.empty() ? "" : "\n") + t; };
    if (w & kWarningLowPushRate)
        add("pushes arrive below 10 Hz (more than 0.1 s apart): the tracker interpolates across long intervals; push "
            "every frame (30 Hz or faster)");
    if (w & kWarningHeadBelowFloor)
        add("the head has been below the floor for over 0.25 s: check the floor height and that the input's frame "
            "(--frame / TrackerOptions::frame) matches the data (its up axis)");
    if (w & kWarningHeadTilted)
        add("the head has been tilted more than 60 degrees from upright for over 2 s: unless the user is lying down or on "
            "all fours, the input's frame (--frame / TrackerOptions::frame) or the headset's axes do not match the data "
            "(e.g. Z-up data read as Y-up)");
    if (w & kWarningHeadJumps)
        add("more than half of the tracked headset's samples in a second were rejected as jumps (it moves faster than "
            "the jump limit, max_jump_m per 1/30 s): the tracker holds its last good pose, so the body lags; check that "
            "positions are in meters and that the recording does not teleport");
    return s;
}
// "warning: <text> (N pushes, the first at t = T s)" lines for a tally, each prefixed by `prefix`.
inline std::string tracker_warning_report(const WarningTally& w, const std::string& prefix) {
    std::string s;
    for (int b = 0; b < WarningTally::kBits; ++b)
        if (w.count[b] > 0)
            s += prefix + "warning: " + tracker_warning_text(1u << b) + " (" + std::to_string(w.count[b]) +
                 " pushes, the first at t = " + std::to_string(w.first_time[b]) + " s)\n";
    return s;
}

}  // namespace sparsepose::runtime
