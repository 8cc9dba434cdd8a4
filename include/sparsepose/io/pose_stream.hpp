#pragma once
// JSON pose stream (JSON Lines, docs/pose_stream.md): one header object, then one object per frame.
//
//   {"format":"sparsepose-pose-stream","version":1,"joints":["pelvis",...],"parents":[-1,0,...],
//    "frame":"y_up","units":"m","quaternion":"xyzw"}
//   {"t":0.0333,"root":[x,y,z],"rot":[[x,y,z,w] x 22],"pos":[[x,y,z] x 22]}
//
// Per frame (PoseFrame): time t (seconds), root translation [3] (the pelvis world position, meters),
// 22 local joint rotations as unit quaternions (x, y, z, w) (joint 0 = root orientation in the world,
// the others relative to the parent; w >= 0), 22 global joint positions [22][3] (meters). Internal
// Y-up frame unless the producer converted it (the header's "frame" says which).
// Numbers are written in the shortest form that reads back to the same double (nlohmann-json), so a
// write -> read round trip is exact. Non-finite values cannot be written (JSON has no NaN): error.
#include <array>
#include <cmath>
#include <istream>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "../body/forward_kinematics.hpp"
#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"

namespace sparsepose::io {

struct PoseFrame {
    double time = 0;
    std::array<double, 3> root_translation{};
    std::array<std::array<double, 4>, body::kNumJoints> local_quaternions{};  // (x, y, z, w)
    std::array<std::array<double, 3>, body::kNumJoints> global_positions{};
};

// A frame from local rotation matrices [22 * 9] (row-major) and the pelvis world position [3]; the
// global positions are FK with `skeleton`: the pelvis at root_translation (trans = root - J[0]).
inline PoseFrame make_pose_frame(double time, const double* local_rotations, const double* root_translation,
                                 const body::Skeleton& skeleton) {
    PoseFrame f;
    f.time = time;
    double trans[3], joints[3 * body::kNumJoints];
    for (int k = 0; k < 3; ++k) {
        f.root_translation[static_cast<size_t>(k)] = root_translation[k];
        trans[k] = root_translation[k] - skeleton.joint(0, k);
    }
    body::forward_kinematics_frame<double>(local_rotations, trans, skeleton.data(), nullptr, joints);
    for (int j = 0; j < body::kNumJoints; ++j) {
        const body::Quat<double> q =
            body::matrix_to_quaternion<double>(Eigen::Map<const body::Mat3<double>>(local_rotations + 9 * j));
        f.local_quaternions[static_cast<size_t>(j)] = {q[1], q[2], q[3], q[0]};
        for (int k = 0; k < 3; ++k) f.global_positions[static_cast<size_t>(j)][static_cast<size_t>(k)] = joints[3 * j + k];
    }
    return f;
}

class PoseStreamWriter {
public:
    // Writes the header line at once. `frame` names the coordinate frame of the values.
    explicit PoseStreamWriter(std::ostream& os, const std::string& frame = "y_up") : os_(os) {
        nlohmann::json h;
        h["format"] = "sparsepose-pose-stream";
        h["version"] = 1;
        h["joints"] = nlohmann::json::array();
        h["parents"] = nlohmann::json::array();
        for (int j = 0; j < body::kNumJoints; ++j) {
            h["joints"].push_back(body::joint_name(j));
            h["parents"].push_back(body::joint_parent(j));
        }
        h["frame"] = frame;
        h["units"] = "m";
        h["quaternion"] = "xyzw";
        os_ << h.dump() << '\n';
        if (!os_) fail("pose stream: writing the header failed");
    }

    void write(const PoseFrame& f) {
        auto finite = [&](double v, const char* field) {
            if (!std::isfinite(v)) fail("pose stream: frame ", frames_, " (t = ", f.time, "): field '", field, "' has a non-finite value ", v);
            return v;
        };
        nlohmann::json j;
        j["t"] = finite(f.time, "t");
        j["root"] = nlohmann::json::array();
        for (double v : f.root_translation) j["root"].push_back(finite(v, "root"));
        j["rot"] = nlohmann::json::array();
        for (const auto& q : f.local_quaternions) {
            nlohmann::json a = nlohmann::json::array();
            for (double v : q) a.push_back(finite(v, "rot"));
            j["rot"].push_back(a);
        }
        j["pos"] = nlohmann::json::array();
        for (const auto& p : f.global_positions) {
            nlohmann::json a = nlohmann::json::array();
            for (double v : p) a.push_back(finite(v, "pos"));
            j["pos"].push_back(a);
        }
        os_ << j.dump() << '\n';
        os_.flush();
        if (!os_) fail("pose stream: writing frame ", frames_, " failed");
        ++frames_;
    }
    int64_t frames_written() const { return frames_; }

private:
    std::ostream& os_;
    int64_t frames_ = 0;
};

// Reads a stream written by PoseStreamWriter (the header is checked on construction). Errors name
// the line and the field.
class PoseStreamReader {
public:
    explicit PoseStreamReader(std::istream& is, const std::string& what = "pose stream") : is_(is), what_(what) {
        nlohmann::json h;
        if (!next_json(h)) fail(what_, ": empty stream (no header line)");
        if (!h.is_object() || !h.contains("format") || h["format"] != "sparsepose-pose-stream")
            fail(what_, ":", line_, ": the first line is not a sparsepose-pose-stream header");
        if (!h.contains("version") || !h["version"].is_number_integer())
            fail(what_, ":", line_, ": header field 'version' must be an integer");
        if (h["version"] != 1) fail(what_, ":", line_, ": unsupported version ", h["version"].dump(), " (expected 1)");
        if (!h.contains("joints") || !h["joints"].is_array() || h["joints"].size() != body::kNumJoints)
            fail(what_, ":", line_, ": header field 'joints' must list ", body::kNumJoints, " names");
        if (h.contains("frame")) {
            if (!h["frame"].is_string()) fail(what_, ":", line_, ": header field 'frame' must be a string, got ", h["frame"].dump());
            frame_ = h["frame"].get<std::string>();
        }
    }
    const std::string& frame() const { return frame_; }

    // false at the end of the stream.
    bool read(PoseFrame& f) {
        nlohmann::json j;
        if (!next_json(j)) return false;
        if (!j.is_object()) fail(what_, ":", line_, ": a frame must be a JSON object");
        auto num = [&](const nlohmann::json& v, const char* field) {
            if (!v.is_number()) fail(what_, ":", line_, ": field '", field, "' has a non-number ", v.dump());
            return v.get<double>();
        };
        auto arr = [&](const char* field, size_t n) -> const nlohmann::json& {
            if (!j.contains(field) || !j[field].is_array() || j[field].size() != n)
                fail(what_, ":", line_, ": field '", field, "' must be an array of ", n);
            return j[field];
        };
        if (!j.contains("t")) fail(what_, ":", line_, ": field 't' is missing");
        f.time = num(j["t"], "t");
        const auto& root = arr("root", 3);
        for (size_t k = 0; k < 3; ++k) f.root_translation[k] = num(root[k], "root");
        const auto& rot = arr("rot", body::kNumJoints);
        const auto& pos = arr("pos", body::kNumJoints);
        for (size_t i = 0; i < static_cast<size_t>(body::kNumJoints); ++i) {
            if (!rot[i].is_array() || rot[i].size() != 4) fail(what_, ":", line_, ": field 'rot' entry ", i, " must be [x, y, z, w]");
            if (!pos[i].is_array() || pos[i].size() != 3) fail(what_, ":", line_, ": field 'pos' entry ", i, " must be [x, y, z]");
            for (size_t k = 0; k < 4; ++k) f.local_quaternions[i][k] = num(rot[i][k], "rot");
            for (size_t k = 0; k < 3; ++k) f.global_positions[i][k] = num(pos[i][k], "pos");
        }
        return true;
    }

private:
    bool next_json(nlohmann::json& out) {
        std::string s;
        while (std::getline(is_, s)) {
            ++line_;
            if (!s.empty() && s.back() == '\r') s.pop_back();
            if (s.find_first_not_of(" \t") == std::string::npos) continue;
            try {
                out = nlohmann::json::parse(s);
            } catch (const nlohmann::json::exception& e) {
                fail(what_, ":", line_, ": not valid JSON (", e.what(), ")");
            }
            return true;
        }
        return false;
    }
    std::istream& is_;
    std::string what_;
    std::string frame_;
    int line_ = 0;
};

}  // namespace sparsepose::io
