#pragma once
// sparsepose fk: forward kinematics of an AMASS file's own frames (native rate, AMASS Z-up frame, no
// resampling, frame change or grounding) to .npy joint positions and, optionally, global rotations.
#include <iostream>
#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/io/npy.hpp>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

namespace detail {
// The skeleton for --body: a fixed body at beta = 0, or `file`: the motion's gender and betas.
inline body::Skeleton fk_skeleton(const std::string& choice, const data::Motion& m) {
    if (choice == "file") {
        if (m.betas.size() > static_cast<size_t>(body::kNumShapeBetas))
            fail("fk: ", m.name, " has ", m.betas.size(), " betas; the SMPL+H shape model takes at most ",
                 body::kNumShapeBetas);
        return body::Skeleton::make(m.gender, m.betas.data(), static_cast<int>(m.betas.size()));
    }
    if (choice == "neutral" || choice == "male" || choice == "female")
        return body::Skeleton::make(body::parse_body_model(choice));
    throw UsageError("--body must be neutral, male, female or file, got '" + choice + "'");
}

// Loads the motion: a single-sequence file, or one sequence of a MoSh pack (--sequence).
inline data::Motion fk_motion(const std::string& path, const std::optional<std::string>& sequence) {
    const data::AmassFileInfo info = data::inspect_amass(path);
    if (info.kind == data::AmassFileKind::no_poses) fail("fk: ", path, " has no 'poses' array (a shape-only file?)");
    if (info.kind == data::AmassFileKind::mosh_pack) {
        if (!sequence)
            throw UsageError(path + " is a MoSh pack of " + std::to_string(info.sequences.size()) +
                             " sequences; choose one with --sequence NAME (e.g. '" +
                             (info.sequences.empty() ? std::string("?") : info.sequences.front()) + "')");
        data::MoshPack pack(path);
        const int64_t i = pack.find(*sequence);
        if (i < 0) fail("fk: ", path, " has no sequence named '", *sequence, "'");
        return pack.sequence(i);
    }
    if (sequence) throw UsageError("--sequence is for MoSh packs; " + path + " holds a single sequence");
    return data::load_amass(path);
}
}  // namespace detail

inline Command fk_command() {
    Command c;
    c.name = "fk";
    c.summary = "forward kinematics of an AMASS file's frames to joint positions (.npy)";
    c.help =
        "usage: sparsepose fk INPUT.npz [--sequence NAME] [--body neutral|male|female|file] --out JOINTS.npy\n"
        "                    [--rotations ROTS.npy] [--first F] [--count N] [--stride S]\n"
        "\n"
        "Forward kinematics of the file's own frames at its native rate, in the AMASS Z-up world frame,\n"
        "with no resampling, frame change or grounding: world joints = FK(J, poses) + trans, the pelvis\n"
        "at J[0] + trans. Output row k is source frame F + k*S.\n"
        "\n"
        "  --sequence NAME  a sequence of a MoSh pack (required for packs, refused for single files)\n"
        "  --body B         rest joints: neutral (default), male or female SMPL+H at beta = 0, or file:\n"
        "                   the file's gender and its betas, J(beta) = template + regressor . beta\n"
        "  --out FILE       joint positions, float64 C order, shape (N, 22, 3), meters\n"
        "  --rotations FILE global joint rotations, float64, shape (N, 22, 3, 3)\n"
        "  --first F        first source frame (default 0)\n"
        "  --count N        number of output frames (default: all remaining, every S-th)\n"
        "  --stride S       source frames per output frame (default 1)\n"
        "\n"
        "exit: 0 written, 2 bad usage or input (frames past the end, S or N not positive, unreadable file)\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"sequence", "body", "out", "rotations", "first", "count", "stride"}, {});
        if (args.positional().size() != 1)
            throw UsageError(args.positional().empty() ? "missing INPUT.npz" : "more than one input file given");
        const std::string input = args.positional()[0];
        const std::string out = args.required("out");
        const long long first = args.integer("first", 0);
        const long long stride = args.integer("stride", 1);
        if (stride <= 0) throw UsageError("--stride must be positive, got " + std::to_string(stride));
        if (first < 0) throw UsageError("--first must be 0 or more, got " + std::to_string(first));
        if (args.value("count") && args.integer("count", 0) <= 0)
            throw UsageError("--count must be positive, got " + std::to_string(args.integer("count", 0)));
        const std::string body_choice = args.value_or("body", "neutral");
        if (body_choice != "neutral" && body_choice != "male" && body_choice != "female" && body_choice != "file")
            throw UsageError("--body must be neutral, male, female or file, got '" + body_choice + "'");

        const data::Motion m = detail::fk_motion(input, args.value("sequence"));
        const int64_t frames = m.frames();
        if (first >= frames)
            fail("fk: --first ", first, " is past the end of ", input, " (", frames, " frames: 0 .. ", frames - 1, ")");
        const int64_t available = (frames - 1 - first) / stride + 1;
        const int64_t count = args.value("count") ? args.integer("count", 0) : available;
        if (count > available)
            fail("fk: --first ", first, " --count ", count, " --stride ", stride, " needs source frame ",
                 first + (count - 1) * stride, ", past the end of ", input, " (", frames, " frames)");
        const body::Skeleton skeleton = detail::fk_skeleton(body_choice, m);

        std::vector<double> poses(static_cast<size_t>(count * data::kPoseWidth)), trans(static_cast<size_t>(count * 3));
        for (int64_t k = 0; k < count; ++k) {
            const int64_t f = first + k * stride;
            std::copy(m.pose(f), m.pose(f) + data::kPoseWidth, poses.begin() + k * data::kPoseWidth);
            std::copy(m.trans.begin() + 3 * f, m.trans.begin() + 3 * f + 3, trans.begin() + 3 * k);
        }
        std::vector<double> G(static_cast<size_t>(count * 9 * body::kNumJoints)),
            p(static_cast<size_t>(count * 3 * body::kNumJoints));
        body::forward_kinematics_axis_angle<double>(poses.data(), data::kPoseWidth, trans.data(), count,
                                                    skeleton.data(), G.data(), p.data());
        io::write_npy(out, {count, body::kNumJoints, 3}, p.data());
        if (auto rot = args.value("rotations")) io::write_npy(*rot, {count, body::kNumJoints, 3, 3}, G.data());
        std::cout << "fk: " << count << " frames of " << m.name << " (" << body::body_model_name(m.gender) << ", "
                  << m.source_fps << " fps, " << frames << " frames; first " << first << ", stride " << stride
                  << "), body " << skeleton.describe() << " -> " << out << "\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
