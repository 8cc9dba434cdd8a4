// The AMASS / MoSh loader (data/amass.hpp) on top of npz: kinds, fields, shapes, ranges, pack indices.
#include <sparsepose/data/amass.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(amass) {
    const std::string path = sparsepose_fuzz::temp_file("in.npz", data, size);
    return sparsepose_fuzz::fuzz_run([&] {
        const sparsepose::data::AmassFileInfo info = sparsepose::data::inspect_amass(path);
        if (info.kind == sparsepose::data::AmassFileKind::mosh_pack) {
            sparsepose::data::MoshPack pack(path, "pack.npz");
            for (int64_t i = 0; i < pack.size(); ++i) (void)pack.sequence(i);
        } else if (info.kind != sparsepose::data::AmassFileKind::no_poses) {
            (void)sparsepose::data::load_amass(path, "x.npz");
        }
    });
}
