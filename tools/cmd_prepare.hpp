#pragma once
// sparsepose prepare: AMASS-format files -> the compact binary dataset of docs/dataset_format.md.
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
        "usage: sparsepose prepare --input PATH [--input PATH ...] --split SPLIT.json --out DIR\n"
        "                          [--root DIR] [--unlisted error|train] [--fps 30]\n"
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
        "                   a MoSh pack sequence is PACK_PATH:seq_name (data/splits/default.json)\n"
        "  --out DIR        output directory (created; an existing dataset there is replaced on success)\n"
        "  --root DIR       data root the split names are relative to (default: the deepest directory\n"
        "                   containing every input)\n"
        "  --unlisted M     error (default): a sequence absent from the split is an error;\n"
        "                   train: it goes to train. A split name missing from the input is always an error.\n"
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
        Args args(argv, {"input", "split", "out", "root", "unlisted", "fps", "resample", "body"}, {"quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::vector<std::string> inputs = args.all("input");
        if (inputs.empty()) throw UsageError("missing required option --input");
        const std::string split = args.required("split");
        const std::string out = args.required("out");
        data::PrepareOptions opt;
        opt.root = args.value_or("root", "");
        const std::string unlisted = args.value_or("unlisted", "error");
        if (unlisted == "train")
            opt.unlisted = data::Unlisted::train;
        else if (unlisted != "error")
            throw UsageError("--unlisted must be error or train, got '" + unlisted + "'");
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
        data::PrepareReport r = data::prepare_dataset(inputs, split, out, opt);
        bar.finish();
        std::cout << "prepared " << r.sequences << " sequences (" << r.per_split["train"] << " train, "
                  << r.per_split["validation"] << " validation, " << r.per_split["test"] << " test), " << r.frames
                  << " frames = " << std::fixed << std::setprecision(1) << r.seconds << " s at " << opt.fps
                  << " fps, from " << r.source_frames << " source frames\n"
                  << "wrote " << out << "/dataset.json and " << out << "/sequences.bin: " << std::setprecision(2)
                  << static_cast<double>(r.bytes) / 1e6 << " MB, in " << r.elapsed_seconds << " s\n";
        if (!r.skipped.empty())
            std::cout << "skipped " << r.skipped.size() << " file(s) without 'poses' (e.g. " << r.skipped[0] << ")\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
