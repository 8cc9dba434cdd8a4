#pragma once
// CLIP targets: per-window CLIP text and / or image embeddings for the cosine terms of Eq. 9-10 (prior)
// and Eq. 12-13 (sparse encoder). CLIP itself is not part of the project; the embeddings come from a
// file (docs/clip_embeddings.md is the spec):
//
//   a safetensors file (io/safetensors.hpp) with
//     tensors       "text" [N, D] and / or "image" [N, D]   (F32 or F64; D = the prior's d_model)
//     __metadata__  "format" = "sparsepose-clip", "format_version" = "1",
//                   "windows" = JSON list of N objects {"sequence": NAME, "end": FRAME} (row i <-> window i;
//                   NAME as in the split / prepared dataset, FRAME the window's last frame at the dataset
//                   rate, 0-based), "source" = what made the vectors (free text, required)
//   Every row must be finite and non-zero (a cosine needs a direction); the norm does not matter.
//   A (sequence, end) pair appears at most once.
//
// ClipTargets::batch(windows) gathers the rows of a batch: ClipBatch<T> with targets [B, D] and a weight
// [B] that is 1 where the window has a row and 0 where it has none (the CLIP terms count weighted rows).
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "../io/safetensors.hpp"
#include "../io/safetensors_writer.hpp"

namespace sparsepose::model {

inline constexpr const char* kClipFormat = "sparsepose-clip";
inline constexpr int kClipFormatVersion = 1;

struct ClipWindow {
    std::string sequence;
    int64_t end = 0;
    bool operator<(const ClipWindow& o) const { return sequence != o.sequence ? sequence < o.sequence : end < o.end; }
};

// The CLIP targets of one batch (undefined tensors when the file has no such kind).
template <class T>
struct ClipBatch {
    Tensor<T> text;          // [B, D]
    Tensor<T> text_weight;   // [B], 1 = the window has a text target
    Tensor<T> image;         // [B, D]
    Tensor<T> image_weight;  // [B]
    bool has_text() const { return text.defined(); }
    bool has_image() const { return image.defined(); }
};

class ClipTargets {
public:
    ClipTargets() = default;

    static ClipTargets read(const std::string& path) { return from_file(io::SafetensorsFile::open(path)); }

    static ClipTargets from_file(const io::SafetensorsFile& f) {
        ClipTargets c;
        c.label_ = f.label();
        const std::string where = "CLIP targets '" + f.label() + "'";
        const std::string format = f.metadata_or("format", "");
        if (format != kClipFormat)
            fail(where, ": __metadata__ 'format' must be '", kClipFormat, "', found '", format, "'");
        const std::string version = f.metadata_or("format_version", "");
        if (version != std::to_string(kClipFormatVersion))
            fail(where, ": __metadata__ 'format_version' must be '", kClipFormatVersion, "', found '", version, "'");
        c.source_ = f.metadata_or("source", "");
        if (c.source_.empty()) fail(where, ": __metadata__ 'source' (what made the vectors) is missing or empty");
        for (const auto& e : f.entries())
            if (e.name != "text" && e.name != "image")
                fail(where, ": unexpected tensor '", e.name, "' (expected 'text' and / or 'image')");
        if (!f.contains("text") && !f.contains("image")) fail(where, ": has neither a 'text' nor an 'image' tensor");
        if (f.contains("text")) c.text_ = f.tensor<float>("text");
        if (f.contains("image")) c.image_ = f.tensor<float>("image");
        for (const char* kind : {"text", "image"}) {
            const Tensor<float>& t = std::string(kind) == "text" ? c.text_ : c.image_;
            if (!t.defined()) continue;
            if (t.rank() != 2 || t.dim(0) < 1 || t.dim(1) < 1)
                fail(where, ": tensor '", kind, "' must be [N, D] with N, D >= 1, got ", t.shape().str());
            if (c.dim_ == 0) {
                c.rows_ = t.dim(0);
                c.dim_ = t.dim(1);
            } else if (t.dim(0) != c.rows_ || t.dim(1) != c.dim_) {
                fail(where, ": tensors 'text' ", c.text_.shape().str(), " and 'image' ", c.image_.shape().str(),
                     " must have the same shape");
            }
            for (int64_t r = 0; r < t.dim(0); ++r) {
                double s = 0;
                for (int64_t k = 0; k < t.dim(1); ++k) {
                    const double v = t[r * t.dim(1) + k];
                    if (!std::isfinite(v)) fail(where, ": tensor '", kind, "' row ", r, " element ", k, " is not finite");
                    s += v * v;
                }
                if (!(s > 0)) fail(where, ": tensor '", kind, "' row ", r, " is all zeros (a cosine needs a direction)");
            }
        }
        if (!f.has_metadata("windows")) fail(where, ": __metadata__ 'windows' is missing");
        nlohmann::json w;
        try {
            w = nlohmann::json::parse(f.metadata("windows"));
        } catch (const nlohmann::json::exception& e) {
            fail(where, ": __metadata__ 'windows' is not valid JSON: ", e.what());
        }
        if (!w.is_array()) fail(where, ": __metadata__ 'windows' must be a JSON list");
        if (static_cast<int64_t>(w.size()) != c.rows_)
            fail(where, ": __metadata__ 'windows' lists ", w.size(), " windows but the tensors have ", c.rows_, " rows");
        for (size_t i = 0; i < w.size(); ++i) {
            const nlohmann::json& e = w[i];
            if (!e.is_object() || e.size() != 2 || !e.contains("sequence") || !e.contains("end") ||
                !e["sequence"].is_string() || !e["end"].is_number_integer())
                fail(where, ": windows[", i, "] must be {\"sequence\": NAME, \"end\": FRAME}, got ", e.dump());
            ClipWindow cw{e["sequence"].get<std::string>(), e["end"].get<int64_t>()};
            if (cw.sequence.empty() || cw.end < 0)
                fail(where, ": windows[", i, "] needs a non-empty sequence and end >= 0, got ", e.dump());
            auto [it, fresh] = c.index_.emplace(cw, static_cast<int64_t>(i));
            if (!fresh)
                fail(where, ": windows[", i, "] (", cw.sequence, ", end ", cw.end, ") repeats windows[", it->second, "]");
            c.windows_.push_back(std::move(cw));
        }
        return c;
    }

    const std::string& label() const { return label_; }
    const std::string& source() const { return source_; }
    int64_t rows() const { return rows_; }
    int64_t dim() const { return dim_; }
    bool has_text() const { return text_.defined(); }
    bool has_image() const { return image_.defined(); }
    const Tensor<float>& text() const { return text_; }    // [N, D] (undefined without text)
    const Tensor<float>& image() const { return image_; }  // [N, D] (undefined without images)
    const std::vector<ClipWindow>& windows() const { return windows_; }

    // Row of a window, or -1.
    int64_t find(const std::string& sequence, int64_t end) const {
        auto it = index_.find(ClipWindow{sequence, end});
        return it == index_.end() ? -1 : it->second;
    }

    // Throws unless the embeddings live in a latent space of width d_model.
    void check_dim(int64_t d_model) const {
        if (dim_ != d_model)
            fail("CLIP targets '", label_, "': the embeddings are ", dim_, "-d but the motion prior's latent is ", d_model,
                 "-d (model.prior.d_model)");
    }

    // Throws unless the file belongs to this data: every window must name a sequence of `frames`
    // (name -> frame count) and end inside it, and at least one must be one of `trainable` (the windows the
    // stage trains on); otherwise the CLIP loss terms would silently stay 0. `data` names the dataset.
    void check_matches(const std::map<std::string, int64_t>& frames, const std::vector<ClipWindow>& trainable,
                       const std::string& data) const {
        for (size_t i = 0; i < windows_.size(); ++i) {
            const ClipWindow& w = windows_[i];
            auto it = frames.find(w.sequence);
            if (it == frames.end())
                fail("CLIP targets '", label_, "': windows[", i, "] names sequence '", w.sequence, "', which is not in the dataset ",
                     data, " (CLIP targets made for another dataset?)");
            if (w.end >= it->second)
                fail("CLIP targets '", label_, "': windows[", i, "] ends at frame ", w.end, " but sequence '", w.sequence,
                     "' has ", it->second, " frames in the dataset ", data);
        }
        for (const ClipWindow& w : trainable)
            if (find(w.sequence, w.end) >= 0) return;
        fail("CLIP targets '", label_, "': none of its ", windows_.size(), " windows is a training window of the dataset ", data,
             " (window ends must fall on the config's window_stride grid), so the CLIP losses would be 0");
    }

    // The targets of a batch of windows (missing windows: weight 0, zero row).
    template <class T>
    ClipBatch<T> batch(const std::vector<ClipWindow>& windows) const {
        const int64_t B = static_cast<int64_t>(windows.size());
        ClipBatch<T> out;
        auto gather = [&](const Tensor<float>& src, Tensor<T>& dst, Tensor<T>& weight) {
            if (!src.defined()) return;
            dst = Tensor<T>(Shape{B, dim_});
            weight = Tensor<T>(Shape{B});
            for (int64_t b = 0; b < B; ++b) {
                const int64_t r = find(windows[static_cast<size_t>(b)].sequence, windows[static_cast<size_t>(b)].end);
                if (r < 0) continue;
                weight[b] = T(1);
                for (int64_t k = 0; k < dim_; ++k) dst[b * dim_ + k] = static_cast<T>(src[r * dim_ + k]);
            }
        };
        gather(text_, out.text, out.text_weight);
        gather(image_, out.image, out.image_weight);
        return out;
    }

private:
    std::string label_, source_;
    int64_t rows_ = 0, dim_ = 0;
    Tensor<float> text_, image_;
    std::vector<ClipWindow> windows_;
    std::map<ClipWindow, int64_t> index_;
};

// Writes a CLIP targets file (text and / or image may be undefined, not both).
inline void write_clip_targets(const std::string& path, const std::vector<ClipWindow>& windows,
                               const Tensor<float>& text, const Tensor<float>& image, const std::string& source,
                               const std::map<std::string, std::string>& extra = {}) {
    if (!text.defined() && !image.defined()) fail("write_clip_targets '", path, "': needs text and / or image embeddings");
    nlohmann::json w = nlohmann::json::array();
    for (const auto& cw : windows) w.push_back({{"sequence", cw.sequence}, {"end", cw.end}});
    io::SafetensorsWriter out;
    for (const auto& [k, v] : extra) out.set_metadata(k, v);
    out.set_metadata("format", kClipFormat);
    out.set_metadata("format_version", std::to_string(kClipFormatVersion));
    out.set_metadata("source", source);
    out.set_metadata("windows", w.dump());
    if (text.defined()) out.add("text", text);
    if (image.defined()) out.add("image", image);
    // Validate by reading back what would be written (the same checks as the reader).
    ClipTargets::from_file(io::SafetensorsFile::from_bytes(out.to_bytes(), path));
    out.write(path);
}

}  // namespace sparsepose::model
