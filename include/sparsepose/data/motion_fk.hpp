#pragma once
// Forward kinematics of a motion file's own frames: what `sparsepose fk` computes.
//
// No resampling, frame change or grounding: the file's native rate, the AMASS Z-up world frame, world
// joints = FK(J, poses) + trans with the pelvis at J[0] + trans. Output frame k is source frame
// first + k * stride.
//   joints    [count, 22, 3]     meters
//   rotations [count, 22, 3, 3]  global joint rotations, row-major
#include <algorithm>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "../body/forward_kinematics.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "amass.hpp"
#include "motion.hpp"

namespace sparsepose::data {

// A single-sequence AMASS / SMPL file, or one sequence of a MoSh pack (`sequence` is required for a pack
// and refused for a single file). `what` prefixes the errors ("fk").
inline Motion load_motion_file(const std::string& path, const std::optional<std::string>& sequence, const std::string& what) {
    const AmassFileInfo info = inspect_amass(path);
    if (info.kind == AmassFileKind::no_poses) fail(what, ": ", path, " has no 'poses' array (a shape-only file?)");
    if (info.kind == AmassFileKind::mosh_pack) {
        if (!sequence)
            fail(what, ": ", path, " is a MoSh pack of ", info.sequences.size(), " sequences; choose one with --sequence NAME (e.g. '",
                 info.sequences.empty() ? std::string("?") : info.sequences.front(), "')");
        MoshPack pack(path);
        const int64_t i = pack.find(*sequence);
        if (i < 0) fail(what, ": ", path, " has no sequence named '", *sequence, "'");
        return pack.sequence(i);
    }
    if (sequence) fail(what, ": --sequence is for MoSh packs; ", path, " holds a single sequence");
    return load_amass(path);
}

// The rest joints for a motion: "neutral", "male" or "female" at beta = 0, or "file": the motion's own
// gender and betas (J(beta) = template + regressor beta).
inline body::Skeleton motion_skeleton(const std::string& choice, const Motion& m, const std::string& what) {
    if (choice == "file") {
        if (m.betas.size() > static_cast<size_t>(body::kNumShapeBetas))
            fail(what, ": ", m.name, " has ", m.betas.size(), " betas; the SMPL+H shape model takes at most ", body::kNumShapeBetas);
        return body::Skeleton::make(m.gender, m.betas.data(), static_cast<int>(m.betas.size()));
    }
    if (choice == "neutral" || choice == "male" || choice == "female") return body::Skeleton::make(body::parse_body_model(choice));
    fail(what, ": the body must be neutral, male, female or file, got '", choice, "'");
}

struct SourceFramesFk {
    int64_t count = 0;
    std::vector<double> joints;     // [count, 22, 3]
    std::vector<double> rotations;  // [count, 22, 3, 3]
};

// FK of source frames first, first + stride, ... (count of them; count < 0: every remaining one). Errors
// name the file and the frames past its end.
inline SourceFramesFk source_frames_fk(const Motion& m, const body::Skeleton& skeleton, int64_t first, int64_t count,
                                       int64_t stride, const std::string& source) {
    if (stride <= 0) fail("fk: the stride must be positive, got ", stride);
    if (first < 0) fail("fk: the first frame must be 0 or more, got ", first);
    const int64_t frames = m.frames();
    if (first >= frames) fail("fk: --first ", first, " is past the end of ", source, " (", frames, " frames: 0 .. ", frames - 1, ")");
    const int64_t available = (frames - 1 - first) / stride + 1;
    if (count < 0) count = available;
    if (count == 0) fail("fk: the frame count must be positive");
    if (count > available)
        fail("fk: --first ", first, " --count ", count, " --stride ", stride, " needs source frame ", first + (count - 1) * stride,
             ", past the end of ", source, " (", frames, " frames)");
    std::vector<double> poses(static_cast<size_t>(count * kPoseWidth)), trans(static_cast<size_t>(count * 3));
    for (int64_t k = 0; k < count; ++k) {
        const int64_t f = first + k * stride;
        std::copy(m.pose(f), m.pose(f) + kPoseWidth, poses.begin() + k * kPoseWidth);
        std::copy(m.trans.begin() + 3 * f, m.trans.begin() + 3 * f + 3, trans.begin() + 3 * k);
    }
    SourceFramesFk r;
    r.count = count;
    r.rotations.resize(static_cast<size_t>(count * 9 * body::kNumJoints));
    r.joints.resize(static_cast<size_t>(count * 3 * body::kNumJoints));
    body::forward_kinematics_axis_angle<double>(poses.data(), kPoseWidth, trans.data(), count, skeleton.data(), r.rotations.data(),
                                                r.joints.data());
    return r;
}

}  // namespace sparsepose::data
