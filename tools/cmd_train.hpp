#pragma once
// sparsepose train prior|sparse|seq|avatarposer|vaehmd-pose|vaehmd: one training stage (include/sparsepose/train/train.hpp).
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <sparsepose/train/mpi_communicator.hpp>
#include <sparsepose/train/mpi_launch.hpp>
#include <sparsepose/train/train.hpp>

#include "cli.hpp"

namespace sparsepose::cli {

// SPARSEPOSE_TEST_FAULT=kill|perturb|stall:RANK:STEP (the tests of docs/distributed.md's checks: a process
// that dies, a process whose weights diverge, a process that is alive but stuck); unset: none.
inline train::FaultInjection fault_from_environment() {
    train::FaultInjection f;
    const char* v = std::getenv("SPARSEPOSE_TEST_FAULT");
    if (!v || !*v) return f;
    const std::string s = v;
    const size_t a = s.find(':'), b = a == std::string::npos ? a : s.find(':', a + 1);
    const std::string kind = s.substr(0, a);
    if (b == std::string::npos || (kind != "kill" && kind != "perturb" && kind != "stall"))
        throw UsageError("SPARSEPOSE_TEST_FAULT must be kill:RANK:STEP, perturb:RANK:STEP or stall:RANK:STEP, got '" + s + "'");
    f.kill = kind == "kill";
    f.perturb = kind == "perturb";
    f.stall = kind == "stall";
    f.rank = std::atoi(s.substr(a + 1, b - a - 1).c_str());
    f.step = std::atoll(s.substr(b + 1).c_str());
    return f;
}

inline Command train_command() {
    Command c;
    c.name = "train";
    c.summary = "train a stage: the motion prior, the sparse encoder, the sequence model, or a baseline (AvatarPoser, VAE-HMD)";
    c.help =
        "usage: sparsepose train prior|sparse|seq|avatarposer|vaehmd-pose|vaehmd --config CFG.json --data DIR\n"
        "                        --out RUN_DIR\n"
        "                        [--prior RUN_DIR] [--sparse RUN_DIR] [--clip FILE] [--resume] [--force]\n"
        "                        [--threads N] [--seed N] [--max-steps N] [--checksum-every N]\n"
        "                        [--collective-timeout SECONDS] [--quiet]\n"
        "       mpirun -np N sparsepose train ...   (data parallel over N processes: docs/distributed.md)\n"
        "\n"
        "Trains one stage of the method, in the paper's order (docs/config.md, `train` section):\n"
        "  prior   the full motion prior (encoder + decoder, Eq. 8)\n"
        "  sparse  the sparse motion encoder against the frozen prior (--prior RUN_DIR)\n"
        "  seq     the LSTM sequence model (Eq. 15) with the prior and the sparse encoder frozen\n"
        "          (--prior for the motion loss, --sparse for the motion embeddings; the No Motion Prior\n"
        "          ablation is a config with model.sequence.motion_embedding false and needs no --sparse)\n"
        "  avatarposer  the AvatarPoser baseline of Table 1 (a transformer over the last\n"
        "          model.avatarposer.window frames of X; needs no other run; the config's model.avatarposer\n"
        "          and train.avatarposer blocks; evaluated by `sparsepose eval --run RUN_DIR` like seq runs)\n"
        "  vaehmd-pose  the VAE-HMD baseline's pose VAE on single full poses (model.vaehmd, train.vaehmd_pose)\n"
        "  vaehmd   the VAE-HMD baseline: an encoder of the last model.vaehmd.window frames under the pose\n"
        "           VAE's decoder, loaded from --prior RUN_DIR (a vaehmd-pose run) and frozen (docs/vaehmd.md)\n"
        "\n"
        "  --config FILE    run config (configs/tiny.json, small.json, paper.json)\n"
        "  --data DIR       a prepared dataset (sparsepose prepare)\n"
        "  --out RUN_DIR    run directory: config.json, run.json, log.jsonl (every loss term of every step\n"
        "                   and validation), curves.svg, checkpoints, model.safetensors (the final weights)\n"
        "  --prior RUN_DIR  a finished prior run (for vaehmd: a vaehmd-pose run);  --sparse RUN_DIR  a finished\n"
        "                   sparse run\n"
        "  --clip FILE      CLIP targets for the prior / sparse stage (docs/clip_embeddings.md)\n"
        "  --resume         continue the run in RUN_DIR from its last checkpoint (bit-identical to an\n"
        "                   uninterrupted run at the same thread count); starts it if RUN_DIR is new\n"
        "  --force          delete an existing run in RUN_DIR and start over\n"
        "  --threads N      threads (default: SPARSEPOSE_NUM_THREADS, OMP_NUM_THREADS or all cores)\n"
        "  --seed N         override the config's seed (e.g. a second prior for Motion Distance)\n"
        "  --max-steps N    stop after global step N as if killed (no final checkpoint; for tests)\n"
        "  --quiet          no progress display on stderr\n"
        "  --checksum-every N  under mpirun: steps between the checks that every process holds the same\n"
        "                   weights (default 50; also at every checkpoint and at the end)\n"
        "  --collective-timeout SECONDS  under mpirun: a process that waits longer than this in one\n"
        "                   collective of the training loop (another process stuck, the network down) ends\n"
        "                   the job with a message; 0: no bound (default 600)\n"
        "\n"
        "Under mpirun (a tool built with MPI) every process trains its share of each global batch (the\n"
        "config's batch), the gradients are summed over the processes, rank 0 writes RUN_DIR (on a file\n"
        "system every process can read); the result equals one process up to rounding.\n"
        "\n"
        "Example:\n"
        "  sparsepose train prior  --config configs/small.json --data prepared --out runs/prior\n"
        "  sparsepose train sparse --config configs/small.json --data prepared --out runs/sparse --prior runs/prior\n"
        "  sparsepose train seq    --config configs/small.json --data prepared --out runs/seq \\\n"
        "                          --prior runs/prior --sparse runs/sparse\n"
        "  sparsepose train avatarposer --config configs/small.json --data prepared --out runs/avatarposer\n"
        "  sparsepose train vaehmd-pose --config configs/small.json --data prepared --out runs/vaehmd_pose\n"
        "  sparsepose train vaehmd --config configs/small.json --data prepared --out runs/vaehmd --prior runs/vaehmd_pose\n"
        "\n"
        "exit: 0 trained (or stopped at --max-steps), 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"config", "data", "out", "prior", "sparse", "clip", "threads", "seed", "max-steps", "checksum-every",
                   "collective-timeout"},
                  {"resume", "force", "quiet"});
        if (args.positional().empty())
            throw UsageError("missing the stage (prior, sparse, seq, avatarposer, vaehmd-pose or vaehmd)");
        if (args.positional().size() > 1) throw UsageError("unexpected argument '" + args.positional()[1] + "'");
        const std::string s = args.positional()[0];
        if (s != "prior" && s != "sparse" && s != "seq" && s != "avatarposer" && s != "vaehmd-pose" && s != "vaehmd")
            throw UsageError("unknown stage '" + s + "' (expected prior, sparse, seq, avatarposer, vaehmd-pose or vaehmd)");
        train::TrainOptions o;
        o.stage = train::parse_stage(s);
        o.config_path = args.required("config");
        o.data_dir = args.required("data");
        o.out_dir = args.required("out");
        o.prior_dir = args.value_or("prior", "");
        o.sparse_dir = args.value_or("sparse", "");
        o.clip_path = args.value_or("clip", "");
        o.resume = args.flag("resume");
        o.force = args.flag("force");
        if (o.resume && o.force) throw UsageError("--resume and --force contradict each other");
        const long long threads = args.integer("threads", 0);
        if (args.value("threads") && (threads < 1 || threads > 4096))
            throw UsageError("--threads must be a positive integer, got " + *args.value("threads"));
        o.threads = static_cast<int>(threads);
        const long long max_steps = args.integer("max-steps", 0);
        if (args.value("max-steps") && max_steps < 1)
            throw UsageError("--max-steps must be a positive integer, got " + *args.value("max-steps"));
        o.max_steps = max_steps;
        if (args.value("seed")) {
            const long long seed = args.integer("seed", 0);
            if (seed < 0) throw UsageError("--seed must be >= 0");
            o.seed = static_cast<uint64_t>(seed);
        }
        o.progress = !args.flag("quiet");
        const long long checksum_every = args.integer("checksum-every", 50);
        if (checksum_every < 1) throw UsageError("--checksum-every must be a positive integer");
        o.checksum_every = checksum_every;
        if (const auto t = args.value("collective-timeout")) {
            char* end = nullptr;
            const double seconds = std::strtod(t->c_str(), &end);
            if (t->empty() || *end != '\0' || !(seconds >= 0) || seconds > 1e9)
                throw UsageError("--collective-timeout must be a number of seconds >= 0 (0: no bound), got '" + *t + "'");
            o.collective_timeout = seconds;
        }
        o.fault = fault_from_environment();
        // MPI only when a launcher started us (a plain run never initialises MPI).
        const train::MpiLaunch launch = train::detect_mpi_launch();
        if (launch.launched && !train::kBuiltWithMpi) throw Error(train::mpi_not_built_message(launch));
#if defined(SPARSEPOSE_USE_MPI)
        std::unique_ptr<train::MpiSession> session;
        std::unique_ptr<train::MpiCommunicator> comm;
        if (launch.launched) {
            session = std::make_unique<train::MpiSession>();
            comm = std::make_unique<train::MpiCommunicator>();
            o.comm = comm.get();
        }
        train::TrainResult r;
        try {
            r = train::run(o);
        } catch (const std::exception& e) {
            if (!comm || comm->size() == 1) throw;
            // One process failed: say which, and end them all (no process may wait in a collective).
            std::cerr << "sparsepose train: error on rank " << comm->rank() << " of " << comm->size() << ": " << e.what()
                      << "\n"
                      << std::flush;
            train::MpiCommunicator::abort_job(kExitUsage);
        }
        const bool lead = !comm || comm->rank() == 0;
#else
        const train::TrainResult r = train::run(o);
        const bool lead = true;
#endif
        if (!lead) return kExitOk;
        const train::LoopResult& l = r.loop;
        char buf[192];
        if (l.ranks > 1)
            std::snprintf(buf, sizeof buf,
                          "%lld steps this run in %.1f s (%.1f windows/s over %d processes at %d thread(s); %.1f %% of "
                          "the time in the gradient sum)",
                          static_cast<long long>(l.steps_this_process), l.seconds, l.windows_per_second, l.ranks, r.threads,
                          l.seconds > 0 ? 100.0 * l.reduce_seconds / l.seconds : 0.0);
        else
            std::snprintf(buf, sizeof buf, "%lld steps this run in %.1f s (%.1f windows/s at %d thread(s))",
                          static_cast<long long>(l.steps_this_process), l.seconds, l.windows_per_second, r.threads);
        if (l.finished) {
            std::cout << "trained " << s << ": " << l.steps << " steps; " << buf << "\n";
            if (!l.last_validation.is_null()) std::cout << "last validation loss: " << l.last_validation.dump() << "\n";
            std::cout << "wrote " << l.model_path << " (log " << r.run_dir << "/log.jsonl, curves " << r.run_dir
                      << "/curves.svg)\n";
        } else {
            std::cout << "stopped " << s << " at step " << l.steps << " (--max-steps); " << buf << "\n"
                      << "continue with: sparsepose train " << s << " ... --out " << r.run_dir << " --resume\n";
        }
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
