// The viewer's inputs of runtime/viewer_inputs.hpp: a pose stream in any frame comes back in the internal
// frame; an AMASS file gives the joints the tracker's devices were made from (the head and wrist devices
// of `track A.npz` are those joints); bad inputs are errors naming the file.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include <sparsepose/body/skeleton.hpp>
#include <sparsepose/runtime/viewer_inputs.hpp>

#include "test_util.hpp"

namespace test_runtime_viewer_inputs {
using namespace sparsepose;
using namespace sparsepose_test;

const std::string kCmu = (source_dir() / "data" / "amass_smplh" / "skel__CMU_01_01.npz").string();

void write_text(const std::string& path, const std::string& text) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f << text;
}

TEST_CASE("viewer inputs: a pose stream in the openxr / unity / amass frame is shown in the internal frame") {
    const body::Skeleton skeleton = body::Skeleton::make(body::BodyModel::neutral);
    const io::ViewerMotion truth = runtime::viewer_motion_from_motion_input(kCmu, skeleton);
    REQUIRE(truth.frames > 10);
    const std::string dir = fresh_temp_dir("viewer_inputs", "stream");
    for (const runtime::Frame frame : {runtime::Frame::openxr, runtime::Frame::unity, runtime::Frame::amass,
                                       runtime::Frame::internal}) {
        CAPTURE(runtime::frame_name(frame));
        // The truth's first 10 frames written as a pose stream in `frame` (p = C^T p_internal).
        const runtime::FrameMap map(frame);
        std::ostringstream text;
        io::PoseStreamWriter w(text, runtime::frame_name(frame));
        for (int64_t f = 0; f < 10; ++f) {
            io::PoseFrame p;
            p.time = static_cast<double>(f) / 30.0;
            for (int j = 0; j < body::kNumJoints; ++j)
                map.position_from_internal(&truth.positions[static_cast<size_t>((f * body::kNumJoints + j) * 3)],
                                           p.global_positions[static_cast<size_t>(j)].data());
            p.local_quaternions.fill({0, 0, 0, 1});
            w.write(p);
        }
        const std::string path = dir + "/" + runtime::frame_name(frame) + ".jsonl";
        write_text(path, text.str());
        const io::ViewerMotion m = runtime::load_viewer_input(path, io::ViewerRole::pred, {}, skeleton);
        CHECK(m.frames == 10);
        CHECK(m.fps == doctest::Approx(30.0));
        CHECK(m.joints() == body::kNumJoints);
        double worst = 0;
        for (size_t i = 0; i < m.positions.size(); ++i) worst = std::max(worst, std::abs(m.positions[i] - truth.positions[i]));
        CHECK(worst < 1e-12);
    }
}

TEST_CASE("viewer inputs: an AMASS file's joints are the ones the tracker's devices come from") {
    const body::Skeleton skeleton = body::Skeleton::make(body::BodyModel::neutral);
    const io::ViewerMotion m = runtime::load_viewer_input(kCmu, io::ViewerRole::truth, {}, skeleton);
    const std::vector<runtime::DeviceSample> devices = runtime::amass_device_samples(kCmu, skeleton);
    REQUIRE(static_cast<int64_t>(devices.size()) == m.frames);
    CHECK(m.fps == doctest::Approx(30.0));
    const runtime::FrameMap amass(runtime::Frame::amass);
    double worst = 0;
    for (int64_t f = 0; f < m.frames; ++f)
        for (int k = 0; k < 3; ++k) {
            double p[3];
            amass.position_to_internal(devices[static_cast<size_t>(f)].device[k].position, p);
            const size_t j = static_cast<size_t>(f * body::kNumJoints + body::kTrackedJoints[k]);
            for (int a = 0; a < 3; ++a) worst = std::max(worst, std::abs(p[a] - m.positions[3 * j + static_cast<size_t>(a)]));
        }
    CHECK(worst < 1e-9);
    // An eval prediction file is still read as one (its true_joints), not as an AMASS file.
    const std::string pred = (test_data_dir() / "viewer" / "predictions.npz").string();
    const io::ViewerMotion p = runtime::load_viewer_input(pred, io::ViewerRole::truth, {}, skeleton);
    CHECK(p.source == pred + ":true_joints");
}

TEST_CASE("viewer inputs: bad pose streams and motion files are errors naming the file") {
    const body::Skeleton skeleton = body::Skeleton::make(body::BodyModel::neutral);
    const std::string dir = fresh_temp_dir("viewer_inputs", "bad");
    auto message = [&](const std::string& spec) {
        try {
            runtime::load_viewer_input(spec, io::ViewerRole::pred, {}, skeleton);
        } catch (const Error& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    };
    std::ostringstream one;
    {
        io::PoseStreamWriter w(one, "openxr");
        io::PoseFrame p;
        p.local_quaternions.fill({0, 0, 0, 1});
        w.write(p);
        w.write(p);  // the same time again
    }
    write_text(dir + "/repeated.jsonl", one.str());
    CHECK(has(message(dir + "/repeated.jsonl"), "repeated.jsonl: frame 1 has time 0, not after 0"));
    std::ostringstream header_only;
    { io::PoseStreamWriter w(header_only, "unity"); }
    write_text(dir + "/empty.jsonl", header_only.str());
    CHECK(has(message(dir + "/empty.jsonl"), "empty.jsonl: no frames after the header"));
    std::string bad_frame = header_only.str();
    bad_frame.replace(bad_frame.find("\"unity\""), 7, "\"z_down\"");
    write_text(dir + "/frame.jsonl", bad_frame);
    CHECK(has(message(dir + "/frame.jsonl"), "unknown coordinate frame 'z_down'"));
    CHECK(has(message(dir + "/missing.jsonl"), "missing.jsonl"));
    CHECK(has(message(kCmu + ":no_such_sequence"), "skel__CMU_01_01.npz"));
    // An .npz that is neither a prediction file nor an AMASS file.
    const std::string weights = (source_dir() / "data" / "clip_example.safetensors").string();
    CHECK(has(message(weights), "expected a .bvh"));
}
}  // namespace test_runtime_viewer_inputs
