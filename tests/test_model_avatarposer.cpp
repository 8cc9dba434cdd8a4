// The AvatarPoser baseline (model/avatarposer.hpp, losses.hpp avatarposer_objective, train_avatarposer.hpp,
// eval/avatarposer_predictor.hpp). Where expected numbers come from:
//  - the parameter count 4,124,804 of the published size: the count of the official model
//    (eth-siplab/AvatarPoser models/network.py at d 256, 3 layers, 8 heads, ff 2048), recomputed by hand;
//  - the forward pass and the loss: the PyTorch 1.13 fixture tests/data/fixtures/torch/avatarposer.safetensors
//    (tests/data/fixtures/make_avatarposer_fixture.py, PyTorch's own modules), run through the fixture registry;
//  - the loss by hand: known offsets between prediction and truth, positions from eval's double FK;
//  - causality and the predictor's windows: the model's own forward on windows built by hand;
//  - training: a tiny run, and --resume after a simulated kill against the uninterrupted run (bit-exact).
#include <doctest/doctest.h>

#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/eval/avatarposer_predictor.hpp>
#include <sparsepose/model/avatarposer.hpp>
#include <sparsepose/model/losses.hpp>
#include <sparsepose/testing/fixtures.hpp>
#include <sparsepose/train/train.hpp>

#include "test_util.hpp"
#include "train_test_util.hpp"

namespace test_model_avatarposer {
using namespace sparsepose_test;
using namespace sparsepose;
using namespace train_test;

namespace {

model::AvatarPoserConfig tiny_ap(int64_t window = 6) {
    model::AvatarPoserConfig c;
    c.d_model = 16;
    c.layers = 2;
    c.heads = 2;
    c.feedforward = 32;
    c.dropout = 0.1;
    c.window = window;
    c.head_hidden = 12;
    return c;
}

Tensor<float> random_sparse(int64_t n, uint64_t seed) {
    Rng r(seed);
    Tensor<float> x(Shape{n, data::kSparseDim});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(r.uniform(-1, 1));
    return x;
}

model::Config config_of(const nlohmann::json& model) {
    nlohmann::json j = {{"format", "sparsepose-config"}, {"version", 1}, {"model", model}};
    return model::parse_config(j, "ap.json");
}

}  // namespace

TEST_CASE("avatarposer: the published size has the official parameter count; names and shapes") {
    const model::AvatarPoser<float> paper(model::AvatarPoserConfig{}, 1);  // d 256, 3 layers, 8 heads, ff 2048
    // by hand: embedding 54*256+256; per layer in_proj 3*256*256+768, out_proj 256*256+256, linear1
    // 256*2048+2048, linear2 2048*256+256, two norms 4*256; heads 256*256+256 + 256*6+6 and 256*256+256 + 256*126+126
    const int64_t layer = 3 * 256 * 256 + 768 + 256 * 256 + 256 + 256 * 2048 + 2048 + 2048 * 256 + 256 + 4 * 256;
    const int64_t count = 54 * 256 + 256 + 3 * layer + (256 * 256 + 256 + 256 * 6 + 6) + (256 * 256 + 256 + 256 * 126 + 126);
    CHECK(count == 4124804);  // the official model's parameter count
    CHECK(paper.num_parameters() == 4124804);
    CHECK(paper.kind() == std::string("avatarposer"));
    for (const char* n : {"linear_embedding.weight", "transformer_encoder.layers.2.self_attn.in_proj_weight",
                          "transformer_encoder.layers.0.norm2.bias", "stabilizer.0.weight", "stabilizer.2.bias",
                          "joint_rotation_decoder.0.bias", "joint_rotation_decoder.2.weight"})
        CHECK_MESSAGE(paper.store().contains(n), n);
    CHECK(paper.store().get("stabilizer.2.weight").value.shape() == Shape{6, 256});
    CHECK(paper.store().get("joint_rotation_decoder.2.weight").value.shape() == Shape{126, 256});
    // The official training's init: Linear weights 0.2 clamp(N(0, 2 / fan_in), -1, 1), so std 0.2 sqrt(2 / 256)
    // for linear1 (fan_in 256) and 0.2 sqrt(2 / 2048) for linear2; in_proj_weight keeps xavier_uniform
    // (bound sqrt(6 / (256 + 768)), std bound / sqrt 3).
    auto stats = [&](const char* name) {
        const Tensor<float>& w = paper.store().get(name).value;
        double sq = 0, mx = 0;
        for (int64_t i = 0; i < w.numel(); ++i) {
            sq += double(w[i]) * w[i];
            mx = std::max(mx, std::abs(double(w[i])));
        }
        return std::make_pair(std::sqrt(sq / double(w.numel())), mx);
    };
    CHECK(stats("transformer_encoder.layers.0.linear1.weight").first == doctest::Approx(0.2 * std::sqrt(2.0 / 256)).epsilon(0.02));
    CHECK(stats("transformer_encoder.layers.2.linear2.weight").first == doctest::Approx(0.2 * std::sqrt(2.0 / 2048)).epsilon(0.02));
    CHECK(stats("linear_embedding.weight").second <= 0.2);
    const double xavier = std::sqrt(6.0 / (256 + 768));
    CHECK(stats("transformer_encoder.layers.1.self_attn.in_proj_weight").first == doctest::Approx(xavier / std::sqrt(3.0)).epsilon(0.02));
    CHECK(stats("transformer_encoder.layers.1.self_attn.in_proj_weight").second <= xavier);

    const model::AvatarPoser<float> m(tiny_ap(), 3);
    const Tensor<float> y = m.infer(random_sparse(4 * 6, 1).reshape(Shape{4, 6, 54}));
    CHECK(y.shape() == Shape{4, 132});
    CHECK(has(error_of([&] { m.infer(Tensor<float>(Shape{2, 6, 53})); }), "x must be [B, T, 54], got [2, 6, 53]"));
}

TEST_CASE("avatarposer: the predictor is causal and feeds the start-padded window ending at each frame") {
    const model::AvatarPoser<float> m(tiny_ap(6), 5);
    const eval::AvatarPoserPredictor<float> p(m, 7);  // batch 7: several batches, one partial
    const Tensor<float> a = random_sparse(20, 2);
    Tensor<float> b = a.clone();
    for (int64_t i = 12 * 54; i < b.numel(); ++i) b[i] += 0.5f;  // frames 12.. changed
    const Tensor<float> ya = p.predict_6d(a), yb = p.predict_6d(b);
    REQUIRE(ya.shape() == Shape{20, 132});
    for (int64_t i = 0; i < 12 * 132; ++i) REQUIRE(ya[i] == yb[i]);  // frames 0..11: bit-identical
    double diff = 0;
    for (int64_t i = 12 * 132; i < 13 * 132; ++i) diff = std::max(diff, std::abs(double(ya[i]) - yb[i]));
    CHECK(diff > 1e-4);  // frame 12 sees the change
    // Frame 2 by hand: frames [0, 0, 0, 0, 1, 2] (padded by frame 0), normalized per frame (Eq. 4-7).
    Tensor<float> x = a.clone();
    data::normalize_global_positions(x, data::SignalLayout::paper);
    Tensor<float> w(Shape{1, 6, 54});
    const int64_t frames[6] = {0, 0, 0, 0, 1, 2};
    for (int k = 0; k < 6; ++k) std::copy(x.data() + frames[k] * 54, x.data() + frames[k] * 54 + 54, w.data() + k * 54);
    const Tensor<float> y2 = m.infer(w);
    for (int64_t i = 0; i < 132; ++i) CHECK(y2[i] == doctest::Approx(ya[2 * 132 + i]).epsilon(1e-5));
}

TEST_CASE("avatarposer: l1_loss and the objective by hand (known offsets; positions from eval's FK)") {
    const Var<double> a = Var<double>::constant(Tensor<double>::from(Shape{3}, {1.0, -2.0, 0.5}));
    const Var<double> b = Var<double>::constant(Tensor<double>::from(Shape{3}, {0.0, 1.0, 0.5}));
    CHECK(model::l1_loss(a, b).value()[0] == doctest::Approx((1.0 + 3.0 + 0.0) / 3.0));
    CHECK(has(error_of([&] { model::l1_loss(a, Var<double>::constant(Tensor<double>(Shape{2}))); }), "same shape"));

    const model::AvatarPoser<double> m(tiny_ap(4), 9);
    m.store().set_training(false);
    Rng r(4);
    Tensor<double> x(Shape{2, 4, 54});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = r.uniform(-1, 1);
    const Tensor<double> pred = m.forward(Var<double>::constant(x)).value();
    Tensor<double> truth = pred.clone();
    for (int64_t b = 0; b < 2; ++b)
        for (int64_t k = 0; k < 132; ++k) truth[b * 132 + k] += (k < 6 ? 0.1 : -0.2) * (k % 2 ? 1 : -1);
    const body::Skeleton sk = body::Skeleton::make(body::BodyModel::neutral);
    const model::LossTerms<double> t = model::avatarposer_objective(m, Var<double>::constant(x), truth, sk);
    CHECK(t.value("root") == doctest::Approx(0.1));
    CHECK(t.value("rot") == doctest::Approx(0.2));
    // FK positions of both (root-relative: zero translation) by eval's double FK of the Gram-Schmidt rotations
    const Tensor<double> rp = eval::rot6d_to_rotations(pred.data(), 2), rt = eval::rot6d_to_rotations(truth.data(), 2);
    const Tensor<double> pp = body::forward_kinematics<double>(rp, Tensor<double>(), sk).positions;
    const Tensor<double> pt = body::forward_kinematics<double>(rt, Tensor<double>(), sk).positions;
    double l1 = 0;
    for (int64_t i = 0; i < pp.numel(); ++i) l1 += std::abs(pp[i] - pt[i]);
    l1 /= static_cast<double>(pp.numel());
    CHECK(l1 > 1e-3);
    CHECK(t.value("pos") == doctest::Approx(l1).epsilon(1e-9));
    CHECK(t.total_value() == doctest::Approx(0.02 * 0.1 + 0.2 + l1).epsilon(1e-9));
    CHECK(has(error_of([&] { model::avatarposer_objective(m, Var<double>::constant(x), Tensor<double>(Shape{2, 131}), sk); }),
              "truth must be [B, 132]"));
}

TEST_CASE("avatarposer: forward and loss match PyTorch 1.13 (fixture through the registry, double and float)") {
    const std::string path = (test_data_dir() / "fixtures" / "torch" / "avatarposer.safetensors").string();
    REQUIRE(std::filesystem::exists(path));
    const fixtures::Case c = fixtures::load_case(path);
    for (const fixtures::Precision p : {fixtures::Precision::Double, fixtures::Precision::Float}) {
        const std::vector<fixtures::Row> rows = fixtures::run_case(fixtures::fixture_registry(), c, p);
        CHECK(rows.size() >= 4);
        for (const auto& row : rows) CHECK_MESSAGE(row.pass, row.tensor << " " << row.error << " " << row.note);
    }
}

TEST_CASE("avatarposer config: the block, its errors, and its absence") {
    const model::Config c = config_of({{"avatarposer", {{"d_model", 32}, {"heads", 4}, {"window", 60}}}});
    REQUIRE(c.model.avatarposer);
    CHECK(c.model.avatarposer->window == 60);
    CHECK(c.model.avatarposer->layers == 3);  // the published default
    CHECK(model::parse_config(model::to_json(c), "again").model.avatarposer->d_model == 32);  // round trip
    CHECK_FALSE(config_of(nlohmann::json::object()).model.avatarposer);
    CHECK_FALSE(model::to_json(config_of(nlohmann::json::object()))["model"].contains("avatarposer"));
    CHECK(has(error_of([] { config_of({{"avatarposer", {{"d_model", 30}, {"heads", 4}}}}); }),
              "ap.json: model.avatarposer.heads: 4 does not divide d_model 30"));
    CHECK(has(error_of([] { config_of({{"avatarposer", {{"window", 0}}}}); }), "model.avatarposer.window: 0 must be in [1, 1024]"));
    CHECK(has(error_of([] { config_of({{"avatarposer", {{"windows", 40}}}}); }), "model.avatarposer.windows: unknown key"));
    CHECK(has(error_of([] { model::AvatarPoser<float> m(config_of(nlohmann::json::object())); }),
              "ap.json: model.avatarposer is missing"));
    nlohmann::json j = {{"format", "sparsepose-config"}, {"version", 1},
                        {"train", {{"avatarposer", {{"augment", {{"offset_m", 0.5}}}}}}}};
    CHECK(has(error_of([&] { train::parse_train_config(model::parse_config(j, "t.json")); }),
              "train.avatarposer.augment.offset_m: the avatarposer stage has no offset augmentation"));
    j["train"]["avatarposer"] = {{"latent_yaw_copies", 2}};
    CHECK(has(error_of([&] { train::parse_train_config(model::parse_config(j, "t.json")); }),
              "train.avatarposer.latent_yaw_copies: unknown key"));
    const train::TrainConfig d = train::parse_train_config(config_of(nlohmann::json::object()));
    CHECK(d.avatarposer.batch == 256);  // the official recipe: Adam 1e-4, batch 256
    CHECK(d.avatarposer.lr == 1e-4);
    CHECK_FALSE(d.avatarposer.adamw);
    CHECK(train::parse_stage("avatarposer") == train::Stage::avatarposer);
    CHECK(std::string(train::stage_name(train::Stage::avatarposer)) == "avatarposer");
}

TEST_CASE("train avatarposer: a tiny run; --resume after a simulated kill gives byte-identical weights") {
    const std::string dir = tmp_dir("avatarposer_resume");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["avatarposer"]["epochs"] = 2;
        j["train"]["avatarposer"]["checkpoint_every"] = 2;  // the killed run resumes from step 2's checkpoint
    });
    std::ostringstream log;
    train::TrainOptions o = options(train::Stage::avatarposer, cfg, data, dir + "/full", log);
    const train::TrainResult full = train::run(o);
    REQUIRE(full.loop.finished);
    CHECK(full.loop.steps >= 5);
    CHECK(has(log.str(), "model avatarposer: "));
    CHECK(has(log.str(), "windows of 8 frame(s)"));  // model.avatarposer.window, not the config's window 12
    const train::RunModel run = train::open_run(dir + "/full", train::Stage::avatarposer, "--run");
    CHECK(run.config.model.avatarposer->window == 8);

    o.out_dir = dir + "/killed";
    o.max_steps = 3;
    CHECK_FALSE(train::run(o).loop.finished);
    o.max_steps = 0;
    o.resume = true;
    REQUIRE(train::run(o).loop.finished);
    CHECK(has(log.str(), "resuming " + dir + "/killed at epoch 1, batch 2 (step 2)"));
    CHECK(read_bytes(dir + "/killed/model.safetensors") == read_bytes(dir + "/full/model.safetensors"));

    // no model.avatarposer: a clear error before anything is written
    const std::string bare = tiny_config(dir, "bare", [](nlohmann::json& j) { j["model"].erase("avatarposer"); });
    o = options(train::Stage::avatarposer, bare, data, dir + "/bare_run", log);
    CHECK(has(error_of([&] { train::run(o); }), bare + ": model.avatarposer is missing"));
    CHECK_FALSE(std::filesystem::exists(dir + "/bare_run"));
    // --prior is not needed (noted); a sequence-stage reader refuses the run
    CHECK(has(error_of([&] { train::open_run(dir + "/full", train::Stage::sequence, "--run"); }),
              "holds a avatarposer (a 'avatarposer' run), expected a sequence_model"));
}

}  // namespace test_model_avatarposer
