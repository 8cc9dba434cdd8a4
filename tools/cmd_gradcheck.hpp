#pragma once
// sparsepose gradcheck: runs the gradient-check table and prints one row per check.
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sparsepose/gradcheck_table.hpp>

#include "cli.hpp"

namespace sparsepose::cli {

inline Command gradcheck_command() {
    Command c;
    c.name = "gradcheck";
    c.summary = "check every op's backward against central differences (double)";
    c.help =
        "usage: sparsepose gradcheck [--filter SUBSTRING] [--json FILE] [--threads N]\n"
        "\n"
        "Runs the gradient-check table (include/sparsepose/gradcheck_table.hpp): every op, layer, loss\n"
        "and model, in double, with gradients that start non-zero so that a backward which overwrites\n"
        "instead of accumulating fails. Prints one row per check (op, shape, max abs error, max rel\n"
        "error, PASS/FAIL) and, last, 'N passed, N failed'.\n"
        "\n"
        "  --filter S   only rows whose op or label contains S\n"
        "  --json FILE  also write the rows as JSON\n"
        "  --threads N  thread count (default 2, so threaded paths are the ones checked)\n"
        "\n"
        "exit: 0 all passed, 1 a check failed, 2 the filter matched nothing or bad usage\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"filter", "json", "threads"}, {});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::string filter = args.value_or("filter", "");
        set_num_threads(static_cast<int>(args.integer("threads", 2)));
        auto table = gradcheck_table();
        int passed = 0, failed = 0;
        nlohmann::json rows = nlohmann::json::array();
        std::cout << std::left << std::setw(24) << "op" << std::setw(44) << "shape" << std::setw(14) << "max_abs"
                  << std::setw(14) << "max_rel" << "result\n";
        for (const GradcheckCase& gc : table) {
            if (!filter.empty() && gc.op.find(filter) == std::string::npos &&
                gc.label.find(filter) == std::string::npos)
                continue;
            GradcheckReport r = gc.run();
            std::ostringstream abs_s, rel_s;
            abs_s << std::scientific << std::setprecision(2) << r.max_abs_err;
            rel_s << std::scientific << std::setprecision(2) << r.max_rel_err;
            std::cout << std::left << std::setw(24) << gc.op << std::setw(44) << gc.label << std::setw(14)
                      << abs_s.str() << std::setw(14) << rel_s.str() << (r.ok ? "PASS" : "FAIL") << "\n";
            if (!r.ok) std::cout << "    " << (r.error.empty() ? r.worst : r.error) << "\n";
            (r.ok ? passed : failed)++;
            rows.push_back({{"op", gc.op},
                            {"shape", gc.label},
                            {"max_abs_err", r.max_abs_err},
                            {"max_rel_err", r.max_rel_err},
                            {"atol", gc.options.atol},
                            {"rtol", gc.options.rtol},
                            {"checked", r.checked},
                            {"pass", r.ok},
                            {"worst", r.worst},
                            {"error", r.error}});
        }
        if (passed + failed == 0) {
            std::cerr << "sparsepose gradcheck: the filter '" << filter << "' matches no check\n";
            return kExitUsage;
        }
        if (auto path = args.value("json")) {
            std::ofstream out(*path);
            if (!out) throw std::runtime_error("cannot write " + *path);
            out << nlohmann::json{{"threads", num_threads()}, {"checks", rows}}.dump(1) << "\n";
        }
        std::cout << passed << " passed, " << failed << " failed\n";
        return failed == 0 ? kExitOk : kExitCheckFailed;
    };
    return c;
}

}  // namespace sparsepose::cli
