#pragma once
// Shared by the libFuzzer targets (tests/fuzz/README.md). Each target feeds the bytes to one reader of
// outside data; the reader may accept them or throw sparsepose::Error. Anything else is a finding:
// a crash or sanitizer report, a hang, an allocation over -rss_limit_mb, or an exception of another
// type (a library's message such as nlohmann's type_error or std::bad_alloc instead of ours), which
// fuzz_run() turns into an abort so libFuzzer saves the input.
//
// SPARSEPOSE_FUZZ_TARGET(name) { ... } defines a target's body. In a libFuzzer build it is the
// program's LLVMFuzzerTestOneInput. With SPARSEPOSE_FUZZ_REPLAY defined (the sanitizer build of the
// tests, tests/fuzz/fuzz_replay.cpp) every target is compiled into one program, which registers each
// body under its name and replays a corpus through it: the same inputs, the same checks, one unit to
// compile instead of fourteen.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <sparsepose/core/error.hpp>

namespace sparsepose_fuzz {

// A file of this process holding `size` bytes (overwritten by each call with the same name), for the
// readers that take a path.
inline std::string temp_file(const std::string& name, const uint8_t* data, size_t size) {
    const char* dir = std::getenv("TMPDIR");
    const std::string path = std::string(dir ? dir : "/tmp") + "/sparsepose_fuzz_" + std::to_string(::getpid()) + "_" + name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    return path;
}

template <class F>
int fuzz_run(F&& f) {
    try {
        f();
    } catch (const sparsepose::Error&) {
        // a clean refusal
    } catch (const std::exception& e) {
        std::fprintf(stderr, "fuzz: not our error type: %s\n", e.what());
        std::abort();
    }
    return 0;
}

#if defined(SPARSEPOSE_FUZZ_REPLAY)
using TargetFn = int (*)(const uint8_t* data, size_t size);
struct Target {
    const char* name;
    TargetFn run;
};
inline std::vector<Target>& targets() {
    static std::vector<Target> all;
    return all;
}
struct RegisterTarget {
    RegisterTarget(const char* name, TargetFn run) { targets().push_back({name, run}); }
};
#endif

}  // namespace sparsepose_fuzz

#if defined(SPARSEPOSE_FUZZ_REPLAY)
#define SPARSEPOSE_FUZZ_TARGET(name)                                                                   \
    static int sparsepose_fuzz_target_##name(const uint8_t* data, size_t size);                       \
    static const sparsepose_fuzz::RegisterTarget sparsepose_fuzz_register_##name(#name,               \
                                                                                  sparsepose_fuzz_target_##name); \
    static int sparsepose_fuzz_target_##name(const uint8_t* data, size_t size)
#else
#define SPARSEPOSE_FUZZ_TARGET(name) extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
#endif
