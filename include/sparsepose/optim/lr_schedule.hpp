#pragma once
// Learning-rate schedules as closed forms of the epoch (the trainer calls lr(epoch) and sets it on the
// optimizer), matching PyTorch 1.13's torch.optim.lr_scheduler:
//
//   StepLR:            lr(e) = base_lr * gamma^floor(e / step_size)                (StepLR._get_closed_form_lr)
//   CosineAnnealingLR: lr(e) = eta_min + (base_lr - eta_min) * (1 + cos(pi * e / T_max)) / 2
//                      (Loshchilov & Hutter 2017, Eq. 5 without restarts; CosineAnnealingLR._get_closed_form_lr.
//                      PyTorch's step() uses an equivalent recursive form; past T_max both continue the cosine,
//                      rising again with period 2 T_max.)
//   e = 0, 1, ...: the epoch the rate is used in (PyTorch: before the scheduler's step at the end of epoch e).
#include <cmath>
#include <cstdint>

#include "../core/error.hpp"

namespace sparsepose::optim {

class StepLR {
public:
    StepLR(double base_lr, int64_t step_size, double gamma = 0.1) : base_lr_(base_lr), step_size_(step_size), gamma_(gamma) {
        if (!std::isfinite(base_lr) || base_lr < 0) fail("StepLR: invalid base_lr ", base_lr);
        if (step_size < 1) fail("StepLR: step_size must be >= 1, got ", step_size);
        if (!std::isfinite(gamma) || gamma < 0) fail("StepLR: invalid gamma ", gamma);
    }
    double lr(int64_t epoch) const {
        if (epoch < 0) fail("StepLR: negative epoch ", epoch);
        return base_lr_ * std::pow(gamma_, static_cast<double>(epoch / step_size_));
    }

private:
    double base_lr_;
    int64_t step_size_;
    double gamma_;
};

class CosineAnnealingLR {
public:
    CosineAnnealingLR(double base_lr, int64_t t_max, double eta_min = 0.0) : base_lr_(base_lr), t_max_(t_max), eta_min_(eta_min) {
        if (!std::isfinite(base_lr) || base_lr < 0) fail("CosineAnnealingLR: invalid base_lr ", base_lr);
        if (t_max < 1) fail("CosineAnnealingLR: T_max must be >= 1, got ", t_max);
        if (!std::isfinite(eta_min) || eta_min < 0) fail("CosineAnnealingLR: invalid eta_min ", eta_min);
    }
    double lr(int64_t epoch) const {
        if (epoch < 0) fail("CosineAnnealingLR: negative epoch ", epoch);
        const double pi = 3.14159265358979323846;
        return eta_min_ + (base_lr_ - eta_min_) * (1.0 + std::cos(pi * static_cast<double>(epoch) / static_cast<double>(t_max_))) / 2.0;
    }

private:
    double base_lr_;
    int64_t t_max_;
    double eta_min_;
};

}  // namespace sparsepose::optim
