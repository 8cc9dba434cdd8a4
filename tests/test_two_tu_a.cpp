// The umbrella header (the whole library) in two translation units of one program: a missing `inline`
// is a link error (test_two_tu, the g++ build). The clang++ and no-OpenMP builds compile it with one unit
// only (test_umbrella, or tests_core's unit under SPARSEPOSE_CORE_TESTS_ONE_UNIT), so every header is
// compiled by both compilers, with and without OpenMP.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sparsepose/sparsepose.hpp>
#include <sstream>
#include <string>

int two_tu_b_value();

TEST_CASE("umbrella header links from two translation units") {
    sparsepose::Tensor<float> t(sparsepose::Shape{2, 2});
    t.fill(1.5f);
    CHECK(t.array().sum() == doctest::Approx(6.0));
    CHECK(two_tu_b_value() == 7);
}

TEST_CASE("the umbrella header includes every header of the library") {
    namespace fs = std::filesystem;
    const fs::path root = fs::path(SPARSEPOSE_SOURCE_DIR) / "include" / "sparsepose";
    std::ifstream in(root / "sparsepose.hpp");
    REQUIRE(in);
    std::stringstream text;
    text << in.rdbuf();
    const std::string umbrella = text.str();
    std::set<std::string> listed;
    const std::regex include(R"re(#include "([^"]+)")re");
    for (std::sregex_iterator it(umbrella.begin(), umbrella.end(), include), end; it != end; ++it) listed.insert((*it)[1]);
    int headers = 0;
    for (const auto& e : fs::recursive_directory_iterator(root)) {
        const std::string ext = e.path().extension().string();
        if (!e.is_regular_file() || (ext != ".hpp" && ext != ".h")) continue;
        const std::string rel = fs::relative(e.path(), root).generic_string();
        if (rel == "sparsepose.hpp") continue;
        ++headers;
        CHECK_MESSAGE(listed.count(rel) == 1, rel, " is not included by include/sparsepose/sparsepose.hpp");
    }
    CHECK(headers > 100);
}
