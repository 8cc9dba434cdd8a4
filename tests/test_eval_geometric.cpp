// eval/geometric_features.hpp against the features AIST++'s own code computed (aist_plusplus/features/
// manual.py, extract_manual_features, run on the same windows; tests/data/geometric/README.md), and against
// simple motions whose relations are known by construction.
#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/eval/geometric_features.hpp>
#include <sparsepose/eval/kinetic_features.hpp>
#include <sparsepose/io/npy.hpp>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace test_eval_geometric {
using namespace sparsepose_test;
using namespace sparsepose;

// The first window of the fixture, translated by v (m/s) over time at `fps`.
std::vector<double> translated(const std::vector<double>& window, int64_t W, double fps, const double v[3], bool freeze) {
    std::vector<double> p(window);
    for (int64_t t = 0; t < W; ++t)
        for (int j = 0; j < 22; ++j)
            for (int k = 0; k < 3; ++k) {
                const size_t i = static_cast<size_t>((t * 22 + j) * 3 + k);
                if (freeze) p[i] = window[static_cast<size_t>(j * 3 + k)];  // frame 0's pose, held
                p[i] += v[k] * static_cast<double>(t) / fps;
            }
    return p;
}
}  // namespace test_eval_geometric

TEST_CASE("geometric features: equal to AIST++'s extract_manual_features on five real 120 fps windows") {
    const sparsepose::io::NpyArray w = sparsepose::io::read_npy((sparsepose_test::test_data_dir() / "geometric" / "windows.npy").string());
    const sparsepose::io::NpyArray e = sparsepose::io::read_npy((sparsepose_test::test_data_dir() / "geometric" / "expected_features.npy").string());
    REQUIRE(w.shape == std::vector<int64_t>{5, 60, 22, 3});
    REQUIRE(e.shape == std::vector<int64_t>{5, 32});
    const std::vector<double> pos = w.to_double(), expected = e.to_double();
    int nonzero = 0;
    for (int64_t k = 0; k < 5; ++k) {
        CAPTURE(k);
        // 120 fps: the reference divides velocities by 1/120 s whatever the rate, so this is where both agree.
        const Eigen::VectorXd f = sparsepose::eval::geometric_features(pos.data() + k * 60 * 66, 60, 120.0);
        REQUIRE(f.size() == 32);
        for (int d = 0; d < 32; ++d) {
            CAPTURE(d);
            CHECK(f[d] == doctest::Approx(expected[static_cast<size_t>(k * 32 + d)]).epsilon(1e-6));
            nonzero += f[d] > 0;
        }
    }
    CHECK(nonzero > 60);  // the windows exercise most relations, not only the zero ones
}

TEST_CASE("geometric features: a held pose has no velocity relation; a fast translation only the speed ones") {
    const sparsepose::io::NpyArray w = sparsepose::io::read_npy((sparsepose_test::test_data_dir() / "geometric" / "windows.npy").string());
    const std::vector<double> all = w.to_double();
    const std::vector<double> first(all.begin(), all.begin() + 60 * 66);
    const double still[3] = {0, 0, 0}, fast[3] = {0, 0, 2.0};  // 2 m/s > 2.5 humerus lengths (0.64 m) per second
    const Eigen::VectorXd held = sparsepose::eval::geometric_features(test_eval_geometric::translated(first, 60, 30, still, true).data(), 60, 30);
    const Eigen::VectorXd moved = sparsepose::eval::geometric_features(test_eval_geometric::translated(first, 60, 30, fast, true).data(), 60, 30);
    // Velocity relations: 0, 1 (hands forward), 4, 5 (chest up), 9-11 (hands relative), 12, 13, 21, 22, 31 (fast).
    for (int d : {0, 1, 4, 5, 9, 10, 11, 12, 13, 21, 22, 31}) {
        CAPTURE(d);
        CHECK(held[d] == 0.0);
    }
    // The whole body moving together: every joint fast, no relative motion; the pose relations unchanged.
    for (int d : {12, 13, 21, 22, 31}) CHECK(moved[d] == 1.0);
    for (int d : {0, 1, 4, 5, 9, 10, 11}) CHECK(moved[d] == 0.0);
    for (int d : {2, 3, 6, 7, 8, 14, 15, 16, 17, 18, 19, 20, 23, 24, 25, 26, 27, 28, 29, 30}) {
        CAPTURE(d);
        CHECK(moved[d] == held[d]);
        CHECK((held[d] == 0.0 || held[d] == 1.0));  // a held pose: each relation holds in all frames or none
    }
}

TEST_CASE("geometric features: lying down; a relation in half of the frames; bad input") {
    // Standing: the trunk (neck -> root) points down, so "lying" (trunk 70-110 degrees from up) is off;
    // the same pose turned 90 degrees about x (y -> z) lies.
    const sparsepose::io::NpyArray w = sparsepose::io::read_npy((sparsepose_test::test_data_dir() / "geometric" / "windows.npy").string());
    const std::vector<double> all = w.to_double();
    std::vector<double> stand(all.begin(), all.begin() + 2 * 66), lie(stand);
    for (size_t i = 0; i < lie.size(); i += 3) {
        const double y = stand[i + 1], z = stand[i + 2];
        lie[i + 1] = -z;
        lie[i + 2] = y;
    }
    CHECK(sparsepose::eval::geometric_features(stand.data(), 2, 30)[28] == 0.0);
    CHECK(sparsepose::eval::geometric_features(lie.data(), 2, 30)[28] == 1.0);
    // Frames 0-2 standing, 3-4 lying: the relation holds in frames 3 and 4 of the four frames 1 .. 4.
    std::vector<double> both;
    for (int f = 0; f < 5; ++f) both.insert(both.end(), (f < 3 ? stand : lie).begin(), (f < 3 ? stand : lie).begin() + 66);
    CHECK(sparsepose::eval::geometric_features(both.data(), 5, 30)[28] == doctest::Approx(0.5));
    CHECK_THROWS_WITH(sparsepose::eval::geometric_features(stand.data(), 1, 30), doctest::Contains("at least 2 frames"));
    CHECK_THROWS_WITH(sparsepose::eval::geometric_features(stand.data(), 2, 0), doctest::Contains("fps must be positive"));
}
