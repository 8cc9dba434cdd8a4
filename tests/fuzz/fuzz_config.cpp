// The run config (model/config.hpp, train/train_config.hpp) read as strict JSON, as read_config does.
#include <sparsepose/io/input_file.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/train/train_config.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(config) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto j = sparsepose::io::parse_json_strict(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json");
        const sparsepose::model::Config c = sparsepose::model::parse_config(j, "fuzz.json");
        (void)sparsepose::train::parse_train_config(c);
        (void)sparsepose::model::to_json(c).dump();
    });
}
