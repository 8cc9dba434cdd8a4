#pragma once
// Joint index sets of the 22-joint SMPL body used by the evaluation metrics (docs/metrics.md).
//
// SMPL joints: 0 pelvis, 1 L_Hip, 2 R_Hip, 3 Spine1, 4 L_Knee, 5 R_Knee, 6 Spine2, 7 L_Ankle, 8 R_Ankle,
// 9 Spine3, 10 L_Foot, 11 R_Foot, 12 Neck, 13 L_Collar, 14 R_Collar, 15 Head, 16 L_Shoulder,
// 17 R_Shoulder, 18 L_Elbow, 19 R_Elbow, 20 L_Wrist, 21 R_Wrist.
//
// Where the evaluation codes of the literature disagree, each convention is a named option:
//  - Legs: knees_ankles {4, 5, 7, 8} is the correct set. The paper's code (MP-SSPE data_wrangling.py,
//    SMPL_LEG_JOINTS) uses {4, 5, 6, 7} = L_Knee, R_Knee, Spine2, L_Ankle: R_Ankle is missing and Spine2
//    is included. Its "lower body" set is that tuple plus the feet (10, 11), so the tuple was meant as
//    knees and ankles. paper_code reproduces it for comparison with the paper's numbers.
//  - Upper / lower body: agrol (AGRoL, HMD-Poser, KineST, SAGE) puts the root in the lower body;
//    avatar_jlm (AvatarJLM, MANIKIN) puts it in the upper body.
#include <vector>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"

namespace sparsepose::eval {

inline constexpr int kNumJoints = body::kNumJoints;  // 22 (defined once, in body/)
inline constexpr int kPelvisJoint = 0;
inline constexpr int kHeadJoint = body::kHead;  // 15
inline constexpr int kLeftWristJoint = 20;
inline constexpr int kRightWristJoint = 21;

enum class LegsJointSet {
    knees_ankles,  // {4, 5, 7, 8}: L/R knee, L/R ankle (correct; the default)
    paper_code,   // {4, 5, 6, 7}: the paper code's SMPL_LEG_JOINTS (compatibility only)
};

enum class BodySplit {
    agrol,      // upper {3,6,9,12,13,14,15,16,17,18,19,20,21}, lower {0,1,2,4,5,7,8,10,11} (the default)
    avatar_jlm, // upper {0,3,6,9,12,...,21}, lower {1,2,4,5,7,8,10,11}
};

inline std::vector<int> all_joints() {
    std::vector<int> j(kNumJoints);
    for (int i = 0; i < kNumJoints; ++i) j[static_cast<size_t>(i)] = i;
    return j;
}
// The 21 body joints below the root (AGRoL's pose_body, used by its MPJRE).
inline std::vector<int> body_joints_without_root() {
    std::vector<int> j;
    for (int i = 1; i < kNumJoints; ++i) j.push_back(i);
    return j;
}
inline std::vector<int> hand_joints() { return {kLeftWristJoint, kRightWristJoint}; }
inline std::vector<int> root_joints() { return {kPelvisJoint}; }
inline std::vector<int> foot_joints() { return {10, 11}; }

inline std::vector<int> legs_joints(LegsJointSet set) {
    switch (set) {
        case LegsJointSet::knees_ankles: return {4, 5, 7, 8};
        case LegsJointSet::paper_code: return {4, 5, 6, 7};
    }
    fail("legs_joints: unknown LegsJointSet value ", static_cast<int>(set));
}

inline std::vector<int> upper_body_joints(BodySplit split) {
    switch (split) {
        case BodySplit::agrol: return {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
        case BodySplit::avatar_jlm: return {0, 3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
    }
    fail("upper_body_joints: unknown BodySplit value ", static_cast<int>(split));
}

inline std::vector<int> lower_body_joints(BodySplit split) {
    switch (split) {
        case BodySplit::agrol: return {0, 1, 2, 4, 5, 7, 8, 10, 11};
        case BodySplit::avatar_jlm: return {1, 2, 4, 5, 7, 8, 10, 11};
    }
    fail("lower_body_joints: unknown BodySplit value ", static_cast<int>(split));
}

}  // namespace sparsepose::eval
