// The checkpoint manifest (train/checkpoint.hpp checkpoint_from_json) read as strict JSON, as on --resume.
// (The two checkpoint weight files are safetensors: fuzz_safetensors.)
#include <sparsepose/io/input_file.hpp>
#include <sparsepose/train/checkpoint.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(checkpoint) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto j = sparsepose::io::parse_json_strict(std::string(reinterpret_cast<const char*>(data), size), "checkpoint.json");
        (void)sparsepose::train::checkpoint_from_json(j, "checkpoint.json");
    });
}
