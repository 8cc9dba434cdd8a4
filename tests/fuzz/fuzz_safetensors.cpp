// The weights / safetensors reader (io/safetensors.hpp, io/weights.hpp): header, offsets, every dtype.
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/io/weights.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(safetensors) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto f = sparsepose::io::SafetensorsFile::from_bytes(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
        for (const auto& e : f.entries()) (void)f.tensor<float>(e.name);
        (void)sparsepose::io::weights_info(f);
    });
}
