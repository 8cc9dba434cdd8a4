#pragma once
// BVH export of the 22-joint SMPL body (docs/bvh.md).
//
// Shapes:
//   local_rotations   [N, 22, 3, 3]  joint 0 = root orientation in the world, the others relative to
//                                    their parent; row-major (body/forward_kinematics.hpp)
//   root_translation  [N, 3]         the pelvis WORLD position in meters (= J[0] + trans of FK)
// Internal Y-up frame, meters. The file:
//   - hierarchy: the SMPL tree with the skeleton table's names (pelvis ... right_wrist), OFFSET of a
//     joint = rest joint - rest parent (times `scale`); the root's OFFSET is 0 0 0 and its position
//     channels carry the pelvis world position, so readers that add the root OFFSET and readers that
//     take the channels as absolute (Blender) agree;
//   - the root has 6 channels "Xposition Yposition Zposition" + 3 rotations, every other joint the 3
//     rotations, in `rotation_order` (default ZYX: "Zrotation Yrotation Xrotation", R = Rz Ry Rx),
//     degrees, decomposed gimbal-safely (body/euler.hpp);
//   - an End Site below each leaf (feet, head, wrists) at half the leaf's own bone (parent -> leaf),
//     the length viewers draw for the last segment;
//   - Frame Time = 1 / fps; Y up; units = meters times `scale` (1 by default).
// The file is written to PATH.tmp and renamed, so a failed write leaves no half file at PATH.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <ostream>
#include <sstream>
#include <string>

#include "../body/euler.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"

namespace sparsepose::io {

struct BvhWriteOptions {
    double scale = 1.0;                // file units per meter (100: centimeters)
    std::string rotation_order = "ZYX";  // any Tait-Bryan order: the CHANNELS order of every joint
    int decimals = 6;                  // digits after the point for positions and angles (degrees)
};

namespace detail {

inline void bvh_check_inputs(const char* what, const Tensor<double>& L, const Tensor<double>& t, double fps,
                             const BvhWriteOptions& opt) {
    if (!L.defined() || L.shape().rank() != 4 || L.shape()[1] != body::kNumJoints || L.shape()[2] != 3 ||
        L.shape()[3] != 3)
        fail(what, ": local rotations must be [N, 22, 3, 3], got ", L.defined() ? L.shape().str() : "undefined");
    const int64_t n = L.shape()[0];
    if (!t.defined() || t.shape().rank() != 2 || t.shape()[0] != n || t.shape()[1] != 3)
        fail(what, ": root translation must be [", n, ", 3] to match the rotations ", L.shape().str(), ", got ",
             t.defined() ? t.shape().str() : "undefined");
    if (n < 1) fail(what, ": no frames to write (rotations ", L.shape().str(), ")");
    if (!(fps > 0) || !std::isfinite(fps)) fail(what, ": fps must be positive and finite, got ", fps);
    if (!(opt.scale > 0) || !std::isfinite(opt.scale)) fail(what, ": scale must be positive and finite, got ", opt.scale);
    if (opt.decimals < 1 || opt.decimals > 15) fail(what, ": decimals must be in [1, 15], got ", opt.decimals);
    for (int64_t f = 0; f < n; ++f) {
        for (int k = 0; k < 3; ++k)
            if (!std::isfinite(t[3 * f + k])) fail(what, ": root translation of frame ", f, " is not finite");
        for (int j = 0; j < body::kNumJoints; ++j) {
            Eigen::Map<const body::Mat3<double>> R(L.data() + 9 * (body::kNumJoints * f + j));
            for (int e = 0; e < 9; ++e)
                if (!std::isfinite(R.data()[e]))
                    fail(what, ": frame ", f, " joint ", j, " (", body::joint_name(j), ") has a non-finite rotation");
            const double orth = (R.transpose() * R - body::Mat3<double>::Identity()).cwiseAbs().maxCoeff();
            if (orth > 1e-4 || R.determinant() < 0)
                fail(what, ": frame ", f, " joint ", j, " (", body::joint_name(j),
                     ") is not a rotation matrix (|R^T R - I| = ", orth, ", det ", R.determinant(), ")");
        }
    }
}

inline std::string bvh_number(double v, int decimals) {
    if (std::fabs(v) < 0.5 * std::pow(10.0, -decimals)) v = 0.0;  // no "-0.000000"
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
    return buf;
}

inline const char* bvh_axis_channel(int axis) {
    return axis == 0 ? "Xrotation" : axis == 1 ? "Yrotation" : "Zrotation";
}

}  // namespace detail

// Writes the BVH text to `os` (see the header comment). `what` names the destination in errors.
inline void write_bvh(std::ostream& os, const body::Skeleton& skeleton, const Tensor<double>& local_rotations,
                      const Tensor<double>& root_translation, double fps, const BvhWriteOptions& opt = {},
                      const std::string& what = "write_bvh") {
    detail::bvh_check_inputs(what.c_str(), local_rotations, root_translation, fps, opt);
    const body::EulerOrder order = body::EulerOrder::parse(opt.rotation_order);
    const int J = body::kNumJoints;
    const int64_t n = local_rotations.shape()[0];
    const int d = opt.decimals;
    std::string rot_channels;
    for (int a : order.axes) rot_channels += std::string(" ") + detail::bvh_axis_channel(a);

    bool has_child[body::kNumJoints] = {};
    for (int j = 1; j < J; ++j) has_child[body::joint_parent(j)] = true;
    std::ostringstream out;
    out << "HIERARCHY\n";
    // Depth-first over the tree: children in index order.
    auto emit = [&](auto&& self, int j, int depth) -> void {
        const std::string ind(static_cast<size_t>(depth), '\t');
        const int p = body::joint_parent(j);
        out << ind << (p < 0 ? "ROOT " : "JOINT ") << body::joint_name(j) << "\n" << ind << "{\n";
        out << ind << "\tOFFSET";
        for (int k = 0; k < 3; ++k)
            out << " " << detail::bvh_number(p < 0 ? 0.0 : opt.scale * (skeleton.joint(j, k) - skeleton.joint(p, k)), d);
        out << "\n" << ind << "\tCHANNELS " << (p < 0 ? "6 Xposition Yposition Zposition" : "3") << rot_channels << "\n";
        for (int c = 1; c < J; ++c)
            if (body::joint_parent(c) == j) self(self, c, depth + 1);
        if (!has_child[j]) {
            out << ind << "\tEnd Site\n" << ind << "\t{\n" << ind << "\t\tOFFSET";
            for (int k = 0; k < 3; ++k)
                out << " "
                    << detail::bvh_number(p < 0 ? 0.0 : 0.5 * opt.scale * (skeleton.joint(j, k) - skeleton.joint(p, k)), d);
            out << "\n" << ind << "\t}\n";
        }
        out << ind << "}\n";
    };
    emit(emit, 0, 0);
    out << "MOTION\nFrames: " << n << "\n";
    char ft[64];
    std::snprintf(ft, sizeof ft, "%.10g", 1.0 / fps);
    out << "Frame Time: " << ft << "\n";
    // Channel values follow the hierarchy's depth-first order.
    int dfs[body::kNumJoints], count = 0;
    auto visit = [&](auto&& self, int j) -> void {
        dfs[count++] = j;
        for (int c = 1; c < J; ++c)
            if (body::joint_parent(c) == j) self(self, c);
    };
    visit(visit, 0);
    constexpr double kDeg = 180.0 / 3.14159265358979323846;
    for (int64_t f = 0; f < n; ++f) {
        for (int k = 0; k < 3; ++k) out << (k ? " " : "") << detail::bvh_number(opt.scale * root_translation[3 * f + k], d);
        for (int m = 0; m < J; ++m) {
            const int j = dfs[m];
            const body::Mat3<double> R = Eigen::Map<const body::Mat3<double>>(local_rotations.data() + 9 * (J * f + j));
            const std::array<double, 3> a = body::matrix_to_euler<double>(R, order);
            for (int k = 0; k < 3; ++k) out << " " << detail::bvh_number(a[static_cast<size_t>(k)] * kDeg, d);
        }
        out << "\n";
    }
    os << out.str();
    if (!os) fail(what, ": write failed");
}

// Writes PATH (via PATH.tmp + rename). Errors name the path.
inline void write_bvh(const std::string& path, const body::Skeleton& skeleton, const Tensor<double>& local_rotations,
                      const Tensor<double>& root_translation, double fps, const BvhWriteOptions& opt = {}) {
    const std::string what = "write_bvh " + path;
    std::ostringstream text;
    write_bvh(text, skeleton, local_rotations, root_translation, fps, opt, what);
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        if (!f) fail(what, ": cannot open ", tmp, " for writing");
        const std::string s = text.str();
        f.write(s.data(), static_cast<std::streamsize>(s.size()));
        f.close();
        if (!f) {
            std::remove(tmp.c_str());
            fail(what, ": writing ", tmp, " failed (disk full?)");
        }
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        fail(what, ": cannot rename ", tmp, " to ", path);
    }
}

}  // namespace sparsepose::io
