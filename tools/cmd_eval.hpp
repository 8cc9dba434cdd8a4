#pragma once
// sparsepose eval: trained sequence-stage runs (and the mean-pose baseline) on the test split of a prepared
// dataset -> a Table-1-style comparison on stdout, the metrics JSON, optionally every predicted motion.
//
// A run is a finished sequence-stage run directory (RUN_DIR/model.safetensors of kind sequence_model).
// Its sparse encoder run (unless it is the No Motion Prior ablation) is the one it was trained with: the
// "inputs.sparse" path of RUN_DIR/run.json (as given to `sparsepose train seq --sparse`; tried as given,
// then relative to RUN_DIR's parent), checked against the "sparse_model_crc32" of the run's weights; or
// --sparse RUN_DIR for every run. `--run baseline:mean-pose` is the mean-pose baseline (model/baselines.hpp).
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/eval/evaluate.hpp>
#include <sparsepose/io/npz.hpp>
#include <sparsepose/model/baselines.hpp>
#include <sparsepose/model/model_io.hpp>
#include <sparsepose/train/run_dir.hpp>
#include <sparsepose/train/sequence_run.hpp>
#include <sstream>

#include "cli.hpp"
#if defined(_WIN32)
#include <io.h>
#define SPARSEPOSE_EVAL_ISATTY(fd) _isatty(fd)
#else
#include <unistd.h>
#define SPARSEPOSE_EVAL_ISATTY(fd) isatty(fd)
#endif

namespace sparsepose::cli {

inline constexpr const char* kMeanPoseRun = "baseline:mean-pose";

// "eval NAME: 12/30 sequences" on stderr, redrawn in place (a line per 25 % when stderr is not a terminal).
class ProgressLine {
public:
    ProgressLine(bool enabled, std::string label) : enabled_(enabled), label_(std::move(label)), tty_(SPARSEPOSE_EVAL_ISATTY(2) != 0) {}
    void update(size_t done, size_t total) {
        if (!enabled_ || total == 0) return;
        const size_t quarter = 4 * done / total;
        if (!tty_ && quarter == last_ && done != total) return;
        last_ = quarter;
        std::cerr << (tty_ ? "\r" : "") << label_ << ": " << done << "/" << total << " sequences" << (tty_ ? "" : "\n") << std::flush;
    }
    void done() {
        if (enabled_ && tty_) std::cerr << "\n";
    }

private:
    bool enabled_;
    std::string label_;
    bool tty_;
    size_t last_ = static_cast<size_t>(-1);
};

struct EvalRequest {
    std::vector<std::string> runs;  // run directories or kMeanPoseRun
    std::vector<std::string> names; // display names (empty: directory names; the baseline: "mean-pose")
    std::string data_dir, split = "test";
    std::string sparse_dir;         // overrides every run's sparse encoder run ("" = from run.json)
    std::string md_encoder;         // a prior run for Motion Distance / FID ("" = n/a)
    int motion_stride = 1;          // Motion Distance / FID windows end at every motion_stride-th frame
    eval::LegsJointSet legs = eval::LegsJointSet::KneesAnkles;  // --legs-set
    eval::Averaging averaging = eval::Averaging::Frames;        // --average
    int min_history = eval::kMotionWindow;                       // --min-history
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
    std::unique_ptr<eval::SequenceModelPredictor<float>> predictor;
};

// The run and its sparse encoder run are resolved and CRC-checked by train/sequence_run.hpp (shared with
// `sparsepose export`).
inline LoadedRun load_sequence_run(const std::string& run_dir, const std::string& sparse_override) {
    LoadedRun r;
    const train::SequenceRunFiles files = train::open_sequence_run(run_dir, sparse_override, "eval", "--run");
    r.seq = std::make_unique<model::SequenceModel<float>>(files.seq.config);
    model::load_model(files.seq.path, *r.seq);
    if (files.sparse) {
        r.sparse = std::make_unique<model::SparseMotionEncoder<float>>(files.sparse->config);
        model::load_model(files.sparse->path, *r.sparse);
    }
    r.predictor = std::make_unique<eval::SequenceModelPredictor<float>>(*r.seq, r.sparse.get(), files.seq.config.window);
    return r;
}

inline std::string file_safe(const std::string& s) {
    std::string o;
    for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '_';
    return o;
}

inline io::NpyArray f32_array(const Tensor<double>& t) {
    std::vector<float> v(static_cast<size_t>(t.numel()));
    for (int64_t i = 0; i < t.numel(); ++i) v[static_cast<size_t>(i)] = static_cast<float>(t[i]);
    return io::make_npy(t.shape().to_vector(), v.data());
}

// DIR/<model>/<sequence>.npz + DIR/<model>/index.json (docs/predictions_format.md).
inline void save_predictions(const std::string& dir, const eval::ModelResult& r, const std::vector<eval::EvalSequence>& seqs) {
    const std::string mdir = dir + "/" + file_safe(r.name);
    std::filesystem::create_directories(mdir);
    nlohmann::json index = {{"format", "sparsepose-predictions"}, {"version", 1}, {"model", r.name}, {"fps", 30.0},
                            {"sequences", nlohmann::json::array()}};
    for (size_t i = 0; i < r.predictions.size(); ++i) {
        const eval::EvalSequence& s = seqs[i];
        const std::string file = std::to_string(i) + "_" + file_safe(s.name) + ".npz";
        io::write_npz(mdir + "/" + file, {{"pred_rotations", f32_array(r.predictions[i].pred.rotations)},
                                          {"true_rotations", f32_array(s.truth.rotations)},
                                          {"pred_joints", f32_array(r.predictions[i].pred.positions)},
                                          {"true_joints", f32_array(s.truth.positions)},
                                          {"head", f32_array(s.head)}});
        index["sequences"].push_back({{"name", s.name}, {"file", file}, {"frames", s.frames()}, {"fps", s.fps}});
    }
    std::ofstream(mdir + "/index.json") << index.dump(1) << "\n";
}

}  // namespace detail

// The metrics JSON of the eval command: {"models": [{"name", "frames", "metrics", "full_history"}]}.
inline std::string eval_json(const std::vector<eval::ModelResult>& results, const std::string& split) {
    std::ostringstream os;
    os << "{\"format\": \"sparsepose-eval\", \"version\": 1, \"split\": " << nlohmann::json(split).dump() << ", \"models\": [";
    for (size_t i = 0; i < results.size(); ++i) {
        const auto& r = results[i];
        os << (i ? ",\n  " : "\n  ") << "{\"name\": " << nlohmann::json(r.name).dump() << ", \"frames\": " << r.all.frames
           << ", \"full_history_frames\": " << r.full_history.frames << ",\n   \"metrics\": " << r.all.to_json()
           << ",\n   \"full_history\": " << r.full_history.to_json() << ",\n   \"kinetic\": " << eval::to_json(r.kinetic) << "}";
    }
    os << "\n]}\n";
    return os.str();
}

// The Table-1-style comparison: rows = models, columns = metrics.
inline void print_eval_table(std::ostream& os, const std::vector<eval::ModelResult>& results, bool full_history) {
    struct Col {
        eval::Metric m;
        const char* head;
    };
    const Col cols[] = {{eval::Metric::Mpjpe, "MPJPE"},         {eval::Metric::LegsMpjpe, "Legs"},
                        {eval::Metric::GlobalMpjpe, "Global"},  {eval::Metric::Mpjve, "MPJVE"},
                        {eval::Metric::Mpjre, "MPJRE"},         {eval::Metric::Jitter, "Jitter"},
                        {eval::Metric::HandPe, "HandPE"},       {eval::Metric::UpperPe, "UpperPE"},
                        {eval::Metric::LowerPe, "LowerPE"},     {eval::Metric::RootPe, "RootPE"},
                        {eval::Metric::MotionDistance, "MotionDist"}, {eval::Metric::Fid, "FID"},
                        {eval::Metric::FootSliding, "FootSlide"}};
    size_t wname = 5;
    for (const auto& r : results) wname = std::max(wname, r.name.size());
    os << (full_history ? "frames with a full 60-frame history" : "every frame")
       << " (cm, cm/s, deg, jitter 10^2 m/s^3, foot sliding cm/frame):\n";
    os << std::left << std::setw(static_cast<int>(wname)) << "model" << std::right << std::setw(8) << "frames";
    for (const auto& c : cols) os << std::setw(11) << c.head;
    os << "\n";
    for (const auto& r : results) {
        const eval::MetricsReport& m = full_history ? r.full_history : r.all;
        os << std::left << std::setw(static_cast<int>(wname)) << r.name << std::right << std::setw(8) << m.frames;
        for (const auto& c : cols) os << std::setw(11) << eval::format_metric(m[c.m]);
        os << "\n";
    }
}

// Evaluates every requested run; prints the tables; writes the JSON / predictions when asked.
inline std::vector<eval::ModelResult> run_eval(const EvalRequest& q) {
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
    const std::vector<eval::EvalSequence> seqs = eval::load_eval_sequences(ds, q.split);
    const body::Skeleton skeleton = eval::dataset_skeleton(ds);
    int64_t frames = 0;
    for (const auto& s : seqs) frames += s.frames();
    out << "eval: " << seqs.size() << " " << q.split << " sequences, " << frames << " frames, " << num_threads()
        << " thread(s)\n";

    eval::EvalOptions opt;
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
        opt.metrics.batch_encoder = eval::prior_batch_encoder(*md, 256);
        opt.metrics.motion_window = static_cast<int>(md->window());
        out << "Motion Distance / FID: the full motion encoder of " << q.md_encoder << " (window " << md->window()
            << ", every " << q.motion_stride << " frame(s))\n";
    } else {
        out << "Motion Distance / FID: n/a (no --md-encoder)\n";
    }

    std::vector<eval::ModelResult> results;
    for (size_t i = 0; i < q.runs.size(); ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        eval::ModelResult r;
        ProgressLine line(q.progress, "eval " + names[i]);
        opt.progress = [&line](size_t d, size_t n, const std::string&) { line.update(d, n); };
        if (q.runs[i] == kMeanPoseRun) {
            const model::MeanPoseBaseline b = model::MeanPoseBaseline::fit(ds.load_split("train"));
            eval::Predictor p = [&b](const eval::EvalSequence& s) { return b.predict(s.sparse); };
            r = eval::evaluate(names[i], p, seqs, skeleton, opt);
        } else {
            const detail::LoadedRun lr = detail::load_sequence_run(q.runs[i], q.sparse_dir);
            const eval::SequenceModelPredictor<float>* pp = lr.predictor.get();
            eval::Predictor p = [pp](const eval::EvalSequence& s) { return (*pp)(s); };
            r = eval::evaluate(names[i], p, seqs, skeleton, opt);
        }
        line.done();
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        out << "  " << names[i] << ": " << std::fixed << std::setprecision(1) << secs << " s\n" << std::defaultfloat;
        if (!q.predictions_dir.empty()) {
            detail::save_predictions(q.predictions_dir, r, seqs);
            r.predictions.clear();
        }
        results.push_back(std::move(r));
    }
    out << "\n";
    print_eval_table(out, results, false);
    out << "\n";
    print_eval_table(out, results, true);
    out << "\n";
    eval::print_feature_distributions(out, results);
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

inline Command eval_command() {
    Command c;
    c.name = "eval";
    c.summary = "evaluate trained runs and the mean-pose baseline on a test split (Table 1)";
    c.help =
        "usage: sparsepose eval --run RUN_DIR [--run RUN_DIR ...] --data DIR [--split test]\n"
        "                       [--md-encoder PRIOR_RUN] [--md-stride 1] [--sparse SPARSE_RUN]\n"
        "                       [--json OUT.json] [--save-predictions DIR] [--threads N] [--quiet]\n"
        "                       [--legs-set knees-ankles|paper-code] [--average per-frame|per-sequence]\n"
        "                       [--min-history 60]\n"
        "\n"
        "Predicts every frame of every sequence of the split causally, the way the tracker runs (frame t from\n"
        "frames <= t: the sequence model over the last S frames from a zero state, the sparse latents over\n"
        "the last 60 frames, the start padded by repeating the first frame), and prints one row per run:\n"
        "the metrics over every frame and over the frames with a full 60-frame history (docs/metrics.md).\n"
        "\n"
        "  --run R          a finished sequence-stage run directory (`sparsepose train seq`; its name is the\n"
        "                   directory name), or baseline:mean-pose: the mean training pose (mean local\n"
        "                   rotations of the train split, Gram-Schmidt; the root's heading follows the headset)\n"
        "                   with the root placed so that the head joint sits at the tracked head. Repeatable.\n"
        "  --data DIR       a prepared dataset (`sparsepose prepare`)\n"
        "  --split S        train | validation | test (default test)\n"
        "  --md-encoder R   a second prior run (another seed or config) whose full motion encoder gives\n"
        "                   Motion Distance and the FID; without it both are n/a\n"
        "  --md-stride K    encode the windows ending at every K-th frame (default 1)\n"
        "  --sparse R       the sparse encoder run for every run (default: the one in RUN_DIR/run.json)\n"
        "  --json FILE      write {\"models\": [{\"name\", \"frames\", \"metrics\": {...}, \"full_history\": {...}}]}\n"
        "                   (null where a metric is not available)\n"
        "  --save-predictions DIR   per model DIR/<model>/<i>_<sequence>.npz with the predicted and true local\n"
        "                   rotations and joint positions (docs/predictions_format.md)\n"
        "  --legs-set S     Legs MPJPE joints: knees-ankles (default, 4 5 7 8) or paper-code (the paper's\n"
        "                   code: 4 5 6 7, i.e. Spine2 instead of the left ankle; for comparison only)\n"
        "  --average A      per-frame (default: every frame weighs the same) or per-sequence (mean of the\n"
        "                   per-sequence means, as AvatarPoser / AGRoL / the paper's code)\n"
        "  --min-history N  the second table counts the frames with at least N frames of history (default 60)\n"
        "  FID_k / Div_k (kinetic features of the 60-frame windows, no network) are printed after the tables\n"
        "  --threads N      threads (default: all)\n"
        "  --quiet          no progress lines\n"
        "\n"
        "exit: 0 evaluated, 2 bad usage or bad input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv,
                  {"run", "data", "split", "md-encoder", "md-stride", "sparse", "json", "save-predictions", "threads",
                   "legs-set", "average", "min-history"},
                  {"quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        EvalRequest q;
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
        q.legs = legs == "paper-code" ? eval::LegsJointSet::PaperCode : eval::LegsJointSet::KneesAnkles;
        const std::string avg = args.value_or("average", "per-frame");
        if (avg != "per-frame" && avg != "per-sequence")
            throw UsageError("--average must be per-frame or per-sequence, got '" + avg + "'");
        q.averaging = avg == "per-sequence" ? eval::Averaging::Sequences : eval::Averaging::Frames;
        const long long hist = args.integer("min-history", eval::kMotionWindow);
        if (hist < 1) throw UsageError("--min-history must be >= 1 frame");
        q.min_history = static_cast<int>(hist);
        const long long threads = args.integer("threads", 0);
        if (threads < 0) throw UsageError("--threads must be >= 1");
        if (threads > 0) set_num_threads(static_cast<int>(threads));
        q.progress = !args.flag("quiet");
        run_eval(q);
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
