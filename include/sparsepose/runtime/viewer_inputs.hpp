#pragma once
// The viewer's inputs that need the body model or the device frames (docs/viewer.md), on top of the ones
// io/viewer_motion.hpp reads itself (BVH, eval prediction files):
//
//   AMASS.npz, PACK.npz:SEQUENCE  the motion's joints at 30 fps in the internal frame, exactly as
//                                 `sparsepose prepare` and `track AMASS.npz` see them (motion_joints of
//                                 device_recording.hpp): the truth of a `track` of that file;
//   TRACK.jsonl                   a pose stream (docs/pose_stream.md) as `track --out X.jsonl` writes it,
//                                 in its header's frame (internal / y_up, amass, openxr, unity), mapped to
//                                 the internal frame (p_internal = C p, runtime/coordinates.hpp).
//
// Anything else goes to io::load_viewer_motion. An .npz with pred_joints or true_joints is a prediction
// file; any other .npz is read as an AMASS / MoSh file (its errors name the file and what is missing).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <sstream>
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../io/input_file.hpp"
#include "../io/npz.hpp"
#include "../io/pose_stream.hpp"
#include "../io/viewer_motion.hpp"
#include "coordinates.hpp"
#include "device_recording.hpp"

namespace sparsepose::runtime {

// An eval prediction file (pred_joints / true_joints) rather than an AMASS motion.
inline bool is_prediction_file(const std::string& path) {
    io::NpzFile f(path);
    return f.contains("pred_joints") || f.contains("true_joints");
}

inline io::ViewerMotion viewer_motion_from_motion_input(const std::string& spec, const body::Skeleton& skeleton) {
    const MotionJoints j = motion_joints(load_motion_input(spec), skeleton, kModelFps);
    if (j.frames < 1) fail("viewer: ", spec, ": the motion has no frames");
    io::ViewerMotion m;
    m.source = spec;
    m.fps = j.fps;
    m.frames = j.frames;
    m.positions = j.global_positions;
    for (int k = 0; k < body::kNumJoints; ++k) {
        m.names.push_back(body::joint_name(k));
        m.parents.push_back(body::joint_parent(k));
    }
    return m;
}

// A pose stream's global joint positions in the internal frame. The frame rate is read from the time
// stamps (the median step; 30 fps for a `track` output); times must increase. `text`: the file's
// contents, `path`: its name for messages (tests/fuzz/fuzz_pose_stream.cpp calls this directly).
inline io::ViewerMotion viewer_motion_from_pose_stream_text(const std::string& text, const std::string& path) {
    std::istringstream in(text);
    io::PoseStreamReader reader(in, "viewer: pose stream " + path);
    const std::string& frame = reader.frame();
    const Frame f = frame.empty() || frame == "y_up" ? Frame::internal : parse_frame(frame);
    const FrameMap map(f);
    io::ViewerMotion m;
    m.source = path;
    for (int k = 0; k < body::kNumJoints; ++k) {
        m.names.push_back(body::joint_name(k));
        m.parents.push_back(body::joint_parent(k));
    }
    std::vector<double> times;
    io::PoseFrame p;
    while (reader.read(p)) {
        if (!times.empty() && !(p.time > times.back()))
            fail("viewer: pose stream ", path, ": frame ", times.size(), " has time ", p.time, ", not after ", times.back());
        times.push_back(p.time);
        for (int k = 0; k < body::kNumJoints; ++k) {
            double q[3];
            map.position_to_internal(p.global_positions[static_cast<size_t>(k)].data(), q);
            for (int a = 0; a < 3; ++a) {
                if (!std::isfinite(q[a])) fail("viewer: pose stream ", path, ": frame ", times.size() - 1, " joint ", k, " is not finite");
                m.positions.push_back(q[a]);
            }
        }
    }
    m.frames = static_cast<int64_t>(times.size());
    if (m.frames < 1) fail("viewer: pose stream ", path, ": no frames after the header");
    m.fps = kModelFps;
    if (m.frames > 1) {
        std::vector<double> steps;
        for (size_t i = 1; i < times.size(); ++i) steps.push_back(times[i] - times[i - 1]);
        std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
        const double step = steps[steps.size() / 2];
        if (!(step > 0) || !(1.0 / step <= 1000))
            fail("viewer: pose stream ", path, ": time steps of ", step, " s (expected a frame rate up to 1000 fps)");
        m.fps = 1.0 / step;
    }
    return m;
}

inline io::ViewerMotion viewer_motion_from_pose_stream(const std::string& path) {
    return viewer_motion_from_pose_stream_text(io::read_input_file(path, "viewer: pose stream", io::kMaxTextInputBytes), path);
}

// Every MOTION `sparsepose view` accepts (see the header comment). `skeleton`: the body of AMASS inputs.
inline io::ViewerMotion load_viewer_input(const std::string& spec, io::ViewerRole role, const io::ViewerLoadOptions& opt,
                                          const body::Skeleton& skeleton) {
    if (io::detail::ends_with_ci(spec, ".jsonl")) return viewer_motion_from_pose_stream(spec);
    if (!io::detail::ends_with_ci(spec, ".bvh") && !is_motion_input(spec))
        fail("viewer: --", role == io::ViewerRole::pred ? "pred" : "truth", " ", spec,
             ": expected a .bvh file, a pose stream (.jsonl, as `track` writes it), an .npz (a prediction file of "
             "`eval --save-predictions`, or an AMASS file) or PACK.npz:SEQUENCE");
    if (is_motion_input(spec) && (!io::detail::ends_with_ci(spec, ".npz") || !is_prediction_file(spec)))
        return viewer_motion_from_motion_input(spec, skeleton);
    return io::load_viewer_motion(spec, role, opt);
}

}  // namespace sparsepose::runtime
