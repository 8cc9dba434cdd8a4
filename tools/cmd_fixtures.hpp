#pragma once
// sparsepose fixtures: runs PyTorch reference cases (safetensors files) through our implementation.
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "cli.hpp"
#include <sparsepose/testing/fixture_suite.hpp>
#include <sparsepose/testing/fixtures.hpp>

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

// The command: arguments, then testing/fixture_suite.hpp. The registry and streams are injectable for tests.
inline int run_fixtures(const std::vector<std::string>& argv, const fixtures::Registry& registry, std::ostream& out,
                        std::ostream& err) {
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
    switch (fixtures::run_fixture_suite(args.positional()[0], precisions, args.all("filter"), registry, out, err)) {
        case fixtures::SuiteExit::passed: return kExitOk;
        case fixtures::SuiteExit::failed: return kExitCheckFailed;
        default: return kExitUsage;
    }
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
