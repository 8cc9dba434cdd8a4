// The benchmarks' one program (bench_registry.hpp): `bench_NAME [options]` (a link to this program) or
// `sparsepose_bench NAME [options]`.
#include <cstdio>
#include <cstring>
#include <string>

#include "bench_registry.hpp"

int main(int argc, char** argv) {
    const auto& all = sparsepose_bench::entries();
    auto find = [&](const std::string& name) -> const sparsepose_bench::Entry* {
        for (const auto& e : all)
            if (name == e.name) return &e;
        return nullptr;
    };
    std::string program = argv[0];
    const size_t slash = program.find_last_of('/');
    if (slash != std::string::npos) program = program.substr(slash + 1);
    if (program.rfind("bench_", 0) == 0)
        if (const auto* e = find(program.substr(6))) return e->main(argc, argv);
    if (argc >= 2)
        if (const auto* e = find(argv[1])) return e->main(argc - 1, argv + 1);
    std::fprintf(stderr, "usage: sparsepose_bench NAME [options]   (or build/bench/bench_NAME [options])\nNAME:");
    for (const auto& e : all) std::fprintf(stderr, " %s", e.name);
    std::fprintf(stderr, "\n");
    return 2;
}
