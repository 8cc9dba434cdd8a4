// The tracker model file (runtime/model_bundle.hpp load_model_bundle): metadata, configs, parameters.
#include <sparsepose/runtime/model_bundle.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(tracker_model) {
    const std::string path = sparsepose_fuzz::temp_file("model.safetensors", data, size);
    return sparsepose_fuzz::fuzz_run([&] { (void)sparsepose::runtime::load_model_bundle(path); });
}
