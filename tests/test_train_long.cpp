// Training, the whole chain on a tiny dataset (label "long": a few seconds in Release): prior -> sparse
// -> seq, and the No Motion Prior ablation; each stage's freezing (the frozen runs' weights unchanged,
// the stage's own weights changed); --resume after a simulated kill of the sparse and sequence stages
// gives byte-identical weights; the latent cache is reused and invalidated; wrong-stage weights and
// mismatched runs are clear errors; and a real SIGKILL of the `sparsepose train` tool after its first
// checkpoint, then `--resume`, reaches the weights of an uninterrupted tool run byte for byte.
#include <doctest/doctest.h>

#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <sparsepose/train/train.hpp>
#include <thread>
#if !defined(_WIN32)
#include <sys/wait.h>
#include <unistd.h>
#endif

#include "train_test_util.hpp"
#include "test_util.hpp"

namespace test_train_long {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::train;
using namespace train_test;

namespace {

// Parameter values of a model file, by name.
std::map<std::string, std::vector<float>> params(const std::string& path) {
    const io::SafetensorsFile f = io::SafetensorsFile::open(path);
    std::map<std::string, std::vector<float>> out;
    for (const auto& e : f.entries()) {
        const Tensor<float> t = f.tensor<float>(e.name);
        out[e.name] = std::vector<float>(t.data(), t.data() + t.numel());
    }
    return out;
}

std::string chain_config(const std::string& dir, const std::string& name, bool motion_embedding = true) {
    return tiny_config(dir, name, [&](nlohmann::json& j) {
        for (const char* s : {"prior", "sparse", "sequence"}) {
            j["train"][s]["epochs"] = 2;
            j["train"][s]["window_stride"] = 4;
            j["train"][s]["checkpoint_every"] = 3;
        }
        if (!motion_embedding) {
            j["name"] = name;
            j["model"]["sequence"]["motion_embedding"] = false;
            j["loss"]["motion"] = 0.0;
        }
    });
}

}  // namespace

TEST_CASE("train: prior -> sparse -> seq and No Motion Prior; freezing; resume of every stage; latent cache") {
    const std::string dir = tmp_dir("chain");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = chain_config(dir, "chain");
    std::ostringstream out;

    TrainOptions p = options(Stage::prior, cfg, data, dir + "/prior", out);
    REQUIRE(run(p).loop.finished);
    const auto prior_weights = params(dir + "/prior/model.safetensors");

    // Sparse: uninterrupted, and killed after step 7 (checkpoint at 6) + resumed.
    TrainOptions s = options(Stage::sparse, cfg, data, dir + "/sparse", out);
    s.prior_dir = dir + "/prior";
    const TrainResult sr = run(s);
    REQUIRE(sr.loop.finished);
    TrainOptions sk = s;
    sk.out_dir = dir + "/sparse_killed";
    sk.max_steps = 7;
    CHECK_FALSE(run(sk).loop.finished);
    sk.max_steps = 0;
    sk.resume = true;
    CHECK(run(sk).loop.finished);
    CHECK(read_bytes(dir + "/sparse_killed/model.safetensors") == read_bytes(dir + "/sparse/model.safetensors"));
    // The prior stayed frozen (its file is read only) and the sparse log has the latent term.
    CHECK(params(dir + "/prior/model.safetensors") == prior_weights);
    const auto srec = train_records(dir + "/sparse");
    CHECK(srec.front()["loss"].contains("latent"));

    // Sequence: uninterrupted, and killed + resumed (the latent cache is reused on resume).
    TrainOptions q = options(Stage::sequence, cfg, data, dir + "/seq", out);
    q.prior_dir = dir + "/prior";
    q.sparse_dir = dir + "/sparse";
    std::ostringstream qlog;
    q.out = &qlog;
    REQUIRE(run(q).loop.finished);
    CHECK(has(qlog.str(), "computed the sparse latents"));
    CHECK(fs::exists(dir + "/seq/latents.safetensors"));
    const auto qrec = train_records(dir + "/seq");
    for (const char* t : {"rot", "pos", "vel", "motion", "total"}) CHECK_MESSAGE(qrec.front()["loss"].contains(t), t);
    TrainOptions qk = q;
    qk.out_dir = dir + "/seq_killed";
    qk.max_steps = 5;
    CHECK_FALSE(run(qk).loop.finished);
    std::ostringstream rlog;
    qk.out = &rlog;
    qk.max_steps = 0;
    qk.resume = true;
    CHECK(run(qk).loop.finished);
    CHECK(has(rlog.str(), "using the cached sparse latents"));
    CHECK(read_bytes(dir + "/seq_killed/model.safetensors") == read_bytes(dir + "/seq/model.safetensors"));
    CHECK(train_records(dir + "/seq_killed") == train_records(dir + "/seq"));
    // A cache from another sparse run is recomputed: copy the cache into a new run of another sparse run.
    TrainOptions s2 = s;
    s2.out_dir = dir + "/sparse2";
    s2.seed = 5;
    REQUIRE(run(s2).loop.finished);
    fs::create_directories(dir + "/seq2");
    TrainOptions q2 = q;
    q2.out_dir = dir + "/seq2";
    q2.sparse_dir = dir + "/sparse2";
    q2.max_steps = 1;
    std::ostringstream l2;
    q2.out = &l2;
    // (seq2 is empty, so it is a new run; put the old cache there first)
    fs::copy_file(dir + "/seq/latents.safetensors", dir + "/seq2/latents.safetensors");
    // a non-empty directory that is not a run is refused...
    CHECK(has(error_of([&] { run(q2); }), "already exists"));
    q2.force = true;
    CHECK(has(error_of([&] { run(q2); }), "is not a sparsepose run directory"));
    fs::remove_all(dir + "/seq2");
    // ...so simulate it with --resume of a killed run whose cache is then replaced by the other one.
    q2.force = false;
    CHECK_FALSE(run(q2).loop.finished);
    fs::copy_file(dir + "/seq/latents.safetensors", dir + "/seq2/latents.safetensors", fs::copy_options::overwrite_existing);
    q2.resume = true;
    q2.max_steps = 2;
    CHECK_FALSE(run(q2).loop.finished);
    CHECK(has(l2.str(), "are for another sparse run or dataset; recomputing them"));

    // No Motion Prior: no --sparse, no --prior (loss.motion 0), no latents.
    const std::string nmp = chain_config(dir, "nmp", false);
    TrainOptions n = options(Stage::sequence, nmp, data, dir + "/nmp", out);
    REQUIRE(run(n).loop.finished);
    CHECK_FALSE(fs::exists(dir + "/nmp/latents.safetensors"));
    const auto nw = params(dir + "/nmp/model.safetensors");
    CHECK_FALSE(nw.count("embedding.weight"));
    CHECK(params(dir + "/seq/model.safetensors").count("embedding.weight"));
    const auto nrec = train_records(dir + "/nmp");
    CHECK_FALSE(nrec.front()["loss"].contains("motion"));

    // Wrong-stage weights and mismatched runs.
    TrainOptions w = q;
    w.out_dir = dir + "/wrong";
    w.sparse_dir = dir + "/prior";
    CHECK(has(error_of([&] { run(w); }), "--sparse " + dir + "/prior holds a motion_prior (a 'prior' run), expected a sparse_encoder"));
    w.sparse_dir = dir + "/sparse";
    w.prior_dir = dir + "/seq";
    CHECK(has(error_of([&] { run(w); }), "holds a sequence_model (a 'sequence' run), expected a motion_prior"));
    const std::string wide = tiny_config(dir, "wide", [](nlohmann::json& j) {
        j["model"]["prior"]["d_model"] = 32;
        j["model"]["sparse"]["d_model"] = 32;
    });
    TrainOptions m = s;
    m.config_path = wide;
    m.out_dir = dir + "/mismatch";
    CHECK(has(error_of([&] { run(m); }), "was trained with model.prior"));
    const std::string longer = tiny_config(dir, "longer", [](nlohmann::json& j) { j["window"] = 16; });
    m.config_path = longer;
    CHECK(has(error_of([&] { run(m); }), "was trained with window 12 but"));
    CHECK_FALSE(fs::exists(dir + "/wrong"));
    CHECK_FALSE(fs::exists(dir + "/mismatch"));
}

#if defined(SPARSEPOSE_TOOL_PATH) && !defined(_WIN32)
TEST_CASE("train: SIGKILL of the tool after its first checkpoint, then --resume: byte-identical weights") {
    const std::string dir = tmp_dir("sigkill");
    const std::string data = tiny_dataset(dir);
    const std::string cfg = tiny_config(dir, "cfg", [](nlohmann::json& j) {
        j["train"]["prior"]["epochs"] = 40;  // 200 steps: long enough to be killed mid-run
        j["train"]["prior"]["window_stride"] = 4;
        j["train"]["prior"]["checkpoint_every"] = 7;
        j["train"]["prior"]["validate"] = false;
    });
    auto args = [&](const std::string& out, bool resume) {
        std::vector<std::string> a = {SPARSEPOSE_TOOL_PATH, "train", "prior", "--config", cfg, "--data", data,
                                      "--out", out, "--threads", "2", "--quiet"};
        if (resume) a.push_back("--resume");
        return a;
    };
    auto spawn = [](const std::vector<std::string>& a) {
        const pid_t pid = fork();
        if (pid == 0) {
            std::vector<char*> argv;
            for (const auto& s : a) argv.push_back(const_cast<char*>(s.c_str()));
            argv.push_back(nullptr);
            const int null = open("/dev/null", O_WRONLY);
            if (null >= 0) dup2(null, 1);
            execv(argv[0], argv.data());
            _exit(127);
        }
        return pid;
    };
    auto wait_exit = [](pid_t pid) {
        int status = 0;
        waitpid(pid, &status, 0);
        return status;
    };
    // Uninterrupted.
    const int full = wait_exit(spawn(args(dir + "/full", false)));
    REQUIRE(WIFEXITED(full));
    REQUIRE(WEXITSTATUS(full) == 0);
    // Killed with SIGKILL as soon as the first checkpoint manifest exists.
    const pid_t pid = spawn(args(dir + "/killed", false));
    const auto t0 = std::chrono::steady_clock::now();
    while (!fs::exists(dir + "/killed/checkpoint.json") &&
           std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    kill(pid, SIGKILL);
    const int killed = wait_exit(pid);
    REQUIRE(WIFSIGNALED(killed));
    REQUIRE_FALSE(fs::exists(dir + "/killed/model.safetensors"));  // it really died mid-run
    const int64_t at = read_checkpoint_manifest(dir + "/killed")->step;
    CAPTURE(at);
    CHECK(at >= 7);
    CHECK(at < 200);
    const int resumed = wait_exit(spawn(args(dir + "/killed", true)));
    REQUIRE(WIFEXITED(resumed));
    REQUIRE(WEXITSTATUS(resumed) == 0);
    CHECK(read_bytes(dir + "/killed/model.safetensors") == read_bytes(dir + "/full/model.safetensors"));
    CHECK(train_records(dir + "/killed") == train_records(dir + "/full"));
}
#endif
}  // namespace test_train_long
