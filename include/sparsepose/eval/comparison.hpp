#pragma once
// Evaluating trained runs side by side: the comparison `sparsepose eval` and `sparsepose demo` print.
//
// A run is a finished sequence-stage run directory (RUN_DIR/model.safetensors of kind sequence_model), or
// a finished VAE-HMD run (`train vaehmd`, kind vaehmd: eval/vaehmd_predictor.hpp, mu or --sample-z).
// Its sparse encoder run (unless it is the No Motion Prior ablation) is the one it was trained with: the
// "inputs.sparse" path of RUN_DIR/run.json (as given to `sparsepose train seq --sparse`; tried as given,
// then relative to RUN_DIR's parent), checked against the "sparse_model_crc32" of the run's weights; or
// EvalRequest::sparse_dir for every run. kMeanPoseRun is the mean-pose baseline (model/baselines.hpp).
// A finished `train avatarposer` run (RUN_DIR/model.safetensors of kind avatarposer, recognised by that
// kind) is the AvatarPoser baseline, evaluated causally by eval/avatarposer_predictor.hpp (no sparse run;
// fp32 only: the tracker's per-frame path has the sequence model alone).
// Every run is evaluated causally by eval::evaluate (evaluate.hpp); the results are printed as tables
// (rows = models, columns = the metrics of docs/metrics.md), and optionally written as the metrics JSON
// and as prediction files (predictions_writer.hpp).
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "../core/parallel.hpp"
#include "../io/progress.hpp"
#include "../model/baselines.hpp"
#include "../model/model_io.hpp"
#include "../train/run_dir.hpp"
#include "../train/sequence_run.hpp"
#include "avatarposer_predictor.hpp"
#include "evaluate.hpp"
#include "pipeline_predictor.hpp"
#include "predictions_writer.hpp"
#include "vaehmd_predictor.hpp"

namespace sparsepose::eval {

inline constexpr const char* kMeanPoseRun = "baseline:mean-pose";

struct EvalRequest {
    std::vector<std::string> runs;  // run directories or kMeanPoseRun
    std::vector<std::string> names; // display names (empty: directory names; the baseline: "mean-pose")
    std::string data_dir, split = "test";
    std::string sparse_dir;         // overrides every run's sparse encoder run ("" = from run.json)
    std::string md_encoder;         // a prior run for Motion Distance / FID ("" = n/a)
    int motion_stride = 1;          // Motion Distance / FID windows end at every motion_stride-th frame
    LegsJointSet legs = LegsJointSet::knees_ankles;  // --legs-set
    Averaging averaging = Averaging::frames;        // --average
    int min_history = kMotionWindow;                 // --min-history
    kernels::Precision precision = kernels::Precision::fp32;  // --precision: bf16 runs the tracker's path
    bool sample_z = false;          // --sample-z: VAE-HMD runs decode mu + sigma eps instead of mu
    uint64_t sample_seed = 1;       // --seed: the generator of those eps (vaehmd_predictor.hpp)
    std::string json_out, predictions_dir;
    bool progress = true;
    std::ostream* out = &std::cout;
};

namespace detail {

inline std::string run_display_name(const std::string& run) {
    if (run == kMeanPoseRun) return "mean-pose";
    std::filesystem::path p(run);
    std::string n = p.filename().string();
    if (n.empty() || n == ".") n = p.parent_path().filename().string();
    return n.empty() ? run : n;
}

// A loaded sequence-stage run: its models and predictor.
struct LoadedRun {
    std::unique_ptr<model::SequenceModel<float>> seq;
    std::unique_ptr<model::SparseMotionEncoder<float>> sparse;
    std::unique_ptr<SequenceModelPredictor<float>> predictor;
    model::Config seq_config, sparse_config;
};

// The run and its sparse encoder run are resolved and CRC-checked by train/sequence_run.hpp (shared with
// `sparsepose export`).
inline LoadedRun load_sequence_run(const std::string& run_dir, const std::string& sparse_override) {
    LoadedRun r;
    const train::SequenceRunFiles files = train::open_sequence_run(run_dir, sparse_override, "eval", "--run");
    r.seq = std::make_unique<model::SequenceModel<float>>(files.seq.config);
    model::load_model(files.seq.path, *r.seq);
    r.seq_config = files.seq.config;
    if (files.sparse) {
        r.sparse_config = files.sparse->config;
        r.sparse = std::make_unique<model::SparseMotionEncoder<float>>(files.sparse->config);
        model::load_model(files.sparse->path, *r.sparse);
    }
    r.predictor = std::make_unique<SequenceModelPredictor<float>>(*r.seq, r.sparse.get(), files.seq.config.window);
    return r;
}

// The model kind of RUN_DIR/model.safetensors ("" when there is none: open_run then says why).
inline std::string run_model_kind(const std::string& run_dir) {
    const std::string path = run_dir + "/" + train::kModelFile;
    if (!std::filesystem::is_regular_file(path)) return "";
    return model::weights_kind(io::weights_info(io::SafetensorsFile::open(path)));
}

// A loaded AvatarPoser run and its predictor.
struct LoadedAvatarPoser {
    std::unique_ptr<model::AvatarPoser<float>> model;
    std::unique_ptr<AvatarPoserPredictor<float>> predictor;
};

inline LoadedAvatarPoser load_avatarposer_run(const std::string& run_dir) {
    const train::RunModel run = train::open_run(run_dir, train::Stage::avatarposer, "--run");
    LoadedAvatarPoser r;
    r.model = std::make_unique<model::AvatarPoser<float>>(run.config);
    model::load_model(run.path, *r.model);
    r.predictor = std::make_unique<AvatarPoserPredictor<float>>(*r.model);
    return r;
}

// A finished `train vaehmd` run: the window encoder and its frozen decoder, one file.
struct LoadedVaeHmd {
    std::unique_ptr<model::VaeHmd<float>> model;
    std::unique_ptr<VaeHmdPredictor<float>> predictor;
};
inline LoadedVaeHmd load_vaehmd_run(const std::string& run_dir, bool sample_z, uint64_t seed) {
    const train::RunModel rm = train::open_run(run_dir, train::Stage::vaehmd, "--run");
    LoadedVaeHmd r;
    r.model = std::make_unique<model::VaeHmd<float>>(model::vaehmd_config(rm.config), 0);
    model::load_model(rm.path, *r.model);
    r.predictor = std::make_unique<VaeHmdPredictor<float>>(*r.model, sample_z, seed);
    return r;
}

}  // namespace detail

// The metrics JSON of the eval command: {"models": [{"name", "frames", "metrics", "full_history", "kinetic",
// "geometric"}]}.
inline std::string eval_json(const std::vector<ModelResult>& results, const std::string& split) {
    std::ostringstream os;
    os << "{\"format\": \"sparsepose-eval\", \"version\": 1, \"split\": " << nlohmann::json(split).dump() << ", \"models\": [";
    for (size_t i = 0; i < results.size(); ++i) {
        const auto& r = results[i];
        os << (i ? ",\n  " : "\n  ") << "{\"name\": " << nlohmann::json(r.name).dump() << ", \"frames\": " << r.all.frames
           << ", \"full_history_frames\": " << r.full_history.frames << ",\n   \"metrics\": " << r.all.to_json()
           << ",\n   \"full_history\": " << r.full_history.to_json() << ",\n   \"kinetic\": " << to_json(r.kinetic)
           << ",\n   \"geometric\": " << to_json(r.geometric, "g") << "}";
    }
    os << "\n]}\n";
    return os.str();
}

// The Table-1-style comparison: rows = models, columns = metrics.
inline void print_eval_table(std::ostream& os, const std::vector<ModelResult>& results, bool full_history) {
    struct Col {
        Metric m;
        const char* head;
    };
    const Col cols[] = {{Metric::mpjpe, "MPJPE"},         {Metric::legs_mpjpe, "Legs"},
                        {Metric::global_mpjpe, "Global"},  {Metric::mpjve, "MPJVE"},
                        {Metric::mpjre, "MPJRE"},         {Metric::jitter, "Jitter"},
                        {Metric::hand_pe, "HandPE"},       {Metric::upper_pe, "UpperPE"},
                        {Metric::lower_pe, "LowerPE"},     {Metric::root_pe, "RootPE"},
                        {Metric::motion_distance, "MotionDist"}, {Metric::fid, "FID"},
                        {Metric::foot_sliding, "FootSlide"}};
    size_t wname = 5;
    for (const auto& r : results) wname = std::max(wname, r.name.size());
    os << (full_history ? "frames with a full 60-frame history" : "every frame")
       << " (cm, cm/s, deg, jitter 10^2 m/s^3, foot sliding cm/frame):\n";
    os << std::left << std::setw(static_cast<int>(wname)) << "model" << std::right << std::setw(8) << "frames";
    for (const auto& c : cols) os << std::setw(11) << c.head;
    os << "\n";
    for (const auto& r : results) {
        const MetricsReport& m = full_history ? r.full_history : r.all;
        os << std::left << std::setw(static_cast<int>(wname)) << r.name << std::right << std::setw(8) << m.frames;
        for (const auto& c : cols) os << std::setw(11) << format_metric(m[c.m]);
        os << "\n";
    }
}

// Evaluates every requested run; prints the tables; writes the JSON / predictions when asked.
inline std::vector<ModelResult> run_eval(const EvalRequest& q) {
    std::ostream& out = *q.out;
    if (q.runs.empty()) fail("eval: no run given (--run RUN_DIR or --run ", kMeanPoseRun, ")");
    if (q.data_dir.empty()) fail("eval: no dataset given (--data DIR)");
    if (q.motion_stride < 1) fail("eval: --md-stride must be >= 1, got ", q.motion_stride);
    std::vector<std::string> names = q.names;
    if (names.empty())
        for (const auto& r : q.runs) names.push_back(detail::run_display_name(r));
    if (names.size() != q.runs.size()) fail("eval: ", names.size(), " names for ", q.runs.size(), " runs");
    for (size_t i = 0; i < names.size(); ++i)
        for (size_t k = 0; k < i; ++k)
            if (names[i] == names[k]) fail("eval: two runs have the name '", names[i], "' (", q.runs[k], ", ", q.runs[i], ")");

    const data::Dataset ds = data::Dataset::open(q.data_dir);
    const std::vector<EvalSequence> seqs = load_eval_sequences(ds, q.split);
    const body::Skeleton skeleton = dataset_skeleton(ds);
    int64_t frames = 0;
    for (const auto& s : seqs) frames += s.frames();
    out << "eval: " << seqs.size() << " " << q.split << " sequences, " << frames << " frames, " << num_threads()
        << " thread(s)\n";

    EvalOptions opt;
    opt.keep_predictions = !q.predictions_dir.empty();
    opt.metrics.motion_stride = q.motion_stride;
    opt.metrics.legs = q.legs;
    opt.averaging = q.averaging;
    opt.full_history = q.min_history;
    opt.feature_stride = q.motion_stride;
    std::unique_ptr<model::MotionPrior<float>> md;
    if (!q.md_encoder.empty()) {
        const train::RunModel pm = train::open_run(q.md_encoder, train::Stage::prior, "--md-encoder");
        md = std::make_unique<model::MotionPrior<float>>(pm.config);
        model::load_model(pm.path, *md);
        opt.metrics.batch_encoder = prior_batch_encoder(*md, 256);
        opt.metrics.motion_window = static_cast<int>(md->window());
        out << "Motion Distance / FID: the full motion encoder of " << q.md_encoder << " (window " << md->window()
            << ", every " << q.motion_stride << " frame(s))\n";
    } else {
        out << "Motion Distance / FID: n/a (no --md-encoder)\n";
    }

    std::vector<ModelResult> results;
    for (size_t i = 0; i < q.runs.size(); ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        ModelResult r;
        io::ItemProgress line(q.progress, "eval " + names[i], "sequences");
        opt.progress = [&line](size_t d, size_t n, const std::string& s) { line.update(static_cast<int64_t>(d), static_cast<int64_t>(n), s); };
        if (q.runs[i] == kMeanPoseRun) {
            const model::MeanPoseBaseline b = model::MeanPoseBaseline::fit(ds.view_split("train"));
            Predictor p = [&b](const EvalSequence& s) { return b.predict(s.sparse); };
            r = evaluate(names[i], p, seqs, skeleton, opt);
        } else if (const std::string kind = detail::run_model_kind(q.runs[i]); kind == model::AvatarPoser<float>::kKind) {
            if (q.precision != kernels::Precision::fp32)
                fail("eval: --precision ", kernels::precision_name(q.precision), " runs the tracker's per-frame path, which has "
                     "the sequence model only; the AvatarPoser run ", q.runs[i], " evaluates in fp32 (drop --precision)");
            const detail::LoadedAvatarPoser ap = detail::load_avatarposer_run(q.runs[i]);
            const AvatarPoserPredictor<float>* pp = ap.predictor.get();
            Predictor p = [pp](const EvalSequence& s) { return (*pp)(s); };
            r = evaluate(names[i], p, seqs, skeleton, opt);
        } else if (kind == model::VaeHmd<float>::kKind) {
            if (q.precision != kernels::Precision::fp32)
                fail("eval --precision ", kernels::precision_name(q.precision), ": run ", q.runs[i],
                     " is a VAE-HMD baseline, which has no tracker path (evaluate it with fp32)");
            const detail::LoadedVaeHmd lv = detail::load_vaehmd_run(q.runs[i], q.sample_z, q.sample_seed);
            out << "  " << names[i] << ": VAE-HMD, window " << lv.model->window() << ", z = "
                << (q.sample_z ? "mu + sigma eps (--sample-z, seed " + std::to_string(q.sample_seed) + ")" : std::string("mu"))
                << "\n";
            const VaeHmdPredictor<float>* pp = lv.predictor.get();
            Predictor p = [pp](const EvalSequence& s) { return (*pp)(s); };
            r = evaluate(names[i], p, seqs, skeleton, opt);
        } else if (kind == model::VaeHmdPose<float>::kKind) {
            fail("eval: run ", q.runs[i], " is the VAE-HMD pose VAE (`train vaehmd-pose`), which reads full poses; "
                 "evaluate the `train vaehmd --prior ", q.runs[i], "` run");
        } else {
            const detail::LoadedRun lr = detail::load_sequence_run(q.runs[i], q.sparse_dir);
            if (q.precision == kernels::Precision::fp32) {
                const SequenceModelPredictor<float>* pp = lr.predictor.get();
                Predictor p = [pp](const EvalSequence& s) { return (*pp)(s); };
                r = evaluate(names[i], p, seqs, skeleton, opt);
            } else {  // the tracker's per-frame path with the weights in the requested precision
                const runtime::ModelBundle bundle = runtime::borrow_model_bundle(
                    *lr.seq, lr.seq_config, lr.sparse.get(), lr.sparse ? &lr.sparse_config : nullptr);
                runtime::StreamingPipeline pipeline(bundle, 1, q.precision);
                r = evaluate(names[i], pipeline_predictor(pipeline), seqs, skeleton, opt);
            }
        }
        line.finish();
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        out << "  " << names[i] << ": " << std::fixed << std::setprecision(1) << secs << " s\n" << std::defaultfloat;
        if (!q.predictions_dir.empty()) {
            write_predictions(q.predictions_dir, r, seqs);
            r.predictions.clear();
        }
        results.push_back(std::move(r));
    }
    out << "\n";
    print_eval_table(out, results, false);
    out << "\n";
    print_eval_table(out, results, true);
    out << "\n";
    print_feature_distributions(out, results);
    if (!q.json_out.empty()) {
        const std::filesystem::path jp(q.json_out);
        if (jp.has_parent_path()) std::filesystem::create_directories(jp.parent_path());
        std::ofstream f(q.json_out);
        if (!f) fail("eval: cannot write ", q.json_out);
        f << eval_json(results, q.split);
        if (!f) fail("eval: writing ", q.json_out, " failed");
        out << "\nwrote " << q.json_out << "\n";
    }
    if (!q.predictions_dir.empty()) out << "wrote the predicted and true motion to " << q.predictions_dir << "/<model>/\n";
    return results;
}

}  // namespace sparsepose::eval
