#pragma once
// Running a directory of PyTorch reference cases (tests/data/fixtures/README.md) through a fixture registry
// and printing one row per case, tensor and precision, then "N passed, N failed": what `sparsepose
// fixtures` and the test suites run. A case that cannot be read, that no runner knows, a reference tensor
// no runner compared, a shape mismatch or a non-finite result is a FAIL row (never a skip).
#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "fixture_registry.hpp"

namespace sparsepose::fixtures {

enum class SuiteExit { passed, failed, no_cases };  // no_cases: no file, unreadable DIR, or the filter matched nothing

// dir: a *.safetensors file or a directory of them; filters: case-name substrings (empty: every case).
inline SuiteExit run_fixture_suite(const std::filesystem::path& dir, const std::vector<Precision>& precisions,
                                   const std::vector<std::string>& filters, const Registry& registry, std::ostream& out,
                                   std::ostream& err) {
    namespace fs = std::filesystem;
    std::vector<fs::path> files;
    std::error_code ec;
    if (fs::is_regular_file(dir, ec)) {
        files.push_back(dir);
    } else if (fs::is_directory(dir, ec)) {
        for (const auto& de : fs::directory_iterator(dir, ec))
            if (de.path().extension() == ".safetensors" && de.is_regular_file()) files.push_back(de.path());
        if (ec) {
            err << "fixtures: cannot read '" << dir.string() << "': " << ec.message() << "\n";
            return SuiteExit::no_cases;
        }
    } else {
        err << "fixtures: '" << dir.string() << "' is neither a directory nor a file\n";
        return SuiteExit::no_cases;
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
        err << "fixtures: no *.safetensors file in '" << dir.string() << "'\n";
        return SuiteExit::no_cases;
    }

    int passed = 0, failed = 0, cases = 0;
    bool header = false;
    auto print = [&](const std::string& case_name, const Row& r, Precision p) {
        if (!header) {
            out << std::left << std::setw(34) << "case" << std::setw(34) << "tensor" << std::setw(8) << "dtype"
                << std::setw(12) << "error" << "result\n";
            header = true;
        }
        std::ostringstream e;
        e << std::scientific << std::setprecision(2) << r.error;
        out << std::left << std::setw(34) << case_name << std::setw(34) << r.tensor << std::setw(8)
            << precision_name(p) << std::setw(12) << e.str() << (r.pass ? "PASS" : "FAIL") << "\n";
        if (!r.pass && !r.note.empty()) out << "    " << r.note << "\n";
        (r.pass ? passed : failed)++;
    };
    for (const auto& path : files) {
        Case c;
        std::string load_error;
        try {
            c = load_case(path.string());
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
                print(c.name, failure("-", "cannot read the case: " + load_error), p);
                continue;
            }
            for (const auto& r : run_case(registry, c, p)) print(c.name, r, p);
        }
    }
    if (cases == 0) {
        err << "fixtures: no case in '" << dir.string() << "' matches the filter\n";
        return SuiteExit::no_cases;
    }
    out << passed << " passed, " << failed << " failed\n";
    return failed == 0 ? SuiteExit::passed : SuiteExit::failed;
}

}  // namespace sparsepose::fixtures
