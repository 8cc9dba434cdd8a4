// bench_fk: speed of forward kinematics and the 6D conversion, at 1 and 2 threads.
//
//   bench_fk [--reps N] [--frames F]
//
// Rows (median of N repetitions, default 9; F frames per call, default 1920 = a batch of 32 windows of
// 60 frames):
//   fk plain double / float          forward_kinematics over raw arrays (22 joints per frame)
//   fk axis-angle double             forward_kinematics_axis_angle (Rodrigues + FK), what `sparsepose fk` runs
//   fk op float fwd / fwd+bwd        the fused differentiable op (positions and rotations), recording
//   rot6d op float fwd+bwd           rot6d_to_matrix on [F, 22, 6]
// Figures are frames per second and microseconds per call. A shared 2-vCPU VM is noisy: check `uptime`.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include <sparsepose/body/forward_kinematics.hpp>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/core/rng.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(fk)
namespace sp = sparsepose;
namespace body = sparsepose::body;

namespace {

double median_seconds(int reps, const std::function<void()>& f) {
    f();  // warm-up
    std::vector<double> t;
    for (int r = 0; r < reps; ++r) {
        auto a = std::chrono::steady_clock::now();
        f();
        auto b = std::chrono::steady_clock::now();
        t.push_back(std::chrono::duration<double>(b - a).count());
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

void row(const char* name, int threads, int64_t frames, double s) {
    std::printf("%-28s %7d %12.0f %12.1f\n", name, threads, frames / s, s * 1e6);
}

}  // namespace

int main(int argc, char** argv) {
    int reps = 9;
    int64_t frames = 1920;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (!std::strcmp(argv[i], "--reps")) reps = std::atoi(argv[i + 1]);
        else if (!std::strcmp(argv[i], "--frames")) frames = std::atoll(argv[i + 1]);
        else {
            std::fprintf(stderr, "usage: bench_fk [--reps N] [--frames F]\n");
            return 2;
        }
    }
    if (reps < 1 || frames < 1) {
        std::fprintf(stderr, "bench_fk: --reps and --frames must be positive\n");
        return 2;
    }
    sp::Rng rng(1);
    const int J = body::kNumJoints;
    std::vector<double> aa(static_cast<size_t>(frames * 3 * J)), trans(static_cast<size_t>(frames * 3));
    for (auto& v : aa) v = rng.uniform(-1, 1);
    for (auto& v : trans) v = rng.uniform(-1, 1);
    std::vector<double> L(static_cast<size_t>(frames * 9 * J)), G(L.size()), P(static_cast<size_t>(frames * 3 * J));
    for (int64_t i = 0; i < frames * J; ++i) body::axis_angle_to_matrix<double>(aa.data() + 3 * i, L.data() + 9 * i);
    std::vector<float> Lf(L.begin(), L.end()), Gf(L.size()), Pf(P.size()), tf(trans.begin(), trans.end());
    const body::Skeleton s = body::Skeleton::make(body::BodyModel::neutral);
    const sp::Tensor<double> rest = s.tensor<double>();
    const sp::Tensor<float> restf = s.tensor<float>();
    sp::Tensor<float> Lt(sp::Shape{frames, J, 3, 3}), tt(sp::Shape{frames, 3}), x6(sp::Shape{frames, J, 6});
    std::copy(Lf.begin(), Lf.end(), Lt.data());
    std::copy(tf.begin(), tf.end(), tt.data());
    for (int64_t i = 0; i < frames * J; ++i) body::matrix_to_rot6d<float>(Lf.data() + 9 * i, x6.data() + 6 * i);
    sp::Tensor<float> wr(sp::Shape{frames, J, 3, 3}), wp(sp::Shape{frames, J, 3});
    wr.fill(0.5f);
    wp.fill(0.25f);

    std::printf("bench_fk: %lld frames per call, median of %d\n", static_cast<long long>(frames), reps);
    std::printf("%-28s %7s %12s %12s\n", "what", "threads", "frames/s", "us/call");
    for (int threads : {1, 2}) {
        sp::set_num_threads(threads);
        row("fk plain double", threads, frames, median_seconds(reps, [&] {
                body::forward_kinematics<double>(L.data(), trans.data(), frames, rest.data(), G.data(), P.data());
            }));
        row("fk plain float", threads, frames, median_seconds(reps, [&] {
                body::forward_kinematics<float>(Lf.data(), tf.data(), frames, restf.data(), Gf.data(), Pf.data());
            }));
        row("fk axis-angle double", threads, frames, median_seconds(reps, [&] {
                body::forward_kinematics_axis_angle<double>(aa.data(), 3 * J, trans.data(), frames, rest.data(), G.data(),
                                                            P.data());
            }));
        row("fk op float fwd", threads, frames, median_seconds(reps, [&] {
                sp::NoGradGuard ng;
                auto r = body::forward_kinematics(sp::Var<float>::constant(Lt), sp::Var<float>::constant(tt), s);
            }));
        row("fk op float fwd+bwd", threads, frames, median_seconds(reps, [&] {
                auto l = sp::Var<float>::leaf(Lt);
                auto t = sp::Var<float>::leaf(tt);
                auto r = body::forward_kinematics(l, t, s);
                auto loss = sp::add(sp::sum_all(sp::mul(r.rotations, sp::Var<float>::constant(wr))),
                                    sp::sum_all(sp::mul(r.positions, sp::Var<float>::constant(wp))));
                sp::backward(loss);
            }));
        row("rot6d op float fwd+bwd", threads, frames, median_seconds(reps, [&] {
                auto x = sp::Var<float>::leaf(x6);
                auto R = body::rot6d_to_matrix(x);
                sp::backward(sp::sum_all(sp::mul(R, sp::Var<float>::constant(wr))));
            }));
    }
    return 0;
}

SPARSEPOSE_BENCH_END(fk)
