#pragma once
// sparsepose track: runs the streaming tracker (runtime/tracker.hpp) over a recorded device stream (a CSV,
// docs/track_input.md, or the head / wrists of an AMASS file) and writes the body of every 30 fps tick as a
// BVH (internal Y-up frame) or a JSON pose stream (the input's frame): runtime/pose_recorder.hpp does the work.
#include <iostream>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/runtime/device_recording.hpp>
#include <sparsepose/runtime/pose_recorder.hpp>
#include <sparsepose/runtime/tracker.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "device_options.hpp"

namespace sparsepose::cli {

namespace detail {
inline bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
}  // namespace detail

inline Command track_command() {
    Command c;
    c.name = "track";
    c.summary = "run the streaming tracker over a recorded device stream (CSV or AMASS .npz) to BVH / JSON lines";
    c.help =
        "usage: sparsepose track --model MODEL.safetensors --input SIGNALS.csv|AMASS.npz|PACK.npz:SEQ --out OUT.bvh|OUT.jsonl\n"
        "                        [--frame openxr|unity|amass|internal] [--offsets none|vr] [--floor M]\n"
        "                        [--user-height M] [--threads N] [--precision fp32|bf16] [--quiet]\n"
        "\n"
        "Pushes every sample of the input through runtime::Tracker as a live stream would (timestamps as\n"
        "recorded, resampled to the model's 30 fps) and writes the body of every 30 fps tick.\n"
        "\n"
        "  --model FILE      a tracker model (`sparsepose export`)\n"
        "  --input FILE      a CSV of device poses (docs/track_input.md), an AMASS .npz, or PACK.npz:SEQ (one\n"
        "                    sequence of a MoSh pack): the devices a headset and controllers on the head and\n"
        "                    wrist joints would report (model body, amass frame, 30 fps; as eval's inputs)\n"
        "  --frame F         the input's coordinate frame; required for a CSV; an .npz is always amass\n"
        "  --offsets O       device-to-joint offsets: none, or vr (the documented headset / controller\n"
        "                    estimates, docs/tracker.md); default vr for openxr and unity, none otherwise\n"
        "  --floor M         up-coordinate of the floor in the input's frame (default 0)\n"
        "  --user-height M   the user's height in meters: scales the skeleton (default 0: the model body)\n"
        "  --out FILE        .bvh: BVH in the internal Y-up frame, meters, 30 fps, the (scaled) SMPL skeleton\n"
        "                    (docs/bvh.md); .jsonl: a JSON pose stream in the input's frame (docs/pose_stream.md)\n"
        "  --threads N       threads of the model (default: all)\n"
        "  --precision P     fp32 (default) or bf16: the sparse encoder's weight products in bfloat16 with\n"
        "                    float32 sums, on a CPU with AVX512_BF16 (an error without it); a paper-size frame\n"
        "                    in about 0.6 x the fp32 time (bench/README.md); accuracy: docs/tracker.md\n"
        "  --quiet           no summary line\n"
        "\n"
        "exit: 0 written, 2 bad usage or input (the message names the file, line and column of a bad CSV)\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"model", "input", "out", "frame", "offsets", "floor", "user-height", "threads", "precision"},
                  {"quiet"});
        if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional()[0] + "'");
        const std::string model_path = args.required("model");
        const std::string input = args.required("input");
        const std::string out = args.required("out");
        const bool bvh = detail::ends_with(out, ".bvh");
        if (!bvh && !detail::ends_with(out, ".jsonl"))
            throw UsageError("--out must end in .bvh or .jsonl, got '" + out + "'");
        const bool npz = runtime::is_motion_input(input);
        runtime::TrackerOptions o;
        if (npz) {
            if (args.value("frame") && *args.value("frame") != "amass")
                throw UsageError("--frame: an AMASS .npz input is in the amass frame, got '" + *args.value("frame") + "'");
            o.frame = runtime::Frame::amass;
        } else {
            o.frame = frame_option(args, " for a CSV input");
        }
        const std::string offsets = offsets_option(args, o.frame);
        o.offsets = runtime::parse_device_offsets(offsets);
        o.calibration.floor_height = args.number("floor", 0.0);
        o.calibration.user_height = args.number("user-height", 0.0);
        if (args.value("threads")) {
            const long long th = args.integer("threads", 1);
            if (th < 1) throw UsageError("--threads must be positive, got " + std::to_string(th));
            set_num_threads(static_cast<int>(th));
        }

        o.precision = kernels::parse_precision(args.value_or("precision", "fp32"), "--precision");
        runtime::Tracker tracker(model_path, o);
        const std::vector<runtime::DeviceSample> samples =
            npz ? runtime::amass_device_samples(input, tracker.bundle().skeleton) : runtime::read_device_csv(input);
        runtime::PoseRecorder recorder(o.frame);
        recorder.attach(tracker);
        const runtime::ReplayReport r = runtime::replay_recording(tracker, samples, input);
        std::cerr << runtime::tracker_warning_report(r.warnings, "track " + input + ": ");
        if (bvh) recorder.write_bvh(out, tracker.bundle().skeleton, tracker.scale());
        else recorder.write_pose_stream(out);
        if (!args.flag("quiet"))
            std::cout << "track: " << r.samples << " samples (" << r.rejected_times << " timestamps rejected; held head "
                      << r.held[0] << ", left " << r.held[1] << ", right " << r.held[2] << ") -> " << r.frames
                      << " frames at 30 fps -> " << out << " (frame " << runtime::frame_name(o.frame) << ", offsets "
                      << offsets << ", scale " << tracker.scale() << ", " << kernels::precision_name(o.precision) << "); push p50 " << r.push_ms_quantile(0.5) << " ms\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
