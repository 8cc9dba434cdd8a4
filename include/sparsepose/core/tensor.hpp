#pragma once
// Tensor<T>: a dense, row-major, contiguous array of up to 6 dims over a 64-byte aligned buffer.
//
// Contract:
//  - Copying a Tensor is shallow: both copies share one buffer (like a shared_ptr). Use clone() for a deep copy.
//  - reshape() returns a view of the same buffer; the element count must match.
//  - Tensor::view() wraps memory the caller owns (a parameter store, an arena); the caller keeps it alive.
//  - matrix() views the tensor as [numel / last_dim, last_dim]; array() as a flat column.
// T is float (training, inference) or double (gradient checks).
#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <memory>
#include <new>
#include <vector>

#include "shape.hpp"

namespace sparsepose {

inline constexpr size_t kTensorAlignment = 64;

template <class T>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using MatrixMap = Eigen::Map<RowMatrix<T>, Eigen::Unaligned>;
template <class T>
using ConstMatrixMap = Eigen::Map<const RowMatrix<T>, Eigen::Unaligned>;
template <class T>
using ArrayMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>, Eigen::Unaligned>;
template <class T>
using ConstArrayMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>, Eigen::Unaligned>;

namespace detail {
template <class T>
std::shared_ptr<T> allocate_aligned(int64_t n) {
    size_t count = static_cast<size_t>(std::max<int64_t>(n, 1));
    void* p = ::operator new(count * sizeof(T), std::align_val_t(kTensorAlignment));
    return std::shared_ptr<T>(static_cast<T*>(p),
                              [](T* q) { ::operator delete(static_cast<void*>(q), std::align_val_t(kTensorAlignment)); });
}
}  // namespace detail

template <class T>
class Tensor {
    static_assert(std::is_floating_point<T>::value, "Tensor<T>: T must be float or double");

public:
    using Scalar = T;

    Tensor() = default;
    // Allocates and zero-fills.
    explicit Tensor(const Shape& shape) : shape_(shape), owner_(detail::allocate_aligned<T>(shape.numel())) {
        data_ = owner_.get();
        std::memset(static_cast<void*>(data_), 0, static_cast<size_t>(numel()) * sizeof(T));
    }

    static Tensor zeros(const Shape& shape) { return Tensor(shape); }
    // Allocates WITHOUT zero-filling: for an op's output that its kernel writes in full before anything reads
    // it (a zero-fill of every activation was 6 % of a paper-size prior training step, bench_train + perf).
    static Tensor uninitialized(const Shape& shape) {
        Tensor t;
        t.shape_ = shape;
        t.owner_ = detail::allocate_aligned<T>(shape.numel());
        t.data_ = t.owner_.get();
        return t;
    }
    static Tensor full(const Shape& shape, T value) {
        Tensor t(shape);
        t.fill(value);
        return t;
    }
    static Tensor from(const Shape& shape, const std::vector<T>& values) {
        if (static_cast<int64_t>(values.size()) != shape.numel())
            fail("Tensor::from: shape ", shape.str(), " needs ", shape.numel(), " values, got ", values.size());
        Tensor t(shape);
        std::copy(values.begin(), values.end(), t.data());
        return t;
    }
    static Tensor scalar(T value) { return full(Shape{}, value); }
    // Non-owning view of caller-owned memory; `keepalive` (optional) is held to extend its lifetime.
    static Tensor view(T* data, const Shape& shape, std::shared_ptr<void> keepalive = nullptr) {
        Tensor t;
        t.shape_ = shape;
        t.data_ = data;
        t.keepalive_ = std::move(keepalive);
        return t;
    }

    bool defined() const { return data_ != nullptr; }
    const Shape& shape() const { return shape_; }
    int rank() const { return shape_.rank(); }
    int64_t dim(int i) const { return shape_[i]; }
    int64_t numel() const { return shape_.numel(); }
    T* data() { return data_; }
    const T* data() const { return data_; }
    T& operator[](int64_t i) { return data_[i]; }
    const T& operator[](int64_t i) const { return data_[i]; }

    // Element at a multi-index (checked); mainly for tests and tools.
    T& at(std::initializer_list<int64_t> idx) { return data_[offset(idx)]; }
    const T& at(std::initializer_list<int64_t> idx) const { return data_[offset(idx)]; }

    Tensor reshape(const Shape& shape) const {
        if (shape.numel() != numel())
            fail("reshape: cannot view ", shape_.str(), " (", numel(), " elements) as ", shape.str());
        Tensor t = *this;
        t.shape_ = shape;
        return t;
    }
    Tensor clone() const {
        Tensor t(shape_);
        if (numel() > 0) std::memcpy(static_cast<void*>(t.data_), data_, static_cast<size_t>(numel()) * sizeof(T));
        return t;
    }
    void fill(T value) { std::fill(data_, data_ + numel(), value); }
    void set_zero() {
        if (numel() > 0) std::memset(static_cast<void*>(data_), 0, static_cast<size_t>(numel()) * sizeof(T));
    }
    void copy_from(const Tensor& other) {
        if (other.shape() != shape_) fail("copy_from: shape ", other.shape().str(), " into ", shape_.str());
        if (numel() > 0) std::memcpy(static_cast<void*>(data_), other.data(), static_cast<size_t>(numel()) * sizeof(T));
    }
    template <class U>
    Tensor<U> cast() const {
        Tensor<U> t(shape_);
        for (int64_t i = 0; i < numel(); ++i) t[i] = static_cast<U>(data_[i]);
        return t;
    }

    int64_t rows() const { return rank() == 0 ? 1 : numel() / std::max<int64_t>(dim(-1), 1); }
    int64_t cols() const { return rank() == 0 ? 1 : dim(-1); }
    MatrixMap<T> matrix() { return MatrixMap<T>(data_, rows(), cols()); }
    ConstMatrixMap<T> matrix() const { return ConstMatrixMap<T>(data_, rows(), cols()); }
    ArrayMap<T> array() { return ArrayMap<T>(data_, numel()); }
    ConstArrayMap<T> array() const { return ConstArrayMap<T>(data_, numel()); }

private:
    int64_t offset(std::initializer_list<int64_t> idx) const {
        if (static_cast<int>(idx.size()) != rank())
            fail("Tensor::at: ", idx.size(), " indices for shape ", shape_.str());
        int64_t off = 0;
        int i = 0;
        for (int64_t v : idx) {
            if (v < 0 || v >= shape_[i]) fail("Tensor::at: index ", v, " out of range in dim ", i, " of ", shape_.str());
            off = off * shape_[i] + v;
            ++i;
        }
        return off;
    }

    Shape shape_;
    std::shared_ptr<T> owner_;
    std::shared_ptr<void> keepalive_;
    T* data_ = nullptr;
};

}  // namespace sparsepose
