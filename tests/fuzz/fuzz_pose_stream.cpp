// The JSON pose stream reader (io/pose_stream.hpp PoseStreamReader) as the viewer reads `track` output:
// runtime/viewer_inputs.hpp viewer_motion_from_pose_stream_text (header, frames, frame mapping, time
// steps), then the page.
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/runtime/viewer_inputs.hpp>

#include "fuzz_common.hpp"

SPARSEPOSE_FUZZ_TARGET(pose_stream) {
    return sparsepose_fuzz::fuzz_run([&] {
        const auto m = sparsepose::runtime::viewer_motion_from_pose_stream_text(
            std::string(reinterpret_cast<const char*>(data), size), "fuzz.jsonl");
        (void)sparsepose::io::viewer_html(sparsepose::io::match_viewer_motions(m, m), "fuzz");
    });
}
