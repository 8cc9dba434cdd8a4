// The .npy reader (io/npy.hpp): header dictionary, dtype, shape, data size, conversions.
#include <sparsepose/io/npy.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(npy) {
    return sparsepose_fuzz::fuzz_run([&] {
        const sparsepose::io::NpyArray a = sparsepose::io::parse_npy(data, size, "fuzz.npy");
        if (a.is_numeric()) (void)a.to_double();
        if (a.kind() == 'i' || a.kind() == 'u' || a.kind() == 'b') (void)a.to_int64();
        if (a.is_string()) (void)a.to_strings();
    });
}
