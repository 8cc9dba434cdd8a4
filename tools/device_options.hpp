#pragma once
// The device-stream options `sparsepose track` and `sparsepose devices` share: --frame and --offsets.
#include <sparsepose/core/error.hpp>
#include <sparsepose/runtime/calibration.hpp>
#include <sparsepose/runtime/coordinates.hpp>
#include <string>

#include "cli.hpp"

namespace sparsepose::cli {

// --frame F (required: `what_needs_it` says for what, in the usage error).
inline runtime::Frame frame_option(const Args& args, const std::string& what_needs_it) {
    if (!args.value("frame")) throw UsageError("missing required option --frame (openxr, unity, amass or internal)" + what_needs_it);
    try {
        return runtime::parse_frame(*args.value("frame"));
    } catch (const Error& e) {
        throw UsageError(std::string("--frame: ") + e.what());
    }
}

// --offsets none|vr; the default is vr for the headset frames (openxr, unity), none otherwise.
inline std::string offsets_option(const Args& args, runtime::Frame frame) {
    const bool vr_frame = frame == runtime::Frame::openxr || frame == runtime::Frame::unity;
    const std::string offsets = args.value_or("offsets", vr_frame ? "vr" : "none");
    if (offsets != "none" && offsets != "vr") throw UsageError("--offsets must be none or vr, got '" + offsets + "'");
    return offsets;
}

}  // namespace sparsepose::cli
