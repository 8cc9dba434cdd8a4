// The smallest streaming loop: a Tracker in the Unity frame (left-handed, Y up, +Z forward), one push per
// rendered frame at 90 Hz, the body read back as world joint positions and local quaternions.
//
//   cpp_stream MODEL.safetensors      (e.g. data/models/tiny_tracker.safetensors: random weights)
#include <cmath>
#include <cstdio>
#include <sparsepose/runtime/tracker.hpp>

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: %s MODEL.safetensors\n", argv[0]);
        return 2;
    }
    using namespace sparsepose::runtime;
    try {
        TrackerOptions options;
        options.frame = Frame::unity;
        options.offsets = DeviceOffsets::vr_estimates();  // headset eyes / controller grips -> SMPL joints
        options.calibration.user_height = 1.70;
        Tracker tracker(argv[1], options);
        for (int i = 0; i < 270; ++i) {  // 3 s at 90 Hz
            const double t = i / 90.0;
            const double yaw = 0.4 * std::sin(t), q[4] = {0, std::sin(0.5 * yaw), 0, std::cos(0.5 * yaw)};
            const double ph[3] = {0, 1.6, 0}, pl[3] = {-0.25, 1.1, 0.3 + 0.1 * std::sin(4 * t)}, pr[3] = {0.25, 1.1, 0.3};
            const BodyPose& body = tracker.push(t, DevicePose::from_quaternion(ph, q), DevicePose::from_quaternion(pl, q),
                                                DevicePose::from_quaternion(pr, q));
            if (!body.valid) continue;
            if (i % 45 == 0)
                std::printf("t=%.2f frames=%lld pelvis=(%.3f, %.3f, %.3f) left wrist=(%.3f, %.3f, %.3f) spine1 q=(%.3f, %.3f, %.3f, %.3f)\n",
                            t, static_cast<long long>(body.frames_seen), body.root_translation[0], body.root_translation[1],
                            body.root_translation[2], body.global_positions[20][0], body.global_positions[20][1],
                            body.global_positions[20][2], body.local_quaternions[3][0], body.local_quaternions[3][1],
                            body.local_quaternions[3][2], body.local_quaternions[3][3]);
        }
    } catch (const sparsepose::Error& e) {
        std::fprintf(stderr, "cpp_stream: %s\n", e.what());
        return 1;
    }
    return 0;
}
