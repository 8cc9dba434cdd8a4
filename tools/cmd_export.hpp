#pragma once
// sparsepose export: one deployable tracker model file (runtime/model_bundle.hpp, docs/tracker_model.md)
// from a finished sequence-stage run and its sparse encoder run. The sparse run is resolved and CRC-checked
// exactly as `sparsepose eval` does (train/sequence_run.hpp). The prior run is optional and only recorded
// (its path and CRC-32) in the metadata: inference does not need the full motion prior.
#include <filesystem>
#include <iostream>
#include <map>
#include <sparsepose/model/model_io.hpp>
#include <sparsepose/runtime/model_bundle.hpp>
#include <sparsepose/train/run_dir.hpp>
#include <sparsepose/train/sequence_run.hpp>
#include <string>

#include "cli.hpp"

namespace sparsepose::cli {

struct ExportRequest {
    std::string seq_dir, sparse_dir, prior_dir, out;
    std::ostream* log = &std::cout;
};

// Writes the bundle and loads it back (the same validation the tracker runs). Returns the loaded bundle.
inline runtime::ModelBundle run_export(const ExportRequest& q) {
    if (q.seq_dir.empty()) fail("export: no sequence-stage run given (--seq RUN_DIR)");
    if (q.out.empty()) fail("export: no output file given (--out MODEL.safetensors)");
    const train::SequenceRunFiles files = train::open_sequence_run(q.seq_dir, q.sparse_dir, "export", "--seq");
    if (!files.sparse && !q.sparse_dir.empty())
        fail("export: --sparse ", q.sparse_dir, " given, but the run ", q.seq_dir,
             " is the No Motion Prior ablation (motion_embedding = false), which uses no sparse encoder");
    model::SequenceModel<float> seq(files.seq.config);
    model::load_model(files.seq.path, seq);
    std::unique_ptr<model::SparseMotionEncoder<float>> sparse;
    std::map<std::string, std::string> extra;
    extra["sequence_run"] = q.seq_dir;
    extra["sequence_model_crc32"] = std::to_string(files.seq.crc32);
    if (files.sparse) {
        sparse = std::make_unique<model::SparseMotionEncoder<float>>(files.sparse->config);
        model::load_model(files.sparse->path, *sparse);
        extra["sparse_run"] = files.sparse->dir;
        extra["sparse_model_crc32"] = std::to_string(files.sparse->crc32);
    }
    if (!q.prior_dir.empty()) {
        const train::RunModel pm = train::open_run(q.prior_dir, train::Stage::prior, "--prior");
        extra["prior_run"] = q.prior_dir;
        extra["prior_model_crc32"] = std::to_string(pm.crc32);
    }
    const std::filesystem::path op(q.out);
    if (op.has_parent_path()) std::filesystem::create_directories(op.parent_path());
    runtime::write_model_bundle(q.out, seq, files.seq.config, sparse.get(), files.sparse ? &files.sparse->config : nullptr, extra);
    runtime::ModelBundle b = runtime::load_model_bundle(q.out);
    *q.log << "export: wrote " << q.out << " (" << (b.sparse ? "sparse encoder + " : "no sparse encoder (No Motion Prior), ")
           << "sequence model; S = " << b.sequence_window() << ", encoder window " << b.encoder_window() << ", body "
           << body::body_model_name(b.seq_config.body) << ", "
           << (b.seq->num_parameters() + (b.sparse ? b.sparse->num_parameters() : 0)) << " parameters)\n";
    return b;
}

inline Command export_command() {
    Command c;
    c.name = "export";
    c.summary = "bundle a trained sequence run (+ its sparse encoder) into one tracker model file";
    c.help =
        "usage: sparsepose export --seq RUN_DIR [--sparse RUN_DIR] [--prior RUN_DIR] --out MODEL.safetensors\n"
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
        "  --out FILE   the model file to write\n"
        "\n"
        "exit: 0 written, 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"seq", "sparse", "prior", "out"}, {});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        ExportRequest q;
        q.seq_dir = args.required("seq");
        q.out = args.required("out");
        q.sparse_dir = args.value_or("sparse", "");
        q.prior_dir = args.value_or("prior", "");
        run_export(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
