// The CLIP embeddings file (model/clip_targets.hpp): safetensors with 'windows' metadata.
#include <sparsepose/model/clip_targets.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(clip) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto f = sparsepose::io::SafetensorsFile::from_bytes(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
        const sparsepose::model::ClipTargets c = sparsepose::model::ClipTargets::from_file(f);
        (void)c.batch<float>(c.windows());
    });
}
