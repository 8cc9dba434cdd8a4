#pragma once
// sparsepose demo: prepare the bundled data, train every stage, evaluate; the work is demo::run_demo
// (include/sparsepose/demo.hpp), this file parses the arguments.
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/demo.hpp>
#include <algorithm>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command demo_command() {
    Command c;
    c.name = "demo";
    c.summary = "prepare the bundled data, train the rows of the paper's Tables 1 and 4, evaluate, print both tables";
    c.help =
        "usage: sparsepose demo [--out DIR] [--rows default|all|ROW,ROW,...] [--seeds N] [--quick] [--force]\n"
        "                       [--resume] [--threads N] [--jobs N] [--data data] [--split data/splits/default.json]\n"
        "                       [--config configs/small.json]\n"
        "\n"
        "Run from the repository root. Prepares the bundled AMASS data, trains every requested row of the\n"
        "paper's Tables 1 and 4 from the small config (each with N seeds, and a second motion prior with its\n"
        "own seed for Motion Distance / FID), evaluates every run with the mean-pose baseline on the test split\n"
        "and prints both tables: per row the mean over the seeds and their spread (max - min).\n"
        "Target for the default rows: 10 minutes on 2 cores after the build.\n"
        "\n"
        "  --rows SPEC      default: ours, avatarposer, vaehmd, no_motion_prior; all: every row, that is also\n"
        "                   avatarposer60, vaehmd60 (Table 1) and no_motion_loss, finetuned_prior,\n"
        "                   different_prior (Table 4); or a comma-separated list of those (ours is always in)\n"
        "  --seeds N        independently trained runs per row (default 2): seed + 100 (k - 1), k = 1..N\n"
        "  --out DIR        output directory (default ./sparsepose-demo); refused if it exists, unless --force\n"
        "                   (which replaces a previous demo directory only)\n"
        "  --resume         continue the demo in --out (killed, or asked for more rows or seeds): keeps its\n"
        "                   dataset, resumes every run from its checkpoint (finished runs are only read),\n"
        "                   evaluates everything again; needs the same --data, --split, --config, --quick\n"
        "  --quick          one short epoch per stage (a smoke test; the numbers mean nothing)\n"
        "  --threads N      threads per training run (default 1: the small models gain little from a second\n"
        "                   thread, and at 2 threads OpenMP's spinning barriers are several times slower when\n"
        "                   anything else runs)\n"
        "  --jobs N         training runs at once (default: the machine's cores / --threads, at least 1): the\n"
        "                   rows and seeds train independently, so 2 runs of 1 thread on 2 cores take about half\n"
        "                   the time, with the same tables at any N; progress bars are off when N > 1\n"
        "  --quiet          no progress bars\n"
        "\n"
        "exit: 0 done (whatever the comparison shows), 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"out", "threads", "jobs", "data", "split", "config", "rows", "seeds"}, {"quick", "force", "resume", "quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        demo::DemoRequest q;
        q.out_dir = args.value_or("out", q.out_dir);
        q.data_dir = args.value_or("data", q.data_dir);
        q.split = args.value_or("split", q.split);
        q.config = args.value_or("config", q.config);
        q.rows = demo::parse_demo_rows(args.value_or("rows", "default"));
        const long long seeds = args.integer("seeds", 2);
        if (seeds < 1 || seeds > 20) throw UsageError("--seeds must be between 1 and 20");
        q.seeds = static_cast<int>(seeds);
        q.quick = args.flag("quick");
        q.force = args.flag("force");
        q.resume = args.flag("resume");
        if (q.force && q.resume) throw UsageError("--resume and --force contradict each other");
        q.progress = !args.flag("quiet");
        // Default 1 thread: the demo's small models (d 64) gain little from a second thread, and libgomp's
        // spinning barriers make 2 threads several times slower whenever anything else runs on the cores
        // (measured on the 2-core VM: the whole demo 320 s at 1 thread beside a one-core build, 1310 s at 2).
        const long long threads = args.integer("threads", 1);
        if (threads < 1) throw UsageError("--threads must be >= 1");
        set_num_threads(static_cast<int>(threads));
        // The cores this process may use (OpenMP's count, which follows the CPU affinity mask).
        const long long cores = std::max(1, detail::hardware_threads());
        const long long jobs = args.integer("jobs", std::max(1LL, cores / threads));
        if (jobs < 1 || jobs > 64) throw UsageError("--jobs must be between 1 and 64");
        q.jobs = static_cast<int>(jobs);
        demo::run_demo(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
