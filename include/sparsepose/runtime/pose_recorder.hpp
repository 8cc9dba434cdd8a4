#pragma once
// Recording what a Tracker produces, and replaying a recorded device stream through it.
//
// PoseRecorder keeps the body of every 30 fps tick (Tracker::set_tick_callback) and writes it as
//   - a BVH (io/bvh_writer.hpp): local rotations and root in the internal Y-up frame, the tracker's
//     (user-height scaled) SMPL skeleton, 30 fps (docs/bvh.md), or
//   - a JSON pose stream (io/pose_stream.hpp): the caller's frame, as the tracker reports it
//     (docs/pose_stream.md).
// replay_recording pushes every sample of a recording as a live stream would (timestamps as recorded)
// and counts what the tracker rejected or held. `sparsepose track` is these two calls.
#include <algorithm>
#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/bvh_writer.hpp"
#include "../io/pose_stream.hpp"
#include "coordinates.hpp"
#include "device_recording.hpp"
#include "tracker.hpp"

namespace sparsepose::runtime {

class PoseRecorder {
public:
    // Records in the tracker's frame for a pose stream, and in the internal frame for a BVH.
    explicit PoseRecorder(Frame frame) : frame_(frame), map_(frame) {}

    // Attaches to every tick of `tracker` (replaces its tick callback). The recorder must outlive the
    // tracker's use of it.
    void attach(Tracker& tracker) {
        tracker.set_tick_callback([this](const BodyPose& p) { add(p); });
    }

    void add(const BodyPose& p) {
        for (int j = 0; j < kPoseJoints; ++j) {
            const body::Mat3<double> L = map_.rotation_to_internal(Eigen::Map<const body::Mat3<double>>(p.local_rotations[j]));
            local_internal_.insert(local_internal_.end(), L.data(), L.data() + 9);
        }
        const body::Vec3<double> r = map_.position_to_internal(Eigen::Map<const body::Vec3<double>>(p.root_translation));
        root_internal_.insert(root_internal_.end(), r.data(), r.data() + 3);
        io::PoseFrame f;
        f.time = p.time;
        for (int k = 0; k < 3; ++k) f.root_translation[static_cast<size_t>(k)] = p.root_translation[k];
        for (int j = 0; j < kPoseJoints; ++j)
            for (int k = 0; k < 4; ++k) {
                f.local_quaternions[static_cast<size_t>(j)][static_cast<size_t>(k)] = p.local_quaternions[j][k];
                if (k < 3) f.global_positions[static_cast<size_t>(j)][static_cast<size_t>(k)] = p.global_positions[j][k];
            }
        frames_.push_back(f);
    }

    int64_t frames() const { return static_cast<int64_t>(frames_.size()); }

    // BVH of the recorded ticks on `skeleton` scaled by `scale` (Tracker::scale(): the offsets are s * J,
    // the root channels are divided by s so that the scaled skeleton reproduces the tracked positions).
    void write_bvh(const std::string& path, const body::Skeleton& skeleton, double scale) const {
        const int64_t n = frames();
        if (n == 0) fail("PoseRecorder: no pose to write to ", path);
        Tensor<double> L(Shape{n, kPoseJoints, 3, 3}), R(Shape{n, 3});
        std::copy(local_internal_.begin(), local_internal_.end(), L.data());
        io::BvhWriteOptions bo;
        bo.scale = scale;
        for (int64_t i = 0; i < n * 3; ++i) R[i] = root_internal_[static_cast<size_t>(i)] / bo.scale;
        io::write_bvh(path, skeleton, L, R, kModelFps, bo);
    }

    // JSON pose stream of the recorded ticks, in the tracker's frame.
    void write_pose_stream(const std::string& path) const {
        std::ofstream f(path, std::ios::binary | std::ios::trunc);
        if (!f) fail("PoseRecorder: cannot open ", path, " for writing");
        io::PoseStreamWriter w(f, frame_name(frame_));
        for (const io::PoseFrame& pf : frames_) w.write(pf);
        f.flush();
        if (!f) fail("PoseRecorder: writing ", path, " failed");
    }

private:
    Frame frame_;
    FrameMap map_;
    std::vector<double> local_internal_, root_internal_;
    std::vector<io::PoseFrame> frames_;
};

// What a replay did: per-push wall times and what the tracker did not use.
struct ReplayReport {
    int64_t samples = 0;
    int64_t rejected_times = 0;      // pushes whose timestamp was rejected
    int64_t held[3] = {0, 0, 0};     // head, left, right: pushes where that input was held or replaced
    int64_t frames = 0;              // model frames produced
    WarningTally warnings;           // what looked wrong in the stream (tracker_warning_report)
    std::vector<double> push_ms;     // wall time of every push, sorted

    double push_ms_quantile(double q) const {
        if (push_ms.empty()) return 0;
        return push_ms[std::min(push_ms.size() - 1, static_cast<size_t>(q * static_cast<double>(push_ms.size())))];
    }
};

// Pushes every sample through `tracker` in order. `source` names the recording in the error raised when
// no pose was produced at all.
inline ReplayReport replay_recording(Tracker& tracker, const std::vector<DeviceSample>& samples, const std::string& source) {
    ReplayReport r;
    r.samples = static_cast<int64_t>(samples.size());
    r.push_ms.reserve(samples.size());
    for (const DeviceSample& s : samples) {
        const auto t0 = std::chrono::steady_clock::now();
        const BodyPose& p = tracker.push(s.t, s.device[0], s.device[1], s.device[2]);
        r.push_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
        r.warnings.add(p.warnings, s.t);
        if (p.time_rejected) ++r.rejected_times;
        else
            for (int k = 0; k < 3; ++k) r.held[k] += p.inputs[k].status != InputStatus::used;
    }
    r.frames = tracker.pose().frames_seen;
    if (r.frames == 0)
        fail("track ", source, ": no pose was produced (the head was never tracked, or every timestamp was rejected)");
    std::sort(r.push_ms.begin(), r.push_ms.end());
    return r;
}

}  // namespace sparsepose::runtime
