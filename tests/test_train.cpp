// Training (include/sparsepose/train/): the train config (defaults = the paper's settings from
// the authors' released code, strict errors), augmentation (hand-derived 90-degree case; consistency with
// an independent FK of the augmented rotations on real data), seeds, checkpoint manifests, the log, the
// SVG curves, run-directory rules, and tiny end-to-end prior runs: resume after a simulated kill gives
// byte-identical weights, CLIP targets train 10 steps, the loss goes down. The three-stage chain and a
// real SIGKILL are in test_train_long.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <numeric>
#include <set>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/body/rotations.hpp>
#include <sparsepose/model/clip_targets.hpp>
#include <sparsepose/train/augment.hpp>
#include <sparsepose/train/checkpoint.hpp>
#include <sparsepose/train/latent_cache.hpp>
#include <sparsepose/train/stage_data.hpp>
#include <sparsepose/train/logger.hpp>
#include <sparsepose/train/seeds.hpp>
#include <sparsepose/train/svg_plot.hpp>
#include <sparsepose/train/train.hpp>
#include <sparsepose/train/train_config.hpp>

#include "train_test_util.hpp"
#include "test_util.hpp"

namespace test_train {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::train;
using namespace train_test;

namespace {

model::Config config_with_train(const nlohmann::json& t) {
    nlohmann::json j = {{"format", "sparsepose-config"}, {"version", 1}, {"train", t}};
    return model::parse_config(j, "t.json");
}

}  // namespace

TEST_CASE("train config: paper defaults, the shipped configs, schedules by hand") {
    const TrainConfig d = parse_train_config(config_with_train(nlohmann::json::object()));
    // The authors' released code: Adam lr 0.002, StepLR(15, 0.5), batch 128, 150 epochs, no clipping.
    CHECK(d.sequence.epochs == 150);
    CHECK(d.sequence.batch == 128);
    CHECK(d.sequence.lr == doctest::Approx(0.002));
    CHECK_FALSE(d.sequence.adamw);
    CHECK(d.sequence.clip_grad_norm == 0);
    CHECK(d.sequence.schedule.type == ScheduleType::step);
    // MotionCLIP paper_model: AdamW 1e-4, batch 20.
    CHECK(d.prior.adamw);
    CHECK(d.prior.batch == 20);
    CHECK(d.prior.lr == doctest::Approx(1e-4));
    // StepLR by hand: 0.002 * 0.5^floor(e / 15).
    CHECK(d.sequence.lr_at(0) == doctest::Approx(0.002));
    CHECK(d.sequence.lr_at(14) == doctest::Approx(0.002));
    CHECK(d.sequence.lr_at(15) == doctest::Approx(0.001));
    CHECK(d.sequence.lr_at(30) == doctest::Approx(0.0005));
    CHECK(d.prior.lr_at(77) == doctest::Approx(1e-4));
    // Cosine by hand: t_max defaults to the epochs; lr(e) = lr (1 + cos(pi e / T)) / 2.
    const TrainConfig c = parse_train_config(
        config_with_train({{"prior", {{"epochs", 4}, {"lr", 0.01}, {"schedule", {{"type", "cosine"}}}}}}));
    CHECK(c.prior.lr_at(0) == doctest::Approx(0.01));
    CHECK(c.prior.lr_at(2) == doctest::Approx(0.005));
    CHECK(c.prior.lr_at(1) == doctest::Approx(0.01 * (1 + std::cos(M_PI / 4)) / 2));
    for (const char* f : {"tiny", "small", "paper", "small_no_motion_prior"}) {
        CAPTURE(f);
        const model::Config cfg = model::read_config(kRepo + "/configs/" + f + ".json");
        const TrainConfig t = parse_train_config(cfg);
        CHECK(t.sequence.latent_yaw_copies >= 1);
        CHECK(t.sequence.augment.offset_m == 0);
    }
    const TrainConfig p = parse_train_config(model::read_config(kRepo + "/configs/paper.json"));
    CHECK(p.sequence.batch == 128);
    CHECK(p.sequence.lr == doctest::Approx(0.002));
    CHECK(p.sequence.schedule.step_size == 15);
    CHECK(p.sequence.schedule.gamma == doctest::Approx(0.5));
    CHECK(p.prior.batch == 20);
    CHECK(p.prior.adamw);
}

TEST_CASE("train config: errors name the file and the key path") {
    auto err = [](const nlohmann::json& t) { return error_of([&] { parse_train_config(config_with_train(t)); }); };
    CHECK(has(err({{"priors", nlohmann::json::object()}}), "t.json: train.priors: unknown key"));
    CHECK(has(err({{"prior", {{"epoch", 3}}}}), "t.json: train.prior.epoch: unknown key"));
    CHECK(has(err({{"prior", {{"epochs", 0}}}}), "t.json: train.prior.epochs: must be a positive integer, got 0"));
    CHECK(has(err({{"prior", {{"epochs", 2.0}}}}), "train.prior.epochs: must be an integer"));
    CHECK(has(err({{"sparse", {{"lr", -1}}}}), "train.sparse.lr: must be a finite number > 0"));
    CHECK(has(err({{"sparse", {{"optimizer", "sgd"}}}}), "train.sparse.optimizer: unknown optimizer 'sgd'"));
    CHECK(has(err({{"sequence", {{"schedule", {{"type", "step"}, {"step_size", 0}}}}}}),
              "train.sequence.schedule.step_size: must be a positive integer, got 0"));
    CHECK(has(err({{"sequence", {{"schedule", {{"type", "constant"}, {"gamma", 0.5}}}}}}),
              "train.sequence.schedule.gamma: unknown key"));
    CHECK(has(err({{"sequence", {{"schedule", {{"type", "linear"}}}}}}), "unknown schedule 'linear'"));
    CHECK(has(err({{"sequence", {{"augment", {{"yaw", true}, {"offset_m", 0.5}}}}}}),
              "train.sequence.augment.offset_m: the sequence stage has no offset augmentation"));
    CHECK(has(err({{"sequence", {{"latent_yaw_copies", 0}}}}), "train.sequence.latent_yaw_copies: must be a positive"));
    CHECK(has(err({{"prior", {{"latent_yaw_copies", 4}}}}), "train.prior.latent_yaw_copies: unknown key"));
    CHECK(has(err({{"prior", {{"validate", 1}}}}), "train.prior.validate: must be true or false"));
    CHECK(has(err({{"prior", {{"augment", {{"offset_m", -1}}}}}}), "train.prior.augment.offset_m: must be a finite number >= 0"));
    CHECK(has(err({{"prior", {{"checkpoint_every", -1}}}}), "train.prior.checkpoint_every: must be >= 0"));
    CHECK(has(err({{"prior", {{"lr", 0.001}, {"schedule", {{"type", "cosine"}, {"eta_min", 0.01}}}}}}),
              "train.prior.schedule.eta_min: 0.01 exceeds lr"));
    CHECK(has(err({{"prior", 3}}), "train.prior: must be a JSON object"));
    CHECK(has(error_of([] { parse_stage("seqq"); }), "unknown training stage 'seqq'"));
}

TEST_CASE("augment: a 90-degree yaw and an offset, by hand") {
    // Ry(90 deg): (x, y, z) -> (z, y, -x).
    data::Batch b;
    const int64_t L = 2;
    b.sparse = Tensor<float>(Shape{1, L, 54});
    b.rot6d = Tensor<float>(Shape{1, L, 132});
    b.joints = Tensor<float>(Shape{1, L, 66});
    b.trans = Tensor<float>(Shape{1, L, 3});
    b.real = Tensor<float>::full(Shape{1, L}, 1.0f);
    for (int64_t i = 0; i < b.sparse.numel(); ++i) b.sparse[i] = static_cast<float>(i % 7 + 1);
    for (int64_t i = 0; i < b.rot6d.numel(); ++i) b.rot6d[i] = static_cast<float>(i % 5 + 1);
    for (int64_t i = 0; i < b.joints.numel(); ++i) b.joints[i] = static_cast<float>(i % 3 + 1);
    for (int64_t i = 0; i < b.trans.numel(); ++i) b.trans[i] = static_cast<float>(i + 1);
    const data::Batch orig{b.sparse.clone(), b.rot6d.clone(), b.trans.clone(), b.joints.clone(), b.real.clone(), {}};
    const double J0[3] = {0.5, -0.2, 0.25};
    const WindowAugment a{M_PI / 2, 0.3, -0.7};
    augment_window(b, 0, a, J0);
    auto rot = [](const float* v) { return std::array<double, 3>{v[2], v[1], -v[0]}; };
    for (int64_t t = 0; t < L; ++t) {
        const float* s0 = orig.sparse.data() + t * 54;
        const float* s1 = b.sparse.data() + t * 54;
        for (int k = 0; k < 3; ++k) {
            const auto p = rot(s0 + 3 * k);  // positions: rotated + offset
            CHECK(s1[3 * k] == doctest::Approx(p[0] + 0.3).epsilon(1e-6));
            CHECK(s1[3 * k + 1] == doctest::Approx(p[1]));
            CHECK(s1[3 * k + 2] == doctest::Approx(p[2] - 0.7).epsilon(1e-6));
            const auto v = rot(s0 + 9 + 3 * k);  // velocities: rotated only
            for (int c = 0; c < 3; ++c) CHECK(s1[9 + 3 * k + c] == doctest::Approx(v[c]).epsilon(1e-6));
            for (int col = 0; col < 2; ++col) {  // rotations: both 6D columns rotated
                const auto r = rot(s0 + 18 + 6 * k + 3 * col);
                for (int c = 0; c < 3; ++c) CHECK(s1[18 + 6 * k + 3 * col + c] == doctest::Approx(r[c]).epsilon(1e-6));
            }
        }
        for (int i = 36; i < 54; ++i) CHECK(s1[i] == s0[i]);  // angular velocities unchanged
        const float* r0 = orig.rot6d.data() + t * 132;
        const float* r1 = b.rot6d.data() + t * 132;
        for (int col = 0; col < 2; ++col) {
            const auto r = rot(r0 + 3 * col);
            for (int c = 0; c < 3; ++c) CHECK(r1[3 * col + c] == doctest::Approx(r[c]).epsilon(1e-6));
        }
        for (int i = 6; i < 132; ++i) CHECK(r1[i] == r0[i]);  // local joint rotations unchanged
        for (int j = 0; j < 22; ++j) {
            const auto p = rot(orig.joints.data() + t * 66 + 3 * j);
            CHECK(b.joints[t * 66 + 3 * j] == doctest::Approx(p[0] + 0.3).epsilon(1e-6));
            CHECK(b.joints[t * 66 + 3 * j + 2] == doctest::Approx(p[2] - 0.7).epsilon(1e-6));
        }
        // The world pelvis J0 + trans moves like a joint.
        const float* tr0 = orig.trans.data() + t * 3;
        const float w0[3] = {static_cast<float>(J0[0] + tr0[0]), static_cast<float>(J0[1] + tr0[1]),
                             static_cast<float>(J0[2] + tr0[2])};
        const auto w = rot(w0);
        CHECK(J0[0] + b.trans[t * 3] == doctest::Approx(w[0] + 0.3).epsilon(1e-6));
        CHECK(J0[1] + b.trans[t * 3 + 1] == doctest::Approx(w[1]).epsilon(1e-6));
        CHECK(J0[2] + b.trans[t * 3 + 2] == doctest::Approx(w[2] - 0.7).epsilon(1e-6));
    }
    CHECK(has(error_of([&] { augment_window(b, 1, a, J0); }), "window 1 is outside the batch of 1"));
    // The yaw copies: k 2 pi / K.
    CHECK(yaw_of_copy(1, 4) == doctest::Approx(M_PI / 2));
    CHECK(has(error_of([] { yaw_of_copy(4, 4); }), "copy 4 of 4 is out of range"));
    // Draws stay in range.
    Rng rng(3);
    for (int i = 0; i < 200; ++i) {
        const WindowAugment d = draw_augment(rng, AugmentConfig{true, 0.5});
        CHECK(d.yaw >= 0);
        CHECK(d.yaw < kTwoPi);
        CHECK(std::hypot(d.dx, d.dz) <= 0.5);
    }
    const WindowAugment none = draw_augment(rng, AugmentConfig{false, 0.0});
    CHECK(none.identity());
}

TEST_CASE("augment: real windows stay consistent (independent FK of the augmented rotations)") {
    const std::string dir = tmp_dir("augment");
    const data::Dataset ds = data::Dataset::open(tiny_dataset(dir));
    const std::vector<data::SequenceData> seqs = ds.load_split("train");
    const std::vector<data::Window> ws = data::cut_windows(seqs, {12, 10, -1});
    data::Batch b = data::make_batch(seqs, ws, 0, 3, 12);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const double* J0 = sk.data();
    const WindowAugment a[3] = {{0.7, 0.2, -0.4}, {2.9, -0.35, 0.1}, {5.5, 0.0, 0.0}};
    for (int i = 0; i < 3; ++i) augment_window(b, i, a[i], J0);
    double worst = 0;
    for (int64_t i = 0; i < 3; ++i)
        for (int64_t t = 0; t < 12; ++t) {
            // FK (the SMPL reference form, 4x4 transforms in double) of the augmented local rotations + trans.
            double local[22 * 9], global[22 * 9], joints[22 * 3], trans[3];
            for (int j = 0; j < 22; ++j) {
                double r6[6];
                for (int k = 0; k < 6; ++k) r6[k] = b.rot6d[(i * 12 + t) * 132 + 6 * j + k];
                body::rot6d_to_matrix<double>(r6, local + 9 * j);
            }
            for (int k = 0; k < 3; ++k) trans[k] = b.trans[(i * 12 + t) * 3 + k];
            body::forward_kinematics_ref(local, trans, J0, global, joints);
            for (int k = 0; k < 66; ++k) worst = std::max(worst, std::fabs(joints[k] - b.joints[(i * 12 + t) * 66 + k]));
            // The sparse positions are the tracked joints, their rotations the tracked global rotations.
            for (int q = 0; q < 3; ++q) {
                const int j = body::kTrackedJoints[q];
                for (int k = 0; k < 3; ++k)
                    worst = std::max(worst, std::fabs(joints[3 * j + k] - b.sparse[(i * 12 + t) * 54 + 3 * q + k]));
                double r6[6];
                body::matrix_to_rot6d<double>(global + 9 * j, r6);
                for (int k = 0; k < 6; ++k)
                    worst = std::max(worst, std::fabs(r6[k] - b.sparse[(i * 12 + t) * 54 + 18 + 6 * q + k]));
            }
        }
    CHECK(worst < 2e-5);  // float storage of the augmented arrays
}

TEST_CASE("seeds: epoch orders are permutations, reproducible, different per epoch and stage") {
    const std::vector<int64_t> a = epoch_order(1, "prior", 0, 50), b = epoch_order(1, "prior", 0, 50);
    CHECK(a == b);
    std::vector<int64_t> sorted = a;
    std::sort(sorted.begin(), sorted.end());
    std::vector<int64_t> iota(50);
    std::iota(iota.begin(), iota.end(), 0);
    CHECK(sorted == iota);
    CHECK(a != iota);
    CHECK(epoch_order(1, "prior", 1, 50) != a);
    CHECK(epoch_order(2, "prior", 0, 50) != a);
    CHECK(epoch_order(1, "sparse", 0, 50) != a);
    CHECK(epoch_order(1, "prior", 0, 0).empty());
    CHECK(derive_seed(1, "init/prior") != derive_seed(1, "init/sparse"));
    CHECK(derive_seed(1, "x", 0) != derive_seed(1, "x", 1));
}

TEST_CASE("checkpoint: manifest round trip (exact RNG states) and malformed manifests") {
    Rng r(12345);
    r.normal();  // leaves a cached spare normal
    CheckpointState s;
    s.stage = "sparse";
    s.epoch = 3;
    s.batch = 7;
    s.step = 99;
    s.store_rng = r.state();
    s.augment_rng = Rng(7).state();
    s.log_bytes = 12345678901ULL;
    s.threads = 2;
    s.elapsed_seconds = 1.25;
    s.model_file = "checkpoint-000000099.model.safetensors";
    s.optim_file = "checkpoint-000000099.optim.safetensors";
    const nlohmann::json j = nlohmann::json::parse(to_json(s).dump());
    const CheckpointState t = checkpoint_from_json(j, "m.json");
    CHECK(t.stage == "sparse");
    CHECK(t.epoch == 3);
    CHECK(t.batch == 7);
    CHECK(t.step == 99);
    CHECK(t.log_bytes == 12345678901ULL);
    Rng a(0), b2(0);
    a.set_state(t.store_rng);
    b2.set_state(r.state());
    for (int i = 0; i < 5; ++i) CHECK(a.normal() == b2.normal());  // spare included
    CHECK(a.next_u64() == b2.next_u64());
    nlohmann::json bad = j;
    bad["format"] = "x";
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: not a sparsepose-checkpoint manifest"));
    bad = j;
    bad["version"] = 9;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "checkpoint version 9 is not supported"));
    bad = j;
    bad.erase("step");
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: malformed checkpoint manifest"));
    bad = j;
    bad["model_file"] = "../x";
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "bad file name '../x'"));
    bad = j;
    bad["rng"]["store"]["words"] = {1, 2, 3};
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "rng.store: 'words' must list 4 integers"));
    // Numbers that are not integers, or out of range: found by fuzz_checkpoint (a 110-digit "threads" is parsed
    // as a double, and nlohmann's get<int>() of it was undefined behaviour); the crash input is in
    // tests/fuzz/corpus/checkpoint/crash-threads-huge-number.
    bad = j;
    bad["threads"] = 4.4e107;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: 'threads' must be an integer, got 4.4e+107"));
    bad["threads"] = 0;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: 'threads' is 0, outside 1 .. 65536"));
    bad = j;
    bad["step"] = 1e300;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: 'step' must be an integer"));
    bad = j;
    bad["log_bytes"] = -5;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "m.json: 'log_bytes' must be a non-negative integer"));
    bad = j;
    bad["rng"]["store"]["spare_bits"] = 0.5;
    CHECK(has(error_of([&] { checkpoint_from_json(bad, "m.json"); }), "'spare_bits' must be a non-negative integer"));
}

TEST_CASE("logger: lines, read back, truncation on resume") {
    const std::string dir = tmp_dir("log");
    const std::string p = dir + "/log.jsonl";
    uint64_t after_two = 0;
    {
        TrainLog log(p, 0);
        log.write({{"kind", "train"}, {"step", 1}, {"loss", {{"total", 2.0}}}});
        log.write({{"kind", "train"}, {"step", 2}, {"loss", {{"total", 1.5}}}});
        after_two = log.bytes();
        log.write({{"kind", "train"}, {"step", 3}, {"loss", {{"total", 1.0}}}});
    }
    CHECK(read_log(p).size() == 3);
    CHECK(fs::file_size(p) > after_two);
    {
        TrainLog log(p, after_two);  // a resume from step 2
        log.write({{"kind", "train"}, {"step", 3}, {"loss", {{"total", 0.9}}}});
    }
    const auto recs = read_log(p);
    REQUIRE(recs.size() == 3);
    CHECK(recs[2]["loss"]["total"].get<double>() == 0.9);
    CHECK(has(error_of([&] { TrainLog(p, 1u << 30); }), "is shorter"));
    std::ofstream(dir + "/bad.jsonl") << "{\"a\": 1}\n{oops\n";
    CHECK(has(error_of([&] { read_log(dir + "/bad.jsonl"); }), "line 2: not valid JSON"));
    { TrainLog fresh(p, 0); }
    CHECK(read_log(p).empty());
}

TEST_CASE("svg: loss curves from a log") {
    std::vector<nlohmann::json> log;
    for (int s = 1; s <= 900; ++s)
        log.push_back({{"kind", "train"}, {"step", s}, {"loss", {{"total", 3.0 / s}, {"rot", 1.0 / s}, {"pos", std::nan("")}}}});
    log.push_back({{"kind", "validation"}, {"step", 450}, {"loss", {{"total", 0.02}, {"rot", 0.01}}}});
    log.push_back({{"kind", "validation"}, {"step", 900}, {"loss", {{"total", 0.01}, {"rot", 0.005}}}});
    const auto panels = curves_from_log(log);
    REQUIRE(panels.size() == 3);
    CHECK(panels[0].title == "total");  // total first
    CHECK(panels[0].series.size() == 2);
    CHECK(panels[0].series[0].points.size() <= kMaxBins);  // binned
    CHECK(panels[0].series[1].points.size() == 2);
    const std::string svg = render_panels(panels, "a & b");
    CHECK(has(svg, "<svg xmlns=\"http://www.w3.org/2000/svg\""));
    CHECK(has(svg, "a &amp; b"));
    CHECK(has(svg, "(log y)"));  // 3 / s spans more than 20x
    CHECK(has(svg, "no data"));  // the all-NaN "pos" panel
    CHECK(has(svg, "validation"));
    CHECK_FALSE(has(svg, "nan"));
    CHECK(has(render_panels({}, "empty"), "</svg>"));
}

TEST_CASE("train: a tiny prior run; --resume after a simulated kill gives byte-identical weights") {
    const std::string dir = tmp_dir("resume");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 3;
        j["train"]["prior"]["window_stride"] = 4;  // 36 train windows -> 5 steps per epoch
        j["train"]["prior"]["checkpoint_every"] = 4;
        j["train"]["prior"]["schedule"] = {{"type", "step"}, {"step_size", 1}, {"gamma", 0.5}};
    });
    std::ostringstream out;
    TrainOptions full = options(Stage::prior, cfg, data, dir + "/full", out);
    const TrainResult a = run(full);
    CHECK(a.loop.finished);
    CHECK(a.loop.steps == 15);
    for (const char* f : {"model.safetensors", "log.jsonl", "curves.svg", "checkpoint.json", "run.json", "config.json"})
        CHECK_MESSAGE(fs::exists(dir + "/full/" + f), f);
    const auto recs = read_log(dir + "/full/log.jsonl");
    CHECK(recs.size() == 15 + 3);  // every step + one validation per epoch
    CHECK(recs[5]["kind"] == "validation");                           // after the 5 steps of epoch 0
    CHECK(recs[6]["lr"].get<double>() == doctest::Approx(0.0005));  // epoch 1 of StepLR(1, 0.5), lr 1e-3
    // Killed after step 10 (last checkpoint: step 8), then resumed.
    TrainOptions killed = options(Stage::prior, cfg, data, dir + "/killed", out);
    killed.max_steps = 10;
    const TrainResult b = run(killed);
    CHECK_FALSE(b.loop.finished);
    CHECK_FALSE(fs::exists(dir + "/killed/model.safetensors"));
    CHECK(read_checkpoint_manifest(dir + "/killed")->step == 8);
    CHECK(has(error_of([&] { open_run(dir + "/killed", Stage::prior, "--prior"); }), "the run is unfinished"));
    CHECK(read_log(dir + "/killed/log.jsonl").size() == 11);  // 10 steps + epoch 0's validation (past the checkpoint)
    // Without --resume or --force the directory is refused.
    CHECK(has(error_of([&] { run(options(Stage::prior, cfg, data, dir + "/killed", out)); }),
              "already exists; use --resume"));
    TrainOptions resume = options(Stage::prior, cfg, data, dir + "/killed", out);
    resume.resume = true;
    const TrainResult c = run(resume);
    CHECK(c.loop.finished);
    CHECK(c.loop.steps == 15);
    CHECK(c.loop.steps_this_process == 7);
    CHECK(read_bytes(dir + "/killed/model.safetensors") == read_bytes(dir + "/full/model.safetensors"));
    CHECK(train_records(dir + "/killed") == train_records(dir + "/full"));  // the log holds no step twice
    // A finished run resumes as a no-op; --force starts over; a different config is refused.
    CHECK(run(resume).loop.finished);
    const std::string cfg2 = tiny_config(dir, "cfg2", [](nlohmann::json& j) { j["train"]["prior"]["epochs"] = 2; });
    TrainOptions other = options(Stage::prior, cfg2, data, dir + "/killed", out);
    other.resume = true;
    CHECK(has(error_of([&] { run(other); }), "--resume: the config differs"));
    other.resume = false;
    other.force = true;
    other.max_steps = 2;
    CHECK_FALSE(run(other).loop.finished);
    CHECK_FALSE(fs::exists(dir + "/killed/model.safetensors"));
    // --force never deletes a directory that is not a run.
    fs::create_directories(dir + "/precious");
    std::ofstream(dir + "/precious/notes.txt") << "keep";
    TrainOptions bad = options(Stage::prior, cfg, data, dir + "/precious", out);
    bad.force = true;
    CHECK(has(error_of([&] { run(bad); }), "is not a sparsepose run directory"));
    CHECK(fs::exists(dir + "/precious/notes.txt"));
    // The stored model loads as a motion prior with the run's config.
    const RunModel rm = open_run(dir + "/full", Stage::prior, "--prior");
    CHECK(rm.config.model.prior.d_model == 16);
    CHECK(has(error_of([&] { open_run(dir + "/full", Stage::sparse, "--sparse"); }),
              "--sparse " + dir + "/full holds a motion_prior (a 'prior' run), expected a sparse_encoder"));
    CHECK(has(error_of([&] { open_run(dir + "/killed", Stage::prior, "--prior"); }), "not a finished run directory"));
}

TEST_CASE("train: bad invocations are clear errors and leave no run directory") {
    const std::string dir = tmp_dir("errors");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg");
    std::ostringstream out;
    auto err = [&](TrainOptions o) { return error_of([&] { run(o); }); };
    CHECK(has(err(options(Stage::prior, dir + "/none.json", data, dir + "/r", out)), "none.json: cannot open the config file"));
    std::ofstream(dir + "/broken.json") << "{\"format\": ";
    CHECK(has(err(options(Stage::prior, dir + "/broken.json", data, dir + "/r", out)), "broken.json: not valid JSON"));
    const std::string typo = tiny_config(dir, "typo", [](nlohmann::json& j) { j["train"]["prior"]["bacth"] = 3; });
    CHECK(has(err(options(Stage::prior, typo, data, dir + "/r", out)), "typo.json: train.prior.bacth: unknown key"));
    CHECK(has(err(options(Stage::prior, cfg, dir + "/no_data", dir + "/r", out)), "not a prepared dataset"));
    const std::string male = tiny_config(dir, "male", [](nlohmann::json& j) { j["body"] = "male"; });
    CHECK(has(err(options(Stage::prior, male, data, dir + "/r", out)),
              "was prepared with body 'neutral' but " + male + " says body 'male'"));
    // dataset.json fields of the wrong type: our messages, naming the dataset and the field.
    auto edited_dataset = [&](const std::string& name, const std::function<void(nlohmann::json&)>& edit) {
        const std::string copy = dir + "/" + name;
        fs::create_directories(copy);
        fs::copy(data, copy, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
        nlohmann::json j = nlohmann::json::parse(std::ifstream(copy + "/dataset.json"));
        edit(j);
        std::ofstream(copy + "/dataset.json") << j.dump();
        return copy;
    };
    const std::string body_number = edited_dataset("body_number", [](nlohmann::json& j) { j["body"] = 3; });
    CHECK(has(err(options(Stage::prior, cfg, body_number, dir + "/r", out)), "dataset " + body_number + ": 'body' must be a string, got 3"));
    const std::string bad_rest = edited_dataset("bad_rest", [](nlohmann::json& j) { j["rest_joints"][5] = "x"; });
    CHECK(has(err(options(Stage::prior, cfg, bad_rest, dir + "/r", out)), "rest_joints must be [22][3] finite numbers"));
    const std::string layout_number = edited_dataset("layout_number", [](nlohmann::json& j) { j["sparse_layout"]["layout"] = 1; });
    CHECK(has(err(options(Stage::prior, cfg, layout_number, dir + "/r", out)), "'sparse_layout.layout' must be a string"));
    CHECK(has(err(options(Stage::sparse, cfg, data, dir + "/r", out)), "needs the motion prior run (--prior RUN_DIR)"));
    TrainOptions s = options(Stage::sparse, cfg, data, dir + "/r", out);
    s.prior_dir = dir + "/nowhere";
    CHECK(has(err(s), "--prior " + dir + "/nowhere: not a finished run directory"));
    CHECK(has(err(options(Stage::sequence, cfg, data, dir + "/r", out)), "needs the motion prior run"));
    TrainOptions q = options(Stage::sequence, cfg, data, dir + "/r", out);
    q.prior_dir = dir + "/nowhere";
    const std::string nmp = tiny_config(dir, "nmp", [](nlohmann::json& j) { j["model"]["sequence"]["motion_embedding"] = true; });
    q.config_path = nmp;
    CHECK(has(err(q), "needs the sparse encoder run (--sparse RUN_DIR)"));
    q.sparse_dir = dir + "/nowhere_else";
    CHECK(has(err(q), "--prior " + dir + "/nowhere: not a finished run directory"));
    q.sparse_dir.clear();
    q.prior_dir.clear();
    const std::string nomotion = tiny_config(dir, "nomotion", [](nlohmann::json& j) { j["loss"]["motion"] = 0.0; });
    q.config_path = nomotion;
    CHECK(has(err(q), "needs the sparse encoder run (--sparse RUN_DIR)"));
    CHECK_FALSE(fs::exists(dir + "/r"));
    const std::string bare = tiny_config(dir, "bare", [](nlohmann::json& j) {
        j["loss"]["motion"] = 0.0;
        j["model"]["sequence"]["motion_embedding"] = false;
    });
    TrainOptions c = options(Stage::sequence, bare, data, dir + "/r", out);
    c.clip_path = dir + "/x.safetensors";
    CHECK(has(err(c), "--clip is for the prior and sparse stages"));
    CHECK_FALSE(fs::exists(dir + "/r"));
}

TEST_CASE("train: the prior with CLIP targets (10 steps) and a falling loss") {
    const std::string dir = tmp_dir("clip");
    const std::string data = tiny_dataset(dir);
    // A CLIP targets file for some windows of the tiny dataset: random unit vectors (NOT CLIP embeddings).
    const data::Dataset ds = data::Dataset::open(data);
    std::vector<model::ClipWindow> windows;
    for (int64_t i : ds.indices("train"))
        for (int64_t e = 3; e < ds.record(i).frames; e += 6) windows.push_back({ds.record(i).name, e});
    const auto N = static_cast<int64_t>(windows.size());
    Tensor<float> text(Shape{N, 16}), image(Shape{N, 16});
    Rng rng(11);
    for (int64_t i = 0; i < text.numel(); ++i) text[i] = static_cast<float>(rng.normal()), image[i] = static_cast<float>(rng.normal());
    model::write_clip_targets(dir + "/clip.safetensors", windows, text, image, "random unit vectors for a test");
    const std::string cfg = tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 8;
        j["train"]["prior"]["window_stride"] = 3;  // 50 windows, 7 steps per epoch
        j["train"]["prior"]["lr"] = 0.003;
        j["train"]["prior"]["checkpoint_every"] = 0;
        j["loss"]["clip_text"] = 0.5;
        j["loss"]["clip_image"] = 0.5;
    });
    std::ostringstream out;
    TrainOptions o = options(Stage::prior, cfg, data, dir + "/run", out);
    o.clip_path = dir + "/clip.safetensors";
    const TrainResult r = run(o);
    REQUIRE(r.loop.finished);
    CHECK(r.loop.steps == 8 * 7);
    const auto recs = train_records(dir + "/run");
    std::vector<double> total, text_term;
    int64_t with_clip = 0;
    for (const auto& rec : recs) {
        if (rec["kind"] != "train") continue;
        total.push_back(rec["loss"]["total"].get<double>());
        if (rec["loss"].contains("clip_text") && rec["loss"].contains("clip_image")) ++with_clip;
    }
    CHECK(with_clip >= 10);  // the CLIP terms trained in (at least) 10 steps
    // The loss goes down: the mean of the last 6 steps is below the mean of the first 6.
    REQUIRE(total.size() == 56);
    const double first = std::accumulate(total.begin(), total.begin() + 6, 0.0) / 6;
    const double last = std::accumulate(total.end() - 6, total.end(), 0.0) / 6;
    CAPTURE(first);
    CAPTURE(last);
    CHECK(last < 0.8 * first);
    // A CLIP file of the wrong width is refused before training.
    Tensor<float> wide(Shape{N, 8});
    for (int64_t i = 0; i < wide.numel(); ++i) wide[i] = 1.0f;
    model::write_clip_targets(dir + "/wide.safetensors", windows, wide, Tensor<float>(), "ones for a test");
    TrainOptions w = options(Stage::prior, cfg, data, dir + "/run_wide", out);
    w.clip_path = dir + "/wide.safetensors";
    CHECK(has(error_of([&] { run(w); }), "the embeddings are 8-d but the motion prior's latent is 16-d"));
}
TEST_CASE("stage data: the sequences are views into the memory-mapped sequences.bin; batches equal the copy path's") {
    const std::string dir = tmp_dir("stage_views");
    const std::string data = tiny_dataset(dir);
    const model::Config config = model::read_config(kRepo + "/configs/tiny.json");
    const StageData sd(data, config, 3);
    const data::Dataset ds = data::Dataset::open(data);
    for (bool validation : {false, true}) {
        const auto& seqs = sd.sequences(validation);
        REQUIRE_FALSE(seqs.empty());
        for (const auto& s : seqs) {
            // No copy: no owned arrays, every array inside the mapping (the one StageData's Dataset made).
            REQUIRE(s.mapping != nullptr);
            CHECK(s.owned.empty());
            for (const auto& [name, a] : s.arrays) {
                CHECK(s.mapping->contains(a.data()));
                CHECK(s.mapping->contains(a.data() + a.size() - 1));
            }
        }
        // The batches gathered from the mapping are those of the copy path (load_split), byte for byte.
        const std::vector<data::SequenceData> copies = ds.load_split(validation ? "validation" : "train");
        std::vector<int64_t> ids(static_cast<size_t>(sd.num_windows(validation)));
        for (size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<int64_t>(ids.size() - 1 - i);
        const data::Batch b = sd.batch(validation, ids, 0, ids.size());
        std::vector<data::Window> sel;
        for (int64_t i : ids) sel.push_back(sd.windows(validation)[static_cast<size_t>(i)]);
        const data::Batch c = data::make_batch(copies, sel, 0, sel.size(), sd.window());
        using Pair = std::pair<const Tensor<float>*, const Tensor<float>*>;
        for (const auto& [x, y] : std::initializer_list<Pair>{
                 {&b.sparse, &c.sparse}, {&b.rot6d, &c.rot6d}, {&b.trans, &c.trans}, {&b.joints, &c.joints}, {&b.real, &c.real}}) {
            REQUIRE(x->shape() == y->shape());
            CHECK(std::memcmp(x->data(), y->data(), sizeof(float) * static_cast<size_t>(x->numel())) == 0);
        }
    }
}

TEST_CASE("latent cache: written to disk, mapped, reopened with equal values; another key or a damaged file is recomputed") {
    const std::string dir = tmp_dir("latent_cache");
    const std::string data = tiny_dataset(dir);
    const model::Config config = model::read_config(kRepo + "/configs/tiny.json");
    const StageData sd(data, config, 1);
    const model::SparseMotionEncoder<float> enc(config);
    const std::string path = dir + "/" + kLatentCacheFile;
    std::vector<std::string> notes;
    auto note = [&](const std::string& n) { notes.push_back(n); };
    const int64_t K = 3, D = enc.d_model();
    // The reference: the encoder's latents of yaw copy k of each sequence, computed here directly.
    auto expected = [&](bool validation, size_t i, int64_t k) {
        const auto& s = sd.sequences(validation)[i];
        Tensor<float> x(Shape{s.frames(), data::kSparseSignalSize});
        std::copy(s.array("sparse").begin(), s.array("sparse").end(), x.data());
        augment_sparse(x.data(), s.frames(), WindowAugment{yaw_of_copy(k, validation ? 1 : K), 0.0, 0.0});
        return enc.sequence_latents(x, 128);
    };
    auto check_values = [&](const LatentCache& c) {
        for (bool validation : {false, true})
            for (size_t i = 0; i < sd.sequences(validation).size(); ++i)
                for (int64_t k = 0; k < (validation ? 1 : K); ++k) {
                    const Tensor<float> m = expected(validation, i, k);
                    const int64_t N = m.dim(0);
                    for (int64_t t : {int64_t(-2), int64_t(0), N / 2, N - 1}) {
                        const float* p = c.latent(validation, static_cast<int64_t>(i), k, t);
                        CHECK(std::memcmp(p, m.data() + std::max<int64_t>(t, 0) * D, sizeof(float) * static_cast<size_t>(D)) == 0);
                    }
                }
    };
    {
        const LatentCache c = LatentCache::load_or_build(path, enc, sd, K, 123, note);
        REQUIRE(notes.size() == 1);
        CHECK(has(notes.back(), "computed the sparse latents"));
        check_values(c);
        // In the mapped file, which any safetensors reader reads: [K, N, D] per train sequence.
        const float* p = c.latent(false, 0, 0, 0);
        CHECK(p == c.file().f32_view("train.0"));
        const io::SafetensorsFile f = io::SafetensorsFile::open(path);
        CHECK(f.metadata("format") == kLatentCacheFormat);
        CHECK(f.entry("train.1").shape == std::vector<int64_t>{K, sd.sequences(false)[1].frames(), D});
        CHECK(f.entry("validation.0").shape == std::vector<int64_t>{1, sd.sequences(true)[0].frames(), D});
        CHECK(has(error_of([&] { c.latent(false, 0, K, 0); }), "copy 3 of 3"));
    }
    {
        const LatentCache c = LatentCache::load_or_build(path, enc, sd, K, 123, note);
        CHECK(has(notes.back(), "using the cached sparse latents"));
        check_values(c);
    }
    {
        const LatentCache c = LatentCache::load_or_build(path, enc, sd, K, 124, note);  // another sparse run
        CHECK(has(notes[notes.size() - 2], "are for another sparse run or dataset; recomputing them"));
        CHECK(has(notes.back(), "computed the sparse latents"));
        check_values(c);
    }
    fs::resize_file(path, fs::file_size(path) - 8);  // damaged: truncated
    {
        const LatentCache c = LatentCache::load_or_build(path, enc, sd, K, 124, note);
        CHECK(has(notes[notes.size() - 2], "is unusable"));
        CHECK(has(notes.back(), "computed the sparse latents"));
        check_values(c);
    }
    CHECK_FALSE(fs::exists(path + ".tmp"));
}

}  // namespace test_train
