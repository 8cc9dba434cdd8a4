// The .npz (zip) reader (io/npz.hpp): end records, zip64, central directory, local headers, CRC.
#include <sparsepose/io/npz.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(npz) {
    const std::string path = sparsepose_fuzz::temp_file("in.npz", data, size);
    return sparsepose_fuzz::fuzz_run([&] {
        sparsepose::io::NpzFile f(path);
        for (const std::string& n : f.names()) (void)f.read(n);
    });
}
