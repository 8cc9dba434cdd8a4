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
//
// Memory: the cache is written one sequence (one yaw copy) at a time (io::SafetensorsStreamWriter: the
// header first, its offsets known from the shapes) and then memory-mapped (io::SafetensorsFile::map), so
// latent() points into the page cache and a cache larger than RAM (the paper config's is tens of GB) works.
// On a big-endian host the tensors are copied into memory instead.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../io/safetensors.hpp"
#include "../io/safetensors_writer.hpp"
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
        const std::map<std::string, std::string> metadata = {{"format", kLatentCacheFormat}, {"key", key.dump()}};
        if (std::filesystem::exists(path)) {
            try {
                const io::SafetensorsFile f = io::SafetensorsFile::map(path);
                if (f.metadata_or("format", "") == kLatentCacheFormat && f.metadata_or("key", "") == key.dump()) {
                    LatentCache c = from_file(f, data, copies, encoder.d_model());
                    note("using the cached sparse latents in " + path);
                    return c;
                }
                note("the sparse latents cached in " + path + " are for another sparse run or dataset; recomputing them");
            } catch (const Error& e) {
                note(std::string("the latent cache ") + path + " is unusable (" + e.what() + "); recomputing it");
            }
        }
        const auto t0 = std::chrono::steady_clock::now();
        const int64_t D = encoder.d_model();
        std::vector<io::SafetensorsStreamWriter::Spec> specs;
        for (bool validation : {false, true}) {
            const auto& seqs = data.sequences(validation);
            for (size_t i = 0; i < seqs.size(); ++i)
                specs.push_back({tensor_name(validation, i), {validation ? 1 : copies, seqs[i].frames(), D}});
        }
        int64_t frames = 0;
        {
            io::SafetensorsStreamWriter w(path, specs, metadata);
            for (bool validation : {false, true}) {
                const auto& seqs = data.sequences(validation);
                const int64_t K = validation ? 1 : copies;
                for (size_t i = 0; i < seqs.size(); ++i) {
                    const int64_t N = seqs[i].frames();
                    const data::ArrayView& src = seqs[i].array("sparse");
                    for (int64_t k = 0; k < K; ++k) {
                        Tensor<float> x(Shape{N, data::kSparseSignalSize});
                        std::copy(src.begin(), src.end(), x.data());
                        augment_sparse(x.data(), N, WindowAugment{yaw_of_copy(k, K), 0.0, 0.0});
                        const Tensor<float> m = encoder.sequence_latents(x, 128);
                        w.append(m.data(), N * D);  // copy k of tensor i: [N, D]
                        frames += N;
                    }
                }
            }
            w.finish();
        }
        LatentCache c = from_file(io::SafetensorsFile::map(path), data, copies, D);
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
        const Entry& s = (validation ? validation_ : train_).at(static_cast<size_t>(seq));
        if (copy < 0 || copy >= s.copies) fail("LatentCache: copy ", copy, " of ", s.copies);
        t = std::min(std::max<int64_t>(t, 0), s.frames - 1);
        return s.data + (copy * s.frames + t) * dim_;
    }

    // The file the latents are read from (mapped), for tests.
    const io::SafetensorsFile& file() const { return file_; }

private:
    struct Entry {
        const float* data;  // [copies, frames, D], in the mapped file or in `owned_`
        int64_t copies, frames;
    };

    static std::string tensor_name(bool validation, size_t i) {
        return std::string(validation ? "validation." : "train.") + std::to_string(i);
    }

    // The latents of every sequence of `data` in the (mapped) file, their shapes checked.
    static LatentCache from_file(const io::SafetensorsFile& f, const StageData& data, int64_t copies, int64_t dim) {
        LatentCache c;
        c.copies_ = copies;
        c.dim_ = dim;
        c.file_ = f;
        for (bool validation : {false, true}) {
            auto& dst = validation ? c.validation_ : c.train_;
            const auto& seqs = data.sequences(validation);
            for (size_t i = 0; i < seqs.size(); ++i) {
                const std::string name = tensor_name(validation, i);
                const io::TensorEntry& e = f.entry(name);
                const Shape want{validation ? 1 : copies, seqs[i].frames(), dim};
                if (e.shape != want.to_vector())
                    fail("tensor ", i, " has shape ", e.shape_str(), ", expected ", want.str());
                if (e.dtype != io::DType::F32) fail("tensor '", name, "' is ", io::dtype_name(e.dtype), ", expected F32");
                const float* p = f.f32_view(name);
                if (p == nullptr) {  // big-endian host: a converted copy
                    c.owned_.push_back(std::make_shared<const Tensor<float>>(f.tensor<float>(name)));
                    p = c.owned_.back()->data();
                }
                dst.push_back({p, want[0], want[1]});
            }
        }
        if (f.entries().size() != c.train_.size() + c.validation_.size())
            fail("the cache holds ", f.entries().size(), " tensors for ", c.train_.size() + c.validation_.size(), " sequences");
        return c;
    }

    int64_t copies_ = 1, dim_ = 0;
    io::SafetensorsFile file_;
    std::vector<Entry> train_, validation_;
    std::vector<std::shared_ptr<const Tensor<float>>> owned_;
};

}  // namespace sparsepose::train
