// The training log RUN_DIR/log.jsonl (train/logger.hpp read_log), read on resume and by the plots.
#include <sparsepose/train/logger.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(log) {
    const std::string path = sparsepose_fuzz::temp_file("log.jsonl", data, size);
    return sparsepose_fuzz::fuzz_run([&] {
        for (const auto& r : sparsepose::train::read_log(path)) (void)r.dump();
    });
}
