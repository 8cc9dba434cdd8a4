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
// AMASS: the file resampled to 30 fps (data/resample.hpp), FK with the given skeleton in the file's own Z-up
// frame (world joints = FK(J, poses) + trans), and the head / wrist joints taken as the devices (frame amass,
// zero device offsets): exactly what eval feeds the model, expressed in the AMASS frame.
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../body/forward_kinematics.hpp"
#include "../core/error.hpp"
#include "../data/amass.hpp"
#include "../data/resample.hpp"
#include "../io/input_file.hpp"
#include "tracker.hpp"

namespace sparsepose::runtime {

struct DeviceSample {
    double t = 0;
    DevicePose device[3];  // head, left, right
};

inline constexpr size_t kDeviceCsvMaxLine = 1 << 16;  // bytes; a 25-column line needs well under 1 KiB
inline constexpr double kDeviceMaxTime = 1e10;         // seconds (Unix seconds reach it in the year 2286)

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

// Device samples of an AMASS file (see the header comment), AMASS Z-up frame, 30 fps, t = k / 30.
inline std::vector<DeviceSample> amass_device_samples(const std::string& path, const body::Skeleton& skeleton) {
    const data::Motion m = data::resample_interpolate(data::load_amass(path), kModelFps);
    const int64_t n = m.frames();
    std::vector<double> G(static_cast<size_t>(n * body::kNumJoints * 9)), P(static_cast<size_t>(n * body::kNumJoints * 3));
    body::forward_kinematics_axis_angle<double>(m.poses.data(), data::kPoseWidth, m.trans.data(), n, skeleton.data(), G.data(),
                                                P.data());
    std::vector<DeviceSample> out(static_cast<size_t>(n));
    for (int64_t f = 0; f < n; ++f) {
        DeviceSample& s = out[static_cast<size_t>(f)];
        s.t = static_cast<double>(f) / kModelFps;
        for (int k = 0; k < 3; ++k) {
            const int j = body::kTrackedJoints[k];
            s.device[k] = DevicePose::from_matrix(&P[static_cast<size_t>((f * body::kNumJoints + j) * 3)],
                                                  &G[static_cast<size_t>((f * body::kNumJoints + j) * 9)]);
        }
    }
    return out;
}

}  // namespace sparsepose::runtime
