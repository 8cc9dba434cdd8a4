// Replays an AMASS recording through the tracker as if it were live: the head and wrist joints from FK
// (AMASS Z-up frame, zero device offsets) pushed at 30 fps, and the wall time of each push + reading the
// pose measured. Prints p50 / p90 / max over the frames after a warm-up (the first 60).
//
//   replay_amass MODEL.safetensors|CONFIG.json AMASS.npz [--threads N] [--repeat K]
//
// CONFIG.json (e.g. configs/paper.json, configs/small.json): random-init models of that size instead of a
// model file, for timing only (the latency does not depend on the weights). --repeat K plays the recording
// K times, forwards and backwards in turn (no jump at the turns), with time running on.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/runtime/device_recording.hpp>
#include <sparsepose/data/resample.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/runtime/tracker.hpp>

int main(int argc, char** argv) {
    using namespace sparsepose;
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s MODEL.safetensors AMASS.npz [--threads N] [--repeat K]\n", argv[0]);
        return 2;
    }
    int threads = 1, repeat = 1;
    for (int i = 3; i + 1 < argc; i += 2) {
        if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[i + 1]);
        else if (!std::strcmp(argv[i], "--repeat")) repeat = std::atoi(argv[i + 1]);
        else { std::fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
    }
    if (threads < 1 || repeat < 1) { std::fprintf(stderr, "--threads and --repeat must be >= 1\n"); return 2; }
    try {
        set_num_threads(threads);
        runtime::TrackerOptions options;
        options.frame = runtime::Frame::amass;  // the file's own Z-up frame
        const std::string model_arg = argv[1];
        const bool random_init = model_arg.size() > 5 && model_arg.compare(model_arg.size() - 5, 5, ".json") == 0;
        std::unique_ptr<model::SequenceModel<float>> seq;
        std::unique_ptr<model::SparseMotionEncoder<float>> enc;
        model::Config cfg;
        runtime::ModelBundle bundle;
        if (random_init) {
            cfg = model::read_config(model_arg);
            seq = std::make_unique<model::SequenceModel<float>>(cfg);
            if (cfg.model.sequence.motion_embedding) enc = std::make_unique<model::SparseMotionEncoder<float>>(cfg);
            bundle = runtime::borrow_model_bundle(*seq, cfg, enc.get(), enc ? &cfg : nullptr);
        } else {
            bundle = runtime::load_model_bundle(model_arg);
        }
        runtime::Tracker tracker(bundle, options);
        // The devices a headset and controllers on the head and wrists would report in the amass frame
        // (runtime/device_recording.hpp: not the raw joint rotations, whose local axes are the body's).
        const std::vector<runtime::DeviceSample> samples = runtime::amass_device_samples(argv[2], tracker.bundle().skeleton);
        const auto n = static_cast<int64_t>(samples.size());
        std::vector<double> ms;
        ms.reserve(static_cast<size_t>(n * repeat));
        double sink = 0;
        for (int r = 0; r < repeat; ++r) {
            for (int64_t i = 0; i < n; ++i) {
                const int64_t f = r % 2 == 0 ? i : n - 1 - i;  // forwards, then backwards
                const runtime::DevicePose* d = samples[static_cast<size_t>(f)].device;
                const double t = static_cast<double>(r * n + i) / runtime::kModelFps;
                const auto t0 = std::chrono::steady_clock::now();
                const runtime::BodyPose& p = tracker.push(t, d[0], d[1], d[2]);
                sink += p.global_positions[10][2];  // read the pose
                const auto t1 = std::chrono::steady_clock::now();
                if (r * n + i >= 60) ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
            }
        }
        if (ms.empty()) { std::fprintf(stderr, "replay_amass: too few frames (%lld)\n", static_cast<long long>(n)); return 1; }
        std::sort(ms.begin(), ms.end());
        auto q = [&ms](double f) { return ms[static_cast<size_t>(f * static_cast<double>(ms.size() - 1))]; };
        std::printf("%s: %lld frames x %d, %d thread(s): push+read p50 %.3f ms  p90 %.3f ms  max %.3f ms  (checksum %.3f)\n",
                    argv[2], static_cast<long long>(n), repeat, threads, q(0.5), q(0.9), ms.back(), sink);
    } catch (const Error& e) {
        std::fprintf(stderr, "replay_amass: %s\n", e.what());
        return 1;
    }
    return 0;
}
