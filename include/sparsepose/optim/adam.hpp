#pragma once
// Adam and AdamW over a ParameterStore's flat buffers, with PyTorch 1.13's exact formulas
// (torch/optim/adam.py and adamw.py, _single_tensor_adam / _single_tensor_adamw, amsgrad off):
//
//   per parameter, each step:   t += 1
//     Adam  (L2):       g = g + weight_decay * p                              (grad.add(param, alpha=wd))
//     AdamW (decoupled): p = p * (1 - lr * weight_decay)                     (param.mul_(1 - lr * wd))
//     m = m * beta1 + (1 - beta1) * g                                        (exp_avg.mul_(b1).add_(g, alpha=1-b1))
//     v = v * beta2 + (1 - beta2) * g * g                                    (exp_avg_sq.mul_(b2).addcmul_(g, g, value=1-b2))
//     step_size = lr / (1 - beta1^t)                                         (bias correction 1)
//     denom = sqrt(v) / sqrt(1 - beta2^t) + eps                              (eps AFTER the corrected sqrt)
//     p = p - step_size * m / denom                                          (param.addcdiv_(m, denom, value=-step_size))
//   (Kingma & Ba 2015, Algorithm 1 with the bias corrections folded as PyTorch does; Loshchilov & Hutter 2019.)
//
//   store values/grads: [N] flat;  m, v: [N] in the same layout;  step: one count per parameter.
// Frozen parameters (trainable == false) are skipped entirely: no update, no moment change, no step count
// (PyTorch skips parameters whose .grad is None the same way). Scalars are computed in double and rounded
// to T where PyTorch rounds them to the tensor's dtype.
//
// The kernel: one pass over the trainable parts of the flat buffer, in blocks of 512 elements counted from
// each parameter's start, whole blocks per thread (in parallel above kParallelElements). Element-wise and
// block-aligned, so the result is bit-identical at any thread count. adam_reference_step() is the plain
// per-tensor form it is tested against (equal up to FMA contraction, which compilers may apply to the two
// loops differently: the test allows a few ulps; without contraction they agree exactly).
//
// State (step counts, m, v and the hyperparameters, lr included) saves to / restores from the weights
// format (weights_format.md, section 5), so a resumed run is bit-identical to an uninterrupted one.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "../core/finite.hpp"
#include "../core/ops/elementwise.hpp"
#include "../io/safetensors.hpp"
#include "../io/safetensors_writer.hpp"
#include "../io/weights.hpp"
#include "../nn/parameter_store.hpp"

namespace sparsepose::optim {

struct AdamOptions {
    double lr = 1e-3;
    double beta1 = 0.9;
    double beta2 = 0.999;
    double eps = 1e-8;
    double weight_decay = 0.0;  // Adam: L2 added to the gradient; AdamW: decoupled decay
    bool decoupled = false;     // true = AdamW
    bool check_finite = true;   // a non-finite gradient is an error (before anything is updated)
};

// PyTorch's defaults: Adam(lr=1e-3, weight_decay=0), AdamW(lr=1e-3, weight_decay=1e-2).
inline AdamOptions adam_options(double lr = 1e-3, double weight_decay = 0.0) {
    AdamOptions o;
    o.lr = lr;
    o.weight_decay = weight_decay;
    return o;
}
inline AdamOptions adamw_options(double lr = 1e-3, double weight_decay = 1e-2) {
    AdamOptions o = adam_options(lr, weight_decay);
    o.decoupled = true;
    return o;
}

inline void validate(const AdamOptions& o, const char* who) {
    auto finite = [](double x) { return std::isfinite(x); };
    if (!finite(o.lr) || o.lr < 0) fail(who, ": invalid learning rate ", o.lr, " (must be >= 0)");
    if (!finite(o.eps) || o.eps < 0) fail(who, ": invalid eps ", o.eps, " (must be >= 0)");
    if (!finite(o.beta1) || o.beta1 < 0 || o.beta1 >= 1) fail(who, ": invalid beta1 ", o.beta1, " (must be in [0, 1))");
    if (!finite(o.beta2) || o.beta2 < 0 || o.beta2 >= 1) fail(who, ": invalid beta2 ", o.beta2, " (must be in [0, 1))");
    if (!finite(o.weight_decay) || o.weight_decay < 0)
        fail(who, ": invalid weight_decay ", o.weight_decay, " (must be >= 0)");
}

namespace detail {

// The per-step scalars of one parameter at step count t (t >= 1), rounded to T as PyTorch does.
template <class T>
struct AdamScalars {
    T beta1, one_minus_beta1, beta2, one_minus_beta2, wd, decay, step_size, bc2_sqrt, eps;
    bool l2, decoupled;
};
template <class T>
AdamScalars<T> adam_scalars(const AdamOptions& o, int64_t t) {
    const double step = static_cast<double>(t);
    const double bc1 = 1.0 - std::pow(o.beta1, step);
    const double bc2 = 1.0 - std::pow(o.beta2, step);
    AdamScalars<T> s;
    s.beta1 = T(o.beta1);
    s.one_minus_beta1 = T(1.0 - o.beta1);
    s.beta2 = T(o.beta2);
    s.one_minus_beta2 = T(1.0 - o.beta2);
    s.wd = T(o.weight_decay);
    s.decay = T(1.0 - o.lr * o.weight_decay);
    s.step_size = T(o.lr / bc1);
    s.bc2_sqrt = T(std::sqrt(bc2));
    s.eps = T(o.eps);
    s.decoupled = o.decoupled && o.weight_decay != 0.0;
    s.l2 = !o.decoupled && o.weight_decay != 0.0;
    return s;
}

// The element formulas, shared by the kernel and the reference so both evaluate the very same expressions
// (a compiler that contracts a * b + c into an FMA then does it identically in both).
template <class T>
inline T adam_grad(T g, T p, const AdamScalars<T>& s) {
    return s.l2 ? g + s.wd * p : g;  // grad.add(param, alpha=weight_decay)
}
template <class T>
inline void adam_moments(T& m, T& v, T g, const AdamScalars<T>& s) {
    m = m * s.beta1 + s.one_minus_beta1 * g;      // exp_avg.mul_(beta1).add_(grad, alpha=1 - beta1)
    v = v * s.beta2 + s.one_minus_beta2 * g * g;  // exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
}
// AdamW's decay p *= 1 - lr * wd comes first in PyTorch; the moments do not read p then, so applying it
// here, right before the update, is the same computation.
template <class T>
inline T adam_param(T p, T m, T sqrt_v, const AdamScalars<T>& s) {
    if (s.decoupled) p = p * s.decay;                // param.mul_(1 - lr * weight_decay)
    const T denom = sqrt_v / s.bc2_sqrt + s.eps;      // (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(eps)
    return p + (-s.step_size) * m / denom;          // param.addcdiv_(exp_avg, denom, value=-step_size)
}

inline constexpr int64_t kAdamBlock = 512;

// Elements [b, e) (at most kAdamBlock) of one parameter: a plain loop for the moments, Eigen's vectorised
// sqrt (a correctly rounded IEEE operation, so equal to std::sqrt), a plain loop for the update. std::sqrt
// inside the loop would keep it scalar (errno handling blocks vectorisation).
template <class T>
inline void adam_kernel(T* p, const T* g, T* m, T* v, int64_t b, int64_t e, const AdamScalars<T>& s) {
    alignas(64) T root[kAdamBlock];
    const int64_t n = e - b;
    T* pb = p + b;
    const T* gb = g + b;
    T* mb = m + b;
    T* vb = v + b;
    for (int64_t i = 0; i < n; ++i) adam_moments(mb[i], vb[i], adam_grad(gb[i], pb[i], s), s);
    ArrayMap<T>(root, n) = ConstArrayMap<T>(vb, n).sqrt();
    for (int64_t i = 0; i < n; ++i) pb[i] = adam_param(pb[i], mb[i], root[i], s);
}

inline std::string exact_decimal(double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", x);
    return buf;
}

}  // namespace detail

// The plain reference: one step of PyTorch's _single_tensor_adam(w) on one tensor, given its new step count t
// (already incremented). m, v, p are updated in place; all [n].
template <class T>
void adam_reference_step(Tensor<T>& p, const Tensor<T>& grad, Tensor<T>& m, Tensor<T>& v, int64_t t,
                         const AdamOptions& o) {
    if (grad.shape() != p.shape() || m.shape() != p.shape() || v.shape() != p.shape())
        fail("adam_reference_step: shapes differ: p ", p.shape().str(), ", grad ", grad.shape().str(), ", m ",
             m.shape().str(), ", v ", v.shape().str());
    const detail::AdamScalars<T> s = detail::adam_scalars<T>(o, t);
    for (int64_t i = 0; i < p.numel(); ++i) {
        const T gi = detail::adam_grad(grad[i], p[i], s);
        detail::adam_moments(m[i], v[i], gi, s);
        p[i] = detail::adam_param(p[i], m[i], std::sqrt(v[i]), s);
    }
}

template <class T>
class Adam {
public:
    Adam(nn::ParameterStore<T>& store, const AdamOptions& options) : store_(&store), opt_(options) {
        validate(opt_, name());
        if (!store.finalized()) fail(name(), ": the parameter store is not finalized (call finalize() first)");
        m_ = Tensor<T>(Shape{store.numel()});
        v_ = Tensor<T>(Shape{store.numel()});
        steps_.assign(store.size(), 0);
    }
    virtual ~Adam() = default;

    const char* name() const { return opt_.decoupled ? "AdamW" : "Adam"; }
    const AdamOptions& options() const { return opt_; }
    double lr() const { return opt_.lr; }
    void set_lr(double lr) {
        if (!std::isfinite(lr) || lr < 0) fail(name(), ": invalid learning rate ", lr, " (must be >= 0)");
        opt_.lr = lr;
    }

    // One optimizer step over every trainable parameter, using the store's gradients.
    void step() {
        auto& entries = store_->entries();
        if (entries.size() != steps_.size() || store_->numel() != m_.numel())
            fail(name(), ": the parameter store changed after the optimizer was created");
        T* p = store_->values().data();
        const T* g = store_->grads().data();
        if (opt_.check_finite) {
            for (const auto& e : entries) {
                if (!e.trainable) continue;
                const int64_t n = e.value.numel();
                if (all_finite(g + e.offset, n)) continue;
                const int64_t i = first_non_finite(g + e.offset, n);
                fail(name(), ": gradient of '", e.name, "' ", e.shape().str(), " has a non-finite value (",
                     g[e.offset + i], " at element ", i, "); no parameter was updated");
            }
        }
        // Work is cut into blocks of kAdamBlock elements counted from each parameter's start, and threads
        // take whole blocks: every element goes through the same code path (vector body or scalar tail) at any
        // thread count, so the result is bit-identical at 1 or N threads even when the compiler contracts
        // a * b + c into FMAs differently in the two paths.
        segments_.clear();
        int64_t blocks = 0;
        size_t k = 0;
        for (auto& e : entries) {
            const size_t idx = k++;
            if (!e.trainable) continue;
            const int64_t t = ++steps_[idx];
            const int64_t n = e.value.numel();
            if (n == 0) continue;
            segments_.push_back({e.offset, e.offset + n, blocks, detail::adam_scalars<T>(opt_, t)});
            blocks += (n + detail::kAdamBlock - 1) / detail::kAdamBlock;
        }
        T* m = m_.data();
        T* v = v_.data();
        const std::vector<Segment>& segs = segments_;
        sparsepose::detail::for_chunks(blocks, store_->numel(), [&](int64_t b, int64_t e) {
            auto it = std::upper_bound(segs.begin(), segs.end(), b,
                                       [](int64_t x, const Segment& sg) { return x < sg.first_block; });
            --it;  // the segment holding block b (segs[0].first_block == 0 <= b)
            for (int64_t blk = b; blk < e; ++blk) {
                while (blk >= it->first_block + (it->end - it->begin + detail::kAdamBlock - 1) / detail::kAdamBlock) ++it;
                const int64_t lo = it->begin + (blk - it->first_block) * detail::kAdamBlock;
                detail::adam_kernel(p, g, m, v, lo, std::min(it->end, lo + detail::kAdamBlock), it->s);
            }
        });
    }

    // State access (flat, in the store's layout).
    const Tensor<T>& exp_avg() const { return m_; }
    const Tensor<T>& exp_avg_sq() const { return v_; }
    int64_t step_count(const std::string& param) const {
        size_t k = 0;
        for (const auto& e : store_->entries()) {
            if (e.name == param) return steps_[k];
            ++k;
        }
        fail(name(), ": no parameter named '", param, "'");
    }

    // Writes the state (weights_format.md, section 5). `extra` adds free metadata entries (e.g. the epoch).
    void save_state(const std::string& path, const std::map<std::string, std::string>& extra = {}) const {
        io::SafetensorsWriter w;
        for (const auto& [k, val] : extra) {
            if (reserved(k)) fail(name(), "::save_state: metadata key '", k, "' is reserved");
            w.set_metadata(k, val);
        }
        w.set_metadata("format", io::kFormatName);
        w.set_metadata("format_version", std::to_string(io::kFormatVersion));
        w.set_metadata("kind", "optimizer_state");
        w.set_metadata("optimizer", opt_.decoupled ? "adamw" : "adam");
        w.set_metadata("lr", detail::exact_decimal(opt_.lr));
        w.set_metadata("beta1", detail::exact_decimal(opt_.beta1));
        w.set_metadata("beta2", detail::exact_decimal(opt_.beta2));
        w.set_metadata("eps", detail::exact_decimal(opt_.eps));
        w.set_metadata("weight_decay", detail::exact_decimal(opt_.weight_decay));
        size_t k = 0;
        for (const auto& e : store_->entries()) {
            w.add("exp_avg." + e.name, m_.data() + e.offset, e.shape(), io::native_dtype<T>());
            w.add("exp_avg_sq." + e.name, v_.data() + e.offset, e.shape(), io::native_dtype<T>());
            w.add("step." + e.name, Tensor<double>::scalar(static_cast<double>(steps_[k++])), io::DType::F64);
        }
        w.write(path);
    }

    // Restores a state written by save_state() for a store with the same parameters (names and shapes);
    // hyperparameters (lr included) come from the file. Returns the file's metadata (free entries included).
    // All-or-nothing: on any error the optimizer is unchanged.
    std::map<std::string, std::string> load_state(const std::string& path) {
        const io::SafetensorsFile f = io::SafetensorsFile::open(path);
        const std::string who = std::string(name()) + "::load_state: '" + path + "'";
        if (f.metadata_or("format", "") != io::kFormatName || f.metadata_or("kind", "") != "optimizer_state")
            fail(who, " is not a sparsepose optimizer state (metadata format='", f.metadata_or("format", ""),
                 "', kind='", f.metadata_or("kind", ""), "')");
        io::weights_info(f);  // checks format_version
        const std::string want = opt_.decoupled ? "adamw" : "adam";
        if (f.metadata_or("optimizer", "") != want)
            fail(who, " holds the state of optimizer '", f.metadata_or("optimizer", ""), "', not '", want, "'");
        AdamOptions o = opt_;
        o.lr = number(f, who, "lr");
        o.beta1 = number(f, who, "beta1");
        o.beta2 = number(f, who, "beta2");
        o.eps = number(f, who, "eps");
        o.weight_decay = number(f, who, "weight_decay");
        validate(o, who.c_str());

        std::ostringstream missing, misshaped, unexpected;
        int n_missing = 0, n_misshaped = 0, n_unexpected = 0;
        std::map<std::string, bool> expected;
        for (const auto& e : store_->entries()) {
            for (const std::string prefix : {"exp_avg.", "exp_avg_sq.", "step."}) {
                const std::string tn = prefix + e.name;
                expected[tn] = true;
                const std::vector<int64_t> shape = prefix == "step." ? std::vector<int64_t>{} : e.shape().to_vector();
                if (!f.contains(tn)) {
                    missing << (n_missing++ ? ", " : "") << "'" << tn << "'";
                } else if (f.entry(tn).shape != shape) {
                    misshaped << (n_misshaped++ ? ", " : "") << "'" << tn << "' (file " << f.entry(tn).shape_str()
                              << ", model " << Shape(shape).str() << ")";
                }
            }
        }
        for (const auto& e : f.entries())
            if (!expected.count(e.name)) unexpected << (n_unexpected++ ? ", " : "") << "'" << e.name << "'";
        if (n_missing + n_misshaped + n_unexpected > 0) {
            std::string msg = who + " does not match the model:";
            if (!missing.str().empty()) msg += " missing " + missing.str() + ";";
            if (!unexpected.str().empty()) msg += " unexpected " + unexpected.str() + ";";
            if (!misshaped.str().empty()) msg += " mis-shaped " + misshaped.str() + ";";
            msg.pop_back();
            throw Error(msg);
        }
        Tensor<T> m(m_.shape()), v(v_.shape());
        std::vector<int64_t> steps(steps_.size());
        size_t k = 0;
        for (const auto& e : store_->entries()) {
            f.read_into(f.entry("exp_avg." + e.name), m.data() + e.offset);
            f.read_into(f.entry("exp_avg_sq." + e.name), v.data() + e.offset);
            const double s = f.tensor<double>("step." + e.name)[0];
            if (!(s >= 0) || s != std::floor(s) || s > 9.0e15)
                fail(who, ": tensor 'step.", e.name, "' = ", s, " is not a step count");
            steps[k++] = static_cast<int64_t>(s);
        }
        m_ = m;
        v_ = v;
        steps_ = steps;
        opt_ = o;
        return f.metadata();
    }

private:
    struct Segment {
        int64_t begin, end;   // element range in the flat buffers
        int64_t first_block;  // index of its first block in this step's numbering
        detail::AdamScalars<T> s;
    };
    static bool reserved(const std::string& k) {
        for (const char* r : {"format", "format_version", "kind", "optimizer", "lr", "beta1", "beta2", "eps", "weight_decay"})
            if (k == r) return true;
        return false;
    }
    static double number(const io::SafetensorsFile& f, const std::string& who, const std::string& key) {
        const std::string s = f.metadata_or(key, "");
        char* end = nullptr;
        const double x = std::strtod(s.c_str(), &end);
        if (s.empty() || *end != '\0') fail(who, ": metadata '", key, "' = '", s, "' is not a number");
        return x;
    }

    nn::ParameterStore<T>* store_;
    AdamOptions opt_;
    Tensor<T> m_, v_;
    std::vector<int64_t> steps_;
    std::vector<Segment> segments_;
};

// AdamW: Adam with decoupled weight decay (PyTorch's default weight_decay 1e-2).
template <class T>
class AdamW : public Adam<T> {
public:
    explicit AdamW(nn::ParameterStore<T>& store, AdamOptions options = adamw_options())
        : Adam<T>(store, decoupled(options)) {}

private:
    static AdamOptions decoupled(AdamOptions o) {
        o.decoupled = true;
        return o;
    }
};

}  // namespace sparsepose::optim
