#pragma once
// sparsepose export: one deployable tracker model file from a finished sequence-stage run and its sparse
// encoder run; the work is runtime::export_model (runtime/model_export.hpp), this file parses the arguments.
#include <sparsepose/runtime/model_export.hpp>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command export_command() {
    Command c;
    c.name = "export";
    c.summary = "bundle a trained sequence run (+ its sparse encoder) into one tracker model file";
    c.help =
        "usage: sparsepose export --seq RUN_DIR [--sparse RUN_DIR] [--prior RUN_DIR] [--meta KEY=VALUE]...\n"
        "                         --out MODEL.safetensors\n"
        "\n"
        "Writes ONE safetensors file with everything streaming inference needs (docs/tracker_model.md): the\n"
        "sequence model (embedding, LSTM, head) under sequence_model., the sparse motion encoder under\n"
        "sparse_encoder. (none for the No Motion Prior ablation), both configs, the body, the feature layout\n"
        "and the windows in the metadata (format sparsepose-tracker-model, version 1). The file is loaded\n"
        "back and validated before the command succeeds.\n"
        "\n"
        "  --seq R      a finished sequence-stage run (`sparsepose train seq`)\n"
        "  --sparse R   its sparse encoder run (default: the one named in R/run.json, CRC-checked against the\n"
        "               run's weights, exactly as `sparsepose eval` resolves it)\n"
        "  --prior R    the motion prior run (optional; recorded in the metadata only)\n"
        "  --meta K=V   an extra metadata entry (provenance: the commit, the command; repeatable); the keys\n"
        "               export writes itself (format, configs, runs, CRCs) cannot be given\n"
        "  --out FILE   the model file to write\n"
        "\n"
        "exit: 0 written, 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"seq", "sparse", "prior", "out", "meta"}, {});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        runtime::ExportRequest q;
        q.seq_dir = args.required("seq");
        q.out = args.required("out");
        q.sparse_dir = args.value_or("sparse", "");
        q.prior_dir = args.value_or("prior", "");
        for (const std::string& kv : args.all("meta")) {
            const size_t eq = kv.find('=');
            if (eq == std::string::npos || eq == 0) throw UsageError("--meta needs KEY=VALUE, got '" + kv + "'");
            if (q.metadata.count(kv.substr(0, eq))) throw UsageError("--meta key '" + kv.substr(0, eq) + "' given twice");
            q.metadata[kv.substr(0, eq)] = kv.substr(eq + 1);
        }
        runtime::export_model(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
