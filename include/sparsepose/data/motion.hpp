#pragma once
// Motion: one motion-capture sequence of the 22-joint SMPL body, as loaded from AMASS and as handed
// to resampling, feature synthesis and dataset writing.
//
//   poses  [frames, 22, 3]  axis-angle (radians); joint 0 = root orientation in the world frame,
//                           joints 1..21 relative to their parent (SMPL order, hands dropped)
//   trans  [frames, 3]      root translation (meters): world joints = FK(J, poses) + trans, so the
//                           pelvis sits at J[0] + trans, not at trans
//
// `frame` says which world frame poses[:, 0] and trans are in: AMASS's Z-up frame as loaded, or the
// internal Y-up frame after to_y_up() (data/y_up.hpp). Double precision
// throughout; AMASS stores float64, the MoSh pack float32 (promoted exactly).
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"

namespace sparsepose::data {

inline constexpr int kMotionJoints = body::kNumJoints;  // 22
inline constexpr int kPoseWidth = 3 * kMotionJoints;    // 66 axis-angle values per frame

enum class WorldFrame { amass_z_up, y_up };

inline const char* world_frame_name(WorldFrame f) { return f == WorldFrame::y_up ? "y_up" : "amass_z_up"; }

struct Motion {
    std::string name;                // split name: "amass_smplh/x.npz" or "mosh_smpl/pack.npz:seq"
    std::string model;               // body model of the fit: "smplh" (156-wide poses) or "smpl" (72)
    body::BodyModel gender = body::BodyModel::neutral;
    std::vector<double> betas;       // as stored: 16 (SMPL+H) or 10 (SMPL)
    double fps = 0;                  // frame rate (AMASS's 120.00004 / 59.99999 normalized to 120 / 60)
    double source_fps = 0;           // the frame rate exactly as stored in the file
    int64_t source_frames = 0;       // frame count in the file, before any resampling
    WorldFrame frame = WorldFrame::amass_z_up;
    std::vector<double> poses;       // [frames, 22, 3]
    std::vector<double> trans;       // [frames, 3]

    int64_t frames() const { return static_cast<int64_t>(trans.size() / 3); }
    const double* pose(int64_t t) const { return poses.data() + t * kPoseWidth; }
    double* pose(int64_t t) { return poses.data() + t * kPoseWidth; }

    // Throws unless the arrays agree in length, there is at least one frame, everything is finite
    // and the frame rate is positive.
    void check() const {
        if (trans.size() % 3 != 0 || poses.size() != static_cast<size_t>(frames()) * kPoseWidth)
            fail("motion '", name, "': poses has ", poses.size(), " values and trans ", trans.size(),
                 "; expected frames x 66 and frames x 3");
        if (frames() < 1) fail("motion '", name, "': no frames");
        if (!(fps > 0) || !std::isfinite(fps)) fail("motion '", name, "': frame rate ", fps, " is not positive");
        for (size_t i = 0; i < poses.size(); ++i)
            if (!std::isfinite(poses[i]))
                fail("motion '", name, "': poses frame ", i / kPoseWidth, " column ", i % kPoseWidth,
                     " is not finite (", poses[i], ")");
        for (size_t i = 0; i < trans.size(); ++i)
            if (!std::isfinite(trans[i]))
                fail("motion '", name, "': trans frame ", i / 3, " axis ", i % 3, " is not finite (", trans[i], ")");
    }
};

// AMASS stores rates such as 120.00004577636719 and 59.9999885559082 (float32 round-off of the
// capture rate): a rate within 1e-3 of an integer is taken as that integer.
inline double normalize_fps(double fps) {
    const double r = std::round(fps);
    return (r > 0 && std::fabs(fps - r) <= 1e-3) ? r : fps;
}

}  // namespace sparsepose::data
