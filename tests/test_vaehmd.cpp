// The VAE-HMD baseline (model/vae_hmd.hpp, model/vae_hmd_losses.hpp, train/train_vaehmd.hpp,
// eval/vaehmd_predictor.hpp): config, shapes, the losses by hand, causality, both training phases and
// eval through the API and the command line on the tiny bundled dataset. Gradients: the gradient-check
// table (model/vae_hmd_gradcheck_cases.hpp); PyTorch: test_vaehmd_torch.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <iostream>
#include <sparsepose/eval/vaehmd_predictor.hpp>
#include <sparsepose/io/weights.hpp>
#include <sparsepose/model/vae_hmd_losses.hpp>
#include <sparsepose/testing/fixtures_vaehmd.hpp>
#include <sstream>

#include "../tools/cmd_eval.hpp"
#include "../tools/cmd_train.hpp"
#include "fixture_cases.hpp"
#include "train_test_util.hpp"

namespace test_vaehmd {

using namespace train_test;
using namespace sparsepose;
using namespace sparsepose::train;

namespace {

model::VaeHmdConfig small_cfg(int64_t window) {
    model::VaeHmdConfig c;
    c.latent = 5;
    c.hidden = 16;
    c.blocks = 3;
    c.window = window;
    return c;
}

// Rotation about z by `a` radians, as [9] row-major.
void rot_z(double a, double* R) {
    const double c = std::cos(a), s = std::sin(a);
    const double v[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    std::copy(v, v + 9, R);
}

// stdout of f (the commands print their tables there).
template <class F>
std::string stdout_of(F&& f) {
    std::ostringstream s;
    std::streambuf* old = std::cout.rdbuf(s.rdbuf());
    try {
        f();
    } catch (...) {
        std::cout.rdbuf(old);
        throw;
    }
    std::cout.rdbuf(old);
    return s.str();
}

}  // namespace

TEST_CASE("vaehmd config: model.vaehmd parsed, round-tripped, optional; bad values name the key") {
    const model::Config paper = model::read_config(kRepo + "/configs/paper.json");
    REQUIRE(paper.model.vaehmd);
    CHECK(paper.model.vaehmd->latent == 30);  // the paper's code: latent_dim 30, 256 wide, k = 3, 16 frames
    CHECK(paper.model.vaehmd->hidden == 256);
    CHECK(paper.model.vaehmd->blocks == 3);
    CHECK(paper.model.vaehmd->window == 16);
    CHECK(paper.model.vaehmd->beta == 1.0);
    CHECK(model::to_json(model::parse_config(model::to_json(paper), "x")) == model::to_json(paper));
    const TrainConfig tc = parse_train_config(paper);
    CHECK(tc.stage(Stage::vaehmd).batch == 64);
    CHECK(tc.stage(Stage::vaehmd_pose).epochs == 150);

    nlohmann::json j = model::to_json(paper);
    j["model"].erase("vaehmd");
    j["train"].erase("vaehmd");
    const model::Config none = model::parse_config(j, "none.json");
    CHECK_FALSE(none.model.vaehmd);
    CHECK_FALSE(model::to_json(none)["model"].contains("vaehmd"));
    CHECK(has(error_of([&] { model::vaehmd_config(none); }), "none.json: model.vaehmd is missing"));
    CHECK(has(error_of([&] { parse_train_config(none).stage(Stage::vaehmd); }), "none.json: train.vaehmd is missing"));
    CHECK_NOTHROW(parse_train_config(none).stage(Stage::vaehmd_pose));

    auto bad = [&](const char* key, nlohmann::json v) {
        nlohmann::json k = model::to_json(paper);
        k["model"]["vaehmd"][key] = v;
        return error_of([&] { model::parse_config(k, "bad.json"); });
    };
    CHECK(has(bad("hidden", 100), "bad.json: model.vaehmd.hidden: 100 must be a multiple of 8"));
    CHECK(has(bad("latent", 0), "model.vaehmd.latent: must be a positive integer"));
    CHECK(has(bad("dropout", 1.0), "model.vaehmd.dropout: must be in [0, 1)"));
    CHECK(has(bad("beta", -1), "model.vaehmd.beta: must be a finite number >= 0"));
    CHECK(has(bad("windw", 3), "windw"));
    nlohmann::json off = model::to_json(paper);
    off["train"]["vaehmd"]["augment"]["offset_m"] = 0.5;
    CHECK(has(error_of([&] { parse_train_config(model::parse_config(off, "off.json")); }),
              "train.vaehmd.augment.offset_m: the vaehmd stage has no offset augmentation"));
    CHECK(parse_stage("vaehmd-pose") == Stage::vaehmd_pose);
    CHECK(has(error_of([] { parse_stage("vae"); }), "expected prior, sparse, seq, avatarposer, vaehmd-pose or vaehmd"));
}

TEST_CASE("vaehmd models: shapes, parameter names, mu in eval mode, sampling in training or with eps") {
    model::VaeHmdPose<float> pose(small_cfg(1), 3);
    Rng r(5);
    Tensor<float> p(Shape{4, 132});
    for (int64_t i = 0; i < p.numel(); ++i) p[i] = static_cast<float>(r.uniform(-1, 1));
    pose.set_training(false);
    const auto a = pose.forward(Var<float>::constant(p));
    CHECK(a.mu.shape() == Shape{4, 5});
    CHECK(a.logvar.shape() == Shape{4, 5});
    CHECK(a.recon.shape() == Shape{4, 132});
    // 132 -> 16, 3 blocks (2 linears + alpha), 16 -> 10; decoder 5 -> 16, 3 blocks, 16 -> 132
    const int64_t block = 2 * (16 * 16 + 16) + 1;
    CHECK(pose.num_parameters() == (132 * 16 + 16) + 3 * block + (16 * 10 + 10) + (5 * 16 + 16) + 3 * block + (16 * 132 + 132));
    CHECK(has(error_of([&] { pose.forward(Var<float>::constant(Tensor<float>(Shape{4, 54}))); }), "poses must be [B, 132]"));
    // eps = 0 decodes mu; eval mode without eps too; training mode samples.
    const Tensor<float> zero = Tensor<float>::full(Shape{4, 5}, 0.0f);
    const auto b = pose.forward(Var<float>::constant(p), &zero);
    for (int64_t i = 0; i < b.recon.numel(); ++i) CHECK(b.recon.value()[i] == a.recon.value()[i]);
    pose.set_training(true);
    const auto c = pose.forward(Var<float>::constant(p));
    double diff = 0;
    for (int64_t i = 0; i < c.recon.numel(); ++i) diff += std::fabs(c.recon.value()[i] - a.recon.value()[i]);
    CHECK(diff > 1e-3);

    model::VaeHmd<float> win(small_cfg(8), 3);
    Tensor<float> x(Shape{2, 8, 54});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(r.uniform(-1, 1));
    win.set_training(false);
    const auto w = win.forward(Var<float>::constant(x));
    CHECK(w.mu.shape() == Shape{2, 5});
    CHECK(w.recon.shape() == Shape{2, 132});
    bool names = false;
    for (const auto& e : win.store().entries()) names |= e.name == "encoder.conv2.0.conv1.weight" && e.value.shape() == Shape{8, 9, 3};
    CHECK(names);
    CHECK(has(error_of([&] { win.forward(Var<float>::constant(Tensor<float>(Shape{2, 7, 54}))); }), "must be [B, 8, 54] (window 8)"));
    // The decoder copies from a pose VAE by name; a pose VAE of another latent size is refused.
    win.load_decoder_from(pose);
    model::VaeHmdConfig six = small_cfg(1);
    six.latent = 6;
    model::VaeHmdPose<float> other(six, 1);
    CHECK(has(error_of([&] { win.load_decoder_from(other); }), "the pose VAE has no parameter decoder.input.weight"));
}

TEST_CASE("vaehmd losses by hand: squared FK error, geodesic angles, acos continued linearly") {
    // acos_linear: acos inside +-b, the tangent at +-b outside (pytorch3d acos_linear_extrapolation).
    const double b = 1 - 1e-4;
    Tensor<double> xs(Shape{5});
    const double vals[5] = {0.3, -0.7, 1.0, -1.2, 1.5};
    for (int i = 0; i < 5; ++i) xs[i] = vals[i];
    const Tensor<double> y = acos_linear(Var<double>::constant(xs), b).value();
    const double slope = -1 / std::sqrt(1 - b * b);
    CHECK(y[0] == doctest::Approx(std::acos(0.3)));
    CHECK(y[1] == doctest::Approx(std::acos(-0.7)));
    CHECK(y[2] == doctest::Approx(std::acos(b) + slope * (1 - b)));  // 0.00707 rad: the reference's floor
    CHECK(y[2] == doctest::Approx(0.0070711).epsilon(1e-4));
    CHECK(y[3] == doctest::Approx(std::acos(-b) + slope * (-1.2 + b)));
    CHECK(y[4] == doctest::Approx(std::acos(b) + slope * (1.5 - b)));
    CHECK(has(error_of([&] { acos_linear(Var<double>::constant(xs), 1.0); }), "bound must be in (0, 1)"));

    // Two batch rows; row 0: every joint rotated 0.5 rad about z from the truth, row 1: 2.0 rad.
    Tensor<double> pred(Shape{2, 22, 3, 3}), truth(Shape{2, 22, 3, 3});
    for (int64_t j = 0; j < 22; ++j) {
        rot_z(0.1 * j, truth.data() + j * 9);
        rot_z(0.1 * j + 0.5, pred.data() + j * 9);
        rot_z(-0.05 * j, truth.data() + (22 + j) * 9);
        rot_z(-0.05 * j - 2.0, pred.data() + (22 + j) * 9);
    }
    const double rot = model::vaehmd_rotation_loss(Var<double>::constant(pred), Var<double>::constant(truth)).value()[0];
    CHECK(rot == doctest::Approx((22 * 0.5 + 22 * 2.0) / 2));  // mean over b of the summed angles
    Tensor<double> pa(Shape{2, 22, 3}), pb(Shape{2, 22, 3});
    pa.fill(0.0);
    pb.fill(0.0);
    pb[0] = 0.3;   // row 0, joint 0, x: 0.09
    pb[22 * 3 + 5] = -0.4;  // row 1, joint 1, z: 0.16
    const double pos = model::vaehmd_position_loss(Var<double>::constant(pa), Var<double>::constant(pb)).value()[0];
    CHECK(pos == doctest::Approx((0.09 + 0.16) / 2));

    // The objective: 2500 pos + 100 rot + beta KL; a perfect pose gives pos 0 and rot = 22 x 0.00707.
    model::VaeHmdOutput<double> o;
    Tensor<double> x6(Shape{1, 132});
    for (int64_t j = 0; j < 22; ++j) {
        const double v[6] = {1, 0, 0, 0, 1, 0};  // identity, columns layout
        std::copy(v, v + 6, x6.data() + j * 6);
    }
    o.recon = Var<double>::constant(x6);
    o.mu = Var<double>::constant(Tensor<double>::full(Shape{1, 2}, 0.5));
    o.logvar = Var<double>::constant(Tensor<double>::full(Shape{1, 2}, 0.0));
    const auto t = model::vaehmd_objective(o, x6, body::Skeleton::make(body::BodyModel::neutral), 2.0);
    CHECK(t.value("pos") == doctest::Approx(0.0));
    CHECK(t.value("rot") == doctest::Approx(22 * 0.0070711).epsilon(1e-4));
    CHECK(t.value("kl") == doctest::Approx(0.25));  // -1/2 sum (1 + 0 - 0.25 - 1) over 2 dims
    CHECK(t.total_value() == doctest::Approx(100 * t.value("rot") + 2.0 * 0.25));
}

TEST_CASE("vaehmd predictor: causal (frame t reads frames <= t), mu by default, seeded sampling") {
    model::VaeHmd<float> m(small_cfg(6), 4);
    Rng r(2);
    for (auto& e : m.store().entries())  // alpha != 0, so the residual blocks matter
        for (int64_t i = 0; i < e.value.numel(); ++i) e.value[i] += static_cast<float>(r.uniform(-0.2, 0.2));
    Tensor<float> s(Shape{20, 54});
    for (int64_t i = 0; i < s.numel(); ++i) s[i] = static_cast<float>(r.uniform(-1, 1));
    const eval::VaeHmdPredictor<float> p(m, false, 1, 7);  // batch 7: batches do not align with the window
    const Tensor<float> a = p.predict_6d(s, "seq");
    Tensor<float> s2 = s.clone();
    for (int64_t i = 12 * 54; i < s2.numel(); ++i) s2[i] += 0.5f;  // change frames 12..19
    const Tensor<float> b = p.predict_6d(s2, "seq");
    double before = 0, after = 0;
    for (int64_t t = 0; t < 20; ++t)
        for (int64_t k = 0; k < 132; ++k) (t < 12 ? before : after) += std::fabs(a[t * 132 + k] - b[t * 132 + k]);
    CHECK(before == 0.0);
    CHECK(after > 1e-3);
    // One window of one batch equals the batched prediction at its frame (start padded by frame 0).
    Tensor<float> w(Shape{1, 6, 54});
    for (int64_t k = 0; k < 6; ++k) {
        const int64_t t = std::max<int64_t>(3 - 5 + k, 0);
        Tensor<float> f = s.clone();
        data::normalize_global_positions(f, data::SignalLayout::paper);
        std::copy(f.data() + t * 54, f.data() + (t + 1) * 54, w.data() + k * 54);
    }
    m.set_training(false);
    const Tensor<float> one = m.forward(Var<float>::constant(w)).recon.value();
    for (int64_t k = 0; k < 132; ++k) CHECK(one[k] == doctest::Approx(a[3 * 132 + k]).epsilon(1e-5));
    // Sampling: reproducible for a seed, another seed differs, and the mean is not a sample.
    const eval::VaeHmdPredictor<float> s1(m, true, 9, 7), s1b(m, true, 9, 256), s3(m, true, 10, 7);
    const Tensor<float> z1 = s1.predict_6d(s, "seq"), z1again = s1.predict_6d(s, "seq"), z1b = s1b.predict_6d(s, "seq"),
                        z3 = s3.predict_6d(s, "seq"), other = s1.predict_6d(s, "another sequence");
    double d11 = 0, d1b = 0, d13 = 0, d1a = 0, dname = 0;
    for (int64_t i = 0; i < z1.numel(); ++i) {
        d11 += std::fabs(z1[i] - z1again[i]);
        d1b = std::max<double>(d1b, std::fabs(z1[i] - z1b[i]));
        d13 += std::fabs(z1[i] - z3[i]);
        d1a += std::fabs(z1[i] - a[i]);
        dname += std::fabs(z1[i] - other[i]);
    }
    CHECK(d11 == 0.0);
    CHECK(d1b < 1e-4);  // the same eps per frame at another batch size (only the products' rounding differs)
    CHECK(d13 > 1e-2);
    CHECK(d1a > 1e-2);
    CHECK(dname > 1e-2);  // each sequence has its own draws
}

TEST_CASE("train vaehmd-pose then vaehmd --prior: the decoder frozen, --prior checked, eval through the CLI") {
    const std::string dir = tmp_dir("vaehmd");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg");
    std::ostringstream out;
    // Phase 1 through the command line.
    const std::string pose_msg = stdout_of([&] {
        CHECK(cli::train_command().run({"vaehmd-pose", "--config", cfg, "--data", data, "--out", dir + "/pose",
                                        "--threads", "2", "--quiet"}) == 0);
    });
    // every 4th of the 144 train frames = 37 poses, batch 16: 3 steps
    CHECK(has(pose_msg, "train vaehmd_pose: 37 train windows, 15 validation windows of 1 frame(s)"));
    CHECK(has(pose_msg, "trained vaehmd-pose: 3 steps"));
    const auto recs = read_log(dir + "/pose/log.jsonl");
    REQUIRE(recs.size() == 4);
    for (const char* k : {"pos", "rot", "kl", "total"}) CHECK_MESSAGE(recs[0]["loss"].contains(k), k);

    // --prior errors: missing, another stage's run, another latent size.
    auto err = [&](TrainOptions o) { return error_of([&] { run(o); }); };
    TrainOptions o = options(Stage::vaehmd, cfg, data, dir + "/win", out);
    CHECK(has(err(o), "train vaehmd: needs the finished pose VAE run (--prior RUN_DIR of `sparsepose train vaehmd-pose`)"));
    const std::string other = tiny_config(dir, "other", [](nlohmann::json& j) { j["model"]["vaehmd"]["latent"] = 6; });
    o.prior_dir = dir + "/pose";
    o.config_path = other;
    CHECK(has(err(o), "is a pose VAE with model.vaehmd.latent 4 but " + other + " says latent 6"));
    const std::string noblock = tiny_config(dir, "noblock", [](nlohmann::json& j) { j["train"].erase("vaehmd"); });
    o.config_path = noblock;
    CHECK(has(err(o), noblock + ": train.vaehmd is missing"));
    const std::string nomodel = tiny_config(dir, "nomodel", [](nlohmann::json& j) { j["model"].erase("vaehmd"); });
    CHECK(has(err(options(Stage::vaehmd_pose, nomodel, data, dir + "/x", out)), nomodel + ": model.vaehmd is missing"));
    CHECK_FALSE(fs::exists(dir + "/win"));
    CHECK_FALSE(fs::exists(dir + "/x"));

    // Phase 2 through the command line (window 4 of the tiny config).
    const std::string msg = stdout_of([&] {
        CHECK(cli::train_command().run({"vaehmd", "--config", cfg, "--data", data, "--out", dir + "/win", "--prior",
                                        dir + "/pose", "--threads", "2", "--quiet"}) == 0);
    });
    CHECK(has(msg, "trained vaehmd: 3 steps"));
    // --resume after a simulated kill reaches the same weights (the shared loop, the frozen decoder reloaded).
    const std::string ck = tiny_config(dir, "ck", [](nlohmann::json& j) { j["train"]["vaehmd"]["checkpoint_every"] = 1; });
    TrainOptions full = options(Stage::vaehmd, ck, data, dir + "/full", out);
    full.prior_dir = dir + "/pose";
    CHECK(run(full).loop.finished);
    TrainOptions killed = full;
    killed.out_dir = dir + "/killed";
    killed.max_steps = 2;
    CHECK_FALSE(run(killed).loop.finished);
    CHECK(read_checkpoint_manifest(dir + "/killed")->step == 2);
    killed.max_steps = 0;
    killed.resume = true;
    CHECK(run(killed).loop.finished);
    CHECK(read_bytes(dir + "/killed/model.safetensors") == read_bytes(dir + "/full/model.safetensors"));
    // A vaehmd run is not a pose VAE: as --prior it is refused by its kind.
    o.config_path = cfg;
    o.prior_dir = dir + "/win";
    o.out_dir = dir + "/again";
    CHECK(has(err(o), "holds a vaehmd (a 'vaehmd' run), expected a vaehmd_pose (a 'vaehmd_pose' run)"));

    // The decoder is exactly phase 1's; the encoder trained.
    model::VaeHmdPose<float> pose(*model::weights_config(dir + "/pose/model.safetensors").model.vaehmd, 0);
    model::load_model(dir + "/pose/model.safetensors", pose);
    model::VaeHmd<float> win(*model::weights_config(dir + "/win/model.safetensors").model.vaehmd, 0);
    model::load_model(dir + "/win/model.safetensors", win);
    const model::VaeHmd<float> init(win.config(), derive_seed(1, "init/vaehmd"));  // the run's initial weights
    int decoder = 0, moved = 0;
    for (const auto& e : win.store().entries()) {
        if (e.name.rfind("decoder.", 0) == 0) {
            for (const auto& q : pose.store().entries())
                if (q.name == e.name) {
                    ++decoder;
                    for (int64_t i = 0; i < e.value.numel(); ++i) REQUIRE(e.value[i] == q.value[i]);
                }
        }
    }
    for (const auto& e : win.store().entries())
        for (const auto& q : init.store().entries())
            if (q.name == e.name && e.name.rfind("encoder.", 0) == 0)
                for (int64_t i = 0; i < e.value.numel(); ++i) moved += e.value[i] != q.value[i];
    CHECK(decoder == 2 + 3 * 5 + 2);  // input, 3 blocks of 5 tensors, output
    CHECK(moved > 100);

    // eval --run: the phase-2 run (mu), then --sample-z with a seed, twice, and another seed.
    auto eval_json = [&](std::vector<std::string> extra, const std::string& json) {
        std::vector<std::string> args = {"--run", dir + "/win", "--data", data, "--split", "validation", "--json", json, "--quiet"};
        args.insert(args.end(), extra.begin(), extra.end());
        const std::string text = stdout_of([&] { CHECK(cli::eval_command().run(args) == 0); });
        std::ifstream in(json);
        return std::make_pair(text, nlohmann::json::parse(in));
    };
    const auto mu = eval_json({}, dir + "/mu.json");
    CHECK(has(mu.first, "win: VAE-HMD, window 4, z = mu"));
    const double mpjpe = mu.second["models"][0]["metrics"]["mpjpe_cm"].get<double>();
    CHECK(std::isfinite(mpjpe));
    CHECK(mpjpe > 0);
    const auto s1 = eval_json({"--sample-z", "--seed", "3"}, dir + "/s1.json");
    const auto s2 = eval_json({"--sample-z", "--seed", "3"}, dir + "/s2.json");
    const auto s3 = eval_json({"--sample-z", "--seed", "4"}, dir + "/s3.json");
    CHECK(has(s1.first, "z = mu + sigma eps (--sample-z, seed 3)"));
    CHECK(s1.second["models"] == s2.second["models"]);
    CHECK(s1.second["models"][0]["metrics"]["mpjpe_cm"] != s3.second["models"][0]["metrics"]["mpjpe_cm"]);
    CHECK(s1.second["models"][0]["metrics"]["mpjpe_cm"] != mu.second["models"][0]["metrics"]["mpjpe_cm"]);
    // The pose VAE is not evaluable; --seed without --sample-z is a usage error.
    CHECK(has(error_of([&] { stdout_of([&] { cli::eval_command().run({"--run", dir + "/pose", "--data", data, "--split", "validation", "--quiet"}); }); }),
              "is the VAE-HMD pose VAE (`train vaehmd-pose`)"));
    bool usage = false;
    try {
        cli::eval_command().run({"--run", dir + "/win", "--data", data, "--seed", "3"});
    } catch (const cli::UsageError& e) {
        usage = has(e.what(), "--seed seeds --sample-z");
    }
    CHECK(usage);
}

}  // namespace test_vaehmd

namespace test_vaehmd {

TEST_CASE("vaehmd against PyTorch: pose VAE, window encoder (conv blocks) + decoder, objective (double, float)") {
    // tests/data/fixtures/torch/vaehmd_{pose,window,objective}.safetensors: written by
    // scripts/fixtures/vaehmd_fixture.py with PyTorch 1.13 in float64 (our modules rebuilt in PyTorch from
    // the paper code's description): outputs and d sum(output * upstream) / d (inputs, parameters).
    // Tolerance: the fixture tool's, max|ours - ref| / max|ref| <= 1e-9 (double), 1e-4 (float).
    fixtures::Registry reg;
    fixtures::add_vaehmd_fixture_runners(reg);
    const int rows = sparsepose_test::check_torch_fixture_cases(reg, {"vaehmd_pose", "vaehmd_window", "vaehmd_objective"});
    CHECK(rows > 2 * (3 + 3 + 4));  // every output and gradient tensor, in both precisions
}

}  // namespace test_vaehmd
