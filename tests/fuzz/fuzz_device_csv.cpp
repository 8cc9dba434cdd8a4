// The recorded device CSV reader (runtime/device_recording.hpp parse_device_csv).
#include <sparsepose/runtime/device_recording.hpp>
#include <sstream>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(device_csv) {
    return sparsepose_fuzz::fuzz_run([&] {
        std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
        (void)sparsepose::runtime::parse_device_csv(in, "fuzz.csv");
    });
}
