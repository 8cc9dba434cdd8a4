#pragma once
// FID: the Frechet distance between Gaussian fits of two feature sets (Heusel et al. 2017), here over
// motion-encoder latents of predicted and true windows (docs/metrics.md).
//
//   features: [D] per sample           mean: [D]        covariance: [D, D], unbiased (divides by N - 1)
//   FID = |mu1 - mu2|^2 + tr(S1) + tr(S2) - 2 tr( sqrt( sqrt(S1) S2 sqrt(S1) ) )
//
// The square roots use Eigen's SelfAdjointEigenSolver on symmetric positive semi-definite matrices
// (eigenvalues below 0 from rounding are set to 0), so no complex sqrtm is needed:
// tr sqrt(S1 S2) = tr sqrt(sqrt(S1) S2 sqrt(S1)) because the two matrices are similar.
// With N <= D samples in either set the sample covariance cannot be full rank (it has rank <= N - 1);
// the FID is then NOT AVAILABLE (std::nullopt), never a made-up number.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <optional>

#include "../core/error.hpp"

namespace sparsepose::eval {

// Running mean and co-moment (Welford / Chan et al.), so feature sets add sample by sample and merge
// across sequences and threads without storing the samples.
class GaussianStats {
public:
    GaussianStats() = default;
    explicit GaussianStats(Eigen::Index dim) { reset(dim); }

    void reset(Eigen::Index dim) {
        n_ = 0;
        mean_ = Eigen::VectorXd::Zero(dim);
        m2_ = Eigen::MatrixXd::Zero(dim, dim);
    }
    int64_t count() const { return n_; }
    Eigen::Index dim() const { return mean_.size(); }

    void add(const Eigen::VectorXd& x) {
        if (n_ == 0 && mean_.size() == 0) reset(x.size());
        if (x.size() != dim()) fail("GaussianStats::add: feature of size ", x.size(), " into statistics of size ", dim());
        if (!x.allFinite()) fail("GaussianStats::add: non-finite feature");
        ++n_;
        Eigen::VectorXd delta = x - mean_;
        mean_ += delta / static_cast<double>(n_);
        m2_.noalias() += delta * (x - mean_).transpose();
    }

    void merge(const GaussianStats& o) {
        if (o.n_ == 0) return;
        if (n_ == 0) {
            *this = o;
            return;
        }
        if (o.dim() != dim()) fail("GaussianStats::merge: sizes ", dim(), " and ", o.dim());
        const double na = static_cast<double>(n_), nb = static_cast<double>(o.n_), n = na + nb;
        Eigen::VectorXd delta = o.mean_ - mean_;
        mean_ += delta * (nb / n);
        m2_ += o.m2_ + delta * delta.transpose() * (na * nb / n);
        n_ += o.n_;
    }

    const Eigen::VectorXd& mean() const { return mean_; }
    // Unbiased sample covariance (N - 1), symmetrized.
    Eigen::MatrixXd covariance() const {
        if (n_ < 2) fail("GaussianStats::covariance: needs at least 2 samples, have ", n_);
        Eigen::MatrixXd c = m2_ / static_cast<double>(n_ - 1);
        return 0.5 * (c + c.transpose());
    }

private:
    int64_t n_ = 0;
    Eigen::VectorXd mean_;
    Eigen::MatrixXd m2_;
};

// Square root of a symmetric positive semi-definite matrix: V diag(sqrt(max(l, 0))) V^T.
inline Eigen::MatrixXd psd_sqrt(const Eigen::MatrixXd& s) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (s + s.transpose()));
    if (es.info() != Eigen::Success) fail("psd_sqrt: the eigen decomposition of a ", s.rows(), "x", s.cols(), " matrix failed");
    Eigen::VectorXd r = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
    return es.eigenvectors() * r.asDiagonal() * es.eigenvectors().transpose();
}

// Frechet distance of N(mu1, s1) and N(mu2, s2). Non-negative: a rounding residue below 0 returns 0.
inline double frechet_distance(const Eigen::VectorXd& mu1, const Eigen::MatrixXd& s1, const Eigen::VectorXd& mu2,
                               const Eigen::MatrixXd& s2) {
    const Eigen::Index d = mu1.size();
    if (d == 0 || mu2.size() != d || s1.rows() != d || s1.cols() != d || s2.rows() != d || s2.cols() != d)
        fail("frechet_distance: sizes mu1 ", mu1.size(), ", s1 ", s1.rows(), "x", s1.cols(), ", mu2 ", mu2.size(), ", s2 ",
             s2.rows(), "x", s2.cols());
    if (!mu1.allFinite() || !mu2.allFinite() || !s1.allFinite() || !s2.allFinite())
        fail("frechet_distance: non-finite mean or covariance");
    Eigen::MatrixXd r1 = psd_sqrt(s1);
    Eigen::MatrixXd m = r1 * s2 * r1;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (m + m.transpose()), Eigen::EigenvaluesOnly);
    if (es.info() != Eigen::Success) fail("frechet_distance: the eigen decomposition failed (size ", d, ")");
    double tr_sqrt = es.eigenvalues().cwiseMax(0.0).cwiseSqrt().sum();
    double f = (mu1 - mu2).squaredNorm() + s1.trace() + s2.trace() - 2.0 * tr_sqrt;
    return std::max(0.0, f);
}

// FID of two feature sets; std::nullopt when either has N <= D samples (rank-deficient covariance).
inline std::optional<double> fid(const GaussianStats& a, const GaussianStats& b) {
    if (a.count() == 0 || b.count() == 0) return std::nullopt;
    if (a.dim() != b.dim()) fail("fid: feature sizes differ: ", a.dim(), " and ", b.dim());
    if (a.count() <= a.dim() || b.count() <= b.dim()) return std::nullopt;
    return frechet_distance(a.mean(), a.covariance(), b.mean(), b.covariance());
}

}  // namespace sparsepose::eval
