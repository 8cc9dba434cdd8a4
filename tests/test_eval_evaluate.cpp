// eval/evaluate.hpp (causal prediction + metric columns) and model/baselines.hpp (mean-pose baseline).
// Where expected numbers come from:
//  - causal prediction: an independent per-frame construction of the padded window (written out below)
//    run through SequenceModel::forward at batch 1, compared with the batched predictor; causality by
//    changing future frames;
//  - metrics of a perfect prediction are 0 by definition; frame counts of the full-history column by
//    hand (N - 59);
//  - mean-pose baseline: a constructed dataset whose frames all share one body pose (hand: the mean is
//    that pose), and a two-frame mean worked out by hand.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/eval/evaluate.hpp>
#include <sparsepose/model/baselines.hpp>
#include <sparsepose/model/config.hpp>
#include "test_util.hpp"

namespace test_eval_evaluate {
using namespace sparsepose_test;

using namespace sparsepose;

namespace {

model::Config tiny_config(bool embedding) {
    nlohmann::json j = nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "t", "seed": 5, "window": 6,
      "model": {"prior": {"d_model": 8, "layers": 1, "heads": 2, "feedforward": 16},
                "sparse": {"d_model": 8, "layers": 1, "heads": 2, "feedforward": 16},
                "embedding_dim": 4, "sequence": {"hidden": 8, "layers": 2}},
      "loss": {"warmup": 2}})");
    j["model"]["sequence"]["motion_embedding"] = embedding;
    return model::parse_config(j, "tiny-test");
}

// A synthetic sequence: smooth random local rotations, FK with the neutral body, sparse signals from FK.
data::SequenceData synthetic_sequence(const std::string& name, int64_t n, uint64_t seed, bool constant_pose = false) {
    Rng rng(seed);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    Tensor<double> local(Shape{n, 22, 3, 3}), trans(Shape{n, 3});
    std::vector<double> base(66), rate(66);
    for (auto& b : base) b = 0.4 * rng.normal();
    for (auto& r : rate) r = constant_pose ? 0.0 : 0.05 * rng.normal();
    for (int64_t t = 0; t < n; ++t) {
        for (int j = 0; j < 22; ++j) {
            double aa[3];
            for (int k = 0; k < 3; ++k) aa[k] = base[static_cast<size_t>(3 * j + k)] + rate[static_cast<size_t>(3 * j + k)] * t;
            double* R = local.data() + (t * 22 + j) * 9;
            body::axis_angle_to_matrix<double>(aa, R);
            if (j == 0 && constant_pose) {  // the body turns about +Y (heading changes), the pose is fixed
                double yaw[3] = {0, 0.3 * static_cast<double>(t), 0}, Y[9];
                body::axis_angle_to_matrix<double>(yaw, Y);
                Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> Rm(R);
                const Eigen::Matrix3d turned = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(Y) * Rm;
                Rm = turned;
            }
        }
        for (int k = 0; k < 3; ++k) trans[t * 3 + k] = 0.01 * t * (k + 1);
    }
    const body::FkTensors<double> fk = body::forward_kinematics<double>(local, trans, sk);
    const Tensor<double> X = data::sparse_signals<double>(fk.rotations, fk.positions, data::SignalLayout::paper);
    data::SequenceData s;
    s.record.name = name;
    s.record.frames = n;
    s.record.fps = 30.0;
    std::vector<float> r6(static_cast<size_t>(n * 22 * 6)), sp(static_cast<size_t>(n * 54)), jt(static_cast<size_t>(n * 66)),
        tr(static_cast<size_t>(n * 3));
    for (int64_t i = 0; i < n * 22; ++i) {
        double x[6];
        body::matrix_to_rot6d<double>(local.data() + i * 9, x, body::Rot6dLayout::columns);
        for (int k = 0; k < 6; ++k) r6[static_cast<size_t>(i * 6 + k)] = static_cast<float>(x[k]);
    }
    for (int64_t i = 0; i < n * 54; ++i) sp[static_cast<size_t>(i)] = static_cast<float>(X[i]);
    for (int64_t i = 0; i < n * 66; ++i) jt[static_cast<size_t>(i)] = static_cast<float>(fk.positions[i]);
    for (int64_t i = 0; i < n * 3; ++i) tr[static_cast<size_t>(i)] = static_cast<float>(trans[i]);
    s.set_array("rot6d", r6);
    s.set_array("sparse", sp);
    s.set_array("joints", jt);
    s.set_array("trans", tr);
    s.record.arrays["rot6d"].shape = {n, 22, 6};
    s.record.arrays["sparse"].shape = {n, 54};
    s.record.arrays["joints"].shape = {n, 22, 3};
    s.record.arrays["trans"].shape = {n, 3};
    return s;
}

// The prediction for frame t written out independently: windows by explicit index arithmetic, batch 1.
std::vector<double> reference_frame(const model::SequenceModel<double>& seq, const model::SparseMotionEncoder<double>* enc,
                                    const Tensor<float>& sparse, int64_t t, int64_t S) {
    const int64_t W = enc ? enc->window() : 0;
    auto frame = [](int64_t f) { return f < 0 ? int64_t(0) : f; };
    NoGradGuard ng;
    model::TrainingModeGuard<double> m1(seq.store(), false);
    Tensor<double> x(Shape{1, S, 54});
    Tensor<double> lat = enc ? Tensor<double>(Shape{1, S, enc->d_model()}) : Tensor<double>();
    for (int64_t k = 0; k < S; ++k) {
        const int64_t f = frame(t - S + 1 + k);
        double row[54];
        for (int c = 0; c < 54; ++c) row[c] = sparse[f * 54 + c];
        // Eq. 5-7 by hand: subtract the mean x, z of the three tracked positions
        const double mx = (row[0] + row[3] + row[6]) / 3, mz = (row[2] + row[5] + row[8]) / 3;
        for (int j = 0; j < 3; ++j) {
            row[3 * j] -= mx;
            row[3 * j + 2] -= mz;
        }
        for (int c = 0; c < 54; ++c) x[k * 54 + c] = row[c];
        if (enc) {
            model::TrainingModeGuard<double> m2(enc->store(), false);
            Tensor<double> w(Shape{1, W, 54});
            for (int64_t q = 0; q < W; ++q)
                for (int c = 0; c < 54; ++c) w[q * 54 + c] = sparse[frame(f - W + 1 + q) * 54 + c];
            Var<double> m = enc->forward(Var<double>::constant(w));
            for (int64_t d = 0; d < enc->d_model(); ++d) lat[k * enc->d_model() + d] = m.value()[d];
        }
    }
    Var<double> y = seq.forward(Var<double>::constant(x), enc ? Var<double>::constant(lat) : Var<double>());
    return std::vector<double>(y.value().data() + (S - 1) * 132, y.value().data() + S * 132);
}

}  // namespace

TEST_CASE("SequenceModelPredictor: batched causal prediction equals the per-frame construction") {
    for (bool embedding : {true, false}) {
        CAPTURE(embedding);
        const model::Config cfg = tiny_config(embedding);
        model::SequenceModel<double> seq(cfg);
        model::SparseMotionEncoder<double> enc(cfg);
        const eval::EvalSequence s = eval::make_eval_sequence(synthetic_sequence("a", 15, 11));
        eval::SequenceModelPredictor<double> pred(seq, embedding ? &enc : nullptr, cfg.window, /*batch=*/4);
        const Tensor<double> x6 = pred.predict_6d(s.sparse);
        REQUIRE(x6.shape() == Shape{15, 132});
        double worst = 0;
        for (int64_t t : {0, 1, 5, 6, 9, 14}) {
            const std::vector<double> ref = reference_frame(seq, embedding ? &enc : nullptr, s.sparse, t, cfg.window);
            for (int c = 0; c < 132; ++c) worst = std::max(worst, std::abs(ref[static_cast<size_t>(c)] - x6[t * 132 + c]));
        }
        CHECK(worst < 1e-12);
        // batch size does not change the result
        eval::SequenceModelPredictor<double> pred1(seq, embedding ? &enc : nullptr, cfg.window, 1);
        const Tensor<double> y1 = pred1.predict_6d(s.sparse);
        double d = 0;
        for (int64_t i = 0; i < y1.numel(); ++i) d = std::max(d, std::abs(y1[i] - x6[i]));
        CHECK(d < 1e-12);
        // causality: changing frames after t = 7 leaves frames 0..7 unchanged, and changes frame 8 on
        eval::EvalSequence s2 = s;
        s2.sparse = s.sparse.clone();
        for (int64_t i = 8 * 54; i < s2.sparse.numel(); ++i) s2.sparse[i] += 0.25f;
        const Tensor<double> z6 = pred.predict_6d(s2.sparse);
        double past = 0, future = 0;
        for (int64_t i = 0; i < 8 * 132; ++i) past = std::max(past, std::abs(z6[i] - x6[i]));
        for (int64_t i = 8 * 132; i < 9 * 132; ++i) future = std::max(future, std::abs(z6[i] - x6[i]));
        CHECK(past == 0.0);
        CHECK(future > 1e-6);
        // the rotations it returns are proper rotations
        const Tensor<double> R = pred(s);
        CHECK_NOTHROW(eval::validate_sequence("test", eval::MotionSequence{R, s.truth.positions}));
    }
}

TEST_CASE("SequenceModelPredictor: errors") {
    const model::Config cfg = tiny_config(true);
    model::SequenceModel<double> seq(cfg);
    CHECK_THROWS_WITH_AS(eval::SequenceModelPredictor<double>(seq, nullptr, 6), doctest::Contains("no sparse encoder"), Error);
    model::SparseMotionEncoder<double> enc(cfg);
    eval::SequenceModelPredictor<double> p(seq, &enc, 6);
    CHECK_THROWS_WITH_AS(p.predict_6d(Tensor<float>(Shape{4, 53})), doctest::Contains("[N, 54]"), Error);
}

TEST_CASE("evaluate: a perfect predictor scores 0; the full-history column counts frames 59..N-1") {
    std::vector<eval::EvalSequence> seqs = {eval::make_eval_sequence(synthetic_sequence("a", 70, 1)),
                                            eval::make_eval_sequence(synthetic_sequence("b", 30, 2))};
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    eval::Predictor truth = [](const eval::EvalSequence& s) { return s.truth.rotations.clone(); };
    eval::EvalOptions opt;
    opt.keep_predictions = true;
    const eval::ModelResult r = eval::evaluate("truth", truth, seqs, sk, opt);
    CHECK(r.all.frames == 100);
    CHECK(r.full_history.frames == 70 - 59);  // sequence b has no frame with 60 frames of history
    for (auto m : {eval::Metric::mpjpe, eval::Metric::global_mpjpe, eval::Metric::mpjre, eval::Metric::hand_pe}) {
        REQUIRE(r.all[m].has_value());
        CHECK(*r.all[m] < 1e-4);  // float storage of the truth (joints as float32): ~1e-5 cm
    }
    CHECK_FALSE(r.all[eval::Metric::motion_distance].has_value());  // no encoder given
    REQUIRE(r.predictions.size() == 2);
    // predicted positions are head-aligned: head joint at the tracked head
    CHECK(std::abs(r.predictions[0].pred.positions[(5 * 22 + 15) * 3 + 1] - seqs[0].head[5 * 3 + 1]) < 1e-12);

    // a wrong-shaped prediction is an error naming the model and the sequence
    eval::Predictor bad = [](const eval::EvalSequence& s) { return Tensor<double>(Shape{s.frames() - 1, 22, 3, 3}); };
    CHECK_THROWS_WITH_AS(eval::evaluate("broken", bad, seqs, sk), doctest::Contains("model 'broken' predicted [69, 22, 3, 3] for sequence 'a'"), Error);
    CHECK_THROWS_WITH_AS(eval::evaluate("x", truth, {}, sk), doctest::Contains("no sequences"), Error);
}

TEST_CASE("evaluate: Motion Distance through a prior's encoder") {
    const model::Config cfg = tiny_config(true);
    model::MotionPrior<double> prior(cfg.model, 60, 9);
    std::vector<eval::EvalSequence> seqs = {eval::make_eval_sequence(synthetic_sequence("a", 64, 1))};
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    eval::EvalOptions opt;
    opt.metrics.batch_encoder = eval::prior_batch_encoder(prior, 16);
    opt.metrics.motion_stride = 4;
    eval::Predictor truth = [](const eval::EvalSequence& s) { return s.truth.rotations.clone(); };
    const eval::ModelResult r = eval::evaluate("truth", truth, seqs, sk, opt);
    REQUIRE(r.all[eval::Metric::motion_distance].has_value());
    CHECK(*r.all[eval::Metric::motion_distance] < 1e-9);  // identical windows: 1 - cos = 0
    const model::MeanPoseBaseline mean = model::MeanPoseBaseline::fit({synthetic_sequence("t", 40, 3)});
    eval::Predictor mp = [&mean](const eval::EvalSequence& s) { return mean.predict(s.sparse); };
    const eval::ModelResult b = eval::evaluate("mean", mp, seqs, sk, opt);
    REQUIRE(b.all[eval::Metric::motion_distance].has_value());
    CHECK(*b.all[eval::Metric::motion_distance] > 1e-6);
    CHECK(*b.all[eval::Metric::mpjpe] > 1.0);  // the mean pose of another motion is centimeters off
}

TEST_CASE("MeanPoseBaseline: a constant pose under a turning body is reproduced exactly") {
    // Every frame has the same local pose; only the root's heading turns (about +Y, the head turns with it).
    const data::SequenceData s = synthetic_sequence("c", 20, 4, /*constant_pose=*/true);
    const model::MeanPoseBaseline b = model::MeanPoseBaseline::fit({s});
    CHECK(b.fitted_frames() == 20);
    const eval::EvalSequence e = eval::make_eval_sequence(s);
    const Tensor<double> R = b.predict(e.sparse);
    double worst = 0;
    for (int64_t i = 0; i < R.numel(); ++i) worst = std::max(worst, std::abs(R[i] - e.truth.rotations[i]));
    CHECK(worst < 1e-5);  // float32 storage of the 6D
}

TEST_CASE("MeanPoseBaseline: the mean of two poses by hand, and errors") {
    // Two frames: joint 5 rotated about x by +a and -a: mean 6D = (1, 0, 0, 0, cos a, 0) -> identity.
    data::SequenceData s = synthetic_sequence("d", 2, 6, true);
    std::vector<float> r6 = s.array("rot6d").to_vector();
    const double a = 0.7;
    for (int t = 0; t < 2; ++t) {
        double aa[3] = {t == 0 ? a : -a, 0, 0}, R[9], x[6];
        body::axis_angle_to_matrix<double>(aa, R);
        body::matrix_to_rot6d<double>(R, x, body::Rot6dLayout::columns);
        for (int k = 0; k < 6; ++k) r6[static_cast<size_t>((t * 22 + 5) * 6 + k)] = static_cast<float>(x[k]);
    }
    s.set_array("rot6d", r6);
    const model::MeanPoseBaseline b = model::MeanPoseBaseline::fit({s});
    const double* m = b.mean_rotations().data() + 5 * 9;
    for (int i = 0; i < 9; ++i) CHECK(std::abs(m[i] - (i % 4 == 0 ? 1.0 : 0.0)) < 1e-6);
    CHECK_THROWS_WITH_AS(model::MeanPoseBaseline::fit({}), doctest::Contains("no training frames"), Error);
    CHECK_THROWS_WITH_AS(b.predict(Tensor<float>(Shape{3, 50})), doctest::Contains("[N, 54]"), Error);
}
}  // namespace test_eval_evaluate
