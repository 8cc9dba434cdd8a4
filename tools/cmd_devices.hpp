#pragma once
// sparsepose devices: the device stream (headset + two controllers) a motion would have produced, as a device
// CSV in a caller frame (runtime/device_recording.hpp: motion_device_samples, write_motion_devices_csv).
#include <iostream>
#include <sparsepose/body/skeleton.hpp>
#include <sparsepose/runtime/device_recording.hpp>
#include <string>

#include "body_option.hpp"
#include "cli.hpp"
#include "device_options.hpp"

namespace sparsepose::cli {

inline Command devices_command() {
    Command c;
    c.name = "devices";
    c.summary = "write the headset / controller stream of an AMASS motion as a device CSV in a caller frame";
    c.help =
        "usage: sparsepose devices INPUT.npz|PACK.npz:SEQ --frame openxr|unity|amass|internal --out DEVICES.csv\n"
        "                          [--offsets none|vr] [--floor M] [--fps F] [--body neutral|male|female] [--quiet]\n"
        "\n"
        "Writes what a headset and two controllers on the motion's head and wrist joints would have reported\n"
        "(docs/tracker.md: frames, offsets): the body of `sparsepose prepare` (whole-body Z-up -> Y-up change,\n"
        "FK), the device offsets applied inversely, mapped to --frame, timestamps at the file's own rate.\n"
        "`sparsepose track --input DEVICES.csv --frame F --offsets O` then gives the body `track INPUT.npz` gives.\n"
        "\n"
        "  --frame F     the caller frame of the CSV (required)\n"
        "  --offsets O   none, or vr (the documented headset / controller estimates); default vr for openxr and\n"
        "                unity, none otherwise (as `sparsepose track`)\n"
        "  --floor M     the floor's up-coordinate in that frame (default 0)\n"
        "  --fps F       resample to F (default 0: the file's own rate)\n"
        "  --body B      the body of FK (default neutral, beta = 0: the body of the bundled models)\n"
        "  --out FILE    the CSV to write (docs/track_input.md)\n"
        "\n"
        "exit: 0 written, 2 bad usage or input\n";
    c.run = [](const std::vector<std::string>& argv) -> int {
        Args args(argv, {"frame", "offsets", "floor", "fps", "body", "out"}, {"quiet"});
        if (args.positional().size() != 1) throw UsageError("expected one INPUT.npz (or PACK.npz:SEQUENCE)");
        const std::string input = args.positional()[0];
        if (!runtime::is_motion_input(input)) throw UsageError("INPUT must be an .npz or PACK.npz:SEQUENCE, got '" + input + "'");
        const std::string out = args.required("out");
        runtime::MotionDeviceOptions o;
        o.frame = frame_option(args, "");
        const std::string offsets = offsets_option(args, o.frame);
        o.offsets = runtime::parse_device_offsets(offsets);
        o.floor_height = args.number("floor", 0.0);
        o.fps = args.number("fps", 0.0);
        if (!(o.fps >= 0)) throw UsageError("--fps must be >= 0");
        const body::BodyModel b = body_option(args);
        const auto s = runtime::write_motion_devices_csv(input, out, body::Skeleton::make(b), o, offsets);
        if (!args.flag("quiet"))
            std::cout << "devices: " << input << " -> " << s.size() << " samples -> " << out << " (frame "
                      << runtime::frame_name(o.frame) << ", offsets " << offsets << ")\n";
        return kExitOk;
    };
    return c;
}

}  // namespace sparsepose::cli
