#pragma once
// Shape: up to kMaxDims dimensions of a dense row-major tensor.
// Forward kinematics takes [B, T, 22, 3, 3], so 6 dims leaves room for one more.
#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

#include "error.hpp"

namespace sparsepose {

inline constexpr int kMaxDims = 6;

class Shape {
public:
    Shape() = default;
    Shape(std::initializer_list<int64_t> dims) { assign(dims.begin(), dims.end()); }
    explicit Shape(const std::vector<int64_t>& dims) { assign(dims.begin(), dims.end()); }

    int rank() const { return rank_; }
    // Negative indices count from the end (-1 = last dimension).
    int64_t operator[](int i) const { return dims_[static_cast<size_t>(normalize(i))]; }
    int64_t& operator[](int i) { return dims_[static_cast<size_t>(normalize(i))]; }

    int64_t numel() const {
        int64_t n = 1;
        for (int i = 0; i < rank_; ++i) n *= dims_[static_cast<size_t>(i)];
        return n;
    }
    // Product of dims [begin, end).
    int64_t prod(int begin, int end) const {
        int64_t n = 1;
        for (int i = begin; i < end; ++i) n *= dims_[static_cast<size_t>(i)];
        return n;
    }
    std::vector<int64_t> to_vector() const { return std::vector<int64_t>(dims_.begin(), dims_.begin() + rank_); }

    // Resolves a possibly negative axis, throwing if out of range.
    int normalize(int axis) const {
        int a = axis < 0 ? axis + rank_ : axis;
        if (a < 0 || a >= rank_) fail("shape ", str(), ": axis ", axis, " is out of range for rank ", rank_);
        return a;
    }

    Shape with(int axis, int64_t value) const {
        Shape s = *this;
        s[axis] = value;
        return s;
    }
    Shape without(int axis) const {
        int a = normalize(axis);
        std::vector<int64_t> d;
        for (int i = 0; i < rank_; ++i)
            if (i != a) d.push_back(dims_[static_cast<size_t>(i)]);
        return Shape(d);
    }
    Shape appended(int64_t value) const {
        std::vector<int64_t> d = to_vector();
        d.push_back(value);
        return Shape(d);
    }

    std::string str() const {
        std::string s = "[";
        for (int i = 0; i < rank_; ++i) {
            if (i) s += ", ";
            s += std::to_string(dims_[static_cast<size_t>(i)]);
        }
        return s + "]";
    }

    friend bool operator==(const Shape& a, const Shape& b) {
        if (a.rank_ != b.rank_) return false;
        for (int i = 0; i < a.rank_; ++i)
            if (a.dims_[static_cast<size_t>(i)] != b.dims_[static_cast<size_t>(i)]) return false;
        return true;
    }
    friend bool operator!=(const Shape& a, const Shape& b) { return !(a == b); }

private:
    template <class It>
    void assign(It begin, It end) {
        rank_ = 0;
        for (It it = begin; it != end; ++it) {
            if (rank_ == kMaxDims) fail("Shape: more than ", kMaxDims, " dimensions are not supported");
            if (*it < 0) fail("Shape: negative dimension ", *it);
            dims_[static_cast<size_t>(rank_++)] = static_cast<int64_t>(*it);
        }
    }

    std::array<int64_t, kMaxDims> dims_{};
    int rank_ = 0;
};

}  // namespace sparsepose
