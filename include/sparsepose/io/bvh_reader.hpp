#pragma once
// BVH reader for general files (docs/bvh.md): any hierarchy, any subset and order of the six channels
// per joint, End Sites, CRLF / CR / LF line ends, tabs or spaces.
//
//   BvhMotion m = read_bvh("walk.bvh");
//   Tensor<double> p = bvh_world_positions(m);          // [N, J, 3] in the file's units
//   BvhPose pose = bvh_forward_kinematics(m, 0.01);      // cm -> m: positions [N, J, 3], rotations [N, J, 3, 3]
//
// Semantics (the common reading, the one our writer and the CMU / fairmotion files follow):
//   local rotation of a joint  R = product of its rotation channels in the order listed, each a right-
//                              handed rotation by the value in DEGREES about its axis (body/euler.hpp)
//   local translation          t = OFFSET + (Xposition, Yposition, Zposition) channels (0 when absent)
//   world                      G = G_parent R,  p = p_parent + G_parent t  (root: G = R, p = t)
// End Sites have no channels; they are kept in BvhMotion::end_sites, not among the joints.
//
// Errors raise sparsepose::Error as "bvh FILE:LINE: problem" (missing HIERARCHY / MOTION, unbalanced
// braces, unknown keyword or channel, a CHANNELS count that does not match its names, a non-numeric
// or non-finite value, a frame line with the wrong number of values, fewer or more frame lines than
// "Frames:" says, a non-positive frame time), and beyond the documented limits (docs/input_limits.md):
// joints nested deeper than kBvhMaxDepth, more than kBvhMaxJoints joints, a joint name that is not
// valid UTF-8, a file over io::kMaxTextInputBytes; bvh_forward_kinematics refuses more than
// kBvhMaxJointFrames joints x frames (what it allocates).
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../body/euler.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "input_file.hpp"

namespace sparsepose::io {

inline constexpr int kBvhMaxDepth = 1000;                       // the parser recurses once per level
inline constexpr int kBvhMaxJoints = 100000;
inline constexpr int64_t kBvhMaxJointFrames = int64_t(1) << 24;  // frames x joints of bvh_forward_kinematics

enum class BvhChannel { Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation };

inline const char* bvh_channel_name(BvhChannel c) {
    static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
    return names[static_cast<int>(c)];
}
inline bool bvh_is_rotation(BvhChannel c) { return static_cast<int>(c) >= 3; }
inline int bvh_channel_axis(BvhChannel c) { return static_cast<int>(c) % 3; }

struct BvhEndSite {
    int parent = -1;                      // joint index
    std::array<double, 3> offset{};
};

struct BvhMotion {
    std::string path;
    std::vector<std::string> names;                   // [J] in file (depth-first) order
    std::vector<int> parents;                         // [J], -1 for the root; parents precede children
    std::vector<std::array<double, 3>> offsets;       // [J]
    std::vector<std::vector<BvhChannel>> channels;    // [J] as listed
    std::vector<int> channel_start;                   // [J] column of the joint's first channel in a frame row
    std::vector<BvhEndSite> end_sites;
    int num_channels = 0;                             // values per frame
    double frame_time = 0;                            // seconds
    int64_t frames = 0;
    std::vector<double> values;                       // [frames, num_channels] as in the file

    int num_joints() const { return static_cast<int>(names.size()); }
    double fps() const { return 1.0 / frame_time; }
    // -1 when absent.
    int find_joint(const std::string& name) const {
        for (size_t j = 0; j < names.size(); ++j)
            if (names[j] == name) return static_cast<int>(j);
        return -1;
    }
    double value(int64_t frame, int column) const {
        return values[static_cast<size_t>(frame * num_channels + column)];
    }
};

namespace detail {

struct BvhToken {
    std::string text;
    int line;
};

// Splits the text into lines (LF, CRLF or CR) and each line into whitespace-separated tokens.
inline std::vector<std::vector<std::string>> bvh_lines(const std::string& text) {
    std::vector<std::vector<std::string>> lines(1);
    std::string cur;
    auto flush = [&] {
        if (!cur.empty()) lines.back().push_back(cur);
        cur.clear();
    };
    for (size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (c == '\n' || c == '\r') {
            flush();
            if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
            lines.emplace_back();
        } else if (c == ' ' || c == '\t' || c == '\f' || c == '\v') {
            flush();
        } else {
            cur += c;
        }
    }
    flush();
    return lines;
}

class BvhParser {
public:
    BvhParser(const std::string& text, const std::string& path) : path_(path), lines_(bvh_lines(text)) {}

    BvhMotion parse() {
        BvhMotion m;
        m.path = path_;
        // Hierarchy tokens run until the MOTION keyword (which must start a line).
        size_t motion_line = lines_.size();
        for (size_t l = 0; l < lines_.size(); ++l) {
            if (!lines_[l].empty() && lines_[l][0] == "MOTION") {
                motion_line = l;
                break;
            }
            for (const auto& t : lines_[l]) tokens_.push_back({t, static_cast<int>(l) + 1});
        }
        if (tokens_.empty() || tokens_[0].text != "HIERARCHY")
            error(tokens_.empty() ? 1 : tokens_[0].line, "expected HIERARCHY at the start of the file, found '",
                  tokens_.empty() ? std::string("end of file") : tokens_[0].text, "'");
        pos_ = 1;
        const BvhToken& root = next("ROOT");
        if (root.text != "ROOT") error(root.line, "expected ROOT, found '", root.text, "'");
        parse_joint(m, -1, root.line, 1);
        if (pos_ < tokens_.size()) {
            const BvhToken& t = tokens_[pos_];
            if (t.text == "}") error(t.line, "unbalanced braces: '}' without a matching '{'");
            error(t.line, "unexpected '", t.text, "' after the hierarchy (expected MOTION at the start of a line; a second ROOT is not supported)");
        }
        if (motion_line == lines_.size())
            error(tokens_.back().line, "no MOTION section (the file ends after the hierarchy)");
        parse_motion(m, motion_line);
        return m;
    }

private:
    template <class... A>
    [[noreturn]] void error(int line, const A&... a) const {
        fail("bvh ", path_, ":", line, ": ", a...);
    }
    const BvhToken& next(const char* expected) {
        if (pos_ >= tokens_.size()) {
            const int line = tokens_.empty() ? 1 : tokens_.back().line;
            error(line, "unexpected end of the hierarchy (expected ", expected,
                  "); unbalanced braces or a missing MOTION line?");
        }
        return tokens_[pos_++];
    }
    double number(const std::string& s, int line, const char* what) const {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || end != s.c_str() + s.size()) error(line, what, ": '", s, "' is not a number");
        if (!std::isfinite(v)) error(line, what, ": '", s, "' is not finite");
        return v;
    }
    static bool channel_from(const std::string& s, BvhChannel& c) {
        static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
        for (int i = 0; i < 6; ++i) {
            const std::string n = names[i];
            if (s.size() != n.size()) continue;
            bool eq = true;
            for (size_t k = 0; k < s.size() && eq; ++k)
                eq = std::tolower(static_cast<unsigned char>(s[k])) == std::tolower(static_cast<unsigned char>(n[k]));
            if (eq) {
                c = static_cast<BvhChannel>(i);
                return true;
            }
        }
        return false;
    }
    std::array<double, 3> offset() {
        std::array<double, 3> o{};
        for (int k = 0; k < 3; ++k) {
            const BvhToken& t = next("an OFFSET value");
            o[static_cast<size_t>(k)] = number(t.text, t.line, "OFFSET");
        }
        return o;
    }
    void open_brace(const char* of) {
        const BvhToken& t = next("'{'");
        if (t.text != "{") error(t.line, "expected '{' after ", of, ", found '", t.text, "'");
    }

    // At the token after ROOT / JOINT. Reads "name { OFFSET .. CHANNELS .. children }".
    // `depth`: 1 for the root.
    void parse_joint(BvhMotion& m, int parent, int keyword_line, int depth) {
        const BvhToken& name = next("a joint name");
        if (name.text == "{") error(name.line, "joint without a name");
        if (name.line != keyword_line) error(keyword_line, "joint without a name");
        if (depth > kBvhMaxDepth)
            error(name.line, "joints nested deeper than ", kBvhMaxDepth, " levels (the limit; a real skeleton has tens)");
        if (m.num_joints() >= kBvhMaxJoints) error(name.line, "more than ", kBvhMaxJoints, " joints (the limit)");
        if (!is_valid_utf8(name.text))
            error(name.line, "joint name '", printable(name.text), "' is not valid UTF-8 text");
        const int j = m.num_joints();
        m.names.push_back(name.text);
        m.parents.push_back(parent);
        m.offsets.push_back({});
        m.channels.emplace_back();
        m.channel_start.push_back(m.num_channels);
        open_brace(("joint '" + name.text + "'").c_str());
        bool seen_offset = false, seen_channels = false;
        for (;;) {
            const BvhToken& t = next("'}'");
            if (t.text == "}") break;
            if (t.text == "OFFSET") {
                if (seen_offset) error(t.line, "joint '", name.text, "' has two OFFSET lines");
                m.offsets[static_cast<size_t>(j)] = offset();
                seen_offset = true;
            } else if (t.text == "CHANNELS") {
                if (seen_channels) error(t.line, "joint '", name.text, "' has two CHANNELS lines");
                seen_channels = true;
                const BvhToken& c = next("a channel count");
                const double count = number(c.text, c.line, "CHANNELS count");
                if (count < 0 || count > 6 || count != std::floor(count))
                    error(c.line, "CHANNELS count ", c.text, " of joint '", name.text, "' is not in 0..6");
                // The names must all be on the CHANNELS line.
                std::vector<BvhChannel> list;
                while (pos_ < tokens_.size() && tokens_[pos_].line == c.line) {
                    const BvhToken& ch = tokens_[pos_++];
                    BvhChannel kind;
                    if (!channel_from(ch.text, kind))
                        error(ch.line, "unknown channel '", ch.text, "' of joint '", name.text,
                              "' (expected Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)");
                    for (BvhChannel prev : list)
                        if (prev == kind) error(ch.line, "joint '", name.text, "' lists channel ", ch.text, " twice");
                    list.push_back(kind);
                }
                if (static_cast<double>(list.size()) != count)
                    error(c.line, "joint '", name.text, "': CHANNELS says ", c.text, " but lists ", list.size(), " names");
                m.channels[static_cast<size_t>(j)] = list;
                m.num_channels += static_cast<int>(list.size());
            } else if (t.text == "JOINT") {
                parse_joint(m, j, t.line, depth + 1);
            } else if (t.text == "End") {
                const BvhToken& site = next("Site");
                if (site.text != "Site") error(site.line, "expected 'End Site', found 'End ", site.text, "'");
                open_brace("End Site");
                const BvhToken& o = next("OFFSET");
                if (o.text != "OFFSET") error(o.line, "End Site of joint '", name.text, "': expected OFFSET, found '", o.text, "'");
                BvhEndSite es;
                es.parent = j;
                es.offset = offset();
                const BvhToken& close = next("'}'");
                if (close.text != "}") error(close.line, "End Site of joint '", name.text, "': expected '}', found '", close.text, "'");
                m.end_sites.push_back(es);
            } else if (t.text == "{") {
                error(t.line, "unbalanced braces: unexpected '{' in joint '", name.text, "'");
            } else if (t.text == "ROOT") {
                error(t.line, "ROOT inside joint '", name.text, "' (unbalanced braces?)");
            } else {
                error(t.line, "unknown keyword '", t.text, "' in joint '", name.text, "'");
            }
        }
        if (!seen_offset) error(name.line, "joint '", name.text, "' has no OFFSET");
    }

    // The lines from `first` ("MOTION") on: "Frames: N", "Frame Time: T", then N lines of values.
    void parse_motion(BvhMotion& m, size_t first) {
        if (m.num_channels == 0) error(static_cast<int>(first) + 1, "the hierarchy has no channels");
        size_t l = first + 1;
        auto skip_blank = [&] {
            while (l < lines_.size() && lines_[l].empty()) ++l;
        };
        auto line_no = [&](size_t i) { return static_cast<int>(std::min(i, lines_.size() - 1)) + 1; };
        skip_blank();
        if (l >= lines_.size() || lines_[l].empty() || lines_[l][0].rfind("Frames:", 0) != 0)
            error(line_no(l), "expected 'Frames: N' after MOTION");
        {
            std::string v = lines_[l][0].substr(7);
            if (v.empty() && lines_[l].size() > 1) v = lines_[l][1];
            const double n = number(v, line_no(l), "Frames");
            if (n < 0 || n != std::floor(n) || n > 1e12) error(line_no(l), "Frames: '", v, "' is not a frame count");
            m.frames = static_cast<int64_t>(n);
        }
        ++l;
        skip_blank();
        if (l >= lines_.size() || lines_[l].size() < 2 || lines_[l][0] != "Frame" || lines_[l][1].rfind("Time:", 0) != 0)
            error(line_no(l), "expected 'Frame Time: SECONDS' after the Frames line");
        {
            std::string v = lines_[l][1].substr(5);
            if (v.empty() && lines_[l].size() > 2) v = lines_[l][2];
            m.frame_time = number(v, line_no(l), "Frame Time");
            if (!(m.frame_time > 0)) error(line_no(l), "Frame Time ", v, " is not positive");
        }
        ++l;
        // At most one frame per remaining line (a wrong, huge Frames: count must not allocate).
        const size_t lines_left = lines_.size() - l;
        m.values.reserve(std::min(static_cast<size_t>(m.frames), lines_left) * static_cast<size_t>(m.num_channels));
        int64_t got = 0;
        for (; l < lines_.size(); ++l) {
            const auto& row = lines_[l];
            if (row.empty()) continue;
            if (got == m.frames)
                error(line_no(l), "more frame lines than 'Frames: ", m.frames, "' announces");
            if (static_cast<int>(row.size()) != m.num_channels)
                error(line_no(l), "frame ", got, " has ", row.size(), " values; the hierarchy has ", m.num_channels,
                      " channels");
            for (const auto& s : row) m.values.push_back(number(s, line_no(l), "frame value"));
            ++got;
        }
        if (got != m.frames)
            error(line_no(lines_.size()), "the file ends after ", got, " frame lines; 'Frames: ", m.frames, "' announces ",
                  m.frames);
    }

    std::string path_;
    std::vector<std::vector<std::string>> lines_;
    std::vector<BvhToken> tokens_;
    size_t pos_ = 0;
};

}  // namespace detail

// Parses BVH text; `path` only names the source in errors.
inline BvhMotion parse_bvh(const std::string& text, const std::string& path = "<text>") {
    return detail::BvhParser(text, path).parse();
}

inline BvhMotion read_bvh(const std::string& path) {
    return parse_bvh(read_input_file(path, "bvh", kMaxTextInputBytes), path);
}

struct BvhPose {
    Tensor<double> positions;  // [N, J, 3] world joint positions (file units times the scale)
    Tensor<double> rotations;  // [N, J, 3, 3] world joint rotations (row-major)
};

// Local rotation [3, 3] of joint j at a frame (the product of its rotation channels, degrees).
inline body::Mat3<double> bvh_local_rotation(const BvhMotion& m, int64_t frame, int j) {
    constexpr double kRad = 3.14159265358979323846 / 180.0;
    body::Mat3<double> R = body::Mat3<double>::Identity();
    const auto& ch = m.channels[static_cast<size_t>(j)];
    for (size_t c = 0; c < ch.size(); ++c)
        if (bvh_is_rotation(ch[c]))
            R = R * body::axis_rotation<double>(bvh_channel_axis(ch[c]),
                                                kRad * m.value(frame, m.channel_start[static_cast<size_t>(j)] + static_cast<int>(c)));
    return R;
}

// World positions and rotations of every joint (End Sites excluded). `scale` multiplies all lengths
// (OFFSETs and position channels): 1 keeps the file's units, 0.01 turns centimeters into meters.
inline BvhPose bvh_forward_kinematics(const BvhMotion& m, double scale = 1.0) {
    if (!(scale > 0) || !std::isfinite(scale)) fail("bvh ", m.path, ": unit scale must be positive, got ", scale);
    const int J = m.num_joints();
    const int64_t n = m.frames;
    if (J > 0 && n > kBvhMaxJointFrames / J)
        fail("bvh ", m.path, ": ", n, " frames x ", J, " joints is more than the limit of ", kBvhMaxJointFrames,
             " joint poses (split the file)");
    BvhPose out{Tensor<double>(Shape{n, J, 3}), Tensor<double>(Shape{n, J, 3, 3})};
    for (int64_t f = 0; f < n; ++f) {
        for (int j = 0; j < J; ++j) {
            const size_t uj = static_cast<size_t>(j);
            body::Vec3<double> t(m.offsets[uj][0], m.offsets[uj][1], m.offsets[uj][2]);
            const auto& ch = m.channels[uj];
            for (size_t c = 0; c < ch.size(); ++c)
                if (!bvh_is_rotation(ch[c])) t[bvh_channel_axis(ch[c])] += m.value(f, m.channel_start[uj] + static_cast<int>(c));
            t *= scale;
            const body::Mat3<double> R = bvh_local_rotation(m, f, j);
            Eigen::Map<body::Mat3<double>> G(out.rotations.data() + 9 * (J * f + j));
            Eigen::Map<body::Vec3<double>> p(out.positions.data() + 3 * (J * f + j));
            const int par = m.parents[uj];
            if (par < 0) {
                G = R;
                p = t;
            } else {
                Eigen::Map<const body::Mat3<double>> Gp(out.rotations.data() + 9 * (J * f + par));
                Eigen::Map<const body::Vec3<double>> pp(out.positions.data() + 3 * (J * f + par));
                p = pp + Gp * t;
                G = Gp * R;
            }
        }
    }
    return out;
}

// [N, J, 3] world joint positions (see bvh_forward_kinematics).
inline Tensor<double> bvh_world_positions(const BvhMotion& m, double scale = 1.0) {
    return bvh_forward_kinematics(m, scale).positions;
}

}  // namespace sparsepose::io
