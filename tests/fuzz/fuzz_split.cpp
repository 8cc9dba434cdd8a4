// The split file (data/split.hpp) read as strict JSON, matched against a fixed list of found names.
#include <sparsepose/data/split.hpp>
#include <sparsepose/io/input_file.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(split) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto j = sparsepose::io::parse_json_strict(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json");
        const sparsepose::data::Split s = sparsepose::data::parse_split(j, "fuzz.json");
        (void)sparsepose::data::assign_split(s, {"a.npz", "b.npz", "pack.npz:x"}, sparsepose::data::Unlisted::train, "fuzz.json");
    });
}
