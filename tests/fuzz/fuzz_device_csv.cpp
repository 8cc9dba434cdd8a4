// The recorded device CSV reader (runtime/device_recording.hpp parse_device_csv).
#include <sparsepose/runtime/device_recording.hpp>
#include <sstream>

#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return sparsepose_fuzz::fuzz_run([&] {
        std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
        (void)sparsepose::runtime::parse_device_csv(in, "fuzz.csv");
    });
}
