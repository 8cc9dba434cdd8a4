#pragma once
// sparsepose fixtures: runs PyTorch reference cases (safetensors files) through our implementation.
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "cli.hpp"
#include "fixtures/all.hpp"

namespace sparsepose::cli {

inline const char* fixtures_help() {
    return "usage: sparsepose fixtures DIR [--dtype double|float|both] [--filter S]... [--threads N]\n"
           "\n"
           "Runs every *.safetensors case in DIR (or the one file DIR) through sparsepose and compares each\n"
           "reference tensor (outputs, input and parameter gradients, optimizer trajectories, schedules) with\n"
           "ours. The file format is that of tests/data/fixtures/README.md: each\n"
           "file holds its own shapes, config and masks. Prints one row per case, tensor and dtype, then\n"
           "'N passed, N failed'.\n"
           "\n"
           "  error = max|ours - ref| / max(max|ref|, 1e-30)   (an absolute tolerance scaled to the tensor's\n"
           "          largest magnitude); a tensor passes at error <= 1e-9 in double, <= 1e-4 in float.\n"
           "\n"
           "A case whose module/call no runner knows, a runner error, a reference tensor no runner compared,\n"
           "a shape mismatch or a non-finite result is a FAIL row (never a skip).\n"
           "\n"
           "  --dtype D    double, float or both (default both): the precision our implementation runs in\n"
           "  --filter S   only cases whose name contains S (repeatable: any of them)\n"
           "  --threads N  thread count (default: the library default)\n"
           "\n"
           "exit: 0 all passed, 1 a tensor failed, 2 no case found (empty DIR, filter matched nothing),\n"
           "      unreadable DIR or bad usage\n";
}

// The command body, with the registry and streams injectable for tests.
inline int run_fixtures(const std::vector<std::string>& argv, const fixtures::Registry& registry, std::ostream& out,
                        std::ostream& err) {
    namespace fs = std::filesystem;
    using fixtures::Precision;
    Args args(argv, {"dtype", "filter", "threads"}, {});
    if (args.positional().size() != 1) throw UsageError("expected exactly one DIR argument");
    const std::string dtype = args.value_or("dtype", "both");
    std::vector<Precision> precisions;
    if (dtype == "double" || dtype == "both") precisions.push_back(Precision::Double);
    if (dtype == "float" || dtype == "both") precisions.push_back(Precision::Float);
    if (precisions.empty()) throw UsageError("--dtype must be double, float or both, got '" + dtype + "'");
    if (args.value("threads")) {
        const long long n = args.integer("threads", 0);
        if (n < 1) throw UsageError("--threads needs a positive integer");
        set_num_threads(static_cast<int>(n));
    }
    const std::vector<std::string> filters = args.all("filter");

    const fs::path dir = args.positional()[0];
    std::vector<fs::path> files;
    std::error_code ec;
    if (fs::is_regular_file(dir, ec)) {
        files.push_back(dir);
    } else if (fs::is_directory(dir, ec)) {
        for (const auto& de : fs::directory_iterator(dir, ec))
            if (de.path().extension() == ".safetensors" && de.is_regular_file()) files.push_back(de.path());
        if (ec) {
            err << "sparsepose fixtures: cannot read '" << dir.string() << "': " << ec.message() << "\n";
            return kExitUsage;
        }
    } else {
        err << "sparsepose fixtures: '" << dir.string() << "' is neither a directory nor a file\n";
        return kExitUsage;
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
        err << "sparsepose fixtures: no *.safetensors file in '" << dir.string() << "'\n";
        return kExitUsage;
    }

    int passed = 0, failed = 0, cases = 0;
    bool header = false;
    auto print = [&](const std::string& case_name, const fixtures::Row& r, Precision p) {
        if (!header) {
            out << std::left << std::setw(34) << "case" << std::setw(34) << "tensor" << std::setw(8) << "dtype"
                << std::setw(12) << "error" << "result\n";
            header = true;
        }
        std::ostringstream e;
        e << std::scientific << std::setprecision(2) << r.error;
        out << std::left << std::setw(34) << case_name << std::setw(34) << r.tensor << std::setw(8)
            << fixtures::precision_name(p) << std::setw(12) << e.str() << (r.pass ? "PASS" : "FAIL") << "\n";
        if (!r.pass && !r.note.empty()) out << "    " << r.note << "\n";
        (r.pass ? passed : failed)++;
    };
    for (const auto& path : files) {
        fixtures::Case c;
        std::string load_error;
        try {
            c = fixtures::load_case(path.string());
        } catch (const std::exception& e) {
            load_error = e.what();
            c.name = path.stem().string();
        }
        if (!filters.empty() &&
            std::none_of(filters.begin(), filters.end(), [&](const std::string& f) { return c.name.find(f) != std::string::npos; }))
            continue;
        ++cases;
        for (Precision p : precisions) {
            if (!load_error.empty()) {
                print(c.name, fixtures::failure("-", "cannot read the case: " + load_error), p);
                continue;
            }
            for (const auto& r : fixtures::run_case(registry, c, p)) print(c.name, r, p);
        }
    }
    if (cases == 0) {
        err << "sparsepose fixtures: no case in '" << dir.string() << "' matches the filter\n";
        return kExitUsage;
    }
    out << passed << " passed, " << failed << " failed\n";
    return failed == 0 ? kExitOk : kExitCheckFailed;
}

inline Command fixtures_command() {
    Command c;
    c.name = "fixtures";
    c.summary = "check sparsepose against PyTorch reference cases (safetensors files)";
    c.help = fixtures_help();
    c.run = [](const std::vector<std::string>& argv) -> int {
        static const fixtures::Registry registry = fixtures::fixture_registry();
        return run_fixtures(argv, registry, std::cout, std::cerr);
    };
    return c;
}

}  // namespace sparsepose::cli
