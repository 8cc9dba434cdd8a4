#pragma once
// Exporting a trained run as the one file the tracker loads (runtime/model_bundle.hpp,
// docs/tracker_model.md): a finished sequence-stage run and its sparse encoder run. The sparse run is
// resolved and CRC-checked exactly as evaluation does (train/sequence_run.hpp). The prior run is optional
// and only recorded (its path and CRC-32) in the metadata: inference does not need the full motion prior.
// `sparsepose export` is this call.
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <string>

#include "../model/model_io.hpp"
#include "../train/run_dir.hpp"
#include "../train/sequence_run.hpp"
#include "model_bundle.hpp"

namespace sparsepose::runtime {

struct ExportRequest {
    std::string seq_dir, sparse_dir, prior_dir, out;
    std::map<std::string, std::string> metadata;  // extra __metadata__ entries (--meta KEY=VALUE): provenance
    std::ostream* log = &std::cout;
};

// Writes the bundle and loads it back (the same validation the tracker runs). Returns the loaded bundle.
inline ModelBundle export_model(const ExportRequest& q) {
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
    for (const auto& [k, v] : q.metadata) {
        if (k.empty()) fail("export: --meta needs KEY=VALUE with a non-empty KEY");
        if (extra.count(k)) fail("export: --meta key '", k, "' is written by export itself (", extra.at(k), ")");
        extra[k] = v;
    }
    const std::filesystem::path op(q.out);
    if (op.has_parent_path()) std::filesystem::create_directories(op.parent_path());
    write_model_bundle(q.out, seq, files.seq.config, sparse.get(), files.sparse ? &files.sparse->config : nullptr, extra);
    ModelBundle b = load_model_bundle(q.out);
    *q.log << "export: wrote " << q.out << " (" << (b.sparse ? "sparse encoder + " : "no sparse encoder (No Motion Prior), ")
           << "sequence model; S = " << b.sequence_window() << ", encoder window " << b.encoder_window() << ", body "
           << body::body_model_name(b.seq_config.body) << ", "
           << (b.seq->num_parameters() + (b.sparse ? b.sparse->num_parameters() : 0)) << " parameters)\n";
    return b;
}

}  // namespace sparsepose::runtime
