#pragma once
// sparsepose fk: forward kinematics of an AMASS file's own frames (native rate, AMASS Z-up frame, no
// resampling, frame change or grounding) to .npy joint positions and, optionally, global rotations.
#include <iostream>
#include <optional>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/motion_fk.hpp>
#include <sparsepose/io/npy.hpp>
#include <string>
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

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

        const std::optional<std::string> sequence = args.value("sequence");
        const data::AmassFileInfo info = data::inspect_amass(input);
        if (info.kind == data::AmassFileKind::mosh_pack && !sequence)
            throw UsageError(input + " is a MoSh pack of " + std::to_string(info.sequences.size()) +
                             " sequences; choose one with --sequence NAME (e.g. '" +
                             (info.sequences.empty() ? std::string("?") : info.sequences.front()) + "')");
        if ((info.kind == data::AmassFileKind::smplh || info.kind == data::AmassFileKind::smpl) && sequence)
            throw UsageError("--sequence is for MoSh packs; " + input + " holds a single sequence");
        const data::Motion m = data::load_motion_file(input, sequence, "fk");
        const body::Skeleton skeleton = data::motion_skeleton(body_choice, m, "fk");
        const data::SourceFramesFk fk =
            data::source_frames_fk(m, skeleton, first, args.value("count") ? args.integer("count", 0) : -1, stride, input);
        const int64_t count = fk.count;
        io::write_npy(out, {count, body::kNumJoints, 3}, fk.joints.data());
        if (auto rot = args.value("rotations")) io::write_npy(*rot, {count, body::kNumJoints, 3, 3}, fk.rotations.data());
        std::cout << "fk: " << count << " frames of " << m.name << " (" << body::body_model_name(m.gender) << ", "
                  << m.source_fps << " fps, " << m.frames() << " frames; first " << first << ", stride " << stride
                  << "), body " << skeleton.describe() << " -> " << out << "\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
