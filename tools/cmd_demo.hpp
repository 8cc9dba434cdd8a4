#pragma once
// sparsepose demo: prepare the bundled data, train every stage, evaluate; the work is demo::run_demo
// (include/sparsepose/demo.hpp), this file parses the arguments.
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/demo.hpp>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command demo_command() {
    Command c;
    c.name = "demo";
    c.summary = "prepare the bundled data, train every stage, evaluate (Table 1) in one go";
    c.help =
        "usage: sparsepose demo [--out DIR] [--quick] [--force] [--threads N]\n"
        "                       [--data data] [--split data/splits/default.json] [--config configs/small.json]\n"
        "\n"
        "Run from the repository root. Prepares the bundled AMASS data, trains the small configs of the motion\n"
        "prior, a second prior with another seed (Motion Distance / FID), the sparse encoder, the sequence\n"
        "model and the No Motion Prior ablation, evaluates them with the mean-pose baseline on the test split\n"
        "and prints the comparison. Target: 10 minutes on 2 cores (measured: 5.3 min); --quick: the same files\n"
        "in under a minute.\n"
        "\n"
        "  --out DIR        output directory (default ./sparsepose-demo); refused if it exists, unless --force\n"
        "                   (which replaces a previous demo directory only)\n"
        "  --quick          one short epoch per stage (a smoke test; the numbers mean nothing)\n"
        "  --threads N      threads (default 1: the small models gain little from a second thread, and at 2\n"
        "                   threads OpenMP's spinning barriers are several times slower when anything else runs)\n"
        "  --quiet          no progress bars\n"
        "\n"
        "exit: 0 done (whatever the comparison shows), 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"out", "threads", "data", "split", "config"}, {"quick", "force", "quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        demo::DemoRequest q;
        q.out_dir = args.value_or("out", q.out_dir);
        q.data_dir = args.value_or("data", q.data_dir);
        q.split = args.value_or("split", q.split);
        q.config = args.value_or("config", q.config);
        q.quick = args.flag("quick");
        q.force = args.flag("force");
        q.progress = !args.flag("quiet");
        // Default 1 thread: the demo's small models (d 64) gain little from a second thread, and libgomp's
        // spinning barriers make 2 threads several times slower whenever anything else runs on the cores
        // (measured on the 2-core VM: the whole demo 320 s at 1 thread beside a one-core build, 1310 s at 2).
        const long long threads = args.integer("threads", 1);
        if (threads < 1) throw UsageError("--threads must be >= 1");
        set_num_threads(static_cast<int>(threads));
        demo::run_demo(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
