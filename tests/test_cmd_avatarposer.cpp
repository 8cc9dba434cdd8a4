// `sparsepose train avatarposer` and `sparsepose eval --run` on its run, through the command line
// (tools/cmd_train.hpp, tools/cmd_eval.hpp): a tiny config on a tiny prepared dataset (four bundled clips),
// evaluated on its validation split; the eval JSON's MPJPE must equal eval::evaluate run directly with the
// AvatarPoser predictor on the same weights (the tool must add nothing), and the usage errors are clear.
#include <doctest/doctest.h>

#include <iostream>
#include <sparsepose/eval/avatarposer_predictor.hpp>
#include <sstream>

#include "../tools/cmd_eval.hpp"
#include "../tools/cmd_train.hpp"
#include "test_util.hpp"
#include "train_test_util.hpp"

namespace test_cmd_avatarposer {
using namespace sparsepose_test;
using namespace sparsepose;
using namespace train_test;

namespace {
// Runs a command with std::cout captured.
std::string run_cmd(const cli::Command& c, const std::vector<std::string>& argv) {
    std::ostringstream out;
    std::streambuf* old = std::cout.rdbuf(out.rdbuf());
    try {
        c.run(argv);
    } catch (...) {
        std::cout.rdbuf(old);
        throw;
    }
    std::cout.rdbuf(old);
    return out.str();
}
}  // namespace

TEST_CASE("cli: train avatarposer on the tiny config, then eval --run on that run") {
    const std::string dir = tmp_dir("cmd_avatarposer");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = kRepo + "/configs/tiny.json";
    const std::string run = dir + "/ap";
    const std::string t = run_cmd(cli::train_command(),
                                  {"avatarposer", "--config", cfg, "--data", data, "--out", run, "--threads", "1", "--quiet"});
    CHECK(has(t, "trained avatarposer: "));
    REQUIRE(std::filesystem::exists(run + "/model.safetensors"));
    CHECK(train::read_json_file(run + "/run.json").at("stage") == "avatarposer");

    const std::string json = dir + "/eval.json";
    const std::string e = run_cmd(cli::eval_command(), {"--run", run, "--data", data, "--split", "validation", "--json",
                                                        json, "--threads", "1", "--quiet"});
    CHECK(has(e, "every frame"));
    CHECK(has(e, "\nap "));  // the row, named after the run directory
    const nlohmann::json j = train::read_json_file(json);
    REQUIRE(j.at("models").size() == 1);
    CHECK(j["models"][0]["name"] == "ap");
    const double mpjpe = j["models"][0]["metrics"]["mpjpe_cm"].get<double>();
    CHECK(std::isfinite(mpjpe));
    CHECK(mpjpe > 0);

    // The same evaluation directly (the library, not the tool).
    const data::Dataset ds = data::Dataset::open(data);
    const auto seqs = eval::load_eval_sequences(ds, "validation");
    const train::RunModel rm = train::open_run(run, train::Stage::avatarposer, "--run");
    model::AvatarPoser<float> m(rm.config);
    model::load_model(rm.path, m);
    const eval::AvatarPoserPredictor<float> p(m);
    const eval::ModelResult r = eval::evaluate("ap", [&p](const eval::EvalSequence& s) { return p(s); }, seqs,
                                               eval::dataset_skeleton(ds));
    CHECK(r.all[eval::Metric::mpjpe].value() == doctest::Approx(mpjpe).epsilon(1e-9));

    // Errors: bf16 has no AvatarPoser path; an unknown stage names the choices.
    CHECK(has(error_of([&] {
                  run_cmd(cli::eval_command(), {"--run", run, "--data", data, "--split", "validation", "--precision", "bf16",
                                                "--quiet"});
              }),
              "evaluates in fp32"));
    CHECK(has(error_of([&] { run_cmd(cli::train_command(), {"avatarposr", "--config", cfg, "--data", data, "--out", run}); }),
              "expected prior, sparse, seq, avatarposer, vaehmd-pose or vaehmd"));
}

}  // namespace test_cmd_avatarposer
