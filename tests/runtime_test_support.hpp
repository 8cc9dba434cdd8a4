#pragma once
// Shared helpers of the runtime tests: a tiny random-weights tracker model and a real AMASS recording
// (data/amass_smplh/skel__CMU_01_01.npz, CMU 01_01, bundled with the repository: data/README.md) resampled to
// 30 fps, moved to the internal Y-up frame and run through FK with the neutral body.
#include <memory>
#include <string>
#include <vector>

#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/resample.hpp>
#include <sparsepose/data/sparse_signals.hpp>
#include <sparsepose/data/y_up.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/model/sequence_model.hpp>
#include <sparsepose/model/sparse_encoder.hpp>
#include <sparsepose/runtime/model_bundle.hpp>
#include <sparsepose/runtime/tracker.hpp>

namespace rt_test {

using namespace sparsepose;

// The window of data/models/tiny_tracker.safetensors (the C example and the C API test use that file).
inline constexpr int64_t kTinyModelWindow = 8;

inline model::Config tiny_config(int64_t window, bool embedding = true) {
    nlohmann::json j = nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "tiny-tracker", "seed": 11,
      "model": {"prior": {"d_model": 8, "layers": 1, "heads": 2, "feedforward": 16},
                "sparse": {"d_model": 8, "layers": 1, "heads": 2, "feedforward": 16},
                "embedding_dim": 4, "sequence": {"hidden": 8, "layers": 2}},
      "loss": {"warmup": 2}})");
    j["window"] = window;
    j["model"]["sequence"]["motion_embedding"] = embedding;
    return model::parse_config(j, "tiny-tracker");
}

// Random-init models and a borrowed bundle (the models live as long as this object).
struct TinyModel {
    model::Config cfg;
    std::unique_ptr<model::SequenceModel<float>> seq;
    std::unique_ptr<model::SparseMotionEncoder<float>> enc;
    runtime::ModelBundle bundle;
    explicit TinyModel(int64_t window, bool embedding = true) : cfg(tiny_config(window, embedding)) {
        seq = std::make_unique<model::SequenceModel<float>>(cfg);
        if (embedding) enc = std::make_unique<model::SparseMotionEncoder<float>>(cfg);
        bundle = runtime::borrow_model_bundle(*seq, cfg, enc.get(), embedding ? &cfg : nullptr);
    }
};

// FK of a real recording, internal frame: global rotations [n, 22, 9], positions [n, 22, 3].
struct Recording {
    int64_t n = 0;
    std::vector<double> G, P;
    const double* rot(int64_t t, int j) const { return G.data() + (t * 22 + j) * 9; }
    const double* pos(int64_t t, int j) const { return P.data() + (t * 22 + j) * 3; }
    // The three device poses of frame t (the joints themselves: zero offsets).
    runtime::DevicePose device(int64_t t, int k) const {
        const int j = body::kTrackedJoints[k];
        return runtime::DevicePose::from_matrix(pos(t, j), rot(t, j));
    }
    // Raw sparse signals [n, 54] as float (what eval reads from a prepared dataset).
    Tensor<float> sparse() const {
        const Tensor<double> X = data::sparse_signals<double>(G.data(), P.data(), n, data::SignalLayout::paper);
        Tensor<float> f(Shape{n, 54});
        for (int64_t i = 0; i < n * 54; ++i) f[i] = static_cast<float>(X[i]);
        return f;
    }
};

inline std::string source_dir() { return SPARSEPOSE_SOURCE_DIR; }

// FK of a bundled AMASS file (default: CMU 01_01, a training clip of the default split), resampled to 30 fps.
inline Recording amass_recording(int64_t frames, int64_t first = 0,
                                 const std::string& file = "data/amass_smplh/skel__CMU_01_01.npz") {
    data::Motion m = data::load_amass(source_dir() + "/" + file, file);
    m = data::resample_interpolate(m, 30.0);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
    data::to_y_up(m, J0);
    Recording r;
    r.n = std::min<int64_t>(frames, m.frames() - first);
    r.G.resize(static_cast<size_t>(r.n * 22 * 9));
    r.P.resize(static_cast<size_t>(r.n * 22 * 3));
    body::forward_kinematics_axis_angle<double>(m.poses.data() + first * 66, 66, m.trans.data() + first * 3, r.n, sk.data(),
                                                r.G.data(), r.P.data());
    return r;
}

}  // namespace rt_test
