#pragma once
// The demo: the whole pipeline on the bundled data, in-process, through the same library functions
// `sparsepose prepare`, `sparsepose train` and `sparsepose eval` use:
//   1. prepare data/ with data/splits/default.json               -> OUT/dataset/
//   2. train (configs/small.json): prior, a second prior (seed + 1, for Motion Distance / FID), the sparse
//      encoder, the sequence model, and the No Motion Prior ablation (model/ablations.hpp: no motion
//      embedding and no motion loss, as configs/small_no_motion_prior.json)   -> OUT/runs/<name>/
//   3. evaluate sequence, no_motion_prior and the mean-pose baseline on the test split
//      -> the Table-1-style comparison on stdout, OUT/metrics.json, OUT/predictions/<model>/
// --quick: the same files from 1 epoch of every stage over every 30th window (a smoke test).
// Measured on the 2-core VM at 1 thread (the default) beside a one-core build: the demo 320.6 s, --quick
// 27.5 s (48 s beside a 2-thread build).
// `sparsepose demo` is this call.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "data/prepare.hpp"
#include "eval/comparison.hpp"
#include "model/ablations.hpp"
#include "train/train.hpp"

namespace sparsepose::demo {

inline constexpr const char* kDemoMarker = "demo.json";

struct DemoRequest {
    std::string out_dir = "sparsepose-demo";
    std::string data_dir = "data";
    std::string split = "data/splits/default.json";
    std::string config = "configs/small.json";
    bool quick = false, force = false, progress = true;
    std::ostream* out = &std::cout;
};

namespace detail {

// The demo's stage configs: the given config as is (+ quick caps), and its No Motion Prior variant.
inline nlohmann::json demo_config_json(const std::string& path, bool quick, bool no_motion_prior) {
    nlohmann::json j;
    {
        std::ifstream in(path);
        if (!in) fail("demo: cannot open the config ", path);
        try {
            in >> j;
        } catch (const std::exception& e) {
            fail("demo: ", path, " is not valid JSON (", e.what(), ")");
        }
    }
    // Table 4's No Motion Prior row exactly as configs/<size>_no_motion_prior.json: no embedding, no motion loss.
    if (no_motion_prior) j = model::ablation_config(j, "no_motion_prior");
    if (quick) {
        for (const char* s : {"prior", "sparse", "sequence"}) {
            nlohmann::json& st = j["train"][s];
            st["epochs"] = 1;
            st["window_stride"] = 30;
            st["validate"] = false;
            st["keep"] = "last";  // no validation to choose by
            if (std::string(s) == "sequence") st["latent_yaw_copies"] = 1;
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
    // The output directory: refused when it exists, unless --force (then only a previous demo's is deleted).
    if (fs::exists(q.out_dir)) {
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
                             {"version", 1},
                             {"quick", q.quick},
                             {"data", q.data_dir},
                             {"split", q.split},
                             {"config", q.config},
                             {"threads", num_threads()},
                             {"licence",
                              "the bundled motion data are AMASS / CMU / ACCAD and other AMASS subsets under the AMASS "
                              "non-commercial licence; the weights trained on them carry it too (data/README.md)"}};
    detail::write_json_file(O + "/" + kDemoMarker, marker);
    out << "sparsepose demo" << (q.quick ? " --quick" : "") << ": " << num_threads() << " thread(s), output in " << O << "/\n";

    // 1. prepare
    out << "\n[1/3] prepare " << q.data_dir << " (" << q.split << ")\n" << std::flush;
    data::PrepareOptions po;
    const data::PrepareReport pr = data::prepare_dataset({q.data_dir}, q.split, O + "/dataset", po);
    out << "  " << pr.sequences << " sequences (" << pr.per_split.at("train") << " train, " << pr.per_split.at("validation")
        << " validation, " << pr.per_split.at("test") << " test), " << pr.frames << " frames, " << std::fixed
        << std::setprecision(1) << pr.elapsed_seconds << " s\n"
        << std::defaultfloat;

    // 2. train
    const std::string cfg = O + "/configs/" + fs::path(q.config).stem().string() + (q.quick ? "-quick" : "") + ".json";
    const std::string cfg_nomp = O + "/configs/" + fs::path(q.config).stem().string() + (q.quick ? "-quick" : "") +
                                 "-no-motion-prior.json";
    detail::write_json_file(cfg, detail::demo_config_json(q.config, q.quick, false));
    detail::write_json_file(cfg_nomp, detail::demo_config_json(q.config, q.quick, true));
    const model::Config base = model::read_config(cfg);
    struct StageRun {
        const char* name;
        train::Stage stage;
        std::string config, prior, sparse;
        std::optional<uint64_t> seed;
    };
    const std::string R = O + "/runs/";
    const std::vector<StageRun> runs = {
        {"prior", train::Stage::prior, cfg, "", "", std::nullopt},
        {"prior_md", train::Stage::prior, cfg, "", "", base.seed + 1},
        {"sparse", train::Stage::sparse, cfg, R + "prior", "", std::nullopt},
        {"sequence", train::Stage::sequence, cfg, R + "prior", R + "sparse", std::nullopt},
        {"no_motion_prior", train::Stage::sequence, cfg_nomp, "", "", std::nullopt},
    };
    nlohmann::json timings = nlohmann::json::object();
    int k = 0;
    for (const auto& s : runs) {
        ++k;
        out << "\n[2/3] train " << s.name << " (" << train::stage_name(s.stage) << " stage, " << k << "/" << runs.size()
            << ")\n" << std::flush;
        train::TrainOptions o;
        o.stage = s.stage;
        o.config_path = s.config;
        o.data_dir = O + "/dataset";
        o.out_dir = R + s.name;
        o.prior_dir = s.prior;
        o.sparse_dir = s.sparse;
        o.seed = s.seed;
        o.progress = q.progress;
        o.out = &out;
        const auto ts = std::chrono::steady_clock::now();
        const train::TrainResult tr = train::run(o);
        if (!tr.loop.finished) fail("demo: training ", s.name, " did not finish");
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
        timings[s.name] = secs;
        out << "  " << s.name << ": " << tr.loop.steps << " steps in " << std::fixed << std::setprecision(1) << secs << " s -> "
            << tr.loop.model_path << "\n" << std::defaultfloat;
    }

    // 3. evaluate
    out << "\n[3/3] evaluate on the test split\n" << std::flush;
    eval::EvalRequest e;
    e.runs = {R + "sequence", R + "no_motion_prior", eval::kMeanPoseRun};
    e.data_dir = O + "/dataset";
    e.md_encoder = R + "prior_md";
    e.motion_stride = q.quick ? 10 : 2;
    e.json_out = O + "/metrics.json";
    e.predictions_dir = O + "/predictions";
    e.progress = q.progress;
    e.out = &out;
    const auto te = std::chrono::steady_clock::now();
    eval::run_eval(e);
    timings["eval"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - te).count();
    timings["total"] = elapsed();
    marker["seconds"] = timings;
    detail::write_json_file(O + "/" + kDemoMarker, marker);

    out << "\nDone in " << std::fixed << std::setprecision(1) << elapsed() << " s. Everything is in " << O << "/:\n"
        << "  metrics.json            the table above as JSON (every frame: \"metrics\"; full history: \"full_history\")\n"
        << "  predictions/<model>/    predicted and true motion of every test sequence (docs/predictions_format.md)\n"
        << "  runs/<run>/             weights (model.safetensors), log.jsonl, curves.svg, config.json, run.json\n"
        << "  dataset/                the prepared dataset;  configs/  the configs used;  demo.json  timings\n"
        << "The bundled data and the weights trained on them carry the AMASS non-commercial licence.\n"
        << std::defaultfloat;
}

}  // namespace sparsepose::demo
