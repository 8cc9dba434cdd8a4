#pragma once
// Loading AMASS-format motion files into Motion (data/motion.hpp), 22 body joints, in AMASS's Z-up
// frame exactly as stored (to_y_up in data/y_up.hpp and resample in data/resample.hpp come after).
//
// Supported files (.npz, stored zips; keys as in data/README.md):
//   SMPL+H G  `*_poses.npz`: poses [N, 156] (52 joints x 3), trans [N, 3], betas [16], gender (0-d <U
//             or |S), mocap_framerate (0-d, e.g. 120.00004577636719). Hand joints are dropped.
//   SMPL      the same keys with poses [N, 72] (24 joints; the two hand joints 22, 23 are dropped).
//   MoSh pack many SMPL sequences in one archive: poses [total, 72], trans [total, 3], seq_start [S],
//             seq_len [S], seq_fps [S], seq_betas [S, B], seq_gender [S], seq_name [S]; sequence i is
//             rows seq_start[i] .. seq_start[i] + seq_len[i]. Its split name is "PACK_PATH:seq_name".
// Rejected with a message naming the file and field: SMPL-X files (poses [N, 165], or
// surface_model_type 'smplx', or a 'mocap_frame_rate' key), other pose widths, missing or
// mis-shaped fields, non-finite values, an unknown gender, a bad pack index, and values beyond the
// documented limits (docs/input_limits.md): a frame rate outside [kAmassMinFps, kAmassMaxFps] (resampling
// 1e-9 fps to 30 would allocate without end), more than kMaxSequenceFrames frames in a sequence, a pose
// value beyond +-kAmassMaxAbsPose radians, a translation beyond +-kAmassMaxAbsTrans meters. Archives without a
// `poses` array (AMASS's per-subject shape.npz) are reported as AmassFileKind::no_poses so a
// directory walk can skip them.
//
//   AmassFileInfo info = inspect_amass(path);     // kind + sequence names; reads only small entries
//   Motion m = load_amass(path, "amass_smplh/x.npz");
//   MoshPack pack(path, "mosh_smpl/pack.npz");     // loads the whole pack once
//   Motion s = pack.sequence(pack.find("female_1912_DropJump_qpose"));
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../io/input_file.hpp"
#include "../io/npz.hpp"
#include "motion.hpp"

namespace sparsepose::data {

enum class AmassFileKind { smplh, smpl, mosh_pack, no_poses };

inline const char* amass_file_kind_name(AmassFileKind k) {
    switch (k) {
        case AmassFileKind::smplh: return "smplh";
        case AmassFileKind::smpl: return "smpl";
        case AmassFileKind::mosh_pack: return "mosh_pack";
        case AmassFileKind::no_poses: return "no_poses";
    }
    return "?";
}

struct AmassFileInfo {
    AmassFileKind kind = AmassFileKind::no_poses;
    std::vector<std::string> sequences;  // MoSh pack: the seq_name list; single files: {""}; no_poses: {}
};

inline constexpr double kAmassMinFps = 1.0;
inline constexpr double kAmassMaxFps = 1000.0;
inline constexpr int64_t kMaxSequenceFrames = 1000000;  // frames of one sequence, as stored or after resampling
inline constexpr double kAmassMaxAbsPose = 1000.0;      // radians per axis-angle component (real data: < 10)
inline constexpr double kAmassMaxAbsTrans = 10000.0;    // meters

namespace detail {

// The range checks of the header comment; `where` names the file (and sequence).
inline void check_amass_rate(const std::string& where, const char* field, double fps) {
    if (!(fps >= kAmassMinFps && fps <= kAmassMaxFps))
        fail("amass ", where, ": field '", field, "' is ", fps, "; expected a frame rate in [", kAmassMinFps, ", ",
             kAmassMaxFps, "] fps");
}
inline void check_amass_frames(const std::string& where, int64_t n) {
    if (n > kMaxSequenceFrames)
        fail("amass ", where, ": ", n, " frames, more than the limit of ", kMaxSequenceFrames, " frames per sequence");
}
// poses [n, width] (first n rows from `first`), trans [n, 3]: finite and within the limits.
inline void check_amass_values(const std::string& where, const std::vector<double>& poses, int64_t first, int64_t n,
                               int64_t width, const std::vector<double>& trans) {
    for (int64_t t = 0; t < n; ++t)
        for (int64_t k = 0; k < width; ++k) {
            const double v = poses[static_cast<size_t>((first + t) * width + k)];
            if (!std::isfinite(v)) fail("amass ", where, ": field 'poses' frame ", t, " column ", k, " is not finite (", v, ")");
            if (!(std::fabs(v) <= kAmassMaxAbsPose))
                fail("amass ", where, ": field 'poses' frame ", t, " column ", k, " is ", v, " (expected an angle within +-",
                     kAmassMaxAbsPose, " radians)");
        }
    for (int64_t t = 0; t < n; ++t)
        for (int64_t k = 0; k < 3; ++k) {
            const double v = trans[static_cast<size_t>((first + t) * 3 + k)];
            if (!std::isfinite(v)) fail("amass ", where, ": field 'trans' frame ", t, " axis ", k, " is not finite (", v, ")");
            if (!(std::fabs(v) <= kAmassMaxAbsTrans))
                fail("amass ", where, ": field 'trans' frame ", t, " axis ", k, " is ", v, " (expected a position within +-",
                     kAmassMaxAbsTrans, " m)");
        }
}

inline std::string shape_of(const io::NpyArray& a) { return a.shape_str(); }

// The single string of a 0-d (or one-element) string array.
inline std::string scalar_string(const io::NpzFile& f, const std::string& key) {
    const io::NpyArray a = f.read(key);
    if (!a.is_string() || a.numel() != 1)
        fail("amass ", f.path(), ": field '", key, "' should be one string, got dtype '", a.dtype, "' shape ",
             a.shape_str());
    return a.to_strings()[0];
}
inline double scalar_number(const io::NpzFile& f, const std::string& key) {
    const io::NpyArray a = f.read(key);
    if (!a.is_numeric() || a.numel() != 1)
        fail("amass ", f.path(), ": field '", key, "' should be one number, got dtype '", a.dtype, "' shape ",
             a.shape_str());
    return a.to_double()[0];
}
inline void require(const io::NpzFile& f, const std::string& key) {
    if (!f.contains(key)) {
        std::string have;
        for (const auto& n : f.names()) have += (have.empty() ? "" : ", ") + n;
        fail("amass ", f.path(), ": missing field '", key, "' (the file has: ", have, ")");
    }
}
inline void check_numeric(const io::NpzFile& f, const std::string& key, const io::NpyArray& a) {
    if (!a.is_numeric()) fail("amass ", f.path(), ": field '", key, "' has non-numeric dtype '", a.dtype, "'");
}

// SMPL-X detection by what AMASS's SMPL-X G files carry.
inline void reject_smplx(const io::NpzFile& f) {
    const char* hint = "; only SMPL+H (poses 156 wide) and SMPL (72) files are supported: use AMASS's 'SMPL+H G' "
                       "release";
    if (f.contains("surface_model_type")) {
        const io::NpyArray a = f.read("surface_model_type");
        if (a.is_string() && a.numel() == 1) {
            std::string s = a.to_strings()[0];
            if (s.find("smplx") != std::string::npos || s.find("SMPLX") != std::string::npos ||
                s.find("smpl-x") != std::string::npos)
                fail("amass ", f.path(), ": an SMPL-X file (surface_model_type '", s, "')", hint);
        }
    }
    if (f.contains("poses")) {
        const io::NpyArray p = f.read_header("poses");
        if (p.shape.size() == 2 && p.shape[1] == 165)
            fail("amass ", f.path(), ": an SMPL-X file (poses ", p.shape_str(), " = 55 joints x 3)", hint);
    }
    if (f.contains("mocap_frame_rate") && !f.contains("mocap_framerate"))
        fail("amass ", f.path(), ": an SMPL-X file (it has 'mocap_frame_rate', SMPL-X G's key)", hint);
}

// Copies the first 22 joints (66 columns) of each row of a [N, width] pose array.
inline std::vector<double> body_poses(const std::vector<double>& all, int64_t first, int64_t n, int64_t width) {
    std::vector<double> out(static_cast<size_t>(n) * kPoseWidth);
    for (int64_t t = 0; t < n; ++t)
        std::copy_n(all.begin() + (first + t) * width, kPoseWidth, out.begin() + t * kPoseWidth);
    return out;
}

inline body::BodyModel parse_gender(const std::string& where, const std::string& text) {
    try {
        return body::parse_body_model(text);
    } catch (const Error&) {
        fail("amass ", where, ": unknown gender '", io::printable(text), "' (expected male, female or neutral)");
    }
}

}  // namespace detail

// Kind and sequence names of an AMASS-format archive, reading only its directory, array headers and
// (for a pack) the seq_name array. SMPL-X files and unsupported pose widths throw.
inline AmassFileInfo inspect_amass(const std::string& path) {
    io::NpzFile f(path);
    AmassFileInfo info;
    detail::reject_smplx(f);
    if (f.contains("seq_start") && f.contains("seq_len")) {
        info.kind = AmassFileKind::mosh_pack;
        detail::require(f, "seq_name");
        const io::NpyArray names = f.read("seq_name");
        if (!names.is_string() || names.shape.size() != 1)
            fail("amass ", path, ": pack field 'seq_name' should be a 1-d string array, got dtype '", names.dtype,
                 "' shape ", names.shape_str());
        info.sequences = names.to_strings();
        for (const std::string& n : info.sequences)
            if (!io::is_valid_utf8(n))
                fail("amass ", path, ": pack field 'seq_name' holds '", io::printable(n), "', which is not valid UTF-8");
        return info;
    }
    if (!f.contains("poses")) {
        info.kind = AmassFileKind::no_poses;
        return info;
    }
    const io::NpyArray p = f.read_header("poses");
    if (p.shape.size() != 2 || (p.shape[1] != 156 && p.shape[1] != 72))
        fail("amass ", path, ": field 'poses' has shape ", p.shape_str(),
             "; expected [N, 156] (SMPL+H) or [N, 72] (SMPL)");
    info.kind = p.shape[1] == 156 ? AmassFileKind::smplh : AmassFileKind::smpl;
    info.sequences = {""};
    return info;
}

// Loads a single-sequence SMPL+H or SMPL file. `name` becomes Motion::name (default: the path).
inline Motion load_amass(const std::string& path, const std::string& name = "") {
    io::NpzFile f(path);
    detail::reject_smplx(f);
    if (f.contains("seq_start"))
        fail("amass ", path, ": a MoSh pack of several sequences; open it with MoshPack (name 'PATH:seq_name')");
    for (const char* key : {"poses", "trans", "betas", "gender", "mocap_framerate"}) detail::require(f, key);
    Motion m;
    m.name = name.empty() ? path : name;
    const io::NpyArray poses = f.read("poses");
    detail::check_numeric(f, "poses", poses);
    if (poses.shape.size() != 2 || (poses.shape[1] != 156 && poses.shape[1] != 72))
        fail("amass ", path, ": field 'poses' has shape ", poses.shape_str(),
             "; expected [N, 156] (SMPL+H) or [N, 72] (SMPL)");
    const int64_t n = poses.shape[0], width = poses.shape[1];
    if (n < 1) fail("amass ", path, ": field 'poses' has no frames (shape ", poses.shape_str(), ")");
    m.model = width == 156 ? "smplh" : "smpl";
    const io::NpyArray trans = f.read("trans");
    detail::check_numeric(f, "trans", trans);
    if (trans.shape != std::vector<int64_t>{n, 3})
        fail("amass ", path, ": field 'trans' has shape ", trans.shape_str(), "; expected [", n, ", 3] to match poses ",
             poses.shape_str());
    const io::NpyArray betas = f.read("betas");
    detail::check_numeric(f, "betas", betas);
    if (betas.shape.size() != 1 || betas.shape[0] < 1)
        fail("amass ", path, ": field 'betas' has shape ", betas.shape_str(), "; expected [num_betas]");
    m.betas = betas.to_double();
    m.gender = detail::parse_gender(path, detail::scalar_string(f, "gender"));
    m.source_fps = detail::scalar_number(f, "mocap_framerate");
    detail::check_amass_rate(path, "mocap_framerate", m.source_fps);
    detail::check_amass_frames(path, n);
    m.fps = normalize_fps(m.source_fps);
    const std::vector<double> all_poses = poses.to_double();
    m.trans = trans.to_double();
    detail::check_amass_values(path, all_poses, 0, n, width, m.trans);
    m.poses = detail::body_poses(all_poses, 0, n, width);
    m.source_frames = n;
    for (double b : m.betas)
        if (!std::isfinite(b)) fail("amass ", path, ": field 'betas' has a non-finite value");
    try {
        m.check();
    } catch (const Error& e) {
        fail("amass ", path, ": ", e.what());
    }
    return m;
}

// A MoSh pack (see the header comment), loaded once; sequences are cut out on request.
class MoshPack {
public:
    // `name_prefix` is the pack's split name (its path relative to the data root); sequence names are
    // name_prefix + ":" + seq_name.
    explicit MoshPack(const std::string& path, std::string name_prefix = "")
        : path_(path), prefix_(name_prefix.empty() ? path : std::move(name_prefix)) {
        io::NpzFile f(path);
        detail::reject_smplx(f);
        for (const char* key : {"poses", "trans", "seq_start", "seq_len", "seq_fps", "seq_betas", "seq_gender", "seq_name"})
            detail::require(f, key);
        const io::NpyArray poses = f.read("poses");
        detail::check_numeric(f, "poses", poses);
        if (poses.shape.size() != 2 || (poses.shape[1] != 72 && poses.shape[1] != 156))
            fail("amass ", path, ": pack field 'poses' has shape ", poses.shape_str(), "; expected [N, 72] or [N, 156]");
        total_ = poses.shape[0];
        width_ = poses.shape[1];
        const io::NpyArray trans = f.read("trans");
        detail::check_numeric(f, "trans", trans);
        if (trans.shape != std::vector<int64_t>{total_, 3})
            fail("amass ", path, ": pack field 'trans' has shape ", trans.shape_str(), "; expected [", total_, ", 3]");
        poses_ = poses.to_double();
        trans_ = trans.to_double();
        const io::NpyArray start = f.read("seq_start"), len = f.read("seq_len"), fps = f.read("seq_fps");
        const io::NpyArray betas = f.read("seq_betas"), gender = f.read("seq_gender"), names = f.read("seq_name");
        if (start.kind() != 'i' || len.kind() != 'i' || start.shape.size() != 1 || len.shape != start.shape)
            fail("amass ", path, ": pack fields 'seq_start' ", start.shape_str(), " and 'seq_len' ", len.shape_str(),
                 " should be 1-d integer arrays of one length");
        const int64_t S = start.shape[0];
        auto expect_len = [&](const io::NpyArray& a, const char* key) {
            if (a.shape.empty() || a.shape[0] != S)
                fail("amass ", path, ": pack field '", key, "' has shape ", a.shape_str(), "; expected ", S,
                     " rows (one per sequence)");
        };
        expect_len(fps, "seq_fps");
        expect_len(betas, "seq_betas");
        expect_len(gender, "seq_gender");
        expect_len(names, "seq_name");
        detail::check_numeric(f, "seq_fps", fps);
        detail::check_numeric(f, "seq_betas", betas);
        if (betas.shape.size() != 2) fail("amass ", path, ": pack field 'seq_betas' should be [S, num_betas]");
        if (!gender.is_string() || !names.is_string())
            fail("amass ", path, ": pack fields 'seq_gender' and 'seq_name' should be string arrays");
        start_ = start.to_int64();
        len_ = len.to_int64();
        fps_ = fps.to_double();
        const std::vector<double> b = betas.to_double();
        const auto nb = static_cast<size_t>(betas.shape[1]);
        const std::vector<std::string> g = gender.to_strings();
        names_ = names.to_strings();
        for (int64_t i = 0; i < S; ++i) {
            const auto u = static_cast<size_t>(i);
            const std::string where = path + " sequence " + std::to_string(i) + " ('" + io::printable(names_[u]) + "')";
            if (names_[u].empty()) fail("amass ", path, ": pack sequence ", i, " has an empty name");
            if (!io::is_valid_utf8(names_[u]))
                fail("amass ", path, ": pack sequence ", i, " name '", io::printable(names_[u]), "' is not valid UTF-8");
            if (start_[u] < 0 || len_[u] < 1 || start_[u] > total_ || len_[u] > total_ - start_[u])
                fail("amass ", where, ": rows [", start_[u], ", ", start_[u] + len_[u], ") lie outside the ", total_,
                     " pose rows");
            detail::check_amass_rate(where, "seq_fps", fps_[u]);
            detail::check_amass_frames(where, len_[u]);
            detail::check_amass_values(where, poses_, start_[u], len_[u], width_, trans_);
            genders_.push_back(detail::parse_gender(where, g[u]));
            betas_.emplace_back(b.begin() + static_cast<std::ptrdiff_t>(u * nb),
                                b.begin() + static_cast<std::ptrdiff_t>((u + 1) * nb));
            if (!index_.emplace(names_[u], i).second)
                fail("amass ", path, ": pack sequence name '", names_[u], "' appears twice");
        }
    }

    const std::string& path() const { return path_; }
    int64_t size() const { return static_cast<int64_t>(names_.size()); }
    const std::vector<std::string>& sequence_names() const { return names_; }
    // Index of a sequence by its seq_name (without the prefix), or -1.
    int64_t find(const std::string& seq_name) const {
        auto it = index_.find(seq_name);
        return it == index_.end() ? -1 : it->second;
    }
    std::string split_name(int64_t i) const { return prefix_ + ":" + names_.at(static_cast<size_t>(i)); }

    Motion sequence(int64_t i) const {
        if (i < 0 || i >= size()) fail("MoshPack ", path_, ": sequence index ", i, " is outside [0, ", size(), ")");
        const auto u = static_cast<size_t>(i);
        Motion m;
        m.name = split_name(i);
        m.model = width_ == 72 ? "smpl" : "smplh";
        m.gender = genders_[u];
        m.betas = betas_[u];
        m.source_fps = fps_[u];
        m.fps = normalize_fps(fps_[u]);
        m.source_frames = len_[u];
        m.poses = detail::body_poses(poses_, start_[u], len_[u], width_);
        m.trans.assign(trans_.begin() + start_[u] * 3, trans_.begin() + (start_[u] + len_[u]) * 3);
        try {
            m.check();
        } catch (const Error& e) {
            fail("amass ", path_, ": ", e.what());
        }
        return m;
    }

private:
    std::string path_, prefix_;
    int64_t total_ = 0, width_ = 0;
    std::vector<double> poses_, trans_;
    std::vector<int64_t> start_, len_;
    std::vector<double> fps_;
    std::vector<std::vector<double>> betas_;
    std::vector<body::BodyModel> genders_;
    std::vector<std::string> names_;
    std::map<std::string, int64_t> index_;
};

}  // namespace sparsepose::data
