#pragma once
// The predicted and true motion of every evaluated sequence, as files (docs/predictions_format.md):
// DIR/<model>/<i>_<sequence>.npz (float32 arrays pred_rotations [N, 22, 3, 3], true_rotations, pred_joints
// [N, 22, 3], true_joints, head [N, 3]) and DIR/<model>/index.json. `sparsepose view` reads them
// (io/viewer_motion.hpp).
#include <cctype>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/npz.hpp"
#include "evaluate.hpp"

namespace sparsepose::eval {

// A name made safe for a file name: every character but letters, digits, '-', '_' and '.' becomes '_'.
inline std::string file_safe_name(const std::string& s) {
    std::string o;
    for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '_';
    return o;
}

inline io::NpyArray float32_array(const Tensor<double>& t) {
    std::vector<float> v(static_cast<size_t>(t.numel()));
    for (int64_t i = 0; i < t.numel(); ++i) v[static_cast<size_t>(i)] = static_cast<float>(t[i]);
    return io::make_npy(t.shape().to_vector(), v.data());
}

// Writes DIR/<model>/<i>_<sequence>.npz + DIR/<model>/index.json (docs/predictions_format.md).
inline void write_predictions(const std::string& dir, const ModelResult& r, const std::vector<EvalSequence>& seqs) {
    const std::string mdir = dir + "/" + file_safe_name(r.name);
    std::filesystem::create_directories(mdir);
    nlohmann::json index = {{"format", "sparsepose-predictions"}, {"version", 1}, {"model", r.name}, {"fps", 30.0},
                            {"sequences", nlohmann::json::array()}};
    for (size_t i = 0; i < r.predictions.size(); ++i) {
        const EvalSequence& s = seqs[i];
        const std::string file = std::to_string(i) + "_" + file_safe_name(s.name) + ".npz";
        io::write_npz(mdir + "/" + file, {{"pred_rotations", float32_array(r.predictions[i].pred.rotations)},
                                          {"true_rotations", float32_array(s.truth.rotations)},
                                          {"pred_joints", float32_array(r.predictions[i].pred.positions)},
                                          {"true_joints", float32_array(s.truth.positions)},
                                          {"head", float32_array(s.head)}});
        index["sequences"].push_back({{"name", s.name}, {"file", file}, {"frames", s.frames()}, {"fps", s.fps}});
    }
    std::ofstream f(mdir + "/index.json");
    f << index.dump(1) << "\n";
    if (!f) fail("predictions: writing ", mdir, "/index.json failed");
}

}  // namespace sparsepose::eval
