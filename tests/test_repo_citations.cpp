// The repository stands on its own: no comment, doc, help text or script cites a file that a reader of the
// repository does not have (the team's design notes, or the notes and data kept beside the repository).
// What a reader needs is in docs/design.md and the other docs. Tests may still read optional extra data
// from beside the repository; where that data lives is written once, in tests/test_util.hpp.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace test_repo_citations {
using namespace sparsepose_test;

// Citations of what lives outside the repository: the design notes file, the directory beside the
// repository (as "../shared" or as one of its sub-paths), and its reference notes by name.
const std::regex& outside_citation() {
    static const std::regex r(
        R"(DESIGN\.md|\.\./shared\b|\bshared/(data|fixtures|reference|paper|anchors|evaluation|hooks)\b|)"
        R"(\b(engines|mpsspe_code|sota|SOURCES)\.md\b|\breference/data\.md\b)");
    return r;
}

bool scanned_extension(const std::string& ext) {
    static const std::set<std::string> exts = {".hpp", ".h", ".cpp", ".c", ".md", ".txt", ".cmake", ".sh",
                                               ".py", ".json", ".in", ".cs", ".html", ".js", ".svg"};
    return exts.count(ext) != 0;
}

// Every line of the repository's own text files that cites something outside it, as "path:line: text".
std::vector<std::string> citations() {
    const fs::path root = source_dir();
    // Directories that are not ours to check: build trees and generated output.
    const std::set<std::string> skip_dirs = {".git", ".ci-cache", "sparsepose-demo"};
    // The one place that names the optional extra data, and this test's own patterns.
    const std::set<std::string> allowed = {"tests/test_util.hpp", "tests/test_repo_citations.cpp"};
    std::vector<std::string> found;
    for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it) {
        const fs::path& p = it->path();
        const std::string name = p.filename().string();
        if (it->is_directory()) {
            if (skip_dirs.count(name) || name.rfind("build", 0) == 0) it.disable_recursion_pending();
            continue;
        }
        const std::string rel = fs::relative(p, root).generic_string();
        if (!it->is_regular_file() || !scanned_extension(p.extension().string()) || allowed.count(rel)) continue;
        std::ifstream in(p, std::ios::binary);
        std::string line;
        for (int n = 1; std::getline(in, line); ++n)
            if (std::regex_search(line, outside_citation())) found.push_back(rel + ":" + std::to_string(n) + ": " + line);
    }
    return found;
}

TEST_CASE("the pattern finds each kind of outside citation and nothing else") {
    for (const char* cited : {"see DESIGN.md, Conventions", "(../shared/data/SOURCES.md)", "shared/fixtures/torch",
                              "engines.md 4.4", "mpsspe_code.md section 5", "sota.md", "shared/reference/data.md"})
        CHECK_MESSAGE(std::regex_search(std::string(cited), outside_citation()), cited);
    for (const char* ours : {"docs/design.md", "docs/metrics.md", "std::shared_ptr", "a shared library", "metadata.md",
                             "shared/ by the test", "docs/dataset_format.md"})
        CHECK_MESSAGE(!std::regex_search(std::string(ours), outside_citation()), ours);
}

TEST_CASE("no comment, doc, help text or script cites the design notes or the files beside the repository") {
    const std::vector<std::string> found = citations();
    std::ostringstream msg;
    for (const std::string& f : found) msg << "\n  " << f;
    CHECK_MESSAGE(found.empty(), found.size(), " citation(s) of files outside the repository (describe what is "
                                               "needed in docs/design.md or the docs it belongs in):", msg.str());
}

TEST_CASE("docs/design.md exists and README.md links it") {
    const fs::path design = source_dir() / "docs" / "design.md";
    REQUIRE(fs::is_regular_file(design));
    std::ifstream readme(source_dir() / "README.md");
    std::stringstream text;
    text << readme.rdbuf();
    CHECK(has(text.str(), "(docs/design.md)"));
}

}  // namespace test_repo_citations
