#pragma once
// Reverse-mode autograd on an append-only tape.
//
// Note [tape]: every op that produces an output needing a gradient appends one entry (output node +
// backward closure) to the thread's active Tape<T>. Creation order is a topological order, so
// backward() is one reverse loop over the entries; no recursion, no dependency counting. Each backward
// closure ACCUMULATES (+=) into its inputs' gradients.
//
// Note [no-grad]: inside a NoGradGuard (or when no input requires a gradient) an op records nothing and
// its closure is never built into the tape: nothing is saved, intermediate values die with their Vars.
//
// Note [tape lifetime]: backward(root) frees the tape afterwards (entries and the tensors they saved)
// unless retain_graph is true. Calling backward again on a root recorded before the free throws.
// Non-leaf gradients are reset at the start of each backward; leaf gradients accumulate until zeroed.
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "tensor.hpp"

namespace sparsepose {

namespace detail {
inline bool& grad_mode_flag() {
    static thread_local bool enabled = true;
    return enabled;
}
}  // namespace detail

inline bool grad_enabled() { return detail::grad_mode_flag(); }

// RAII: disables recording on this thread for its lifetime (inference, numerical differences).
class NoGradGuard {
public:
    NoGradGuard() : previous_(detail::grad_mode_flag()) { detail::grad_mode_flag() = false; }
    ~NoGradGuard() { detail::grad_mode_flag() = previous_; }
    NoGradGuard(const NoGradGuard&) = delete;
    NoGradGuard& operator=(const NoGradGuard&) = delete;

private:
    bool previous_;
};

template <class T>
struct Node {
    Tensor<T> value;
    Tensor<T> grad;  // undefined until something flows into it (or an external buffer for parameters)
    bool requires_grad = false;
    bool is_leaf = true;
    const char* op = "leaf";
    uint64_t tape_generation = 0;  // generation of the tape that recorded this node (0 = not recorded)

    Tensor<T>& grad_buffer() {
        if (!grad.defined()) grad = Tensor<T>(value.shape());
        return grad;
    }
    // For a backward closure that writes its WHOLE contribution in one pass: `fresh` says the buffer was
    // just allocated, uninitialized, and must be overwritten (a GEMM with beta 0, `=` instead of `+=`);
    // otherwise it holds earlier contributions and must be added to. Zero-filling every activation's
    // gradient first was part of the 6 % of a paper-size prior step spent in memset.
    Tensor<T>& grad_buffer_to_write(bool& fresh) {
        fresh = !grad.defined();
        if (fresh) grad = Tensor<T>::uninitialized(value.shape());
        return grad;
    }
};

template <class T>
class Var {
public:
    Var() = default;
    explicit Var(std::shared_ptr<Node<T>> node) : node_(std::move(node)) {}

    // A value that never receives a gradient.
    static Var constant(Tensor<T> value) { return leaf(std::move(value), false); }
    // A leaf; its gradient is allocated (zero) on first use.
    static Var leaf(Tensor<T> value, bool requires_grad = true) {
        auto n = std::make_shared<Node<T>>();
        n->value = std::move(value);
        n->requires_grad = requires_grad;
        return Var(n);
    }
    // A leaf whose gradient accumulates into caller-owned memory (a parameter store's flat gradient).
    static Var leaf(Tensor<T> value, Tensor<T> grad_buffer) {
        if (grad_buffer.shape() != value.shape())
            fail("Var::leaf: gradient buffer ", grad_buffer.shape().str(), " does not match value ",
                 value.shape().str());
        auto n = std::make_shared<Node<T>>();
        n->value = std::move(value);
        n->grad = std::move(grad_buffer);
        n->requires_grad = true;
        return Var(n);
    }

    bool defined() const { return node_ != nullptr; }
    const Tensor<T>& value() const { return checked()->value; }
    Tensor<T>& value() { return checked()->value; }
    // The accumulated gradient; undefined (defined() == false) if nothing has flowed into it yet.
    const Tensor<T>& grad() const { return checked()->grad; }
    const Shape& shape() const { return checked()->value.shape(); }
    int64_t dim(int i) const { return shape()[i]; }
    int rank() const { return shape().rank(); }
    int64_t numel() const { return shape().numel(); }
    bool requires_grad() const { return node_ && node_->requires_grad; }
    const char* op() const { return checked()->op; }
    void zero_grad() {
        if (checked()->grad.defined()) node_->grad.set_zero();
    }
    Node<T>* node() const { return node_.get(); }
    const std::shared_ptr<Node<T>>& node_ptr() const { return node_; }

    // Adds g into this variable's gradient (used by backward closures).
    void accumulate_grad(const Tensor<T>& g) const {
        bool fresh = false;
        Tensor<T>& buf = node_->grad_buffer_to_write(fresh);
        if (fresh)
            buf.array() = g.array();
        else
            buf.array() += g.array();
    }

private:
    Node<T>* checked() const {
        if (!node_) fail("Var: use of an undefined variable");
        return node_.get();
    }
    std::shared_ptr<Node<T>> node_;
};

template <class T>
class Tape {
public:
    using BackwardFn = std::function<void(const Tensor<T>& grad_out)>;

    // The calling thread's tape for scalar type T.
    static Tape& active() {
        static thread_local Tape tape;
        return tape;
    }

    uint64_t generation() const { return generation_; }
    size_t size() const { return entries_.size(); }

    void push(const std::shared_ptr<Node<T>>& out, BackwardFn fn) {
        out->tape_generation = generation_;
        out->is_leaf = false;
        entries_.push_back(Entry{out, std::move(fn)});
    }

    // Backpropagates `upstream` (ones for a one-element root when null) from `root` through the tape.
    void backward(const Var<T>& root, const Tensor<T>* upstream = nullptr, bool retain_graph = false) {
        Node<T>* r = root.node();
        if (!r) fail("backward: undefined root variable");
        if (!r->requires_grad)
            fail("backward: the output of '", r->op, "' ", r->value.shape().str(),
                 " does not require a gradient (no input requires one, or it was computed under NoGradGuard)");
        if (!r->is_leaf && r->tape_generation != generation_)
            fail("backward: the tape that recorded '", r->op, "' ", r->value.shape().str(),
                 " was already freed by an earlier backward(); pass retain_graph = true to call backward twice");
        Tensor<T> seed;
        if (upstream) {
            if (upstream->shape() != r->value.shape())
                fail("backward: upstream gradient ", upstream->shape().str(), " does not match output of '", r->op,
                     "' ", r->value.shape().str());
            seed = *upstream;
        } else {
            if (r->value.numel() != 1)
                fail("backward: output of '", r->op, "' has shape ", r->value.shape().str(),
                     "; a non-scalar root needs an explicit upstream gradient");
            seed = Tensor<T>::full(r->value.shape(), T(1));
        }
        for (auto& e : entries_) e.out->grad = Tensor<T>();  // non-leaf gradients start from zero
        root.accumulate_grad(seed);
        for (size_t i = entries_.size(); i-- > 0;) {
            Entry& e = entries_[i];
            if (e.out->grad.defined()) e.fn(e.out->grad);
        }
        if (!retain_graph) clear();
    }

    // Frees every entry and what it saved (capacity is kept); later backward() on old roots throws.
    void clear() {
        entries_.clear();
        ++generation_;
    }

private:
    struct Entry {
        std::shared_ptr<Node<T>> out;
        BackwardFn fn;
    };
    std::vector<Entry> entries_;
    uint64_t generation_ = 1;
};

// backward(root): gradient of a one-element root; backward(root, upstream): vector-Jacobian product.
template <class T>
void backward(const Var<T>& root, bool retain_graph = false) {
    Tape<T>::active().backward(root, nullptr, retain_graph);
}
template <class T>
void backward(const Var<T>& root, const Tensor<T>& upstream, bool retain_graph = false) {
    Tape<T>::active().backward(root, &upstream, retain_graph);
}

// True when an op over these inputs must record (grad mode on and some input requires a gradient).
template <class T, class... Rest>
bool needs_grad(const Var<T>& first, const Rest&... rest) {
    if (!grad_enabled()) return false;
    return first.requires_grad() || (rest.requires_grad() || ...);
}
template <class T>
bool needs_grad_any(const std::vector<Var<T>>& inputs) {
    if (!grad_enabled()) return false;
    for (const auto& v : inputs)
        if (v.requires_grad()) return true;
    return false;
}

// Wraps an op's computed value in a Var; when `record` is true, appends the backward closure to the tape.
// The closure receives the gradient of the output and must ACCUMULATE into the inputs that require grad.
template <class T, class F>
Var<T> make_result(const char* op, Tensor<T> value, bool record, F&& backward_fn) {
    auto node = std::make_shared<Node<T>>();
    node->value = std::move(value);
    node->op = op;
    if (record) {
        node->requires_grad = true;
        Tape<T>::active().push(node, typename Tape<T>::BackwardFn(std::forward<F>(backward_fn)));
    }
    return Var<T>(node);
}

}  // namespace sparsepose
