// Table 4's rows (model/ablations.hpp): the shipped configs are exactly ablation_config of their base
// configs; the ACTOR-style VAE prior (mu / sigma tokens, reparameterized latent, kl_loss against a plain
// double loop of its formula); and every row's training path end to end on the tiny dataset (four bundled
// clips): the VAE prior -> sparse -> sequence chain, the finetuned-encoder run (its encoder changes, its
// run directory is read by eval like any sequence run), the No Motion Prior row without a prior run.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/model/ablations.hpp>
#include <sparsepose/model/losses.hpp>
#include <sparsepose/train/sequence_run.hpp>

#include "../tools/cmd_eval.hpp"
#include "train_test_util.hpp"

namespace test_model_ablations {
inline nlohmann::json read_json(const std::string& p) { return nlohmann::json::parse(std::ifstream(p)); }
}  // namespace test_model_ablations

TEST_CASE("shipped Table 4 configs = ablation_config of configs/small.json and configs/paper.json") {
    using namespace train_test;
    for (const std::string size : {"small", "paper"}) {
        const nlohmann::json base = test_model_ablations::read_json(kRepo + "/configs/" + size + ".json");
        for (const auto& row : model::ablation_rows()) {
            if (row == "ours") continue;
            const std::string path = kRepo + "/configs/" + size + "_" + row + ".json";
            INFO(path);
            REQUIRE(fs::exists(path));
            CHECK(test_model_ablations::read_json(path) == model::ablation_config(base, row));
            const model::Config c = model::read_config(path);  // parses and validates
            if (row == "no_motion_prior") {
                CHECK_FALSE(c.model.sequence.motion_embedding);
                CHECK(c.loss.motion == 0.0);
            }
            if (row == "no_motion_loss") CHECK(c.loss.motion == 0.0);
            if (row == "finetuned_prior") CHECK(train::parse_train_config(c).sequence.finetune_sparse);
            if (row == "different_prior") {
                CHECK(c.model.prior_type == model::PriorType::actor_vae);
                CHECK(c.loss.kl == doctest::Approx(1e-5));
            }
        }
    }
    CHECK(has(error_of([] { model::ablation_config(nlohmann::json::object(), "no_prior"); }), "unknown Table 4 row 'no_prior'"));
    nlohmann::json bad = test_model_ablations::read_json(kRepo + "/configs/tiny.json");
    bad["loss"]["kl"] = 1e-5;
    CHECK(has(error_of([&] { model::parse_config(bad, "k.json"); }), "k.json: loss.kl: 1e-05 needs model.prior_type \"actor_vae\""));
    bad["model"]["prior_type"] = "vae";
    CHECK(has(error_of([&] { model::parse_config(bad, "k.json"); }), "model.prior_type: unknown prior type 'vae'"));
}

TEST_CASE("ACTOR-style VAE prior: mu / sigma tokens, z = mu + sigma eps in training, mu otherwise; kl_loss") {
    using namespace sparsepose;
    model::ModelConfig m;
    m.prior_type = model::PriorType::actor_vae;
    m.prior = model::TransformerConfig{8, 1, 2, 16, 0.0, nn::Activation::gelu};
    m.sparse = m.prior;
    model::MotionPrior<double> p(m, 6, 5);
    CHECK(p.is_vae());
    CHECK(p.store().contains("encoder.sigma_token"));
    Rng r(3);
    Tensor<double> motion(Shape{2, 6, model::kPoseDim});
    for (int64_t i = 0; i < motion.numel(); ++i) motion[i] = r.uniform(-1, 1);
    const Var<double> x = Var<double>::constant(motion);
    NoGradGuard ng;
    p.set_training(false);
    const model::PriorOutput<double> e = p.forward(x);
    REQUIRE(e.logvar.defined());
    const Tensor<double> mu = p.encode(x).value();
    for (int64_t i = 0; i < mu.numel(); ++i) CHECK(e.latent.value()[i] == mu[i]);
    const Tensor<double> recon_mu = p.decode(Var<double>::constant(mu), 6).value();
    for (int64_t i = 0; i < recon_mu.numel(); ++i) CHECK(e.recon.value()[i] == recon_mu[i]);
    // Training mode: same mu and logvar (no dropout here), a sampled z: another reconstruction, which
    // equals decoding mu + exp(logvar / 2) * eps with eps drawn from the store's generator.
    p.set_training(true);
    p.store().rng().reseed(11);
    const model::PriorOutput<double> t = p.forward(x);
    Rng eps_rng(11);
    Tensor<double> z(mu.shape());
    for (int64_t i = 0; i < z.numel(); ++i) z[i] = mu[i] + std::exp(0.5 * e.logvar.value()[i]) * eps_rng.normal();
    const Tensor<double> recon_z = p.decode(Var<double>::constant(z), 6).value();
    double diff = 0;
    for (int64_t i = 0; i < recon_z.numel(); ++i) {
        CHECK(t.recon.value()[i] == doctest::Approx(recon_z[i]).epsilon(1e-12));
        diff = std::max(diff, std::abs(t.recon.value()[i] - recon_mu[i]));
    }
    CHECK(diff > 1e-6);
    // kl_loss against its formula in a plain loop.
    double want = 0;
    for (int64_t b = 0; b < 2; ++b) {
        double s = 0;
        for (int64_t d = 0; d < 8; ++d) {
            const double u = mu[b * 8 + d], lv = e.logvar.value()[b * 8 + d];
            s += 1 + lv - u * u - std::exp(lv);
        }
        want += -0.5 * s / 2;
    }
    CHECK(model::kl_loss(e.latent, e.logvar).value()[0] == doctest::Approx(want).epsilon(1e-12));
    // The MotionCLIP prior has no sigma token and no logvar.
    m.prior_type = model::PriorType::motionclip;
    model::MotionPrior<double> plain(m, 6, 5);
    CHECK_FALSE(plain.store().contains("encoder.sigma_token"));
    CHECK_FALSE(plain.forward(x).logvar.defined());
}

TEST_CASE("Table 4 training paths on the tiny dataset: VAE prior chain, finetuned encoder, No Motion Prior") {
    using namespace train_test;
    const std::string dir = tmp_dir("ablations");
    const std::string data = tiny_dataset(dir);
    std::ostringstream log;
    const nlohmann::json tiny = test_model_ablations::read_json(kRepo + "/configs/tiny.json");
    auto config_of = [&](const std::string& row) {
        const std::string p = dir + "/" + row + ".json";
        write_json(p, model::ablation_config(tiny, row));
        return p;
    };
    const std::string ours = config_of("ours"), vae = config_of("different_prior"), fine = config_of("finetuned_prior"),
                      nomp = config_of("no_motion_prior"), noml = config_of("no_motion_loss");
    auto run = [&](train::Stage s, const std::string& cfg, const std::string& out, const std::string& prior,
                   const std::string& sparse) {
        train::TrainOptions o = options(s, cfg, data, dir + "/" + out, log);
        o.prior_dir = prior.empty() ? "" : dir + "/" + prior;
        o.sparse_dir = sparse.empty() ? "" : dir + "/" + sparse;
        const train::TrainResult r = train::run(o);
        REQUIRE(r.loop.finished);
        return r;
    };
    // With a Different Motion Prior: the VAE prior logs its KL term; a MotionCLIP config refuses it.
    run(train::Stage::prior, vae, "prior_vae", "", "");
    bool kl_logged = false;
    for (const auto& rec : train::read_log(dir + "/prior_vae/log.jsonl"))
        if (rec["kind"] == "train" && rec["loss"].contains("kl")) kl_logged = std::isfinite(rec["loss"]["kl"].get<double>());
    CHECK(kl_logged);
    CHECK(has(error_of([&] { run(train::Stage::sparse, ours, "sparse_wrong", "prior_vae", ""); }),
              "is a actor_vae prior but " + ours + " says model.prior_type motionclip"));
    run(train::Stage::sparse, vae, "sparse_vae", "prior_vae", "");
    run(train::Stage::sequence, vae, "seq_vae", "prior_vae", "sparse_vae");

    // With Finetuned Motion Prior: starts from a sparse run, trains it; eval reads the run as any other.
    run(train::Stage::prior, ours, "prior", "", "");
    run(train::Stage::sparse, ours, "sparse", "prior", "");
    run(train::Stage::sequence, fine, "seq_fine", "prior", "sparse");
    const std::string own = dir + "/seq_fine/" + train::kFinetunedSparseDir;
    REQUIRE(fs::exists(own + "/model.safetensors"));
    const train::SequenceRunFiles files = train::open_sequence_run(dir + "/seq_fine", "");
    REQUIRE(files.sparse);
    CHECK(files.sparse->dir == own);
    model::SparseMotionEncoder<float> before(files.sparse->config.model, files.sparse->config.window, 0),
        after(files.sparse->config.model, files.sparse->config.window, 0);
    model::load_model(dir + "/sparse/model.safetensors", before);
    model::load_model(own + "/model.safetensors", after);
    double changed = 0;
    for (int64_t i = 0; i < before.store().values().numel(); ++i)
        changed = std::max(changed, static_cast<double>(std::abs(before.store().values()[i] - after.store().values()[i])));
    CHECK(changed > 1e-5);  // the encoder was trained
    // The same sequence init as the frozen-encoder row: step-0 weights differ only through training.
    CHECK(has(error_of([&] {
              nlohmann::json j = model::ablation_config(model::ablation_config(tiny, "no_motion_prior"), "finetuned_prior");
              write_json(dir + "/bad.json", j);
              run(train::Stage::sequence, dir + "/bad.json", "seq_bad", "", "sparse");
          }),
              "finetune_sparse needs motion embeddings"));

    // No Motion Prior and No Motion Distance Loss: no prior run needed (loss.motion = 0).
    run(train::Stage::sequence, nomp, "seq_nomp", "", "");
    run(train::Stage::sequence, noml, "seq_noml", "", "sparse");

    // eval on the validation split of every row's run, causally, like ours.
    eval::EvalRequest e;
    e.runs = {dir + "/seq_fine", dir + "/seq_vae", dir + "/seq_nomp", dir + "/seq_noml"};
    e.data_dir = data;
    e.split = "validation";
    e.progress = false;
    std::ostringstream eval_out;
    e.out = &eval_out;
    const std::vector<eval::ModelResult> res = eval::run_eval(e);
    REQUIRE(res.size() == 4);
    fs::remove_all(dir);
}

TEST_CASE("keep = best_validation: the lowest-validation epoch's weights become model.safetensors, best.json says which") {
    using namespace train_test;
    const std::string dir = tmp_dir("keep_best");
    const std::string data = tiny_dataset(dir);
    std::ostringstream log;
    const std::string cfg = tiny_config(dir, "best", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 4;
        j["train"]["prior"]["lr"] = 0.05;  // large steps: the validation loss moves (not necessarily down)
        j["train"]["prior"]["keep"] = "best_validation";
    });
    const train::TrainResult r = train::run(options(train::Stage::prior, cfg, data, dir + "/prior", log));
    REQUIRE(r.loop.finished);
    REQUIRE(fs::exists(dir + "/prior/best.json"));
    const nlohmann::json best = test_model_ablations::read_json(dir + "/prior/best.json");
    // The kept epoch has the lowest validation total of the log.
    double lowest = 1e300;
    int64_t lowest_epoch = -1;
    for (const auto& rec : train::read_log(dir + "/prior/log.jsonl"))
        if (rec["kind"] == "validation" && rec["loss"]["total"].get<double>() < lowest) {
            lowest = rec["loss"]["total"].get<double>();
            lowest_epoch = rec["epoch"].get<int64_t>() + 1;
        }
    CHECK(best["epoch"].get<int64_t>() == lowest_epoch);
    CHECK(best["validation_total"].get<double>() == doctest::Approx(lowest));
    CHECK(read_bytes(dir + "/prior/model.safetensors") == read_bytes(dir + "/prior/best.safetensors"));
    CHECK(has(log.str(), "kept the weights of epoch " + std::to_string(lowest_epoch)));
    // Errors: an unknown choice, and best_validation without validation.
    const std::string bad = tiny_config(dir, "bad", [](nlohmann::json& j) { j["train"]["sequence"]["keep"] = "best"; });
    CHECK(has(error_of([&] { train::run(options(train::Stage::prior, bad, data, dir + "/x", log)); }),
              "train.sequence.keep: unknown choice 'best' (expected last or best_validation)"));
    const std::string bad2 = tiny_config(dir, "bad2", [](nlohmann::json& j) {
        j["train"]["sparse"]["keep"] = "best_validation";
        j["train"]["sparse"]["validate"] = false;
    });
    CHECK(has(error_of([&] { train::run(options(train::Stage::prior, bad2, data, dir + "/y", log)); }),
              "train.sparse.keep: best_validation needs validate = true"));
    fs::remove_all(dir);
}

TEST_CASE("eval options on the command line: --legs-set, --average, --min-history, kinetic JSON") {
    using namespace train_test;
    const std::string dir = tmp_dir("eval_options");
    const std::string data = tiny_dataset(dir);
    std::ostringstream log;
    const std::string cfg = dir + "/nomp.json";
    write_json(cfg, model::ablation_config(test_model_ablations::read_json(kRepo + "/configs/tiny.json"), "no_motion_prior"));
    REQUIRE(train::run(options(train::Stage::sequence, cfg, data, dir + "/seq", log)).loop.finished);
    auto eval_json = [&](const std::vector<std::string>& extra, const std::string& name) {
        std::vector<std::string> a = {"--run", dir + "/seq", "--data", data, "--split", "validation", "--quiet",
                                      "--json", dir + "/" + name + ".json"};
        a.insert(a.end(), extra.begin(), extra.end());
        REQUIRE(cli::eval_command().run(a) == 0);
        return test_model_ablations::read_json(dir + "/" + name + ".json")["models"][0];
    };
    const nlohmann::json base = eval_json({}, "base");
    const nlohmann::json paper = eval_json({"--legs-set", "paper-code", "--min-history", "30"}, "paper");
    CHECK(base["metrics"]["mpjpe_cm"] == paper["metrics"]["mpjpe_cm"]);
    CHECK(base["metrics"]["legs_mpjpe_cm"] != paper["metrics"]["legs_mpjpe_cm"]);  // another joint set
    // The validation sequence has 58 frames: no frame has 60 frames of history, 28 have 30.
    CHECK(base["full_history_frames"] == 0);
    CHECK(paper["full_history_frames"] == 58 - 29);
    // One validation sequence: per-sequence and per-frame averages agree.
    const nlohmann::json seqavg = eval_json({"--average", "per-sequence"}, "seq");
    CHECK(seqavg["metrics"]["mpjpe_cm"].get<double>() == doctest::Approx(base["metrics"]["mpjpe_cm"].get<double>()));
    // Kinetic features: no 60-frame window in a 58-frame sequence.
    CHECK(base["kinetic"]["windows"] == 0);
    CHECK(base["kinetic"]["fid_k"].is_null());
    CHECK(base["geometric"]["windows"] == 0);
    CHECK(base["geometric"]["fid_g"].is_null());
    CHECK(has(error_of([&] { cli::eval_command().run({"--run", dir + "/seq", "--data", data, "--legs-set", "hips"}); }),
              "--legs-set must be knees-ankles or paper-code, got 'hips'"));
    CHECK(has(error_of([&] { cli::eval_command().run({"--run", dir + "/seq", "--data", data, "--average", "mean"}); }),
              "--average must be per-frame or per-sequence"));
    CHECK(has(error_of([&] { cli::eval_command().run({"--run", dir + "/seq", "--data", data, "--min-history", "0"}); }),
              "--min-history must be >= 1 frame"));
    fs::remove_all(dir);
}
