#pragma once
// The `sparsepose prepare` pipeline: AMASS-format files -> prepared dataset (data/dataset_format.hpp).
//
// 1. find_inputs: every .npz under the given files / directory trees (recursively, sorted), named by
//    its path relative to the data root ('/' separators); MoSh packs contribute "NAME:seq_name".
// 2. The names are matched against the split (data/split.hpp) before any heavy work, so a missing or
//    unlisted sequence fails fast.
// 3. One file at a time (memory holds one file, or one MoSh pack): load (data/amass.hpp), rotate the
//    whole body to Y-up about the dataset body's rest pelvis (data/y_up.hpp), resample
//    (data/resample.hpp), compute the arrays (sequence_arrays), append them to the writer.
//
// The dataset body (rest joints for the frame change, FK positions and the sparse signals) is the
// neutral SMPL+H body at beta = 0 by default (docs/design.md), or male / female at beta = 0.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "../body/forward_kinematics.hpp"
#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../io/input_file.hpp"
#include "../version.hpp"
#include "amass.hpp"
#include "dataset_writer.hpp"
#include "motion.hpp"
#include "resample.hpp"
#include "sparse_signals.hpp"
#include "split.hpp"
#include "y_up.hpp"

namespace sparsepose::data {

// The index's description of the "sparse" array (data/sparse_signals.hpp, paper layout).
inline nlohmann::json sparse_layout_json() {
    nlohmann::json fields = nlohmann::json::array();
    for (int k = 0; k < 4; ++k)
        fields.push_back({{"name", kPaperLayout[k].name}, {"offset", kPaperLayout[k].offset}, {"width", kPaperLayout[k].width}});
    return {{"layout", "paper"},
            {"joints", {body::kHead, body::kLeftWrist, body::kRightWrist}},
            {"fields", fields},
            {"velocity", "g_t - g_(t-1) per frame, 0 at frame 0"},
            {"angular_velocity", "6D of R_(t-1)^T R_t, identity at frame 0"},
            {"rotation_6d_layout", "columns"},
            {"normalized", false}};
}

struct InputFile {
    std::string path;  // as found on disk
    std::string name;  // relative to the data root, '/' separators
};

namespace detail {
inline bool is_npz(const std::filesystem::path& p) {
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext == ".npz";
}
inline std::filesystem::path absolute_normal(const std::string& p) {
    std::error_code ec;
    auto a = std::filesystem::weakly_canonical(std::filesystem::absolute(p), ec);
    if (ec) fail("prepare: cannot resolve the path '", p, "' (", ec.message(), ")");
    return a.lexically_normal();
}
// Deepest directory containing every input (a file input counts by its parent directory).
inline std::filesystem::path common_root(const std::vector<std::filesystem::path>& inputs) {
    std::filesystem::path root;
    bool first = true;
    for (const auto& in : inputs) {
        std::filesystem::path dir = std::filesystem::is_directory(in) ? in : in.parent_path();
        if (first) {
            root = dir;
            first = false;
            continue;
        }
        std::filesystem::path common;
        auto a = root.begin(), b = dir.begin();
        for (; a != root.end() && b != dir.end() && *a == *b; ++a, ++b) common /= *a;
        root = common;
    }
    return root;
}
}  // namespace detail

// Every .npz file of the inputs (files, or directories searched recursively), sorted by name, each
// named relative to `root` (empty root: the deepest directory containing all inputs). An input that
// does not exist, or a file outside the root, is an error.
inline std::vector<InputFile> find_inputs(const std::vector<std::string>& inputs, const std::string& root_in = "") {
    if (inputs.empty()) fail("prepare: no --input given");
    std::vector<std::filesystem::path> abs;
    for (const auto& in : inputs) {
        if (!std::filesystem::exists(in)) fail("prepare: input '", in, "' does not exist");
        abs.push_back(detail::absolute_normal(in));
    }
    const std::filesystem::path root = root_in.empty() ? detail::common_root(abs) : detail::absolute_normal(root_in);
    std::set<std::string> seen;
    std::vector<InputFile> out;
    auto add = [&](const std::filesystem::path& p) {
        const std::string key = p.string();
        if (!seen.insert(key).second) return;
        const std::filesystem::path rel = p.lexically_relative(root);
        if (rel.empty() || *rel.begin() == "..")
            fail("prepare: input file '", p.string(), "' is outside the data root '", root.string(),
                 "' (names in the split are relative to the root; set it with --root)");
        if (!io::is_valid_utf8(rel.generic_string()))
            fail("prepare: the file name '", io::printable(rel.generic_string()), "' (under '", root.string(),
                 "') is not valid UTF-8; sequence names are UTF-8 text in dataset.json and the split: rename the file");
        out.push_back({p.string(), rel.generic_string()});
    };
    for (const auto& p : abs) {
        if (std::filesystem::is_directory(p)) {
            std::vector<std::filesystem::path> found;
            std::error_code ec;
            for (auto it = std::filesystem::recursive_directory_iterator(p, ec);
                 !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec))
                if (it->is_regular_file() && detail::is_npz(it->path())) found.push_back(it->path().lexically_normal());
            if (ec) fail("prepare: cannot list '", p.string(), "' (", ec.message(), ")");
            std::sort(found.begin(), found.end());
            for (const auto& f : found) add(f);
        } else {
            add(p);
        }
    }
    std::sort(out.begin(), out.end(), [](const InputFile& a, const InputFile& b) { return a.name < b.name; });
    return out;
}

// The dataset arrays of one Y-up, resampled motion (float32 on disk; computed in double).
struct SequenceArrays {
    std::vector<float> sparse, rot6d, trans, joints;
};

inline SequenceArrays sequence_arrays(const Motion& m, const body::Skeleton& sk) {
    if (m.frame != WorldFrame::y_up) fail("sequence_arrays: motion '", m.name, "' is not in the Y-up frame");
    const int64_t T = m.frames();
    const auto n = static_cast<size_t>(T);
    std::vector<double> local(n * kMotionJoints * 9), global(n * kMotionJoints * 9), joints(n * kMotionJoints * 3);
    for (size_t i = 0; i < n * kMotionJoints; ++i) body::axis_angle_to_matrix<double>(m.poses.data() + 3 * i, local.data() + 9 * i);
    body::forward_kinematics<double>(local.data(), m.trans.data(), T, sk.data(), global.data(), joints.data());
    SequenceArrays a;
    a.rot6d.resize(n * kMotionJoints * 6);
    for (size_t i = 0; i < n * kMotionJoints; ++i) {
        double x[6];
        body::matrix_to_rot6d<double>(local.data() + 9 * i, x, body::Rot6dLayout::columns);
        for (int k = 0; k < 6; ++k) a.rot6d[6 * i + static_cast<size_t>(k)] = static_cast<float>(x[k]);
    }
    a.trans.assign(m.trans.begin(), m.trans.end());
    a.joints.assign(joints.begin(), joints.end());
    const Tensor<double> x = sparse_signals<double>(global.data(), joints.data(), T, SignalLayout::paper);
    a.sparse.assign(x.data(), x.data() + x.numel());
    return a;
}

struct PrepareOptions {
    double fps = 30.0;
    ResampleMethod resample = ResampleMethod::interpolate;
    Unlisted unlisted = Unlisted::error;  // a sequence no split entry matches: error, train or skip
    Missing missing = Missing::error;     // a split entry matching nothing: error or warn (listed in the report)
    body::BodyModel body = body::BodyModel::neutral;
    std::string root;  // data root for names (empty: deepest common directory of the inputs)
    // Called after each sequence: (done, total, name). May be empty.
    std::function<void(int64_t, int64_t, const std::string&)> progress;
};

struct PrepareReport {
    int64_t sequences = 0, frames = 0, source_frames = 0;
    double seconds = 0;
    std::map<std::string, int64_t> per_split;
    std::vector<std::string> skipped;  // files without poses
    std::vector<std::string> unlisted;  // sequences no split entry matched (left out with Unlisted::skip)
    std::vector<std::string> missing;   // split entries that matched nothing (Missing::warn)
    int64_t moved_to_validation = 0;    // by the split's validation_from_train
    uint64_t bytes = 0;                // sequences.bin + dataset.json
    double elapsed_seconds = 0;
};

// `split_label` names the split in messages (its file, or the list directory it was made from).
inline PrepareReport prepare_dataset(const std::vector<std::string>& inputs, const Split& split,
                                     const std::string& split_label, const std::string& out_dir,
                                     const PrepareOptions& opt) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!(opt.fps >= kAmassMinFps && opt.fps <= kAmassMaxFps))
        fail("prepare: --fps ", opt.fps, " is outside [", kAmassMinFps, ", ", kAmassMaxFps, "] fps");
    const std::string& split_path = split_label;
    const std::vector<InputFile> files = find_inputs(inputs, opt.root);
    PrepareReport report;
    // Pass 1: names only (directories, array headers, pack seq_name lists).
    struct Item {
        size_t file;
        int64_t pack_index;  // -1 for single-sequence files
        std::string name;
    };
    std::vector<Item> items;
    std::vector<std::string> names;
    for (size_t f = 0; f < files.size(); ++f) {
        AmassFileInfo info = inspect_amass(files[f].path);
        if (info.kind == AmassFileKind::no_poses) {
            report.skipped.push_back(files[f].name);
            continue;
        }
        if (info.kind == AmassFileKind::mosh_pack) {
            for (size_t s = 0; s < info.sequences.size(); ++s) {
                items.push_back({f, static_cast<int64_t>(s), files[f].name + ":" + info.sequences[s]});
                names.push_back(items.back().name);
            }
        } else {
            items.push_back({f, -1, files[f].name});
            names.push_back(files[f].name);
        }
    }
    if (items.empty()) fail("prepare: no motion files (.npz with 'poses') found in the input");
    const SplitAssignment assignment = assign_split_detailed(split, names, opt.unlisted, split_path, opt.missing);
    report.unlisted = assignment.unlisted;
    report.missing = assignment.missing;
    report.moved_to_validation = assignment.moved_to_validation;
    std::vector<std::string> splits;
    {  // Unlisted::skip: drop the sequences without a split (items stay grouped by file).
        std::vector<Item> kept;
        for (size_t k = 0; k < items.size(); ++k)
            if (!assignment.split[k].empty()) {
                kept.push_back(items[k]);
                splits.push_back(assignment.split[k]);
            }
        items.swap(kept);
    }
    if (items.empty()) fail("prepare: no sequence of the input is in the split ", split_path);

    // Pass 2: one file at a time.
    const body::Skeleton sk = body::Skeleton::make(opt.body);
    const double J0[3] = {sk.joint(0, 0), sk.joint(0, 1), sk.joint(0, 2)};
    nlohmann::json rest = nlohmann::json::array();
    for (int j = 0; j < kMotionJoints; ++j) rest.push_back({sk.joint(j, 0), sk.joint(j, 1), sk.joint(j, 2)});
    nlohmann::json header = {{"created_by", std::string("sparsepose prepare ") + version_string()},
                             {"fps", opt.fps},
                             {"resample", resample_method_name(opt.resample)},
                             {"world_frame", "y_up"},
                             {"frame_change", "R_root' = M R_root, trans' = M (trans + J0) - J0, M: (x,y,z) -> (y,z,x)"},
                             {"body", body::body_model_name(opt.body)},
                             {"betas", "zero"},
                             {"rest_joints", rest},
                             {"rot6d_layout", "columns"},
                             {"sparse_layout", sparse_layout_json()},
                             {"skipped_files", report.skipped}};
    DatasetWriter writer(out_dir, header);
    const auto total = static_cast<int64_t>(items.size());
    size_t i = 0;
    while (i < items.size()) {
        const InputFile& file = files[items[i].file];
        std::unique_ptr<MoshPack> pack;
        if (items[i].pack_index >= 0) pack = std::make_unique<MoshPack>(file.path, file.name);
        for (; i < items.size() && &files[items[i].file] == &file; ++i) {
            Motion m = pack ? pack->sequence(items[i].pack_index) : load_amass(file.path, file.name);
            report.source_frames += m.frames();
            to_y_up(m, J0);
            if (opt.resample == ResampleMethod::interpolate &&
                interpolated_frame_count(m.frames(), m.fps, opt.fps) > kMaxSequenceFrames)
                fail("prepare: ", items[i].name, ": ", m.frames(), " frames at ", m.fps, " fps resampled to ", opt.fps,
                     " fps would be more than the limit of ", kMaxSequenceFrames, " frames per sequence");
            m = resample(m, opt.fps, opt.resample);
            const SequenceArrays a = sequence_arrays(m, sk);
            SequenceRecord r;
            r.name = items[i].name;
            r.split = splits[i];
            r.frames = m.frames();
            r.model = m.model;
            r.gender = body::body_model_name(m.gender);
            r.betas = m.betas;
            r.source_fps = m.source_fps;
            r.source_frames = m.source_frames;
            r.fps = m.fps;
            const int64_t T = m.frames();
            writer.add(r, {{"sparse", {T, kSparseDim}, a.sparse.data()},
                           {"rot6d", {T, kMotionJoints, 6}, a.rot6d.data()},
                           {"trans", {T, 3}, a.trans.data()},
                           {"joints", {T, kMotionJoints, 3}, a.joints.data()}});
            report.sequences += 1;
            report.frames += T;
            report.seconds += static_cast<double>(T) / m.fps;
            report.per_split[r.split] += 1;
            if (opt.progress) opt.progress(report.sequences, total, r.name);
        }
    }
    writer.finish();
    report.bytes = std::filesystem::file_size(out_dir + "/" + kDatasetDataFile) +
                   std::filesystem::file_size(out_dir + "/" + kDatasetIndexFile);
    report.elapsed_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return report;
}

inline PrepareReport prepare_dataset(const std::vector<std::string>& inputs, const std::string& split_path,
                                     const std::string& out_dir, const PrepareOptions& opt) {
    return prepare_dataset(inputs, read_split(split_path), split_path, out_dir, opt);
}

}  // namespace sparsepose::data
