// The BVH reader (io/bvh_reader.hpp) and the forward kinematics the viewer runs on what it read.
#include <sparsepose/io/bvh_reader.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(bvh) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto m = sparsepose::io::parse_bvh(std::string(reinterpret_cast<const char*>(data), size), "fuzz.bvh");
        (void)sparsepose::io::bvh_forward_kinematics(m, 0.01);
    });
}
