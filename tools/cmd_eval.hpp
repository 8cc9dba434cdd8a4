#pragma once
// sparsepose eval: trained sequence-stage runs, AvatarPoser runs (and the mean-pose baseline) on the test split of a prepared
// dataset -> a Table-1-style comparison on stdout, the metrics JSON, optionally every predicted motion.
// The work is eval::run_eval (eval/comparison.hpp); this file parses the arguments.
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/eval/comparison.hpp>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command eval_command() {
    Command c;
    c.name = "eval";
    c.summary = "evaluate trained runs (ours, AvatarPoser) and the mean-pose baseline on a test split (Table 1)";
    c.help =
        "usage: sparsepose eval --run RUN_DIR [--run RUN_DIR ...] --data DIR [--split test]\n"
        "                       [--md-encoder PRIOR_RUN] [--md-stride 1] [--sparse SPARSE_RUN]\n"
        "                       [--json OUT.json] [--save-predictions DIR] [--threads N] [--quiet]\n"
        "                       [--legs-set knees-ankles|paper-code] [--average per-frame|per-sequence]\n"
        "                       [--min-history 60] [--precision fp32|bf16] [--sample-z [--seed S]]\n"
        "\n"
        "Predicts every frame of every sequence of the split causally, the way the tracker runs (frame t from\n"
        "frames <= t: the sequence model over the last S frames from a zero state, the sparse latents over\n"
        "the last 60 frames, the start padded by repeating the first frame), and prints one row per run:\n"
        "the metrics over every frame and over the frames with a full 60-frame history (docs/metrics.md).\n"
        "\n"
        "  --run R          a finished sequence-stage run directory (`sparsepose train seq`; its name is the\n"
        "                   directory name), a VAE-HMD run (`sparsepose train vaehmd`: frame t from the last\n"
        "                   model.vaehmd.window frames, the decoded mean latent), or baseline:mean-pose: the mean training pose (mean local\n"
        "                   rotations of the train split, Gram-Schmidt; the root's heading follows the headset)\n"
        "                   with the root placed so that the head joint sits at the tracked head; or a finished\n"
        "                   `sparsepose train avatarposer` run (recognised by its model kind): frame t from the last\n"
        "                   model.avatarposer.window frames of X, padded by repeating the first frame (fp32 only).\n"
        "                   Repeatable.\n"
        "  --data DIR       a prepared dataset (`sparsepose prepare`)\n"
        "  --split S        train | validation | test (default test)\n"
        "  --md-encoder R   a second prior run (another seed or config) whose full motion encoder gives\n"
        "                   Motion Distance and the FID; without it both are n/a\n"
        "  --md-stride K    encode the windows ending at every K-th frame (default 1)\n"
        "  --sparse R       the sparse encoder run for every sequence run (default: the one in RUN_DIR/run.json)\n"
        "  --json FILE      write {\"models\": [{\"name\", \"frames\", \"metrics\": {...}, \"full_history\": {...}}]}\n"
        "                   (null where a metric is not available)\n"
        "  --save-predictions DIR   per model DIR/<model>/<i>_<sequence>.npz with the predicted and true local\n"
        "                   rotations and joint positions (docs/predictions_format.md)\n"
        "  --legs-set S     Legs MPJPE joints: knees-ankles (default, 4 5 7 8) or paper-code (the paper's\n"
        "                   code: 4 5 6 7, i.e. Spine2 instead of the left ankle; for comparison only)\n"
        "  --average A      per-frame (default: every frame weighs the same) or per-sequence (mean of the\n"
        "                   per-sequence means, as AvatarPoser / AGRoL / the paper's code)\n"
        "  --min-history N  the second table counts the frames with at least N frames of history (default 60)\n"
        "  FID_k / Div_k and FID_g / Div_g (kinetic and geometric features of the 60-frame windows, no\n"
        "                   network; docs/metrics.md) are printed after the tables\n"
        "  --precision P    fp32 (default: the batched training-path predictor) or bf16: every frame through the\n"
        "                   tracker's per-frame path (runtime::StreamingPipeline) with the weight products in\n"
        "                   bfloat16, as `track --precision bf16` runs them (needs AVX512_BF16)\n"
        "  --sample-z       VAE-HMD runs decode z = mu + sigma eps (the paper's code samples at test time)\n"
        "                   instead of mu; --seed S (default 1) seeds eps per sequence, reproducibly\n"
        "  --threads N      threads (default: all)\n"
        "  --quiet          no progress lines\n"
        "\n"
        "exit: 0 evaluated, 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv,
                  {"run", "data", "split", "md-encoder", "md-stride", "sparse", "json", "save-predictions", "threads",
                   "legs-set", "average", "min-history", "precision", "seed"},
                  {"quiet", "sample-z"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        eval::EvalRequest q;
        q.runs = args.all("run");
        if (q.runs.empty()) throw UsageError("missing required option --run");
        q.data_dir = args.required("data");
        q.split = args.value_or("split", "test");
        q.md_encoder = args.value_or("md-encoder", "");
        q.sparse_dir = args.value_or("sparse", "");
        q.json_out = args.value_or("json", "");
        q.predictions_dir = args.value_or("save-predictions", "");
        const long long stride = args.integer("md-stride", 1);
        if (stride < 1) throw UsageError("--md-stride must be >= 1");
        q.motion_stride = static_cast<int>(stride);
        const std::string legs = args.value_or("legs-set", "knees-ankles");
        if (legs != "knees-ankles" && legs != "paper-code")
            throw UsageError("--legs-set must be knees-ankles or paper-code, got '" + legs + "'");
        q.legs = legs == "paper-code" ? eval::LegsJointSet::paper_code : eval::LegsJointSet::knees_ankles;
        const std::string avg = args.value_or("average", "per-frame");
        if (avg != "per-frame" && avg != "per-sequence")
            throw UsageError("--average must be per-frame or per-sequence, got '" + avg + "'");
        q.averaging = avg == "per-sequence" ? eval::Averaging::sequences : eval::Averaging::frames;
        const long long hist = args.integer("min-history", eval::kMotionWindow);
        if (hist < 1) throw UsageError("--min-history must be >= 1 frame");
        q.min_history = static_cast<int>(hist);
        const long long threads = args.integer("threads", 0);
        if (threads < 0) throw UsageError("--threads must be >= 1");
        if (threads > 0) set_num_threads(static_cast<int>(threads));
        q.precision = kernels::parse_precision(args.value_or("precision", "fp32"), "--precision");
        q.sample_z = args.flag("sample-z");
        if (args.value("seed")) {
            if (!q.sample_z) throw UsageError("--seed seeds --sample-z; give --sample-z too");
            const long long seed = args.integer("seed", 1);
            if (seed < 0) throw UsageError("--seed must be >= 0");
            q.sample_seed = static_cast<uint64_t>(seed);
        }
        q.progress = !args.flag("quiet");
        eval::run_eval(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
