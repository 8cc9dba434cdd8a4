#pragma once
// Training / evaluation windows over loaded sequences, and batches of them.
//
// A window of length L ending at frame e covers frames e - L + 1 .. e; frames before 0 repeat the
// sequence's first frame (docs/design.md: pad the start of a sequence by repeating its first frame, so
// that a window can end at any real frame). `max_padding` caps how many padded frames a window may
// have (default L - 1: windows end at every frame; 0: only windows of real frames). Window ends run
// from L - 1 - max_padding to T - 1 in steps of `stride`.
//
// Batch tensors (B windows, L frames):
//   sparse [B, L, 54]   rot6d [B, L, 132]   trans [B, L, 3]   joints [B, L, 66]
//   real   [B, L]       1 for a real frame, 0 for a padded (repeated first) frame
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "dataset.hpp"

namespace sparsepose::data {

struct WindowSpec {
    int64_t length = 60;
    int64_t stride = 1;
    int64_t max_padding = -1;  // -1: length - 1
};

struct Window {
    int64_t sequence = 0;  // index into the sequence list given to cut_windows / make_batch
    int64_t end = 0;       // last frame, inclusive
};

inline std::vector<Window> cut_windows(const std::vector<int64_t>& frames, const WindowSpec& spec) {
    if (spec.length < 1) fail("windows: length ", spec.length, " must be at least 1");
    if (spec.stride < 1) fail("windows: stride ", spec.stride, " must be at least 1");
    const int64_t pad = spec.max_padding < 0 ? spec.length - 1 : spec.max_padding;
    if (pad > spec.length - 1)
        fail("windows: max_padding ", pad, " must be below the length ", spec.length);
    std::vector<Window> out;
    for (size_t s = 0; s < frames.size(); ++s)
        for (int64_t e = spec.length - 1 - pad; e < frames[s]; e += spec.stride)
            out.push_back({static_cast<int64_t>(s), e});
    return out;
}

inline std::vector<Window> cut_windows(const std::vector<SequenceData>& seqs, const WindowSpec& spec) {
    std::vector<int64_t> frames;
    for (const auto& s : seqs) frames.push_back(s.frames());
    return cut_windows(frames, spec);
}

struct Batch {
    Tensor<float> sparse, rot6d, trans, joints, real;
    std::vector<Window> windows;
};

// Gathers windows[first .. first + count) into one batch of window length `length`.
inline Batch make_batch(const std::vector<SequenceData>& seqs, const std::vector<Window>& windows, size_t first,
                        size_t count, int64_t length) {
    if (length < 1) fail("make_batch: length ", length, " must be at least 1");
    if (first > windows.size() || count > windows.size() - first)
        fail("make_batch: windows [", first, ", ", first + count, ") outside the ", windows.size(), " windows");
    const auto B = static_cast<int64_t>(count);
    Batch b;
    struct Field {
        const char* name;
        Tensor<float>* t;
        int64_t width;
    };
    b.sparse = Tensor<float>(Shape{B, length, kSparseDim});
    b.rot6d = Tensor<float>(Shape{B, length, 132});
    b.trans = Tensor<float>(Shape{B, length, 3});
    b.joints = Tensor<float>(Shape{B, length, 66});
    b.real = Tensor<float>(Shape{B, length});
    const Field fields[4] = {{"sparse", &b.sparse, kSparseDim}, {"rot6d", &b.rot6d, 132}, {"trans", &b.trans, 3},
                             {"joints", &b.joints, 66}};
    for (int64_t i = 0; i < B; ++i) {
        const Window w = windows[first + static_cast<size_t>(i)];
        if (w.sequence < 0 || w.sequence >= static_cast<int64_t>(seqs.size()))
            fail("make_batch: window sequence ", w.sequence, " is outside the ", seqs.size(), " sequences");
        const SequenceData& s = seqs[static_cast<size_t>(w.sequence)];
        if (w.end < 0 || w.end >= s.frames())
            fail("make_batch: window end ", w.end, " is outside sequence '", s.record.name, "' (", s.frames(), " frames)");
        for (const Field& f : fields) {
            const ArrayView& src = s.array(f.name);
            if (s.width(f.name) != f.width)
                fail("make_batch: array '", f.name, "' of '", s.record.name, "' has ", s.width(f.name),
                     " values per frame, expected ", f.width);
            for (int64_t k = 0; k < length; ++k) {
                const int64_t t = std::max<int64_t>(0, w.end - length + 1 + k);
                std::memcpy(f.t->data() + (i * length + k) * f.width, src.data() + t * f.width,
                            static_cast<size_t>(f.width) * sizeof(float));
            }
        }
        for (int64_t k = 0; k < length; ++k) b.real.data()[i * length + k] = (w.end - length + 1 + k) >= 0 ? 1.0f : 0.0f;
        b.windows.push_back(w);
    }
    return b;
}

}  // namespace sparsepose::data
