// The corpus replay of the sanitizer build: every fuzz target in one program (fuzz_common.hpp,
// SPARSEPOSE_FUZZ_REPLAY). `sparsepose_fuzz_replay TARGET DIR` runs every file of DIR once through the
// target, in name order, as libFuzzer's `-runs=0` does; a finding aborts (a sanitizer report, or an
// exception that is not sparsepose::Error), a clean refusal is a pass. The allocation bound of the
// libFuzzer runs comes from ASAN_OPTIONS=max_allocation_size_mb=2048 (set by the ctest entries).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz_common.hpp"

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: sparsepose_fuzz_replay TARGET CORPUS_DIR\n");
        return 2;
    }
    const std::string name = argv[1];
    const auto& all = sparsepose_fuzz::targets();
    const auto it = std::find_if(all.begin(), all.end(), [&](const sparsepose_fuzz::Target& t) { return name == t.name; });
    if (it == all.end()) {
        std::fprintf(stderr, "sparsepose_fuzz_replay: no target named '%s'; the targets are:", name.c_str());
        for (const auto& t : all) std::fprintf(stderr, " %s", t.name);
        std::fprintf(stderr, "\n");
        return 2;
    }
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_directory(argv[2], ec)) {
        std::fprintf(stderr, "sparsepose_fuzz_replay: corpus %s: not a directory\n", argv[2]);
        return 2;
    }
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(argv[2]))
        if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    if (files.empty()) {
        std::fprintf(stderr, "sparsepose_fuzz_replay: corpus %s is empty\n", argv[2]);
        return 2;
    }
    for (const auto& f : files) {
        std::ifstream in(f, std::ios::binary);
        if (!in) {
            std::fprintf(stderr, "sparsepose_fuzz_replay: %s: cannot open the file\n", f.string().c_str());
            return 2;
        }
        const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        const std::vector<uint8_t> data(bytes.begin(), bytes.end());
        it->run(data.data(), data.size());
    }
    std::printf("%s: %zu inputs replayed\n", name.c_str(), files.size());
    return 0;
}
