#pragma once
// The motions the HTML viewer plays (docs/viewer.md): joint world positions per frame plus the tree.
//
//   ViewerMotion m = load_viewer_motion("walk.bvh", ViewerRole::truth);          // a BVH
//   ViewerMotion p = load_viewer_motion("0_seq.npz", ViewerRole::pred);          // pred_joints
//   ViewerPair pair = match_viewer_motions(p, m);   // same skeleton, common frame count, errors in cm
//
// Shapes: positions [frames, joints, 3] meters, Y up; parents [joints] (-1 for the root).
// Sources:
//   .bvh  read_bvh + bvh_world_positions times `bvh_scale` (file units -> meters; 1 for our own
//         files, 0.01 for centimeter files). If the hierarchy contains all 22 SMPL joint names (the
//         skeleton table's, as our writer names them), those 22 are taken in SMPL order with SMPL's
//         parents; otherwise the file's whole hierarchy (End Sites excluded).
//   .npz  a prediction file of `sparsepose eval --save-predictions` (docs/predictions_format.md):
//         role pred reads `pred_joints`, role truth reads `true_joints` ([N, 22, 3]); frame rate
//         `npz_fps` if set, else the file's entry in the `index.json` beside it, else 30 (the dataset
//         rate).
// Matching two motions: the frame count becomes the shorter one's (with a notice); the joint trees
// must be the same (count and parents), else an error saying what differs. Per-frame error = mean
// over joints of |pred - truth|, in cm.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "bvh_reader.hpp"
#include "input_file.hpp"
#include "npz.hpp"

namespace sparsepose::io {

enum class ViewerRole { pred, truth };

struct ViewerMotion {
    std::string source;              // path (and array) it came from, for messages and the page
    std::vector<std::string> names;  // [J]
    std::vector<int> parents;        // [J]
    double fps = 30;
    int64_t frames = 0;
    std::vector<double> positions;   // [frames, J, 3] meters
    int joints() const { return static_cast<int>(parents.size()); }
};

struct ViewerLoadOptions {
    double bvh_scale = 1.0;  // BVH file units -> meters
    double npz_fps = 0;      // frame rate of prediction files; 0: from index.json beside the file, else 30
};

namespace detail {
inline bool ends_with_ci(const std::string& s, const std::string& suffix) {
    if (s.size() < suffix.size()) return false;
    for (size_t i = 0; i < suffix.size(); ++i)
        if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i]) return false;
    return true;
}

// The "fps" of `path`'s entry in the index.json beside it (docs/predictions_format.md), else 30 (no index,
// or no entry for the file). An index that is not valid JSON, or an entry whose fps is not a frame rate
// in (0, 1000], is an error naming the index (a wrong playback rate would mislead silently).
inline double predictions_index_fps(const std::string& path) {
    const std::filesystem::path p(path);
    const std::filesystem::path index = p.parent_path() / "index.json";
    std::error_code ec;
    if (!std::filesystem::exists(index, ec)) return 30.0;
    const std::string where = index.string();
    const nlohmann::json j = read_json_strict(where, "viewer: predictions index", kMaxTextInputBytes);
    if (!j.is_object() || !j.contains("sequences") || !j.at("sequences").is_array())
        fail("viewer: predictions index ", where, ": expected an object with a 'sequences' list");
    for (const auto& s : j.at("sequences")) {
        if (!s.is_object() || !s.contains("file") || !s.at("file").is_string() ||
            s.at("file").get<std::string>() != p.filename().string())
            continue;
        const nlohmann::json fps = s.contains("fps") ? s.at("fps") : nlohmann::json();
        if (fps.is_null()) return 30.0;
        if (!fps.is_number() || !(fps.get<double>() > 0 && fps.get<double>() <= 1000))
            fail("viewer: predictions index ", where, ": the entry of '", p.filename().string(), "' has fps ", fps.dump(),
                 "; expected a frame rate in (0, 1000]");
        return fps.get<double>();
    }
    return 30.0;
}

}  // namespace detail

inline ViewerMotion viewer_motion_from_bvh(const BvhMotion& bvh, double scale) {
    const Tensor<double> p = bvh_world_positions(bvh, scale);
    ViewerMotion m;
    m.source = bvh.path;
    m.fps = bvh.fps();
    m.frames = bvh.frames;
    std::vector<int> pick;
    bool smpl = true;
    for (int j = 0; j < body::kNumJoints && smpl; ++j) {
        pick.push_back(bvh.find_joint(body::joint_name(j)));
        smpl = pick.back() >= 0;
    }
    if (!smpl) {
        pick.clear();
        for (int j = 0; j < bvh.num_joints(); ++j) pick.push_back(j);
        m.names = bvh.names;
        m.parents = bvh.parents;
    } else {
        for (int j = 0; j < body::kNumJoints; ++j) {
            m.names.push_back(body::joint_name(j));
            m.parents.push_back(body::joint_parent(j));
        }
    }
    const int J = bvh.num_joints(), K = static_cast<int>(pick.size());
    m.positions.resize(static_cast<size_t>(m.frames * K * 3));
    for (int64_t f = 0; f < m.frames; ++f)
        for (int k = 0; k < K; ++k)
            for (int a = 0; a < 3; ++a)
                m.positions[static_cast<size_t>((f * K + k) * 3 + a)] = p[(f * J + pick[static_cast<size_t>(k)]) * 3 + a];
    return m;
}

inline ViewerMotion load_viewer_motion(const std::string& path, ViewerRole role, const ViewerLoadOptions& opt = {}) {
    const char* role_name = role == ViewerRole::pred ? "pred" : "truth";
    if (detail::ends_with_ci(path, ".bvh")) return viewer_motion_from_bvh(read_bvh(path), opt.bvh_scale);
    if (!detail::ends_with_ci(path, ".npz"))
        fail("viewer: --", role_name, " ", path, ": expected a .bvh file or a prediction file (.npz)");
    if (!(opt.npz_fps >= 0) || !std::isfinite(opt.npz_fps)) fail("viewer: fps must be positive, got ", opt.npz_fps);
    NpzFile f(path);
    const std::string key = role == ViewerRole::pred ? "pred_joints" : "true_joints";
    if (!f.contains(key))
        fail("viewer: --", role_name, " ", path, ": no array '", key,
             "' (a prediction file of `sparsepose eval --save-predictions` has pred_joints and true_joints)");
    const NpyArray a = f.read(key);
    if (!a.is_numeric() || a.shape.size() != 3 || a.shape[1] != body::kNumJoints || a.shape[2] != 3)
        fail("viewer: ", path, ": array '", key, "' has shape ", a.shape_str(), " (", a.dtype, "); expected [N, 22, 3]");
    if (a.shape[0] < 1) fail("viewer: ", path, ": array '", key, "' has no frames");
    ViewerMotion m;
    m.source = path + ":" + key;
    m.fps = opt.npz_fps > 0 ? opt.npz_fps : detail::predictions_index_fps(path);
    m.frames = a.shape[0];
    m.positions = a.to_double();
    for (size_t i = 0; i < m.positions.size(); ++i)
        if (!std::isfinite(m.positions[i]))
            fail("viewer: ", path, ": array '", key, "' frame ", i / (3 * body::kNumJoints), " joint ",
                 (i / 3) % body::kNumJoints, " is not finite");
    for (int j = 0; j < body::kNumJoints; ++j) {
        m.names.push_back(body::joint_name(j));
        m.parents.push_back(body::joint_parent(j));
    }
    return m;
}

struct ViewerPair {
    ViewerMotion pred, truth;      // both cut to `frames`
    int64_t frames = 0;
    std::vector<double> error_cm;  // [frames] mean joint distance
    double mean_error_cm = 0;
    std::string notice;            // empty, or what was adjusted (frame counts)
};

inline ViewerPair match_viewer_motions(ViewerMotion pred, ViewerMotion truth) {
    if (pred.joints() != truth.joints())
        fail("viewer: pred (", pred.source, ") has ", pred.joints(), " joints, truth (", truth.source, ") has ",
             truth.joints(),
             " joints; the viewer needs the same skeleton on both sides (a BVH is mapped to SMPL only when it names all "
             "22 SMPL joints)");
    for (int j = 0; j < pred.joints(); ++j)
        if (pred.parents[static_cast<size_t>(j)] != truth.parents[static_cast<size_t>(j)])
            fail("viewer: pred and truth have ", pred.joints(), " joints but different trees: joint ", j, " ('",
                 pred.names[static_cast<size_t>(j)], "') has parent ", pred.parents[static_cast<size_t>(j)], " in pred and ",
                 truth.parents[static_cast<size_t>(j)], " in truth");
    ViewerPair out;
    out.frames = std::min(pred.frames, truth.frames);
    if (pred.frames != truth.frames)
        out.notice = "pred has " + std::to_string(pred.frames) + " frames and truth " + std::to_string(truth.frames) +
                     "; showing the first " + std::to_string(out.frames);
    if (std::fabs(pred.fps - truth.fps) > 1e-6 * std::max(pred.fps, truth.fps)) {
        if (!out.notice.empty()) out.notice += "; ";
        char buf[160];
        std::snprintf(buf, sizeof buf, "frame rates differ (pred %.4g fps, truth %.4g fps); frames are paired by index", pred.fps,
                      truth.fps);
        out.notice += buf;
    }
    const size_t J = static_cast<size_t>(pred.joints());
    pred.positions.resize(static_cast<size_t>(out.frames) * J * 3);
    truth.positions.resize(static_cast<size_t>(out.frames) * J * 3);
    pred.frames = truth.frames = out.frames;
    out.error_cm.resize(static_cast<size_t>(out.frames));
    double total = 0;
    for (size_t f = 0; f < static_cast<size_t>(out.frames); ++f) {
        double e = 0;
        for (size_t j = 0; j < J; ++j) {
            double d2 = 0;
            for (size_t a = 0; a < 3; ++a) {
                const double d = pred.positions[(f * J + j) * 3 + a] - truth.positions[(f * J + j) * 3 + a];
                d2 += d * d;
            }
            e += std::sqrt(d2);
        }
        out.error_cm[f] = 100.0 * e / static_cast<double>(J);
        total += out.error_cm[f];
    }
    out.mean_error_cm = out.frames > 0 ? total / static_cast<double>(out.frames) : 0.0;
    out.pred = std::move(pred);
    out.truth = std::move(truth);
    return out;
}

}  // namespace sparsepose::io
