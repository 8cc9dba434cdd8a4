#pragma once
// The benchmarks as one program or as seven (bench/CMakeLists.txt). With SPARSEPOSE_BENCH_ONE_PROGRAM
// (unity builds, the default) every bench_NAME.cpp is compiled into one unit: its code lives in namespace
// bench_NAME, its main registers under NAME, and bench_all.cpp runs the one the program was started as
// (build/bench/bench_NAME is a link to build/bench/sparsepose_bench) or the one its first argument names.
// The benchmarks share most of the library's templates, so one unit costs about half the compile time of
// seven. Without it the macros expand to nothing and each file is its own program.
#include <vector>

namespace sparsepose_bench {

using Main = int (*)(int argc, char** argv);
struct Entry {
    const char* name;
    Main main;
};
inline std::vector<Entry>& entries() {
    static std::vector<Entry> all;
    return all;
}
struct Register {
    Register(const char* name, Main main) { entries().push_back({name, main}); }
};

}  // namespace sparsepose_bench

#if defined(SPARSEPOSE_BENCH_ONE_PROGRAM)
#define SPARSEPOSE_BENCH_BEGIN(name) namespace bench_##name {
#define SPARSEPOSE_BENCH_END(name) \
    }                              \
    static const sparsepose_bench::Register sparsepose_bench_register_##name(#name, bench_##name::main);
#else
#define SPARSEPOSE_BENCH_BEGIN(name)
#define SPARSEPOSE_BENCH_END(name)
#endif
