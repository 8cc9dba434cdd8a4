#pragma once
// Helpers shared by every test suite: the message of an expected error, where the test data are, and
// fresh scratch directories. The suites are compiled several files to one translation unit (unity
// builds, tests/CMakeLists.txt), so each test file keeps its own helpers inside a namespace named after
// the file; only what several files need lives here.
#include <chrono>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>

#include <sparsepose/core/error.hpp>

namespace sparsepose_test {

namespace fs = std::filesystem;

// The message of the exception `f` throws, or "" when it throws none. Tests check that an error names
// the file, the field and the problem, so they compare messages rather than exception types. Any other
// exception than sparsepose::Error (a library's own message reaching the user) is marked, so that a test
// expecting our message fails on it.
template <class F>
std::string error_of(F&& f) {
    try {
        f();
    } catch (const sparsepose::Error& e) {
        return e.what();
    } catch (const std::exception& e) {
        return std::string("NOT OUR ERROR: ") + e.what();
    }
    return "";
}

inline bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// The repository root (compiled in by CMake: the tests read the bundled data/ and configs/).
inline fs::path source_dir() { return fs::path(SPARSEPOSE_SOURCE_DIR); }

// tests/data: $SPARSEPOSE_TEST_DATA (set by ctest) or the source tree's copy.
inline fs::path test_data_dir() {
    const char* d = std::getenv("SPARSEPOSE_TEST_DATA");
    return d ? fs::path(d) : source_dir() / "tests" / "data";
}

// The optional extra data: full copies of the bundled motion capture, FK ground truth and reference
// files, kept beside the repository (../shared/data) on the team's machines. A fresh clone has none, and
// every test that wants them skips with a message. This is the one place that names the location.
inline std::optional<fs::path> extra_data_dir() {
    const fs::path p = source_dir() / ".." / "shared" / "data";
    if (fs::is_directory(p)) return p;
    return std::nullopt;
}

// A path inside the extra data, or an empty path (fs::exists is false) when they are absent.
inline fs::path extra_data(const std::string& relative) {
    const std::optional<fs::path> d = extra_data_dir();
    return d ? *d / relative : fs::path();
}

// A path under the system temporary directory that no other test (or earlier run) uses:
// sparsepose_<tag>_<time>_<counter>_<name>. Nothing is created.
inline fs::path unique_temp_path(const std::string& tag, const std::string& name) {
    static int counter = 0;
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    return fs::temp_directory_path() /
           ("sparsepose_" + tag + "_" + std::to_string(stamp) + "_" + std::to_string(counter++) + "_" + name);
}

// An empty scratch directory $TMPDIR/sparsepose_<tag>_<name>, emptied first when it exists (a fixed name,
// so a failed test leaves its files where they can be looked at).
inline std::string fresh_temp_dir(const std::string& tag, const std::string& name) {
    const fs::path d = fs::temp_directory_path() / ("sparsepose_" + tag + "_" + name);
    fs::remove_all(d);
    fs::create_directories(d);
    return d.string();
}

}  // namespace sparsepose_test
