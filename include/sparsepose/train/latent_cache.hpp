#pragma once
// The sequence stage's cache of the frozen sparse encoder's latents M*_t (paper Section 3.4: the sparse
// encoder is frozen, so its latents are computed once, before training).
//
//   train sequence i:       [K, N_i, D]  copy k = M*_t of the sparse signals rotated by yaw k 2 pi / K
//                                        (train/augment.hpp), for every frame t (window t-W+1..t, start
//                                        padded by repeating frame 0: SparseMotionEncoder::sequence_latents)
//   validation sequence i:  [1, N_i, D]  yaw 0 (validation is not augmented)
// K = latent_yaw_copies when yaw augmentation is on, else 1. The training yaw is drawn from the same K
// angles, so the cached latent always matches the rotated input.
//
// File: RUN_DIR/latents.safetensors, tensors "train.<i>" / "validation.<i>" (F32), __metadata__
// "format" = "sparsepose-latent-cache", "key" = JSON of what the latents depend on (the sparse model
// file's CRC-32, the dataset fingerprint, K, window, D). A cache whose key differs (another sparse run,
// another dataset) is recomputed and replaced; a damaged one too.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/safetensors.hpp"
#include "../model/sparse_encoder.hpp"
#include "augment.hpp"
#include "stage_data.hpp"

namespace sparsepose::train {

inline constexpr const char* kLatentCacheFile = "latents.safetensors";
inline constexpr const char* kLatentCacheFormat = "sparsepose-latent-cache";

class LatentCache {
public:
    LatentCache() = default;

    // Loads `path` when its key matches; otherwise computes the latents and writes `path`.
    // `note` receives one-line messages (what was done, how long it took).
    static LatentCache load_or_build(const std::string& path, const model::SparseMotionEncoder<float>& encoder,
                                     const StageData& data, int64_t copies, uint32_t sparse_model_crc,
                                     const std::function<void(const std::string&)>& note) {
        if (copies < 1) fail("LatentCache: copies must be >= 1, got ", copies);
        const nlohmann::json key = {{"sparse_model_crc32", sparse_model_crc}, {"dataset_crc32", data.fingerprint()},
                                    {"copies", copies}, {"window", encoder.window()}, {"d_model", encoder.d_model()},
                                    {"yaw", "k * 2 pi / copies"}};
        LatentCache c;
        c.copies_ = copies;
        c.dim_ = encoder.d_model();
        if (std::filesystem::exists(path)) {
            try {
                const io::SafetensorsFile f = io::SafetensorsFile::open(path);
                if (f.metadata_or("format", "") == kLatentCacheFormat && f.metadata_or("key", "") == key.dump()) {
                    for (bool validation : {false, true}) {
                        auto& dst = validation ? c.validation_ : c.train_;
                        const auto& seqs = data.sequences(validation);
                        for (size_t i = 0; i < seqs.size(); ++i) {
                            Tensor<float> t = f.tensor<float>(std::string(validation ? "validation." : "train.") + std::to_string(i));
                            const Shape want{validation ? 1 : copies, seqs[i].frames(), c.dim_};
                            if (t.shape() != want) fail("tensor ", i, " has shape ", t.shape().str(), ", expected ", want.str());
                            dst.push_back(t);
                        }
                    }
                    note("using the cached sparse latents in " + path);
                    return c;
                }
                note("the sparse latents cached in " + path + " are for another sparse run or dataset; recomputing them");
            } catch (const Error& e) {
                note(std::string("the latent cache ") + path + " is unusable (" + e.what() + "); recomputing it");
            }
            c.train_.clear();
            c.validation_.clear();
        }
        const auto t0 = std::chrono::steady_clock::now();
        int64_t frames = 0;
        io::SafetensorsWriter w;
        w.set_metadata("format", kLatentCacheFormat);
        w.set_metadata("key", key.dump());
        for (bool validation : {false, true}) {
            auto& dst = validation ? c.validation_ : c.train_;
            const auto& seqs = data.sequences(validation);
            const int64_t K = validation ? 1 : copies;
            for (size_t i = 0; i < seqs.size(); ++i) {
                const int64_t N = seqs[i].frames();
                Tensor<float> out(Shape{K, N, c.dim_});
                const std::vector<float>& src = seqs[i].array("sparse");
                for (int64_t k = 0; k < K; ++k) {
                    Tensor<float> x(Shape{N, data::kSparseSignalSize});
                    std::copy(src.begin(), src.end(), x.data());
                    augment_sparse(x.data(), N, WindowAugment{yaw_of_copy(k, K), 0.0, 0.0});
                    const Tensor<float> m = encoder.sequence_latents(x, 128);
                    std::copy(m.data(), m.data() + N * c.dim_, out.data() + k * N * c.dim_);
                    frames += N;
                }
                w.add(std::string(validation ? "validation." : "train.") + std::to_string(i), out, io::DType::F32);
                dst.push_back(out);
            }
        }
        w.write(path);
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        char buf[160];
        std::snprintf(buf, sizeof buf, "computed the sparse latents of %lld frames (%lld yaw copies) in %.1f s (%.0f frames/s)",
                      static_cast<long long>(frames), static_cast<long long>(copies), s, s > 0 ? frames / s : 0.0);
        note(buf);
        return c;
    }

    int64_t copies() const { return copies_; }
    int64_t dim() const { return dim_; }

    // M*_t of frame t (clamped to 0: padded frames repeat frame 0) of sequence `seq`, yaw copy `copy`: [D].
    const float* latent(bool validation, int64_t seq, int64_t copy, int64_t t) const {
        const Tensor<float>& s = (validation ? validation_ : train_).at(static_cast<size_t>(seq));
        if (copy < 0 || copy >= s.dim(0)) fail("LatentCache: copy ", copy, " of ", s.dim(0));
        const int64_t N = s.dim(1);
        t = std::min(std::max<int64_t>(t, 0), N - 1);
        return s.data() + (copy * N + t) * dim_;
    }

private:
    int64_t copies_ = 1, dim_ = 0;
    std::vector<Tensor<float>> train_, validation_;
};

}  // namespace sparsepose::train
