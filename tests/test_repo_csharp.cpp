// examples/csharp/SparsePose.cs is what docs/c_api.md tells a C# / Unity integrator to paste: after its
// leading comment lines the file must be the document's ```csharp block, character for character, so the
// declarations CI compiles and runs under Mono (scripts/test.sh, check "csharp") are the documented ones.
#include <doctest/doctest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "test_util.hpp"

namespace test_repo_csharp {
using namespace sparsepose_test;

std::string read_file(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    REQUIRE_MESSAGE(in.good(), "cannot open " << p.string());
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// The lines between "```csharp" and the next "```" of a Markdown text.
std::string csharp_block(const std::string& markdown) {
    std::istringstream in(markdown);
    std::string line, block;
    bool inside = false;
    while (std::getline(in, line)) {
        if (!inside && line == "```csharp") {
            inside = true;
        } else if (inside && line == "```") {
            return block;
        } else if (inside) {
            block += line + "\n";
        }
    }
    return inside ? block : std::string();
}

// The text after the leading "//" comment lines.
std::string without_leading_comments(const std::string& code) {
    std::istringstream in(code);
    std::string line, rest;
    bool leading = true;
    while (std::getline(in, line)) {
        if (leading && line.rfind("//", 0) == 0) continue;
        leading = false;
        rest += line + "\n";
    }
    return rest;
}

TEST_CASE("examples/csharp/SparsePose.cs holds exactly the C# declarations of docs/c_api.md") {
    const std::string block = csharp_block(read_file(source_dir() / "docs" / "c_api.md"));
    REQUIRE_MESSAGE(has(block, "DllImport"), "docs/c_api.md has no ```csharp block with the declarations");
    const std::string file = without_leading_comments(read_file(source_dir() / "examples" / "csharp" / "SparsePose.cs"));
    CHECK(file == block);
    // The program that CI runs uses those declarations and declares no P/Invoke of its own.
    const std::string program = read_file(source_dir() / "examples" / "csharp" / "TrackCsv.cs");
    CHECK(has(program, "SparsePose.sp_tracker_push"));
    CHECK_FALSE(has(program, "DllImport"));
}

TEST_CASE("csharp_block and without_leading_comments read what they should") {
    CHECK(csharp_block("text\n```csharp\nint a;\nint b;\n```\nmore\n") == "int a;\nint b;\n");
    CHECK(csharp_block("```cpp\nx\n```\n").empty());
    CHECK(without_leading_comments("// one\n// two\nint a;\n// kept\n") == "int a;\n// kept\n");
}
}  // namespace test_repo_csharp
