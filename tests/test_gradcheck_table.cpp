// Runs the whole gradient-check table (include/sparsepose/gradcheck_table.hpp) at 2 threads, and scans
// the op headers themselves for "// op: NAME" markers: an op without a table row fails here.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sparsepose/gradcheck_table.hpp>
#include "test_util.hpp"

namespace test_gradcheck_table {
using namespace sparsepose_test;

using namespace sparsepose;

TEST_CASE("every row of the gradient-check table passes at 2 threads") {
    set_num_threads(2);
    auto table = gradcheck_table();
    REQUIRE(table.size() > 10);
    int failed = 0;
    for (const GradcheckCase& c : table) {
        GradcheckReport r = c.run();
        CHECK_MESSAGE(r.ok, r.str());
        CHECK(r.checked > 0);
        if (!r.ok) ++failed;
    }
    CHECK(failed == 0);
}

TEST_CASE("every op marked in the headers has a row in the table") {
    namespace fs = std::filesystem;
    const fs::path root = fs::path(SPARSEPOSE_SOURCE_DIR) / "include" / "sparsepose";
    REQUIRE(fs::exists(root));
    std::set<std::string> in_table;
    for (const GradcheckCase& c : gradcheck_table()) in_table.insert(c.op);
    const std::regex marker(R"(^\s*//\s*op:\s*([A-Za-z0-9_]+)\s*$)");
    int markers = 0;
    for (const auto& entry : fs::recursive_directory_iterator(root)) {
        if (!entry.is_regular_file() || entry.path().extension() != ".hpp") continue;
        std::ifstream in(entry.path());
        std::string line;
        while (std::getline(in, line)) {
            std::smatch m;
            if (std::regex_match(line, m, marker)) {
                ++markers;
                CHECK_MESSAGE(in_table.count(m[1].str()) == 1,
                              "op '" << m[1].str() << "' in " << entry.path().filename().string()
                                     << " has no row in the gradient-check table");
            }
        }
    }
    CHECK(markers >= 10);
}

TEST_CASE("the harness catches a backward that overwrites instead of accumulating") {
    // A deliberately wrong op: its backward assigns the gradient (=) rather than adding (+=).
    GradcheckFn wrong = [](const std::vector<Var<double>>& v) {
        const Var<double>& x = v[0];
        Tensor<double> out = x.value().clone();
        out.array() *= 2.0;
        return make_result("wrong_overwrite", std::move(out), needs_grad(x), [x](const Tensor<double>& g) {
            x.node()->grad_buffer().array() = 2.0 * g.array();
        });
    };
    Rng rng(3);
    GradcheckReport r = gradcheck("wrong_overwrite", wrong, {{"x", random_tensor(rng, Shape{3, 2})}});
    CHECK_FALSE(r.ok);
    CHECK(r.worst.find("analytic") != std::string::npos);
}

TEST_CASE("the harness catches a wrong derivative and a NaN") {
    GradcheckFn wrong_scale = [](const std::vector<Var<double>>& v) {
        const Var<double>& x = v[0];
        Tensor<double> out = x.value().clone();
        out.array() *= 3.0;
        return make_result("wrong_scale", std::move(out), needs_grad(x), [x](const Tensor<double>& g) {
            x.node()->grad_buffer().array() += 3.0001 * g.array();
        });
    };
    Rng rng(4);
    CHECK_FALSE(gradcheck("wrong_scale", wrong_scale, {{"x", random_tensor(rng, Shape{4})}}).ok);

    GradcheckFn nan_grad = [](const std::vector<Var<double>>& v) {
        const Var<double>& x = v[0];
        Tensor<double> out = x.value().clone();
        return make_result("nan_grad", std::move(out), needs_grad(x), [x](const Tensor<double>& g) {
            x.node()->grad_buffer().array() += g.array() * std::numeric_limits<double>::quiet_NaN();
        });
    };
    GradcheckReport r = gradcheck("nan_grad", nan_grad, {{"x", random_tensor(rng, Shape{4})}});
    CHECK_FALSE(r.ok);
}
}  // namespace test_gradcheck_table
