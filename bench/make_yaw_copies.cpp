// make_yaw_copies: a large synthetic prepared dataset from a small one, for the memory measurements of
// docs/distributed.md ("Memory per rank"): the train sequences of SRC written K times, copy k rotated
// about the vertical axis (+Y through the origin) by yaw k 2 pi / K, consistently in every array (the
// training augmentation of train/augment.hpp: sparse positions / velocities / rotations, the root's
// rotation in rot6d, joints, trans about the rest pelvis); the validation and test sequences once,
// unrotated. The result is a normal prepared dataset (data/dataset_writer.hpp; sequence names get the
// suffix "@yawK" for copy K > 0).
//
//   make_yaw_copies SRC OUT (--copies K | --frames F)
//     --frames F: the smallest K whose train frames reach F (4 million for the dataset)
//
// One sequence is in memory at a time (SRC is memory-mapped), so the output may be larger than RAM.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "sparsepose/data/dataset.hpp"
#include "sparsepose/data/dataset_writer.hpp"
#include "sparsepose/data/windows.hpp"
#include "sparsepose/train/augment.hpp"

using namespace sparsepose;

int main(int argc, char** argv) {
    try {
        if (argc != 5 || (std::string(argv[3]) != "--copies" && std::string(argv[3]) != "--frames")) {
            std::cerr << "usage: make_yaw_copies SRC OUT (--copies K | --frames F)\n";
            return 2;
        }
        const std::string src = argv[1], out = argv[2];
        const long long n = std::atoll(argv[4]);
        if (n < 1) fail("make_yaw_copies: ", argv[3], " must be a positive integer, got '", argv[4], "'");
        const data::Dataset ds = data::Dataset::open(src);
        int64_t train_frames = 0;
        for (int64_t i : ds.indices("train")) train_frames += ds.record(i).frames;
        if (train_frames == 0) fail("make_yaw_copies: ", src, " has no train sequences");
        const int64_t K = std::string(argv[3]) == "--copies" ? n : (n + train_frames - 1) / train_frames;
        // The rest pelvis J0 of the dataset's body: trans rotates about it (train/augment.hpp).
        const auto& rest = ds.index().at("rest_joints");
        const double J0[3] = {rest[0][0].get<double>(), rest[0][1].get<double>(), rest[0][2].get<double>()};
        nlohmann::json header = ds.index();
        for (const char* k : {"format", "version", "data_file", "data_bytes", "dtype", "split", "totals", "sequences"})
            header.erase(k);
        header["yaw_copies"] = {{"source", src}, {"copies", K}, {"yaw", "k * 2 pi / copies, train split only"}};
        data::DatasetWriter w(out, header);
        for (int64_t i = 0; i < ds.size(); ++i) {
            const data::SequenceData s = ds.view(i);
            const int64_t N = s.frames(), copies = s.record.split == "train" ? K : 1;
            for (int64_t k = 0; k < copies; ++k) {
                // The whole sequence as one window of length N ending at its last frame (no padding).
                data::Batch b = data::make_batch({s}, {data::Window{0, N - 1}}, 0, 1, N);
                train::augment_window(b, 0, train::WindowAugment{train::yaw_of_copy(k, copies), 0.0, 0.0}, J0);
                data::SequenceRecord r = s.record;
                if (k > 0) r.name += "@yaw" + std::to_string(k);
                w.add(r, {{"sparse", {N, data::kSparseDim}, b.sparse.data()},
                          {"rot6d", {N, 22, 6}, b.rot6d.data()},
                          {"trans", {N, 3}, b.trans.data()},
                          {"joints", {N, 22, 3}, b.joints.data()}});
            }
        }
        const nlohmann::json index = w.finish();
        std::cout << out << ": " << index["totals"]["sequences"] << " sequences, " << index["totals"]["frames"] << " frames ("
                  << K << " yaw copies of " << train_frames << " train frames), " << index["data_bytes"] << " bytes\n";
        return 0;
    } catch (const std::exception& e) {
        std::cerr << "make_yaw_copies: " << e.what() << "\n";
        return 1;
    }
}
