// The prepared dataset (data/dataset.hpp): dataset.json + sequences.bin. Input layout: 4 bytes (little-
// endian) = length L of dataset.json, then L bytes of it, then the bytes of sequences.bin.
#include <filesystem>
#include <sparsepose/data/dataset.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(dataset) {
    if (size < 4) return 0;
    const size_t n = std::min<size_t>(size - 4, data[0] | (data[1] << 8) | (data[2] << 16) | (size_t(data[3]) << 24));
    static const std::string root = [] {
        const char* t = std::getenv("TMPDIR");
        const std::string d = std::string(t ? t : "/tmp") + "/sparsepose_fuzz_" + std::to_string(::getpid()) + "_dataset";
        std::filesystem::create_directories(d);
        return d;
    }();
    {
        std::ofstream(root + "/dataset.json", std::ios::binary).write(reinterpret_cast<const char*>(data + 4), static_cast<std::streamsize>(n));
        std::ofstream(root + "/sequences.bin", std::ios::binary)
            .write(reinterpret_cast<const char*>(data + 4 + n), static_cast<std::streamsize>(size - 4 - n));
    }
    return sparsepose_fuzz::fuzz_run([&] {
        const sparsepose::data::Dataset d = sparsepose::data::Dataset::open(root);
        for (int64_t i = 0; i < d.size(); ++i) (void)d.load(i);
        (void)d.fps();
    });
}
