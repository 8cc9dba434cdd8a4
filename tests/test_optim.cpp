// Optimizers, schedules and clipping. Expected values: hand derivations (noted at each check), the plain
// per-tensor reference adam_reference_step (PyTorch 1.13's _single_tensor_adam(w) written out), and
// self-consistency (resume == uninterrupted, 1 thread == 2 threads). PyTorch parity itself is checked by
// test_fixtures_tool / `sparsepose fixtures` on the adam, adam_l2, adamw, steplr, cosine_lr and
// clip_grad_norm fixtures.
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/io/weights.hpp>
#include <sparsepose/optim/adam.hpp>
#include <sparsepose/optim/clip_grad.hpp>
#include <sparsepose/optim/lr_schedule.hpp>
#include "test_util.hpp"

namespace test_optim {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::optim;
namespace fs = std::filesystem;

namespace {

struct TempDir {
    fs::path path;
    TempDir() {
        path = fs::temp_directory_path() / ("sparsepose_test_optim_" + std::to_string(std::rand()) + "_" +
                                            std::to_string(reinterpret_cast<uintptr_t>(this)));
        fs::create_directories(path);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
    std::string file(const std::string& name) const { return (path / name).string(); }
};

// A store with a few parameters; `big` makes the total cross kParallelElements so the threaded path runs.
template <class T>
void build(nn::ParameterStore<T>& s, bool big) {
    s.add("enc.weight", big ? Shape{300, 250} : Shape{4, 3});
    s.add("enc.bias", Shape{7});
    s.add("frozen.weight", Shape{5, 2});
    s.add("empty", Shape{0});
    s.add("dec.weight", big ? Shape{97, 101} : Shape{3, 3});
    s.finalize();
    s.set_trainable("frozen.", false);
}

template <class T>
void randomize(Tensor<T>& t, Rng& rng, double scale) {
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<T>(scale * rng.normal());
}

// Equal up to a few ulps: the kernel and the reference evaluate the same expressions, but a compiler may
// contract a * b + c into an FMA in one loop and not the other (GCC's default -ffp-contract=fast).
template <class T>
bool close_ulps(const Tensor<T>& a, const Tensor<T>& b) {
    if (a.shape() != b.shape()) return false;
    for (int64_t i = 0; i < a.numel(); ++i)
        if (!(std::abs(a[i] - b[i]) <= T(16) * std::numeric_limits<T>::epsilon() * std::max(T(1), std::abs(b[i]))))
            return false;
    return true;
}

template <class T>
bool same_bits(const Tensor<T>& a, const Tensor<T>& b) {
    return a.numel() == b.numel() &&
           std::memcmp(a.data(), b.data(), static_cast<size_t>(a.numel()) * sizeof(T)) == 0;
}

}  // namespace

TEST_CASE_TEMPLATE("Adam/AdamW over the flat store == the per-tensor reference (up to FMA contraction); frozen untouched",
                   T, float, double) {
    for (bool decoupled : {false, true}) {
        CAPTURE(decoupled);
        set_num_threads(2);
        nn::ParameterStore<T> s;
        build(s, true);
        Rng rng(7);
        randomize(s.values(), rng, 1.0);
        AdamOptions o = decoupled ? adamw_options(3e-3, 0.05) : adam_options(3e-3, 0.02);
        Adam<T> opt(s, o);
        // The reference state, per parameter.
        std::map<std::string, std::array<Tensor<T>, 3>> ref;  // p, m, v
        for (auto& p : s.entries()) ref[p.name] = {p.value.clone(), Tensor<T>(p.shape()), Tensor<T>(p.shape())};
        const Tensor<T> frozen_before = s.get("frozen.weight").value.clone();
        for (int step = 1; step <= 4; ++step) {
            randomize(s.grads(), rng, 0.5);
            if (step == 3) opt.set_lr(1e-3);  // a schedule changing lr between steps
            o.lr = opt.lr();
            opt.step();
            for (auto& p : s.entries()) {
                if (!p.trainable) continue;
                auto& r = ref[p.name];
                adam_reference_step(r[0], p.grad, r[1], r[2], step, o);
                CAPTURE(p.name);
                CHECK(close_ulps(p.value, r[0]));
            }
        }
        CHECK(same_bits(s.get("frozen.weight").value, frozen_before));
        CHECK(opt.step_count("frozen.weight") == 0);
        CHECK(opt.step_count("enc.weight") == 4);
        const auto& fw = s.get("frozen.weight");
        for (int64_t i = 0; i < fw.value.numel(); ++i) {
            CHECK(opt.exp_avg()[fw.offset + i] == T(0));
            CHECK(opt.exp_avg_sq()[fw.offset + i] == T(0));
        }
        // m and v of a trainable parameter equal the reference's.
        const auto& dw = s.get("dec.weight");
        CHECK(close_ulps(Tensor<T>::view(const_cast<T*>(opt.exp_avg().data()) + dw.offset, dw.shape()).clone(),
                         ref["dec.weight"][1]));
    }
}

TEST_CASE("Adam: the first step by hand (bias correction makes it lr * g / (|g| + eps))") {
    // Step 1: m = (1 - b1) g, v = (1 - b2) g^2; m_hat = g, v_hat = g^2, so p -= lr * g / (|g| + eps).
    // In PyTorch's grouping: step_size = lr / (1 - b1), denom = sqrt(v) / sqrt(1 - b2) + eps.
    nn::ParameterStore<double> s;
    auto& p = s.add("p", Shape{3});
    s.finalize();
    p.value.copy_from(Tensor<double>::from(Shape{3}, {1.0, -2.0, 0.25}));
    p.grad.copy_from(Tensor<double>::from(Shape{3}, {0.5, -4.0, 0.0}));
    Adam<double> opt(s, adam_options(0.1));
    opt.step();
    CHECK(p.value[0] == doctest::Approx(1.0 - 0.1 * 0.5 / (0.5 + 1e-8)).epsilon(1e-14));
    CHECK(p.value[1] == doctest::Approx(-2.0 + 0.1 * 4.0 / (4.0 + 1e-8)).epsilon(1e-14));
    CHECK(p.value[2] == 0.25);  // zero gradient: m = 0, no move
    CHECK(opt.exp_avg()[1] == doctest::Approx(0.1 * -4.0).epsilon(1e-15));
    CHECK(opt.exp_avg_sq()[1] == doctest::Approx(0.001 * 16.0).epsilon(1e-13));
}

TEST_CASE("AdamW decays decoupled from the gradient; Adam's L2 goes through the moments") {
    // Zero gradient. AdamW: m = v = 0, so only p *= 1 - lr * wd (exactly). Adam L2: g = wd * p, so the
    // first step moves p by lr * sign(p) * |g| / (|g| + eps).
    nn::ParameterStore<double> s;
    auto& p = s.add("p", Shape{2});
    s.finalize();
    p.value.copy_from(Tensor<double>::from(Shape{2}, {2.0, -1.0}));
    AdamW<double> w(s, adamw_options(0.1, 0.5));
    w.step();
    CHECK(p.value[0] == 2.0 * (1.0 - 0.1 * 0.5));
    CHECK(p.value[1] == -1.0 * (1.0 - 0.1 * 0.5));
    CHECK(std::string(w.name()) == "AdamW");
    CHECK(w.options().decoupled);

    p.value.copy_from(Tensor<double>::from(Shape{2}, {2.0, -1.0}));
    Adam<double> a(s, adam_options(0.1, 0.5));
    a.step();
    CHECK(p.value[0] == doctest::Approx(2.0 - 0.1 * 1.0 / (1.0 + 1e-8)).epsilon(1e-14));
    CHECK(p.value[1] == doctest::Approx(-1.0 + 0.1 * 0.5 / (0.5 + 1e-8)).epsilon(1e-14));
    // AdamW's default weight decay is PyTorch's 1e-2.
    CHECK(adamw_options().weight_decay == 0.01);
    CHECK(adam_options().weight_decay == 0.0);
}

TEST_CASE_TEMPLATE("save / restore: 3 steps + save + restore into a fresh optimizer + 3 steps == 6 straight, bit-exact",
                   T, float, double) {
    for (bool decoupled : {false, true}) {
        CAPTURE(decoupled);
        TempDir dir;
        const AdamOptions o = decoupled ? adamw_options(2e-3, 0.1) : adam_options(2e-3, 0.01);
        StepLR sched(2e-3, 2, 0.5);
        auto grads_for = [](nn::ParameterStore<T>& s, int step) {
            Rng g(100 + static_cast<uint64_t>(step));
            randomize(s.grads(), g, 1.0);
        };
        // Straight: 6 steps.
        nn::ParameterStore<T> a;
        build(a, false);
        Rng init(3);
        randomize(a.values(), init, 1.0);
        const Tensor<T> initial = a.values().clone();
        Adam<T> oa(a, o);
        for (int step = 0; step < 6; ++step) {
            oa.set_lr(sched.lr(step));
            grads_for(a, step);
            oa.step();
        }
        // Interrupted: 3 steps, save weights + state, restore into fresh objects, 3 more.
        {
            nn::ParameterStore<T> b;
            build(b, false);
            b.values().copy_from(initial);
            Adam<T> ob(b, o);
            for (int step = 0; step < 3; ++step) {
                ob.set_lr(sched.lr(step));
                grads_for(b, step);
                ob.step();
            }
            io::save_weights(dir.file("model.safetensors"), b);
            ob.save_state(dir.file("optim.safetensors"), {{"epoch", "3"}});
        }
        nn::ParameterStore<T> c;
        build(c, false);
        Adam<T> oc(c, decoupled ? adamw_options(0.5, 0.0) : adam_options(0.5, 0.0));  // hyperparameters come from the file
        io::load_weights(dir.file("model.safetensors"), c);
        const auto meta = oc.load_state(dir.file("optim.safetensors"));
        CHECK(meta.at("epoch") == "3");
        CHECK(oc.lr() == sched.lr(2));
        CHECK(oc.options().weight_decay == o.weight_decay);
        CHECK(oc.step_count("enc.weight") == 3);
        CHECK(oc.step_count("frozen.weight") == 0);
        for (int step = 3; step < 6; ++step) {
            oc.set_lr(sched.lr(step));
            grads_for(c, step);
            oc.step();
        }
        CHECK(same_bits(c.values(), a.values()));
        CHECK(same_bits(oc.exp_avg(), oa.exp_avg()));
        CHECK(same_bits(oc.exp_avg_sq(), oa.exp_avg_sq()));
        // The state file is an ordinary safetensors file in the documented layout.
        const io::SafetensorsFile f = io::SafetensorsFile::open(dir.file("optim.safetensors"));
        CHECK(f.metadata("kind") == "optimizer_state");
        CHECK(f.metadata("optimizer") == (decoupled ? "adamw" : "adam"));
        CHECK(f.entry("exp_avg.enc.weight").dtype == io::native_dtype<T>());
        CHECK(f.tensor<double>("step.dec.weight")[0] == 3.0);
    }
}

TEST_CASE("load_state rejects mismatched files with messages naming the file and tensors") {
    TempDir dir;
    nn::ParameterStore<double> s;
    build(s, false);
    Adam<double> adam(s, adam_options());
    adam.step();
    adam.save_state(dir.file("adam.safetensors"));
    io::save_weights(dir.file("weights.safetensors"), s);

    AdamW<double> w(s);
    CHECK(error_of([&] { w.load_state(dir.file("adam.safetensors")); }).find("optimizer 'adam', not 'adamw'") !=
          std::string::npos);
    CHECK(error_of([&] { adam.load_state(dir.file("weights.safetensors")); }).find("is not a sparsepose optimizer state") !=
          std::string::npos);

    nn::ParameterStore<double> other;
    other.add("enc.weight", Shape{4, 4});
    other.add("new.bias", Shape{2});
    other.finalize();
    Adam<double> o2(other, adam_options());
    const std::string msg = error_of([&] { o2.load_state(dir.file("adam.safetensors")); });
    CHECK(msg.find("adam.safetensors") != std::string::npos);
    CHECK(msg.find("missing 'exp_avg.new.bias'") != std::string::npos);
    CHECK(msg.find("'exp_avg.enc.weight' (file [4, 3], model [4, 4])") != std::string::npos);
    CHECK(msg.find("unexpected 'exp_avg.dec.weight'") != std::string::npos);
    CHECK(o2.step_count("enc.weight") == 0);  // unchanged
    CHECK(error_of([&] { adam.save_state(dir.file("x.safetensors"), {{"lr", "1"}}); }).find("reserved") != std::string::npos);
}

TEST_CASE("Adam: bad options, a non-finite gradient and an unfinalized store are errors") {
    nn::ParameterStore<float> s;
    s.add("a", Shape{2});
    CHECK(error_of([&] { Adam<float> o(s, adam_options()); }).find("not finalized") != std::string::npos);
    s.add("b", Shape{3});
    s.finalize();
    CHECK(error_of([&] { Adam<float> o(s, adam_options(-1.0)); }).find("invalid learning rate -1") != std::string::npos);
    AdamOptions bad = adam_options();
    bad.beta2 = 1.0;
    CHECK(error_of([&] { Adam<float> o(s, bad); }).find("invalid beta2 1") != std::string::npos);
    bad = adam_options();
    bad.eps = std::nan("");
    CHECK(error_of([&] { Adam<float> o(s, bad); }).find("invalid eps") != std::string::npos);
    CHECK(error_of([&] { Adam<float> o(s, adam_options(1e-3, -0.1)); }).find("invalid weight_decay") != std::string::npos);

    Adam<float> o(s, adam_options());
    s.values().fill(1.0f);
    s.get("b").grad[2] = std::numeric_limits<float>::infinity();
    const std::string msg = error_of([&] { o.step(); });
    CHECK(msg.find("gradient of 'b' [3] has a non-finite value") != std::string::npos);
    CHECK(s.values()[0] == 1.0f);  // nothing updated
    CHECK(o.step_count("a") == 0);
    CHECK(error_of([&] { o.set_lr(std::nan("")); }).find("invalid learning rate") != std::string::npos);
}

TEST_CASE("Adam step is the same at 1 and 2 threads") {
    auto run = [](int threads) {
        set_num_threads(threads);
        nn::ParameterStore<float> s;
        build(s, true);
        Rng rng(11);
        randomize(s.values(), rng, 1.0);
        Adam<float> o(s, adamw_options(1e-2, 0.1));
        for (int i = 0; i < 3; ++i) {
            randomize(s.grads(), rng, 1.0);
            o.step();
        }
        return s.values().clone();
    };
    const Tensor<float> one = run(1), two = run(2);
    set_num_threads(2);
    CHECK(same_bits(one, two));
}

TEST_CASE("StepLR and CosineAnnealingLR by hand") {
    StepLR st(2e-3, 15, 0.5);
    CHECK(st.lr(0) == 2e-3);
    CHECK(st.lr(14) == 2e-3);
    CHECK(st.lr(15) == 1e-3);
    CHECK(st.lr(29) == 1e-3);
    CHECK(st.lr(30) == 5e-4);
    CosineAnnealingLR co(2e-3, 30, 1e-4);
    CHECK(co.lr(0) == 2e-3);                                             // cos 0 = 1
    CHECK(co.lr(15) == doctest::Approx((2e-3 + 1e-4) / 2).epsilon(1e-14));  // cos(pi/2) = 0
    CHECK(co.lr(30) == doctest::Approx(1e-4).epsilon(1e-14));              // cos pi = -1
    CHECK(co.lr(45) == doctest::Approx(co.lr(15)).epsilon(1e-14));         // past T_max the cosine rises again
    CHECK(co.lr(60) == doctest::Approx(2e-3).epsilon(1e-14));
    CHECK(error_of([] { StepLR(1e-3, 0); }).find("step_size must be >= 1") != std::string::npos);
    CHECK(error_of([] { CosineAnnealingLR(1e-3, 0); }).find("T_max must be >= 1") != std::string::npos);
    CHECK(error_of([&] { st.lr(-1); }).find("negative epoch") != std::string::npos);
}

TEST_CASE("clip_grad_norm by hand: returns the norm before clipping, clips only when above max_norm") {
    // Gradients (3, 4) and (12): norms 5 and 12, total sqrt(25 + 144) = 13.
    std::vector<Tensor<double>> g = {Tensor<double>::from(Shape{2}, {3, 4}), Tensor<double>::from(Shape{1, 1}, {12})};
    CHECK(clip_grad_norm(g, 100.0) == 13.0);
    CHECK(g[0][0] == 3.0);  // coef = 100 / 13 > 1: untouched
    CHECK(g[1][0] == 12.0);
    CHECK(clip_grad_norm(g, 6.5) == 13.0);
    const double coef = 6.5 / (13.0 + 1e-6);
    CHECK(g[0][1] == 4.0 * coef);
    CHECK(g[1][0] == 12.0 * coef);

    // Over a store: only trainable parameters count and are scaled.
    nn::ParameterStore<float> s;
    s.add("a", Shape{2});
    s.add("frozen", Shape{1});
    s.finalize();
    s.set_trainable("frozen", false);
    s.get("a").grad[0] = 6.0f;
    s.get("a").grad[1] = 8.0f;
    s.get("frozen").grad[0] = 1000.0f;
    CHECK(clip_grad_norm(s, 1.0) == 10.0);
    CHECK(s.get("a").grad[0] == doctest::Approx(0.6).epsilon(1e-6));
    CHECK(s.get("frozen").grad[0] == 1000.0f);

    s.get("a").grad[1] = std::nanf("");
    const std::string msg = error_of([&] { clip_grad_norm(s, 1.0); });
    CHECK(msg.find("gradient of 'a' has a non-finite value") != std::string::npos);
    CHECK(error_of([&] { clip_grad_norm(g, 0.0); }).find("max_norm must be a positive number") != std::string::npos);
    // Many elements (not a multiple of the 8 accumulation lanes): sum of squares of 1..1001 = n(n+1)(2n+1)/6.
    Tensor<double> big(Shape{1001});
    for (int64_t i = 0; i < 1001; ++i) big[i] = static_cast<double>(i + 1);
    std::vector<Tensor<double>> gb = {big};
    CHECK(clip_grad_norm(gb, 1e12) == doctest::Approx(std::sqrt(1001.0 * 1002.0 * 2003.0 / 6.0)).epsilon(1e-15));
}
}  // namespace test_optim
