#pragma once
// The body module's rows of the gradient-check table (rotation ops and forward kinematics).
// Each op at a tiny shape and at one above its threading threshold (kRotationMinParallel = 2048
// matrices, kFkMinParallel = 64 frames), so the threaded paths are the ones checked at 2 threads.
#include <vector>

#include "../core/gradcheck_cases.hpp"
#include "forward_kinematics.hpp"
#include "rotation_ops.hpp"

namespace sparsepose::body {

namespace detail {
// Well-conditioned 6D inputs: two columns of a random rotation, scaled by [0.5, 1.5] and perturbed, so
// that neither column is short and they are far from parallel.
inline Tensor<double> random_rot6d(Rng& rng, const Shape& shape) {
    Tensor<double> t(shape);
    const int64_t n = t.numel() / 6;
    for (int64_t i = 0; i < n; ++i) {
        Vec3<double> r(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2));
        Mat3<double> R = axis_angle_to_matrix<double>(r);
        const double s1 = rng.uniform(0.5, 1.5), s2 = rng.uniform(0.5, 1.5);
        for (int k = 0; k < 3; ++k) {
            t[6 * i + k] = s1 * R(k, 0) + 0.2 * rng.uniform(-1, 1);
            t[6 * i + 3 + k] = s2 * R(k, 1) + 0.2 * rng.uniform(-1, 1);
        }
    }
    return t;
}
// Random rotation matrices [..., 3, 3] (FK is polynomial in its inputs, but realistic values keep the
// magnitudes of a real body).
inline Tensor<double> random_rotations(Rng& rng, const Shape& shape) {
    Tensor<double> t(shape);
    const int64_t n = t.numel() / 9;
    for (int64_t i = 0; i < n; ++i) {
        Vec3<double> r(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2));
        Eigen::Map<Mat3<double>>(t.data() + 9 * i) = axis_angle_to_matrix<double>(r);
    }
    return t;
}
}  // namespace detail

inline void add_body_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using sparsepose::detail::make_case;
    using Inputs = std::vector<GradcheckInput>;
    using Vars = std::vector<Var<double>>;

    // rot6d_to_matrix: every layout tiny; columns and rows above the threading threshold.
    for (Rot6dLayout layout : {Rot6dLayout::columns, Rot6dLayout::rows, Rot6dLayout::interleaved}) {
        auto mk = [](Shape s) { return [s](Rng& r) { return Inputs{{"x", detail::random_rot6d(r, s)}}; }; };
        GradcheckFn fn = [layout](const Vars& v) { return rot6d_to_matrix(v[0], layout); };
        std::string name = rot6d_layout_name(layout);
        table.push_back(make_case("rot6d_to_matrix", name + " tiny [2, 6]", mk({2, 6}), fn));
        if (layout != Rot6dLayout::interleaved)
            table.push_back(make_case("rot6d_to_matrix", name + " large [3, 700, 6]", mk({3, 700, 6}), fn));
    }
    table.push_back(make_case("rot6d_to_matrix", "interleaved [2, 3, 22, 6]",
                              [](Rng& r) { return Inputs{{"x", detail::random_rot6d(r, Shape{2, 3, 22, 6})}}; },
                              [](const Vars& v) { return rot6d_to_matrix(v[0], Rot6dLayout::interleaved); }));

    auto rots = [](Shape s) { return [s](Rng& r) { return Inputs{{"R", detail::random_rotations(r, s)}}; }; };
    for (Rot6dLayout layout : {Rot6dLayout::columns, Rot6dLayout::rows, Rot6dLayout::interleaved}) {
        GradcheckFn fn = [layout](const Vars& v) { return matrix_to_rot6d(v[0], layout); };
        table.push_back(make_case("matrix_to_rot6d", std::string(rot6d_layout_name(layout)) + " tiny [2, 3, 3]",
                                  rots({2, 3, 3}), fn));
    }
    table.push_back(make_case("matrix_to_rot6d", "large [3, 700, 3, 3]", rots({3, 700, 3, 3}),
                              [](const Vars& v) { return matrix_to_rot6d(v[0]); }));

    // rotmat_mul: all transpose combinations, both broadcasts, and a large batch. Inputs are general
    // matrices (the op is bilinear; nothing assumes orthogonality).
    auto pair = [](Shape a, Shape b) {
        return [a, b](Rng& r) { return Inputs{{"a", random_tensor(r, a)}, {"b", random_tensor(r, b)}}; };
    };
    for (int ta = 0; ta < 2; ++ta)
        for (int tb = 0; tb < 2; ++tb) {
            GradcheckFn fn = [ta, tb](const Vars& v) { return rotmat_mul(v[0], v[1], ta != 0, tb != 0); };
            std::string lab = std::string("tiny [2, 3, 3]") + (ta ? " a^T" : "") + (tb ? " b^T" : "");
            table.push_back(make_case("rotmat_mul", lab, pair({2, 3, 3}, {2, 3, 3}), fn));
            table.push_back(make_case("rotmat_mul", "broadcast a [3, 3] x [4, 3, 3]" + lab.substr(14),
                                      pair({3, 3}, {4, 3, 3}), fn));
            table.push_back(make_case("rotmat_mul", "broadcast b [2, 2, 3, 3] x [3, 3]" + lab.substr(14),
                                      pair({2, 2, 3, 3}, {3, 3}), fn));
        }
    table.push_back(make_case("rotmat_mul", "large a^T [3, 700, 3, 3]", pair({3, 700, 3, 3}, {3, 700, 3, 3}),
                              [](const Vars& v) { return rotmat_mul(v[0], v[1], true, false); }));
    table.push_back(make_case("rotmat_mul", "large broadcast a [3, 3] x [3, 700, 3, 3]",
                              pair({3, 3}, {3, 700, 3, 3}), [](const Vars& v) { return rotmat_mul(v[0], v[1]); }));

    table.push_back(make_case("rotation_transpose", "tiny [2, 3, 3]", rots({2, 3, 3}),
                              [](const Vars& v) { return rotation_transpose(v[0]); }));
    table.push_back(make_case("rotation_transpose", "large [3, 700, 3, 3]", rots({3, 700, 3, 3}),
                              [](const Vars& v) { return rotation_transpose(v[0]); }));

    // forward_kinematics: rest joints of the neutral body (constant). The combined rows weight both
    // outputs with fixed random tensors, so one backward carries gradients from rotations and positions.
    const Skeleton neutral = Skeleton::make(BodyModel::neutral);
    const double female_betas[3] = {1.2594, -0.7, 0.4};
    const Skeleton female = Skeleton::make(BodyModel::female, female_betas, 3);
    auto fk_in = [](Shape lead, bool with_trans) {
        return [lead, with_trans](Rng& r) {
            Shape sl = lead.appended(kNumJoints).appended(3).appended(3);
            Shape sp = lead.appended(kNumJoints).appended(3);
            Inputs in{{"local", detail::random_rotations(r, sl)}};
            if (with_trans) in.push_back({"trans", random_tensor(r, lead.appended(3))});
            in.push_back({"w_rot", random_tensor(r, sl), false});
            in.push_back({"w_pos", random_tensor(r, sp), false});
            return in;
        };
    };
    auto combined = [](const Skeleton& s, bool with_trans) {
        return [s, with_trans](const Vars& v) {
            FkResult<double> fk = forward_kinematics(v[0], with_trans ? v[1] : Var<double>(), s);
            const size_t w = with_trans ? 2 : 1;
            return add(sum_all(mul(fk.rotations, v[w])), sum_all(mul(fk.positions, v[w + 1])));
        };
    };
    auto positions_only = [](const Skeleton& s) {
        return [s](const Vars& v) { return forward_kinematics(v[0], v[1], s).positions; };
    };
    auto rotations_only = [](const Skeleton& s) {
        return [s](const Vars& v) { return forward_kinematics(v[0], v[1], s).rotations; };
    };
    table.push_back(make_case("forward_kinematics", "tiny positions [1, 22, 3, 3] + trans [1, 3]", fk_in({1}, true),
                              positions_only(neutral)));
    table.push_back(make_case("forward_kinematics", "tiny rotations [1, 22, 3, 3]", fk_in({1}, true),
                              rotations_only(neutral)));
    table.push_back(make_case("forward_kinematics", "tiny both outputs [2, 3, 22, 3, 3] + trans", fk_in({2, 3}, true),
                              combined(neutral, true)));
    table.push_back(make_case("forward_kinematics", "no trans, female betas [2, 22, 3, 3]", fk_in({2}, false),
                              combined(female, false)));
    table.push_back(make_case("forward_kinematics", "large both [2, 40, 22, 3, 3] + trans",
                              fk_in({2, 40}, true), combined(neutral, true)));
    table.push_back(make_case("forward_kinematics", "large positions [2, 40, 22, 3, 3] + trans", fk_in({2, 40}, true),
                              positions_only(female)));
    table.push_back(make_case(
        "forward_kinematics", "6D input [2, 3, 22, 6] + trans",
        [](Rng& r) {
            return Inputs{{"x6", detail::random_rot6d(r, Shape{2, 3, kNumJoints, 6})},
                          {"trans", random_tensor(r, Shape{2, 3, 3})}};
        },
        [neutral](const Vars& v) { return forward_kinematics_6d(v[0], v[1], neutral).positions; }));
}

}  // namespace sparsepose::body
