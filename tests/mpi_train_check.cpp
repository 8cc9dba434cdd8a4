// The data-parallel training checks (docs/distributed.md), run by ctest in builds whose tool has MPI
// (tools/CMakeLists.txt, label "mpi"): `mpirun --oversubscribe -np N sparsepose train ...` against the
// plain one-process run of the same config, and the failure paths.
//
//   mpi_train_check TOOL MPIRUN SOURCE_DIR WORK_DIR SCENARIO
//   equal     every stage (prior, sparse, seq, seq with finetune_sparse, and the baselines avatarposer,
//             vaehmd-pose, vaehmd) on the tiny config (21 steps for the method's stages): 2 processes give
//             the 1-process weights within 1e-4 relative (tests/weight_difference.hpp; printed), and
//             reruns with 2 processes give the same bytes
//   uneven    3 processes on the global batch 8 (shares 2, 3, 3) equal 1 process within 1e-4
//   kill      rank 1 is killed after step 12 (SPARSEPOSE_TEST_FAULT): mpirun ends within the timeout,
//             non-zero, naming the killed process; the checkpoint of step 10 is there, and --resume with
//             2 processes finishes with the bytes of the uninterrupted 2-process run
//   diverge   rank 1's weights are changed after step 3: the checksum after step 4 names rank 1, step 4
//   stall     rank 1 sleeps after step 12 (alive, stuck): with --collective-timeout 2 rank 0 ends the job
//             with a message naming itself, the collective and the step, well before the 300 s timeout;
//             the checkpoint of step 10 is there
//   mismatch  rank 1 is started with another config: the start-up check names rank 1
//   small_batch  3 processes on a global batch of 2: a clear error
// The reference (1 process) is our own trainer; the claim checked is that sharding changes nothing but
// rounding, which is what the design (keyed draws, global normalizers, summed gradients) promises.
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include <sparsepose/io/safetensors.hpp>

#include "weight_difference.hpp"

namespace fs = std::filesystem;

namespace {

std::string tool, mpirun, src, work;
int failures = 0;

void check(bool ok, const std::string& what, const std::string& output_on_failure = "") {
    std::cout << (ok ? "ok:     " : "FAILED: ") << what << "\n" << std::flush;
    if (!ok) {
        ++failures;
        if (!output_on_failure.empty()) std::cout << "--- its output:\n" << output_on_failure << "---\n";
    }
}

struct Run {
    int status = -1;
    std::string output;
};

// Runs a shell command, its stdout + stderr captured.
Run sh(const std::string& cmd) {
    Run r;
    const std::string log = work + "/last_command.log";
    const int s = std::system((cmd + " > '" + log + "' 2>&1").c_str());
    r.status = WIFEXITED(s) ? WEXITSTATUS(s) : 128 + (WIFSIGNALED(s) ? WTERMSIG(s) : 0);
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    r.output = ss.str();
    return r;
}

std::string mpi(int n, const std::string& env = "") {
    // --allow-run-as-root: CI runs as root; the vader setting: containers without CMA (docs/distributed.md).
    return "timeout 300 " + mpirun + " --allow-run-as-root --oversubscribe --mca btl_vader_single_copy_mechanism none -np " +
           std::to_string(n) + " -x OMP_NUM_THREADS=1" + (env.empty() ? "" : " -x " + env) + " ";
}

std::string train(const std::string& stage, const std::string& cfg, const std::string& out, const std::string& extra = "") {
    return "'" + tool + "' train " + stage + " --config '" + cfg + "' --data '" + work + "/prep' --out '" + out +
           "' --threads 1 --quiet --force " + extra;
}

std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

using sparsepose_test::weight_difference;

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

void prepare() {
    std::ofstream(work + "/split.json") << R"({"train": ["amass_smplh/sup__clap_sync_poses__16594dd0.npz",
        "amass_smplh/sup__clap_sync_poses__ef6bdee3.npz", "amass_smplh/sup__special_move_sync_poses__94814924.npz"],
        "validation": ["amass_smplh/sup__dribble_shoot_sync_poses__4251b361.npz"], "test": []})";
    std::string inputs;
    for (const char* f : {"sup__clap_sync_poses__16594dd0", "sup__clap_sync_poses__ef6bdee3",
                          "sup__special_move_sync_poses__94814924", "sup__dribble_shoot_sync_poses__4251b361"})
        inputs += " --input '" + src + "/data/amass_smplh/" + f + ".npz'";
    const Run r = sh("'" + tool + "' prepare" + inputs + " --root '" + src + "/data' --split '" + work +
                     "/split.json' --out '" + work + "/prep' --quiet");
    if (r.status != 0) {
        std::cout << r.output;
        std::exit(1);
    }
    // configs/tiny.json for 7 epochs: 21 steps of the global batch 8 (19 train windows: 8, 8, 3).
    std::ifstream in(src + "/configs/tiny.json");
    nlohmann::json j = nlohmann::json::parse(in);
    for (const char* s : {"prior", "sparse", "sequence", "avatarposer", "vaehmd_pose", "vaehmd"}) j["train"][s]["epochs"] = 7;
    std::ofstream(work + "/cfg.json") << j.dump(2);
    j["train"]["sequence"]["finetune_sparse"] = true;
    std::ofstream(work + "/cfg_finetune.json") << j.dump(2);
    j = nlohmann::json::parse(std::ifstream(src + "/configs/tiny.json"));
    j["train"]["prior"]["batch"] = 2;
    std::ofstream(work + "/cfg_batch2.json") << j.dump(2);
    j = nlohmann::json::parse(std::ifstream(src + "/configs/tiny.json"));
    j["seed"] = 2;
    std::ofstream(work + "/cfg_seed2.json") << j.dump(2);
}

// 1 process vs `n` processes of one stage; returns the relative difference (and checks it: the L2 one
// within 1e-4, the worst tensor's within `tensor_limit`).
sparsepose_test::WeightDifference compare(const std::string& stage, const std::string& cfg, const std::string& name, int n,
                                          const std::string& extra, double tensor_limit = 1e-4) {
    const std::string one = work + "/" + name + "_1", many = work + "/" + name + "_" + std::to_string(n);
    const Run a = sh(train(stage, cfg, one, extra));
    const Run b = sh(mpi(n) + train(stage, cfg, many, extra));
    check(a.status == 0 && b.status == 0, name + ": 1 and " + std::to_string(n) + " processes train", a.output + b.output);
    if (a.status != 0 || b.status != 0) return {INFINITY, INFINITY};
    const auto d = weight_difference(many + "/model.safetensors", one + "/model.safetensors");
    const int64_t steps = nlohmann::json::parse(std::ifstream(one + "/checkpoint.json")).at("step").get<int64_t>();
    char buf[240];
    std::snprintf(buf, sizeof buf,
                  "%s: %d processes vs 1 after %lld steps: relative difference %.3g (all weights, L2; limit 1e-4), "
                  "%.3g (worst tensor, max; limit %g)",
                  name.c_str(), n, static_cast<long long>(steps), d.global, d.tensor, tensor_limit);
    check(d.global <= 1e-4 && d.tensor <= tensor_limit, buf);
    return d;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 6) {
        std::cerr << "usage: mpi_train_check TOOL MPIRUN SOURCE_DIR WORK_DIR SCENARIO\n";
        return 2;
    }
    tool = argv[1];
    mpirun = argv[2];
    src = argv[3];
    work = argv[4];
    const std::string scenario = argv[5];
    fs::remove_all(work);
    fs::create_directories(work);
    prepare();
    const std::string cfg = work + "/cfg.json";
    const std::string prior = " --prior '" + work + "/prior_1'", sparse = " --sparse '" + work + "/sparse_1'";

    if (scenario == "equal") {
        compare("prior", cfg, "prior", 2, "");
        compare("sparse", cfg, "sparse", 2, prior);  // both from the same (1-process) prior
        compare("seq", cfg, "seq", 2, prior + sparse);
        compare("seq", work + "/cfg_finetune.json", "finetune", 2, prior + sparse);
        // The baselines (Table 1): their losses are global means too (l1_loss, the VAE-HMD terms).
        // AvatarPoser's worst tensor gets 1e-3: its L1 losses have the gradient sign(pred - truth), which
        // flips where a prediction meets its target to rounding, and Adam turns a flipped sign of a small
        // gradient into a full step (measured 7e-5 on the rotation head's bias, 3e-6 over all weights).
        compare("avatarposer", cfg, "avatarposer", 2, "", 1e-3);
        compare("vaehmd-pose", cfg, "vaehmd_pose", 2, "");
        // The window encoder's worst tensor, 1e-3 too: the geodesic angle's derivative 1 / sqrt(1 - c^2) reaches
        // 70 near a zero angle (acos_linear's bound), which amplifies rounding (measured 6e-5, spread over the
        // encoder's tensors).
        compare("vaehmd", cfg, "vaehmd", 2, " --prior '" + work + "/vaehmd_pose_1'", 1e-3);
        const Run again_prior = sh(mpi(2) + train("prior", cfg, work + "/prior_2_again"));
        check(again_prior.status == 0 && read_bytes(work + "/prior_2_again/model.safetensors") ==
                                             read_bytes(work + "/prior_2/model.safetensors"),
              "prior: a rerun with 2 processes gives byte-identical weights");
        const Run again = sh(mpi(2) + train("seq", cfg, work + "/seq_2_again", prior + sparse));
        check(again.status == 0 && read_bytes(work + "/seq_2_again/model.safetensors") ==
                                       read_bytes(work + "/seq_2/model.safetensors"),
              "seq: a rerun with 2 processes gives byte-identical weights");
    } else if (scenario == "uneven") {
        compare("prior", cfg, "prior", 3, "");
    } else if (scenario == "kill") {
        const std::string full = work + "/full", killed = work + "/killed";
        const Run a = sh(mpi(2) + train("prior", cfg, full));
        check(a.status == 0, "the uninterrupted 2-process run trains");
        const Run k = sh(mpi(2, "SPARSEPOSE_TEST_FAULT=kill:1:12") + train("prior", cfg, killed));
        check(k.status != 0 && k.status != 124,
              "killing rank 1 ends the job (exit " + std::to_string(k.status) + ", not the timeout's 124)", k.output);
        check(has(k.output, "rank 1") && has(k.output, "signal 9"), "mpirun names the killed process and its signal",
              k.output);
        const nlohmann::json manifest = nlohmann::json::parse(std::ifstream(killed + "/checkpoint.json"));
        check(manifest.at("step") == 10 && manifest.at("ranks") == 2, "the last checkpoint (step 10, 2 processes) is there");
        const Run r = sh(mpi(2) + "'" + tool + "' train prior --config '" + cfg + "' --data '" + work + "/prep' --out '" +
                         killed + "' --threads 1 --quiet --resume");
        check(r.status == 0 && has(r.output, "resuming"), "--resume with 2 processes finishes the run", r.output);
        check(read_bytes(killed + "/model.safetensors") == read_bytes(full + "/model.safetensors"),
              "the resumed run's weights are byte-identical to the uninterrupted run's");
    } else if (scenario == "diverge") {
        const Run d = sh(mpi(2, "SPARSEPOSE_TEST_FAULT=perturb:1:3") + train("prior", cfg, work + "/diverged", "--checksum-every 2"));
        check(d.status != 0 && d.status != 124, "a diverged process ends the job", d.output);
        check(has(d.output, "the parameters of rank 1 differ from rank 0's after step 4"),
              "the error names the rank and the step", d.output);
    } else if (scenario == "stall") {
        const std::string stalled = work + "/stalled";
        const auto t0 = std::chrono::steady_clock::now();
        const Run s = sh(mpi(2, "SPARSEPOSE_TEST_FAULT=stall:1:12") + train("prior", cfg, stalled, "--collective-timeout 2"));
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        check(s.status != 0 && s.status != 124,
              "a stuck rank 1 ends the job (exit " + std::to_string(s.status) + ", not the timeout's 124)", s.output);
        check(has(s.output, "rank 0 of 2 waited") && has(s.output, "after step 12") &&
                  has(s.output, "the collective timeout is 2 s"),
              "rank 0 says it waited too long, in which collective and after which step", s.output);
        check(seconds < 120, "the job ended in " + std::to_string(seconds) + " s, not after rank 1's hour");
        const nlohmann::json manifest = nlohmann::json::parse(std::ifstream(stalled + "/checkpoint.json"));
        check(manifest.at("step") == 10, "the last checkpoint (step 10) is there to resume from");
    } else if (scenario == "mismatch") {
        const std::string base = "timeout 300 " + mpirun + " --allow-run-as-root --oversubscribe --mca "
                                 "btl_vader_single_copy_mechanism none -x OMP_NUM_THREADS=1 ";
        const Run m = sh(base + "-np 1 " + train("prior", cfg, work + "/mm") + " : -np 1 " +
                         train("prior", work + "/cfg_seed2.json", work + "/mm"));
        check(m.status != 0 && m.status != 124, "ranks with different configs end the job");
        check(has(m.output, "rank 1 of 2 differs from rank 0 in the config"), "the error names rank 1", m.output);
        check(!fs::exists(work + "/mm/log.jsonl"), "nothing was trained");
    } else if (scenario == "small_batch") {
        const Run m = sh(mpi(3) + train("prior", work + "/cfg_batch2.json", work + "/sb"));
        check(m.status != 0 && m.status != 124, "3 processes on a global batch of 2 end the job");
        check(has(m.output, "is the global batch and is smaller than the 3 processes"), "the error says why", m.output);
    } else {
        std::cerr << "unknown scenario '" << scenario << "'\n";
        return 2;
    }
    std::cout << (failures ? "FAILED" : "passed") << " (" << scenario << ")\n";
    return failures ? 1 : 0;
}
