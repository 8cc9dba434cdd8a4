// The viewer's motion inputs (io/viewer_motion.hpp): a prediction .npz with the index.json beside it
// (docs/predictions_format.md), then the page. Input layout: 4 bytes (little-endian) = length L of
// index.json, L bytes of it, then the .npz bytes. (BVH inputs: fuzz_bvh.)
#include <cstdio>
#include <filesystem>
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/io/viewer_motion.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(viewer_motion) {
    if (size < 4) return 0;
    const size_t n = std::min<size_t>(size - 4, data[0] | (data[1] << 8) | (data[2] << 16) | (size_t(data[3]) << 24));
    static const std::string root = [] {
        const char* t = std::getenv("TMPDIR");
        const std::string d = std::string(t ? t : "/tmp") + "/sparsepose_fuzz_" + std::to_string(::getpid()) + "_viewer";
        std::filesystem::create_directories(d);
        return d;
    }();
    if (n == 0)  // no index.json: the default rate
        std::remove((root + "/index.json").c_str());
    else
        std::ofstream(root + "/index.json", std::ios::binary).write(reinterpret_cast<const char*>(data + 4), static_cast<std::streamsize>(n));
    std::ofstream(root + "/pred.npz", std::ios::binary)
        .write(reinterpret_cast<const char*>(data + 4 + n), static_cast<std::streamsize>(size - 4 - n));
    return sparsepose_fuzz::fuzz_run([&] {
        const auto m = sparsepose::io::load_viewer_motion(root + "/pred.npz", sparsepose::io::ViewerRole::pred);
        (void)sparsepose::io::viewer_html(sparsepose::io::match_viewer_motions(m, m), "fuzz");
    });
}
