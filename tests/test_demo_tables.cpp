// The demo's Tables 1 and 4 (include/sparsepose/demo.hpp, eval/paper_tables.hpp): which runs the demo
// plans for a set of rows and seeds (shared upstream runs, seeds, dependency order), the --rows parser, the
// 60-frame Table 1 variants (model/table1_rows.hpp), and the seed statistics of a table row against values
// worked out by hand.
#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <sparsepose/demo.hpp>
#include <sparsepose/demo_schedule.hpp>
#include <sparsepose/eval/paper_tables.hpp>
#include <sparsepose/model/table1_rows.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "test_util.hpp"

namespace test_demo_tables {
using namespace sparsepose;

inline eval::ModelResult result(const std::string& name, double mpjpe, std::optional<double> fid_k) {
    eval::ModelResult r;
    r.name = name;
    r.all[eval::Metric::mpjpe] = mpjpe;
    r.full_history[eval::Metric::mpjpe] = mpjpe - 1.0;
    r.kinetic.fid = fid_k;
    return r;
}

inline const demo::PlannedTrainRun* find_run(const demo::DemoPlan& p, const std::string& dir) {
    for (const auto& r : p.train)
        if (r.dir == dir) return &r;
    return nullptr;
}
}  // namespace test_demo_tables

using namespace sparsepose;

TEST_CASE("paper tables: a row is the mean over its seeds with the spread max - min; missing values are skipped") {
    using namespace test_demo_tables;
    // By hand: MPJPE 10, 12, 11 -> mean 11, spread 2; FID_k 4, n/a, 6 -> mean 5 over two seeds, spread 2.
    const eval::ModelResult a = result("ours-seed1", 10.0, 4.0), b = result("ours-seed2", 12.0, std::nullopt),
                            c = result("ours-seed3", 11.0, 6.0);
    const eval::PaperTableRow row{"ours", "Ours", {&a, &b, &c}};
    const auto& cols = eval::paper_columns();
    REQUIRE(std::string(cols[0].key) == "mpjpe_cm");
    const eval::SeedStatistic m = eval::row_statistic(row, cols[0], false);
    CHECK(m.count == 3);
    CHECK(*m.mean == doctest::Approx(11.0));
    CHECK(*m.spread == doctest::Approx(2.0));
    const eval::SeedStatistic mf = eval::row_statistic(row, cols[0], true);  // the full-history view
    CHECK(*mf.mean == doctest::Approx(10.0));
    const eval::PaperColumn* fidk = nullptr;
    for (const auto& col : cols)
        if (std::string(col.key) == "fid_k") fidk = &col;
    REQUIRE(fidk);
    const eval::SeedStatistic k = eval::row_statistic(row, *fidk, false);
    CHECK(k.count == 2);
    CHECK(*k.mean == doctest::Approx(5.0));
    CHECK(*k.spread == doctest::Approx(2.0));
    // No seed with the value: n/a, not 0.
    const eval::PaperColumn* motion = nullptr;
    for (const auto& col : cols)
        if (std::string(col.key) == "motion_distance") motion = &col;
    REQUIRE(motion);
    CHECK_FALSE(eval::row_statistic(row, *motion, false).mean);

    std::ostringstream os;
    eval::print_paper_table(os, "Table 1", {row}, false);
    const std::string t = os.str();
    CHECK(t.find("Ours") != std::string::npos);
    CHECK(t.find("11.00 +-2.00") != std::string::npos);
    CHECK(t.find("n/a") != std::string::npos);
    CHECK(eval::format_table_value(0.018634) == "0.0186");  // below 1: three significant digits
    CHECK(eval::format_table_value(0.000296) == "0.000296");
    CHECK(eval::format_table_value(12.094) == "12.09");

    const nlohmann::json j = eval::paper_table_json({row});
    CHECK(j["rows"][0]["label"] == "Ours");
    CHECK(j["rows"][0]["seeds"].size() == 3);
    CHECK(j["rows"][0]["every_frame"]["mpjpe_cm"]["mean"].get<double>() == doctest::Approx(11.0));
    CHECK(j["rows"][0]["every_frame"]["fid_k"]["values"][1].is_null());
    CHECK(j["rows"][0]["full_history"]["mpjpe_cm"]["spread"].get<double>() == doctest::Approx(2.0));
}

TEST_CASE("demo plan: every row x seed trained once, in dependency order, sharing what the paper's rows share") {
    using namespace test_demo_tables;
    const demo::DemoPlan p = demo::demo_plan(demo::demo_rows(), 2, 1);
    // Each run once, and every prior / sparse it names is planned before it.
    std::set<std::string> seen;
    for (const auto& r : p.train) {
        INFO(r.dir);
        CHECK(seen.insert(r.dir).second);
        if (!r.prior.empty()) CHECK(seen.count(r.prior) == 1);
        if (!r.sparse.empty()) CHECK(seen.count(r.sparse) == 1);
        CHECK_NOTHROW(demo::row_config_key(r.config));
    }
    // Seeds: seed k = config seed + 100 (k - 1); the Motion Distance prior has a seed of its own.
    REQUIRE(find_run(p, "prior_md"));
    CHECK(find_run(p, "prior_md")->seed == 2);
    REQUIRE(find_run(p, "ours/seed2/sequence"));
    CHECK(find_run(p, "ours/seed2/sequence")->seed == 101);
    for (const auto& r : p.train)
        if (r.dir != "prior_md") CHECK(r.seed != 2);
    // The sequence-stage ablations start from ours' prior and sparse encoder of the same seed.
    const auto* nml = find_run(p, "no_motion_loss/seed2/sequence");
    REQUIRE(nml);
    CHECK(nml->sparse == "ours/seed2/sparse");
    CHECK(nml->prior.empty());  // no motion loss: no prior needed
    const auto* ft = find_run(p, "finetuned_prior/seed1/sequence");
    REQUIRE(ft);
    CHECK(ft->prior == "ours/seed1/prior");
    CHECK(ft->sparse == "ours/seed1/sparse");
    CHECK(ft->config == "finetuned_prior");
    // The different prior trains its own chain; No Motion Prior needs nothing.
    CHECK(find_run(p, "different_prior/seed1/sequence")->sparse == "different_prior/seed1/sparse");
    CHECK(find_run(p, "different_prior/seed1/prior")->config == "different_prior");
    CHECK(find_run(p, "no_motion_prior/seed1/sequence")->prior.empty());
    // The two VAE-HMD rows share the seed's pose VAE; the variants train from their own configs.
    CHECK(find_run(p, "vaehmd/seed1/vaehmd")->prior == "vaehmd_pose/seed1");
    CHECK(find_run(p, "vaehmd60/seed1/vaehmd")->prior == "vaehmd_pose/seed1");
    CHECK(find_run(p, "vaehmd60/seed1/vaehmd")->config == "vaehmd60");
    CHECK(find_run(p, "avatarposer60/seed2/avatarposer")->stage == "avatarposer");
    // Evaluated: every row x seed, named <row>-seed<k>.
    CHECK(p.eval.size() == demo::demo_rows().size() * 2);
    CHECK(p.eval.front().name == "ours-seed1");
    CHECK(p.eval.back().name == "different_prior-seed2");
    CHECK(p.configs.count("base") == 1);
    // The plain demo: 4 rows, and nothing of the other rows.
    const demo::DemoPlan d = demo::demo_plan(demo::default_demo_rows(), 2, 1);
    CHECK(d.eval.size() == 8);
    CHECK_FALSE(find_run(d, "different_prior/seed1/prior"));
    CHECK(d.configs == std::set<std::string>{"base", "no_motion_prior"});
    CHECK_THROWS_WITH(demo::demo_plan({"ours"}, 0, 1), doctest::Contains("--seeds must be >= 1"));
}

TEST_CASE("demo --rows: all, default, a list in table order with ours added; unknown rows name the choices") {
    CHECK(demo::parse_demo_rows("all") == demo::demo_rows());
    CHECK(demo::parse_demo_rows("default") == demo::default_demo_rows());
    CHECK(demo::parse_demo_rows("no_motion_loss,avatarposer") ==
          std::vector<std::string>{"ours", "avatarposer", "no_motion_loss"});
    CHECK_THROWS_WITH(demo::parse_demo_rows("ours,avatarposr"), doctest::Contains("unknown row 'avatarposr'"));
    CHECK_THROWS_WITH(demo::parse_demo_rows("ours,avatarposr"), doctest::Contains("vaehmd60"));
    CHECK_THROWS_WITH(demo::parse_demo_rows("ours,"), doctest::Contains("unknown row ''"));
}

TEST_CASE("Table 1 variants: the 60-frame rows set the baseline's window, the others leave the config alone") {
    const nlohmann::json base = {{"name", "small"},
                                 {"model", {{"avatarposer", {{"window", 40}}}, {"vaehmd", {{"window", 16}}}}}};
    CHECK(model::table1_config(base, "avatarposer") == base);
    const nlohmann::json a = model::table1_config(base, "avatarposer60");
    CHECK(a["model"]["avatarposer"]["window"] == 60);
    CHECK(a["model"]["vaehmd"]["window"] == 16);
    CHECK(a["name"] == "small_avatarposer60");
    CHECK(model::table1_config(base, "vaehmd60")["model"]["vaehmd"]["window"] == 60);
    CHECK_THROWS_WITH(model::table1_config({{"model", nlohmann::json::object()}}, "vaehmd60"),
                      doctest::Contains("no model.vaehmd block"));
    CHECK_THROWS_WITH(model::table1_label("avatarposer80"), doctest::Contains("unknown Table 1 row"));
}

TEST_CASE("shipped Table 1 variant configs = table1_config of configs/small.json and configs/paper.json") {
    for (const std::string size : {"small", "paper"}) {
        const std::string base_path = sparsepose_test::source_dir().string() + "/configs/" + size + ".json";
        const nlohmann::json base = nlohmann::json::parse(std::ifstream(base_path));
        for (const std::string row : {"avatarposer60", "vaehmd60"}) {
            const std::string path = sparsepose_test::source_dir().string() + "/configs/" + size + "_" + row + ".json";
            INFO(path);
            const nlohmann::json shipped = nlohmann::json::parse(std::ifstream(path));
            CHECK(shipped == model::table1_config(base, row));
            const model::Config c = model::read_config(path);  // parses and validates
            CHECK(c.name == size + "_" + row);
        }
    }
}

// demo_schedule.hpp: the demo's training runs on --jobs threads. Expected behaviour from the rule at the top
// of the header: a job starts only after the jobs it needs have finished, independent jobs overlap, one
// job's error stops the jobs that have not started and is rethrown.
TEST_CASE("demo schedule: 1 job runs the list in order; 2 jobs respect dependencies and overlap independent jobs") {
    using demo::ScheduledJob;
    // 0 <- 1 (1 needs 0), 2 independent, 3 needs 1 and 2: the shape of a seed's prior -> sparse -> sequence
    // beside another row.
    const std::vector<ScheduledJob> list = {{"a", {}}, {"b", {0}}, {"c", {}}, {"d", {1, 2}}};
    std::vector<size_t> order;
    demo::run_scheduled(list, 1, [&](size_t i) { order.push_back(i); });
    CHECK(order == std::vector<size_t>{0, 1, 2, 3});

    std::mutex m;
    std::vector<bool> done(list.size(), false);
    std::vector<int> calls(list.size(), 0);
    bool dependency_broken = false;
    std::atomic<bool> c_started{false};
    bool overlapped = false;
    demo::run_scheduled(list, 2, [&](size_t i) {
        {
            std::lock_guard<std::mutex> lock(m);
            ++calls[i];
            for (size_t d : list[i].needs) dependency_broken = dependency_broken || !done[d];
        }
        if (i == 2) c_started = true;
        if (i == 0) {
            // a waits (up to 10 s) for the independent c, which the second thread takes meanwhile: proof that
            // two jobs run at once.
            const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
            while (!c_started && std::chrono::steady_clock::now() < until) std::this_thread::yield();
            overlapped = c_started;
        }
        std::lock_guard<std::mutex> lock(m);
        done[i] = true;
    });
    CHECK_FALSE(dependency_broken);
    CHECK(overlapped);
    CHECK(calls == std::vector<int>{1, 1, 1, 1});
}

TEST_CASE("demo schedule: a free thread takes the costliest ready job") {
    using demo::ScheduledJob;
    // prior and blocker start at once (2 jobs). blocker keeps the second thread busy until a job after the
    // prior has started, so that first job is the free thread's own pick among a, long, b (all need the
    // prior): "long" (cost 12), although it comes later in the list.
    const std::vector<ScheduledJob> list = {{"prior", {}}, {"blocker", {}}, {"a", {0}}, {"long", {0}, 12.0}, {"b", {0}}};
    std::mutex m;
    std::vector<size_t> after_prior;
    std::atomic<bool> picked{false};
    demo::run_scheduled(list, 2, [&](size_t i) {
        if (i == 1) {
            const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
            while (!picked && std::chrono::steady_clock::now() < until) std::this_thread::yield();
            return;
        }
        if (i >= 2) {
            std::lock_guard<std::mutex> lock(m);
            after_prior.push_back(i);
            picked = true;
        }
    });
    REQUIRE(after_prior.size() == 3);
    CHECK(after_prior[0] == 3);
    std::vector<size_t> order;  // 1 job: the list order, whatever the costs
    demo::run_scheduled(list, 1, [&](size_t i) { order.push_back(i); });
    CHECK(order == std::vector<size_t>{0, 1, 2, 3, 4});
}

TEST_CASE("demo schedule: an error stops what has not started and reaches the caller; bad lists are refused") {
    using demo::ScheduledJob;
    const std::vector<ScheduledJob> list = {{"a", {}}, {"b", {0}}, {"c", {1}}};
    for (int jobs : {1, 2}) {
        std::vector<int> ran(list.size(), 0);
        CHECK_THROWS_WITH(demo::run_scheduled(list, jobs,
                                              [&](size_t i) {
                                                  ran[i] = 1;
                                                  if (i == 0) throw std::runtime_error("a failed");
                                              }),
                          "a failed");
        CHECK(ran == std::vector<int>{1, 0, 0});  // b and c need a: never started
    }
    CHECK_THROWS_WITH(demo::run_scheduled({{"a", {1}}, {"b", {}}}, 2, [](size_t) {}),
                      doctest::Contains("job a needs a later job"));
}
