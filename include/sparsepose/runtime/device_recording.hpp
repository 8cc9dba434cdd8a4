#pragma once
// Recorded device streams for the tracker (docs/track_input.md): a CSV of timestamped headset and
// controller poses, and device streams derived from an AMASS file.
//
// CSV: a header line naming 25 columns, in any order, then one line per sample:
//   t                                        seconds, strictly increasing (the tracker rejects others)
//   head_px head_py head_pz                  position (m) of the headset, in the recording's frame
//   head_qx head_qy head_qz head_qw          its orientation, quaternion [x, y, z, w]
//   head_tracked                             1 / 0 (also true / false)
//   left_...  right_...                      the same 8 columns for the left and the right controller
// Separator ',' (spaces around values are ignored); empty lines and lines starting with '#' are skipped;
// "nan" / "inf" are accepted as numbers (the tracker rejects and holds such samples). Errors name the file,
// the line and the column. Refused as well (docs/input_limits.md): a line longer than kDeviceCsvMaxLine bytes
// (so /dev/zero or a binary file fails fast), NUL bytes, a value with trailing garbage, and times beyond
// +-kDeviceMaxTime seconds: a double at 1e10 still resolves microseconds, while Unix time in milliseconds or
// nanoseconds (a common mistake) would make the 30 fps ticks round away.
//
// Motions (an AMASS .npz, or one sequence of a MoSh pack named PACK.npz:SEQUENCE): the device stream a
// headset and two controllers would have reported for that motion, in any caller frame, with any device
// offsets applied inversely (motion_device_samples). The joints are computed exactly as `sparsepose prepare`
// computes them (data/y_up.hpp's whole-body Z-up -> Y-up change about the skeleton's rest pelvis, then
// data/resample.hpp, then FK), so the default adapter (frame amass, zero offsets, 30 fps) feeds the tracker
// what eval feeds the model.
//
// Why the rotations are not simply the AMASS joint rotations: a joint's world rotation G has the body's
// local axes (x = the body's left, y = up, z = forward), in the AMASS world as in the internal one (the
// internal world rotation is M G, data/y_up.hpp). A device in a caller frame has local axes that follow
// that frame's convention, and the tracker maps it by conjugation, R_internal = C R C^T
// (runtime/coordinates.hpp). The device that sits on the joint therefore reports R = C^T (M G) C; for the
// amass frame (C = M) that is G M, not G. (Feeding G itself, as this adapter once did, rotates every
// device's local axes by M^T: the tracker saw heads looking at the sky.)
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <utility>

#include "../body/forward_kinematics.hpp"
#include "../core/error.hpp"
#include "../data/amass.hpp"
#include "../data/resample.hpp"
#include "../io/input_file.hpp"
#include "../data/y_up.hpp"
#include "calibration.hpp"
#include "coordinates.hpp"
#include "tracker.hpp"

namespace sparsepose::runtime {

inline constexpr size_t kDeviceCsvMaxLine = 1 << 16;  // bytes; a 25-column line needs well under 1 KiB
// kDeviceMaxTime (tracker.hpp): the time limit of every device sample, here and in Tracker::push.

inline constexpr const char* kDeviceNames[3] = {"head", "left", "right"};
inline constexpr const char* kDeviceFields[8] = {"px", "py", "pz", "qx", "qy", "qz", "qw", "tracked"};

// The 25 column names in the canonical order (the order write_device_csv uses).
inline std::vector<std::string> device_csv_columns() {
    std::vector<std::string> c{"t"};
    for (const char* d : kDeviceNames)
        for (const char* f : kDeviceFields) c.push_back(std::string(d) + "_" + f);
    return c;
}

namespace detail {

inline std::string trim(const std::string& s) {
    size_t a = 0, b = s.size();
    while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r')) ++a;
    while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
    return s.substr(a, b - a);
}

inline std::vector<std::string> split_csv(const std::string& line) {
    std::vector<std::string> out;
    std::string cur;
    for (char ch : line) {
        if (ch == ',') {
            out.push_back(trim(cur));
            cur.clear();
        } else {
            cur += ch;
        }
    }
    out.push_back(trim(cur));
    return out;
}

}  // namespace detail

// Parses CSV text; `path` names the source in messages.
inline std::vector<DeviceSample> parse_device_csv(std::istream& in, const std::string& path) {
    const std::vector<std::string> want = device_csv_columns();
    std::string line;
    int64_t lineno = 0;
    std::vector<int> slot;  // column index in the file -> index in `want`
    bool have_header = false;
    std::vector<DeviceSample> out;
    std::streambuf* sb = in.rdbuf();
    for (;;) {
        // One line, at most kDeviceCsvMaxLine bytes (std::getline would read a newline-free file whole).
        line.clear();
        bool any = false;
        for (int c; sb && (c = sb->sbumpc()) != std::char_traits<char>::eof();) {
            any = true;
            if (c == '\n') break;
            if (line.size() >= kDeviceCsvMaxLine)
                fail("track input ", path, ":", lineno + 1, ": line longer than ", kDeviceCsvMaxLine,
                     " bytes (not a device CSV?)");
            line.push_back(static_cast<char>(c));
        }
        if (!any) break;
        ++lineno;
        if (line.find('\0') != std::string::npos)
            fail("track input ", path, ":", lineno, ": the line contains a NUL byte (not a text file?)");
        const std::string t = detail::trim(line);
        if (t.empty() || t[0] == '#') continue;
        const std::vector<std::string> cells = detail::split_csv(t);
        if (!have_header) {
            std::vector<int> seen(want.size(), 0);
            for (size_t c = 0; c < cells.size(); ++c) {
                int k = -1;
                for (size_t w = 0; w < want.size(); ++w)
                    if (cells[c] == want[w]) k = static_cast<int>(w);
                if (k < 0)
                    fail("track input ", path, ":", lineno, ": column ", c + 1, ": unknown column name '", io::printable(cells[c]),
                         "' (expected t and head_/left_/right_ px py pz qx qy qz qw tracked; docs/track_input.md)");
                if (seen[static_cast<size_t>(k)]++)
                    fail("track input ", path, ":", lineno, ": column ", c + 1, ": '", cells[c], "' appears twice");
                slot.push_back(k);
            }
            for (size_t w = 0; w < want.size(); ++w)
                if (!seen[w]) fail("track input ", path, ":", lineno, ": the header has no column '", want[w], "'");
            have_header = true;
            continue;
        }
        if (cells.size() != slot.size())
            fail("track input ", path, ":", lineno, ": ", cells.size(), " values, the header has ", slot.size(), " columns");
        DeviceSample s;
        for (size_t c = 0; c < cells.size(); ++c) {
            const int k = slot[c];
            const std::string& v = cells[c];
            auto bad = [&](const char* what) {
                fail("track input ", path, ":", lineno, ": column ", c + 1, " (", want[static_cast<size_t>(k)], "): '",
                     io::printable(v), "' is not ", what);
            };
            if (k == 0 || (k - 1) % 8 != 7) {
                char* end = nullptr;
                const double x = std::strtod(v.c_str(), &end);
                if (v.empty() || end != v.c_str() + v.size()) bad("a number");
                if (k == 0) {
                    if (!std::isfinite(x)) bad("a finite time");
                    if (std::fabs(x) > kDeviceMaxTime)
                        fail("track input ", path, ":", lineno, ": column ", c + 1, " (t): time ", v, " is beyond +-",
                             kDeviceMaxTime, " s, where a double no longer resolves the 30 fps ticks; t is in seconds "
                             "(Unix time in milliseconds or nanoseconds? divide by 1e3 or 1e9)");
                    s.t = x;
                } else {
                    DevicePose& d = s.device[(k - 1) / 8];
                    const int f = (k - 1) % 8;
                    if (f < 3) d.position[f] = x;
                    else d.quaternion[f - 3] = x;
                }
            } else {
                bool tracked = false;
                if (v == "1" || v == "true") tracked = true;
                else if (v == "0" || v == "false") tracked = false;
                else bad("a tracked flag (1, 0, true or false)");
                s.device[(k - 1) / 8].tracked = tracked;
            }
        }
        for (DevicePose& d : s.device) d.rotation = RotationInput::quaternion;
        out.push_back(s);
    }
    if (!have_header) fail("track input ", path, ": no header line (the file is empty)");
    if (out.empty()) fail("track input ", path, ": a header but no samples");
    return out;
}

inline std::vector<DeviceSample> read_device_csv(const std::string& path) {
    io::require_input_file(path, "track input");
    std::ifstream f(path, std::ios::binary);
    if (!f) fail("track input ", path, ": cannot open the file");
    return parse_device_csv(f, path);
}

// Writes samples (quaternion form: matrix poses are converted) in the canonical column order.
inline void write_device_csv(std::ostream& os, const std::vector<DeviceSample>& samples) {
    const std::vector<std::string> cols = device_csv_columns();
    for (size_t i = 0; i < cols.size(); ++i) os << (i ? "," : "") << cols[i];
    os << "\n";
    os.precision(17);
    for (const DeviceSample& s : samples) {
        os << s.t;
        for (const DevicePose& d : s.device) {
            double q[4] = {d.quaternion[0], d.quaternion[1], d.quaternion[2], d.quaternion[3]};
            if (d.rotation == RotationInput::matrix) matrix_to_xyzw(Eigen::Map<const body::Mat3<double>>(d.matrix), q);
            for (double v : d.position) os << "," << v;
            for (double v : q) os << "," << v;
            os << "," << (d.tracked ? 1 : 0);
        }
        os << "\n";
    }
}

// ---- Motions as device streams ----

// True for a motion input: "FILE.npz" or "PACK.npz:SEQUENCE" (anything else is a device CSV).
inline bool is_motion_input(const std::string& spec) {
    auto ends_npz = [](const std::string& s) { return s.size() >= 4 && s.compare(s.size() - 4, 4, ".npz") == 0; };
    if (ends_npz(spec)) return true;
    const size_t c = spec.rfind(':');
    return c != std::string::npos && ends_npz(spec.substr(0, c));
}

// Loads "FILE.npz" (an AMASS SMPL+H / SMPL file) or "PACK.npz:SEQUENCE" (one sequence of a MoSh pack, by its
// seq_name). Errors name the file and, for a pack, list a few of its sequence names.
inline data::Motion load_motion_input(const std::string& spec) {
    const size_t c = spec.rfind(':');
    if (c != std::string::npos && c + 1 < spec.size() && spec.compare(spec.size() - 4, 4, ".npz") != 0) {
        const std::string path = spec.substr(0, c), seq = spec.substr(c + 1);
        const data::MoshPack pack(path, path);
        const int64_t i = pack.find(seq);
        if (i < 0) {
            std::string some;
            const auto& names = pack.sequence_names();
            for (size_t k = 0; k < names.size() && k < 3; ++k) some += (k ? ", " : "") + names[k];
            fail("track input ", path, ": the pack has no sequence '", seq, "' (", names.size(), " sequences, e.g. ", some, ")");
        }
        return pack.sequence(i);
    }
    if (c != std::string::npos && c + 1 == spec.size())
        fail("track input ", spec, ": empty sequence name after ':' (expected PACK.npz:SEQUENCE)");
    const data::AmassFileInfo info = data::inspect_amass(spec);
    if (info.kind == data::AmassFileKind::mosh_pack) {
        std::string some;
        for (size_t k = 0; k < info.sequences.size() && k < 3; ++k) some += (k ? ", " : "") + info.sequences[k];
        fail("track input ", spec, ": a MoSh pack of ", info.sequences.size(), " sequences; name one as ", spec,
             ":SEQUENCE (e.g. ", some, ")");
    }
    return data::load_amass(spec);
}

struct MotionDeviceOptions {
    Frame frame = Frame::amass;                    // the caller frame the devices report in
    DeviceOffsets offsets = DeviceOffsets::none(); // applied inversely: the devices sit where a headset / grip would
    double floor_height = 0;                       // the floor's up-coordinate in that frame
    double fps = kModelFps;                        // output rate; 0 = the motion's own rate (no resampling)
};

// The joints of a motion in the internal frame, as `sparsepose prepare` and `track FILE.npz` see them: the
// whole-body Z-up -> Y-up change first (about the body's rest pelvis), then resampling to `fps` (0: the
// motion's own rate), then FK with `skeleton`.
struct MotionJoints {
    double fps = 0;
    int64_t frames = 0;
    std::vector<double> global_rotations;  // [frames, 22, 3, 3] row-major
    std::vector<double> global_positions;  // [frames, 22, 3] meters
};

inline MotionJoints motion_joints(data::Motion m, const body::Skeleton& skeleton, double fps) {
    if (!(fps >= 0) || !std::isfinite(fps)) fail("motion_joints: fps ", fps, " is not >= 0");
    const double J0[3] = {skeleton.joint(0, 0), skeleton.joint(0, 1), skeleton.joint(0, 2)};
    if (m.frame != data::WorldFrame::y_up) data::to_y_up(m, J0);  // first, as `sparsepose prepare` does
    if (fps > 0) m = data::resample_interpolate(m, fps);
    MotionJoints out;
    out.fps = m.fps;
    out.frames = m.frames();
    out.global_rotations.resize(static_cast<size_t>(out.frames * body::kNumJoints * 9));
    out.global_positions.resize(static_cast<size_t>(out.frames * body::kNumJoints * 3));
    body::forward_kinematics_axis_angle<double>(m.poses.data(), data::kPoseWidth, m.trans.data(), out.frames, skeleton.data(),
                                                out.global_rotations.data(), out.global_positions.data());
    return out;
}

// The device stream of a motion (see the header comment): sample k at t = k / fps. For joint pose
// (p_j, R_j) in the internal frame and offset (t_o, R_o) (calibration.hpp: R_j = R_d R_o, p_j = p_d + R_d t_o):
//   R_d = R_j R_o^T,  p_d = p_j - R_d t_o,  then p_d.y += floor_height and p = C^T p_d, R = C^T R_d C.
inline std::vector<DeviceSample> motion_device_samples(data::Motion m, const body::Skeleton& skeleton,
                                                       const MotionDeviceOptions& o = {}) {
    if (!std::isfinite(o.floor_height)) fail("motion_device_samples: floor_height is not finite");
    if (!(o.fps >= 0) || !std::isfinite(o.fps)) fail("motion_device_samples: fps ", o.fps, " is not >= 0");
    const MotionJoints joints = motion_joints(std::move(m), skeleton, o.fps);
    const double rate = joints.fps;
    const int64_t n = joints.frames;
    const std::vector<double>& G = joints.global_rotations;
    const std::vector<double>& P = joints.global_positions;
    const FrameMap map(o.frame);
    RigidPose offset[3];
    for (int k = 0; k < 3; ++k) {
        const DeviceOffset& d = o.offsets[k];
        offset[k].p = body::Vec3<double>(d.translation[0], d.translation[1], d.translation[2]);
        offset[k].R = xyzw_to_matrix(d.rotation_xyzw);
    }
    std::vector<DeviceSample> out(static_cast<size_t>(n));
    for (int64_t f = 0; f < n; ++f) {
        DeviceSample& s = out[static_cast<size_t>(f)];
        s.t = static_cast<double>(f) / rate;
        for (int k = 0; k < 3; ++k) {
            const size_t j = static_cast<size_t>(f * body::kNumJoints + body::kTrackedJoints[k]);
            const body::Mat3<double> Rj = Eigen::Map<const body::Mat3<double>>(&G[9 * j]);
            const body::Vec3<double> pj = Eigen::Map<const body::Vec3<double>>(&P[3 * j]);
            const body::Mat3<double> Rd = Rj * offset[k].R.transpose();
            body::Vec3<double> pd = pj - Rd * offset[k].p;
            pd.y() += o.floor_height;
            const body::Mat3<double> R = map.rotation_from_internal(Rd);
            s.device[k] = DevicePose::from_matrix(map.position_from_internal(pd).data(), R.data());
        }
    }
    return out;
}

// `sparsepose devices`: the device stream of a motion input (FILE.npz or PACK.npz:SEQUENCE) written as a device
// CSV (a '#' comment line naming the source, then write_device_csv). Returns the samples written.
inline std::vector<DeviceSample> write_motion_devices_csv(const std::string& spec, const std::string& out_path,
                                                          const body::Skeleton& skeleton, const MotionDeviceOptions& o,
                                                          const std::string& offsets_name) {
    const std::vector<DeviceSample> s = motion_device_samples(load_motion_input(spec), skeleton, o);
    std::ofstream f(out_path, std::ios::binary | std::ios::trunc);
    if (!f) fail("devices: cannot open ", out_path, " for writing");
    const double rate = s.size() > 1 ? 1.0 / (s[1].t - s[0].t) : 0.0;
    f << "# sparsepose devices " << spec << ": frame " << frame_name(o.frame) << ", offsets " << offsets_name << ", floor "
      << o.floor_height << ", " << s.size() << " samples at " << rate << " Hz\n";
    write_device_csv(f, s);
    f.flush();
    if (!f) fail("devices: writing ", out_path, " failed");
    return s;
}

// The default adapter of `sparsepose track FILE.npz` / `PACK.npz:SEQUENCE`: frame amass, zero offsets, 30 fps.
inline std::vector<DeviceSample> amass_device_samples(const std::string& spec, const body::Skeleton& skeleton) {
    return motion_device_samples(load_motion_input(spec), skeleton);
}

}  // namespace sparsepose::runtime
