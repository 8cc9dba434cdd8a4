#pragma once
// The demo: the paper's Tables 1 and 4 on the bundled data, in-process, through the same library
// functions `sparsepose prepare`, `sparsepose train` and `sparsepose eval` use:
//   1. prepare data/ with data/splits/default.json                          -> OUT/dataset/
//   2. train every requested row (demo_rows: Table 1's ours, AvatarPoser (-60), VAE-HMD (-60); Table 4's
//      ablations) from the given config (configs/small.json) and its row variants (model/table1_rows.hpp,
//      model/ablations.hpp), each with --seeds N seeds, plus a second prior (its own seed) for Motion
//      Distance / FID                                                        -> OUT/runs/<row>/seed<k>/<stage>/
//      Rows of one seed share what the paper's rows share: the ablations that change only the sequence
//      stage (no_motion_loss, finetuned_prior) start from that seed's prior and sparse encoder of ours;
//      vaehmd and vaehmd60 share that seed's pose VAE.
//   3. evaluate every run on the test split (the mean-pose baseline beside them), then print Tables 1 and 4:
//      per row the mean over its seeds and their spread (eval/paper_tables.hpp)
//      -> stdout, OUT/metrics.json (every run), OUT/tables.json (the tables), OUT/predictions/<run>/
// Every row is trained the same way: the stage blocks of one config, the checkpoint with the best
// validation loss kept (train.*.keep), the same augmentation; one exception: With Finetuned Motion Prior,
// whose steps cost about 60 times more, sees every 10th sequence window (kFinetunedStrideFactor). Seed k of a row trains with the config's
// seed + 100 (k - 1); the second prior with the config's seed + 1.
// --quick: the same files from 1 epoch of every stage over every 30th window (a smoke test).
// `sparsepose demo` is this call.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <algorithm>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "data/prepare.hpp"
#include "demo_schedule.hpp"
#include "eval/comparison.hpp"
#include "eval/paper_tables.hpp"
#include "model/ablations.hpp"
#include "model/table1_rows.hpp"
#include "train/train.hpp"

namespace sparsepose::demo {

inline constexpr const char* kDemoMarker = "demo.json";
inline constexpr const char* kTablesFile = "tables.json";

// Every row the demo can train, in the order of the tables (Table 1, then Table 4 without its first row).
inline const std::vector<std::string>& demo_rows() {
    static const std::vector<std::string> rows = {"ours",          "avatarposer",    "avatarposer60",  "vaehmd",
                                                  "vaehmd60",      "no_motion_prior", "no_motion_loss", "finetuned_prior",
                                                  "different_prior"};
    return rows;
}
// The rows of the plain demo: ours, the paper's two baselines at their published windows, and the one
// ablation that removes the motion prior.
inline std::vector<std::string> default_demo_rows() { return {"ours", "avatarposer", "vaehmd", "no_motion_prior"}; }

inline bool is_table1_row(const std::string& row) {
    for (const auto& r : model::table1_rows())
        if (r == row) return true;
    return false;
}
inline std::string row_label(const std::string& row) {
    return is_table1_row(row) ? model::table1_label(row) : model::ablation_label(row);
}

// "all" | "default" | a comma-separated list of demo_rows() -> the rows in table order ("ours" is always
// trained: both tables compare against it).
inline std::vector<std::string> parse_demo_rows(const std::string& spec) {
    if (spec == "all") return demo_rows();
    if (spec == "default") return default_demo_rows();
    std::set<std::string> asked{"ours"};
    size_t start = 0;
    while (start <= spec.size()) {
        const size_t comma = spec.find(',', start);
        const std::string name = spec.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        bool known = false;
        for (const auto& r : demo_rows()) known = known || r == name;
        if (!known) {
            std::string all;
            for (const auto& r : demo_rows()) all += (all.empty() ? "" : ", ") + r;
            fail("demo: --rows: unknown row '", name, "' (expected all, default or a comma-separated list of ", all, ")");
        }
        asked.insert(name);
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    std::vector<std::string> rows;
    for (const auto& r : demo_rows())
        if (asked.count(r)) rows.push_back(r);
    return rows;
}

// The config a row trains with: "base" (the given config) or a variant of it.
inline std::string row_config_key(const std::string& row) {
    if (row == "ours" || row == "avatarposer" || row == "vaehmd") return "base";
    return row;
}

// The seed of a row's k-th run (k from 1) and of the Motion Distance prior.
inline uint64_t row_seed(uint64_t config_seed, int k) { return config_seed + 100u * static_cast<uint64_t>(k - 1); }
inline uint64_t motion_distance_seed(uint64_t config_seed) { return config_seed + 1u; }

// One `sparsepose train` run of the plan.
struct PlannedTrainRun {
    std::string dir;     // relative to OUT/runs
    std::string stage;   // the CLI's stage name (train::parse_stage)
    std::string config;  // a row_config_key
    std::string prior, sparse;  // dirs of earlier runs of the plan ("" = none)
    uint64_t seed = 0;
};
// One evaluated run: row, seed index, the run dir (relative to OUT/runs), its name in the eval output.
struct PlannedEvalRun {
    std::string row;
    int seed_index = 1;
    std::string dir, name;
};
struct DemoPlan {
    std::vector<PlannedTrainRun> train;  // in dependency order, each run once
    std::vector<PlannedEvalRun> eval;    // row-major, seeds within a row
    std::set<std::string> configs;       // the config keys the plan uses
};

// The training and evaluation runs of `rows` x `seeds` (plus the Motion Distance prior "prior_md").
inline DemoPlan demo_plan(const std::vector<std::string>& rows, int seeds, uint64_t config_seed) {
    if (seeds < 1) fail("demo: --seeds must be >= 1, got ", seeds);
    DemoPlan p;
    std::set<std::string> planned;
    auto add = [&](const std::string& dir, const char* stage, const std::string& config, const std::string& prior,
                   const std::string& sparse, uint64_t seed) {
        if (planned.insert(dir).second) p.train.push_back({dir, stage, config, prior, sparse, seed});
        p.configs.insert(config);
        return dir;
    };
    add("prior_md", "prior", "base", "", "", motion_distance_seed(config_seed));
    for (const auto& row : rows) {
        for (int k = 1; k <= seeds; ++k) {
            const uint64_t seed = row_seed(config_seed, k);
            const std::string sk = "/seed" + std::to_string(k);
            const std::string cfg = row_config_key(row);
            // ours of this seed: the prior and sparse encoder the sequence-stage ablations start from
            auto ours_upstream = [&](std::string& prior, std::string& sparse) {
                prior = add("ours" + sk + "/prior", "prior", "base", "", "", seed);
                sparse = add("ours" + sk + "/sparse", "sparse", "base", prior, "", seed);
            };
            std::string prior, sparse, evaluated;
            if (row == "ours" || row == "finetuned_prior") {
                ours_upstream(prior, sparse);
                evaluated = add(row + sk + "/sequence", "seq", cfg, prior, sparse, seed);
            } else if (row == "no_motion_loss") {  // no motion loss: the prior is not needed
                ours_upstream(prior, sparse);
                evaluated = add(row + sk + "/sequence", "seq", cfg, "", sparse, seed);
            } else if (row == "no_motion_prior") {
                evaluated = add(row + sk + "/sequence", "seq", cfg, "", "", seed);
            } else if (row == "different_prior") {
                prior = add(row + sk + "/prior", "prior", cfg, "", "", seed);
                sparse = add(row + sk + "/sparse", "sparse", cfg, prior, "", seed);
                evaluated = add(row + sk + "/sequence", "seq", cfg, prior, sparse, seed);
            } else if (row == "avatarposer" || row == "avatarposer60") {
                evaluated = add(row + sk + "/avatarposer", "avatarposer", cfg, "", "", seed);
            } else if (row == "vaehmd" || row == "vaehmd60") {
                prior = add("vaehmd_pose" + sk, "vaehmd-pose", "base", "", "", seed);
                evaluated = add(row + sk + "/vaehmd", "vaehmd", cfg, prior, "", seed);
            } else {
                fail("demo: no plan for row '", row, "'");
            }
            p.eval.push_back({row, k, evaluated, row + "-seed" + std::to_string(k)});
        }
    }
    return p;
}

struct DemoRequest {
    std::string out_dir = "sparsepose-demo";
    std::string data_dir = "data";
    std::string split = "data/splits/default.json";
    std::string config = "configs/small.json";
    std::vector<std::string> rows = default_demo_rows();
    int seeds = 2;
    bool quick = false, force = false, progress = true;
    // Continue a demo in out_dir (a killed one, or one asked for more rows or seeds): its dataset is kept,
    // every run resumes from its checkpoint (a finished run is only read), then everything is evaluated.
    bool resume = false;
    // Training runs at once (each on num_threads() threads; demo_schedule.hpp): the rows and seeds are
    // independent, so on 2 cores two 1-thread runs finish the demo in about half the time of one after
    // the other, with the same tables.
    int jobs = 1;
    std::ostream* out = &std::cout;
};

// The demo's With Finetuned Motion Prior row sees every 10th of the other rows' sequence windows.
inline constexpr int kFinetunedStrideFactor = 10;
// Its runs' time against any other run's, for the schedule (demo_schedule.hpp): measured 966-1,405 s against
// 60-130 s for the other runs of `--rows all` on 2 cores (README).
inline constexpr double kFinetunedRunCost = 12.0;

namespace detail {

inline nlohmann::json read_json_file(const std::string& path) {
    nlohmann::json j;
    std::ifstream in(path);
    if (!in) fail("demo: cannot open the config ", path);
    try {
        in >> j;
    } catch (const std::exception& e) {
        fail("demo: ", path, " is not valid JSON (", e.what(), ")");
    }
    return j;
}

// The config of one row variant: the given config changed as model/table1_rows.hpp or model/ablations.hpp
// say (exactly as the shipped configs/<size>_<row>.json), plus the quick caps.
inline nlohmann::json demo_config_json(const std::string& path, const std::string& key, bool quick) {
    nlohmann::json j = read_json_file(path);
    if (key != "base") j = is_table1_row(key) ? model::table1_config(j, key) : model::ablation_config(j, key);
    if (key == "finetuned_prior" && !quick) {
        // Each of its steps runs the sparse encoder for every frame of every window (60 x the encoder work of
        // a sparse-stage step, no latent cache): over all the windows of the other rows it would take hours
        // on 2 cores, so the demo trains it on every kFinetunedStrideFactor-th of their windows.
        nlohmann::json& st = j["train"]["sequence"];
        st["window_stride"] = st.value("window_stride", 1) * kFinetunedStrideFactor;
    }
    if (quick) {
        if (j.contains("train") && j["train"].is_object())
            for (auto& [name, st] : j["train"].items()) {
                st["epochs"] = 1;
                st["window_stride"] = 30;
                st["validate"] = false;
                st["keep"] = "last";  // no validation to choose by
                if (name == "sequence") st["latent_yaw_copies"] = 1;
            }
        j["name"] = j.value("name", std::string("config")) + "-quick";
    }
    model::parse_config(j, path);  // validate before anything runs
    return j;
}

inline void write_json_file(const std::string& path, const nlohmann::json& j) {
    std::ofstream f(path);
    if (!f) fail("demo: cannot write ", path);
    f << j.dump(2) << "\n";
}

}  // namespace detail

inline void run_demo(const DemoRequest& q) {
    std::ostream& out = *q.out;
    namespace fs = std::filesystem;
    const auto t0 = std::chrono::steady_clock::now();
    auto elapsed = [&t0] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
    for (const auto& [what, p] : {std::pair<const char*, std::string>{"--data", q.data_dir}, {"--split", q.split}, {"--config", q.config}})
        if (!fs::exists(p))
            fail("demo: ", what, " ", p, " does not exist (run the demo from the repository root, or give ", what, ")");
    if (q.rows.empty() || q.rows.front() != "ours") fail("demo: the rows must start with ours (parse_demo_rows)");
    const model::Config given = model::read_config(q.config);
    const DemoPlan plan = demo_plan(q.rows, q.seeds, given.seed);
    // Every variant config is made and validated before anything is written.
    std::map<std::string, nlohmann::json> config_json;
    for (const auto& key : plan.configs) config_json[key] = detail::demo_config_json(q.config, key, q.quick);

    if (q.resume && q.force) fail("demo: --resume and --force contradict each other");
    // --resume: the directory must be a demo of the same data, split, config and --quick setting.
    nlohmann::json previous;
    const bool resuming = q.resume && fs::exists(q.out_dir + "/" + kDemoMarker);
    if (q.resume && fs::exists(q.out_dir) && !resuming)
        fail("demo: --resume: ", q.out_dir, " is not a sparsepose demo directory (no ", kDemoMarker, ")");
    if (resuming) {
        previous = detail::read_json_file(q.out_dir + "/" + kDemoMarker);
        for (const auto& [field, want] : {std::pair<const char*, nlohmann::json>{"data", q.data_dir}, {"split", q.split},
                                          {"config", q.config}, {"quick", q.quick}})
            if (!previous.contains(field) || previous.at(field) != want)
                fail("demo: --resume: ", q.out_dir, "/", kDemoMarker, " has ", field, " ",
                     previous.contains(field) ? previous.at(field).dump() : std::string("(none)"), ", this run ", want.dump(),
                     " (resume with the same --data, --split, --config and --quick, or start over with --force)");
    }
    // The output directory: refused when it exists, unless --force (then only a previous demo's is deleted)
    // or --resume.
    if (fs::exists(q.out_dir) && !resuming) {
        if (!q.force) fail("demo: ", q.out_dir, " already exists; use --force to replace it, or --out DIR");
        const bool empty = fs::is_directory(q.out_dir) && fs::directory_iterator(q.out_dir) == fs::directory_iterator();
        if (!empty && !fs::exists(q.out_dir + "/" + kDemoMarker))
            fail("demo: ", q.out_dir, " exists and is not a sparsepose demo directory (no ", kDemoMarker,
                 "); refusing to delete it with --force");
        fs::remove_all(q.out_dir);
    }
    fs::create_directories(q.out_dir + "/configs");
    fs::create_directories(q.out_dir + "/runs");
    const std::string O = q.out_dir;
    nlohmann::json marker = {{"format", "sparsepose-demo"},
                             {"version", 2},
                             {"quick", q.quick},
                             {"data", q.data_dir},
                             {"split", q.split},
                             {"config", q.config},
                             {"rows", q.rows},
                             {"seeds", q.seeds},
                             {"threads", num_threads()},
                             {"jobs", q.jobs},
                             {"resumed", resuming},
                             {"licence",
                              "the bundled motion data are AMASS / CMU / ACCAD and other AMASS subsets under the AMASS "
                              "non-commercial licence; the weights trained on them carry it too (data/README.md)"}};
    detail::write_json_file(O + "/" + kDemoMarker, marker);
    std::string row_list;
    for (const auto& r : q.rows) row_list += (row_list.empty() ? "" : ", ") + r;
    out << "sparsepose demo" << (q.quick ? " --quick" : "") << ": rows " << row_list << "; " << q.seeds << " seed(s) each; "
        << num_threads() << " thread(s) per run, " << q.jobs << " run(s) at once, output in " << O << "/\n";

    // 1. prepare (kept when resuming: the runs' checkpoints are tied to the dataset's bytes)
    out << "\n[1/3] prepare " << q.data_dir << " (" << q.split << ")\n" << std::flush;
    if (resuming && fs::exists(O + "/dataset/" + data::kDatasetIndexFile)) {
        out << "  --resume: keeping " << O << "/dataset\n";
    } else {
        data::PrepareOptions po;
        const data::PrepareReport pr = data::prepare_dataset({q.data_dir}, q.split, O + "/dataset", po);
        out << "  " << pr.sequences << " sequences (" << pr.per_split.at("train") << " train, " << pr.per_split.at("validation")
            << " validation, " << pr.per_split.at("test") << " test), " << pr.frames << " frames, " << std::fixed
            << std::setprecision(1) << pr.elapsed_seconds << " s\n"
            << std::defaultfloat;
    }

    // 2. train
    const std::string stem = fs::path(q.config).stem().string() + (q.quick ? "-quick" : "");
    std::map<std::string, std::string> config_path;
    for (const auto& [key, j] : config_json) {
        config_path[key] = O + "/configs/" + stem + (key == "base" ? "" : "-" + key) + ".json";
        detail::write_json_file(config_path[key], j);
    }
    const std::string R = O + "/runs/";
    nlohmann::json timings = nlohmann::json::object();
    // A resumed demo keeps the training times of the runs that had finished (their time is not spent again).
    const nlohmann::json old_timings = previous.contains("seconds") && previous.at("seconds").is_object()
                                           ? previous.at("seconds")
                                           : nlohmann::json::object();
    // Each run writes its messages into its own buffer, printed as one block when it ends (with --jobs 2
    // two runs train at once; their progress bars would overwrite each other, so they are off then).
    const int jobs = std::max(1, std::min<int>(q.jobs, static_cast<int>(plan.train.size())));
    const bool bars = q.progress && jobs == 1;
    std::map<std::string, size_t> index_of;
    std::vector<ScheduledJob> schedule;
    for (size_t i = 0; i < plan.train.size(); ++i) {
        const PlannedTrainRun& s = plan.train[i];
        ScheduledJob job{s.dir, {}, s.config == "finetuned_prior" ? kFinetunedRunCost : 1.0};
        for (const std::string& dep : {s.prior, s.sparse})
            if (!dep.empty()) job.needs.push_back(index_of.at(dep));
        index_of[s.dir] = i;
        schedule.push_back(job);
    }
    std::mutex out_mutex;
    size_t started = 0;
    run_scheduled(schedule, jobs, [&](size_t i) {
        const PlannedTrainRun& s = plan.train[i];
        std::ostringstream buffer;
        std::ostream& run_out = jobs == 1 ? out : buffer;
        {
            std::lock_guard<std::mutex> lock(out_mutex);
            out << "\n[2/3] train " << s.dir << " (" << s.stage << " stage, seed " << s.seed << ", " << ++started << "/"
                << plan.train.size() << (jobs == 1 ? ")\n" : "), started\n") << std::flush;
        }
        train::TrainOptions o;
        o.stage = train::parse_stage(s.stage);
        o.config_path = config_path.at(s.config);
        o.data_dir = O + "/dataset";
        o.out_dir = R + s.dir;
        o.prior_dir = s.prior.empty() ? "" : R + s.prior;
        o.sparse_dir = s.sparse.empty() ? "" : R + s.sparse;
        o.seed = s.seed;
        o.resume = resuming;
        o.progress = bars;
        o.out = &run_out;
        fs::create_directories(fs::path(o.out_dir).parent_path());
        const auto ts = std::chrono::steady_clock::now();
        const train::TrainResult tr = train::run(o);
        if (!tr.loop.finished) fail("demo: training ", s.dir, " did not finish");
        double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
        std::lock_guard<std::mutex> lock(out_mutex);
        if (resuming && tr.loop.steps_this_process == 0 && old_timings.contains(s.dir) && old_timings.at(s.dir).is_number())
            secs = old_timings.at(s.dir).get<double>();  // finished before: its original training time
        timings[s.dir] = secs;
        if (jobs > 1) out << "\n[2/3] " << s.dir << " finished:\n" << buffer.str();
        out << "  " << s.dir << ": " << tr.loop.steps << " steps in " << std::fixed << std::setprecision(1) << secs << " s -> "
            << tr.loop.model_path << "\n" << std::defaultfloat << std::flush;
    });

    // 3. evaluate
    out << "\n[3/3] evaluate on the test split\n" << std::flush;
    eval::EvalRequest e;
    for (const auto& r : plan.eval) {
        e.runs.push_back(R + r.dir);
        e.names.push_back(r.name);
    }
    e.runs.push_back(eval::kMeanPoseRun);
    e.names.push_back("mean-pose");
    e.data_dir = O + "/dataset";
    e.md_encoder = R + "prior_md";
    e.motion_stride = q.quick ? 10 : 2;
    e.json_out = O + "/metrics.json";
    e.predictions_dir = O + "/predictions";
    e.progress = q.progress;
    e.out = &out;
    const auto te = std::chrono::steady_clock::now();
    const std::vector<eval::ModelResult> results = eval::run_eval(e);
    timings["eval"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - te).count();

    // The tables: rows in table order, each with its seeds.
    std::vector<eval::PaperTableRow> table1, table4;
    for (const auto& row : q.rows) {
        eval::PaperTableRow t{row, row_label(row), {}};
        for (size_t i = 0; i < plan.eval.size(); ++i)
            if (plan.eval[i].row == row) t.seeds.push_back(&results[i]);
        if (row == "ours" || is_table1_row(row)) table1.push_back(t);
        if (row == "ours" || !is_table1_row(row)) table4.push_back(t);
    }
    table1.push_back({"mean-pose", "Mean pose (not in the paper)", {&results.back()}});
    nlohmann::json tables = {{"format", "sparsepose-demo-tables"},
                             {"version", 1},
                             {"seeds", q.seeds},
                             {"spread", "max - min over the seeds"},
                             {"table1", eval::paper_table_json(table1)},
                             {"table4", eval::paper_table_json(table4)}};
    detail::write_json_file(O + "/" + kTablesFile, tables);
    for (const bool full : {false, true}) {
        out << "\n";
        eval::print_paper_table(out, "Table 1, ours against the baselines", table1, full);
        if (table4.size() > 1) {
            out << "\n";
            eval::print_paper_table(out, "Table 4, ablations", table4, full);
        }
    }
    timings["total"] = elapsed();
    marker["seconds"] = timings;
    detail::write_json_file(O + "/" + kDemoMarker, marker);

    out << "\nDone in " << std::fixed << std::setprecision(1) << elapsed() << " s. Everything is in " << O << "/:\n"
        << "  tables.json             Tables 1 and 4 as JSON (per row: mean, spread and every seed's value)\n"
        << "  metrics.json            every run's metrics (every frame: \"metrics\"; full history: \"full_history\")\n"
        << "  predictions/<run>/      predicted and true motion of every test sequence (docs/predictions_format.md)\n"
        << "  runs/<row>/seed<k>/     weights (model.safetensors, best.json), log.jsonl, curves.svg, config.json, run.json\n"
        << "  dataset/                the prepared dataset;  configs/  the configs used;  demo.json  timings\n"
        << "The bundled data and the weights trained on them carry the AMASS non-commercial licence.\n"
        << std::defaultfloat;
}

}  // namespace sparsepose::demo
