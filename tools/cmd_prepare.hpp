#pragma once
// sparsepose prepare: AMASS-format files -> the compact binary dataset of docs/dataset_format.md.
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sparsepose/data/prepare.hpp>
#include <sparsepose/io/progress.hpp>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command prepare_command() {
    Command c;
    c.name = "prepare";
    c.summary = "turn AMASS files into a training dataset (sparse signals, 6D rotations, split)";
    c.help =
        "usage: sparsepose prepare --input PATH [--input PATH ...] (--split SPLIT.json | --split-lists DIR)\n"
        "                          --out DIR [--root DIR] [--unlisted error|train|skip] [--missing error|warn]\n"
        "                          [--save-split FILE] [--validation-fraction 0.05] [--validation-seed 1] [--fps 30]\n"
        "                          [--resample interpolate|stride] [--body neutral|male|female] [--quiet]\n"
        "\n"
        "Reads AMASS SMPL+H `*_poses.npz` files, SMPL (72) files and MoSh packs (files, or directory trees\n"
        "searched recursively, a full AMASS download included; one file in memory at a time), rotates each\n"
        "body from AMASS's Z-up into the Y-up frame, resamples it to --fps and writes DIR/dataset.json and\n"
        "DIR/sequences.bin (docs/dataset_format.md): per sequence the 54-dim sparse signals, the 22 local\n"
        "rotations in 6D, the root translation and the FK joint positions, plus the split.\n"
        "\n"
        "  --input PATH     an .npz file or a directory (repeatable)\n"
        "  --split FILE     JSON with train / validation / test lists of names relative to the data root;\n"
        "                   a MoSh pack sequence is PACK_PATH:seq_name (data/splits/default.json); an entry\n"
        "                   naming a directory (\"CMU\", \"BMLrub/rub001\") takes every file under it, and AMASS\n"
        "                   subset aliases of other releases match (BMLrub = BioMotionLab_NTroje, HDM05 =\n"
        "                   MPI_HDM05, ...; data/splits/README.md)\n"
        "  --split-lists DIR  instead of --split: protocol-1 style lists DIR/<SUBSET>_train.txt and _test.txt\n"
        "                   (data/splits/protocol1/); shape.npz lines are dropped and a seeded\n"
        "                   --validation-fraction of each subset's training files becomes validation\n"
        "  --validation-fraction F, --validation-seed N   for --split-lists (default 0.05 and 1: the\n"
        "                   shipped data/splits/protocol1.json)\n"
        "  --save-split FILE  write the split made by --split-lists as JSON; without --input and --out\n"
        "                   this converts only\n"
        "  --out DIR        output directory (created; an existing dataset there is replaced on success)\n"
        "  --root DIR       data root the split names are relative to (default: the deepest directory\n"
        "                   containing every input)\n"
        "  --unlisted M     error (default): a sequence absent from the split is an error;\n"
        "                   train: it goes to train; skip: it is left out (an AMASS download with more\n"
        "                   subsets than the split names)\n"
        "  --missing M      error (default): a split entry that matches nothing in the input is an error;\n"
        "                   warn: it is listed and the rest prepared\n"
        "  --fps F          target frame rate (default 30)\n"
        "  --resample M     interpolate (default; exact rate, slerp + lerp) or stride (the paper code's\n"
        "                   int(fps) / round(fps / 30) subsampling)\n"
        "  --body B         body for the frame change, FK and features (default neutral, beta = 0)\n"
        "  --quiet          no progress bar\n"
        "\n"
        "Example (the bundled data):\n"
        "  sparsepose prepare --input data --split data/splits/default.json --out prepared\n"
        "\n"
        "exit: 0 written, 2 bad usage or bad input (nothing is left in DIR on failure)\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv,
                  {"input", "split", "split-lists", "save-split", "validation-fraction", "validation-seed", "out", "root",
                   "unlisted", "missing", "fps", "resample", "body"},
                  {"quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::vector<std::string> inputs = args.all("input");
        const std::string lists = args.value_or("split-lists", "");
        const std::string save = args.value_or("save-split", "");
        if (!lists.empty() && args.value("split").has_value()) throw UsageError("give --split or --split-lists, not both");
        if (lists.empty() && (!save.empty() || args.value("validation-fraction").has_value() || args.value("validation-seed").has_value()))
            throw UsageError("--save-split, --validation-fraction and --validation-seed need --split-lists");
        data::Split split_table;
        std::string split_label;
        if (!lists.empty()) {
            data::SplitListsOptions lo;
            lo.validation_fraction = args.number("validation-fraction", 0.05);
            if (!(lo.validation_fraction >= 0 && lo.validation_fraction < 1))
                throw UsageError("--validation-fraction must be in [0, 1)");
            const long long seed = args.integer("validation-seed", 1);
            if (seed < 0) throw UsageError("--validation-seed must be a non-negative integer");
            lo.seed = static_cast<uint64_t>(seed);
            const nlohmann::json j = data::split_from_lists(lists, lo);
            split_label = lists;
            split_table = data::parse_split(j, lists);
            if (!save.empty()) {
                std::ofstream f(save);
                if (!(f << j.dump(1) << "\n")) fail("prepare: cannot write the split to '", save, "'");
                std::cout << "wrote the split " << save << " (" << j["train"].size() << " train, "
                          << j["validation"].size() << " validation, " << j["test"].size() << " test files)\n";
            }
            if (inputs.empty() && !args.value("out").has_value() && !save.empty()) return kExitOk;
        }
        if (inputs.empty()) throw UsageError("missing required option --input");
        if (lists.empty()) {
            split_label = args.required("split");
            split_table = data::read_split(split_label);
        }
        const std::string out = args.required("out");
        data::PrepareOptions opt;
        opt.root = args.value_or("root", "");
        const std::string unlisted = args.value_or("unlisted", "error");
        if (unlisted == "train")
            opt.unlisted = data::Unlisted::train;
        else if (unlisted == "skip")
            opt.unlisted = data::Unlisted::skip;
        else if (unlisted != "error")
            throw UsageError("--unlisted must be error, train or skip, got '" + unlisted + "'");
        const std::string missing = args.value_or("missing", "error");
        if (missing == "warn")
            opt.missing = data::Missing::warn;
        else if (missing != "error")
            throw UsageError("--missing must be error or warn, got '" + missing + "'");
        opt.fps = args.number("fps", 30.0);
        if (!(opt.fps > 0)) throw UsageError("--fps must be positive");
        const std::string method = args.value_or("resample", "interpolate");
        if (method != "interpolate" && method != "stride")
            throw UsageError("--resample must be interpolate or stride, got '" + method + "'");
        opt.resample = data::parse_resample_method(method);
        const std::string b = args.value_or("body", "neutral");
        if (b != "neutral" && b != "male" && b != "female")
            throw UsageError("--body must be neutral, male or female, got '" + b + "'");
        opt.body = body::parse_body_model(b);
        io::ItemProgress bar(!args.flag("quiet"), "prepare", "files");
        opt.progress = [&bar](int64_t done, int64_t total, const std::string& name) { bar.update(done, total, name); };
        data::PrepareReport r = data::prepare_dataset(inputs, split_table, split_label, out, opt);
        bar.finish();
        std::cout << "prepared " << r.sequences << " sequences (" << r.per_split["train"] << " train, "
                  << r.per_split["validation"] << " validation, " << r.per_split["test"] << " test), " << r.frames
                  << " frames = " << std::fixed << std::setprecision(1) << r.seconds << " s at " << opt.fps
                  << " fps, from " << r.source_frames << " source frames\n"
                  << "wrote " << out << "/dataset.json and " << out << "/sequences.bin: " << std::setprecision(2)
                  << static_cast<double>(r.bytes) / 1e6 << " MB, in " << r.elapsed_seconds << " s\n";
        if (r.moved_to_validation > 0)
            std::cout << "validation_from_train: " << r.moved_to_validation << " training sequence(s) moved to validation\n";
        if (!r.unlisted.empty() && opt.unlisted == data::Unlisted::skip)
            std::cout << "left out " << r.unlisted.size() << " sequence(s) not in the split (e.g. " << r.unlisted[0] << ")\n";
        if (!r.missing.empty())
            std::cout << "warning: " << r.missing.size() << " split entr" << (r.missing.size() == 1 ? "y" : "ies")
                      << " matched nothing in the input (e.g. " << r.missing[0] << ")\n";
        if (!r.skipped.empty())
            std::cout << "skipped " << r.skipped.size() << " file(s) without 'poses' (e.g. " << r.skipped[0] << ")\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
