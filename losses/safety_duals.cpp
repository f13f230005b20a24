#include "losses/safety_duals.h"

#include <stdexcept>

namespace awm {

torch::Tensor safety_multipliers(double alpha_r, const torch::Tensor& zeta) {
  return torch::softmax(torch::cat({torch::full({1}, alpha_r, zeta.options()), zeta}), 0);
}

torch::Tensor zeta_for_weights(double alpha_r, const torch::Tensor& weights) {
  if (weights.dim() != 1 || weights.size(0) < 2 || !(weights > 0).all().item<bool>())
    throw std::invalid_argument("safety duals: the initial weights must be a vector of >= 2 positive numbers");
  return alpha_r + torch::log(weights.narrow(0, 1, weights.size(0) - 1) / weights[0]);
}

torch::Tensor mixed_violation(const torch::Tensor& v_top1, const torch::Tensor& v_pair, const torch::Tensor& p_pair) {
  const torch::Tensor p = p_pair.unsqueeze(-1);
  return (1.0 - p) * v_top1 + p * v_pair;
}

torch::Tensor dual_objective(double alpha_r, const torch::Tensor& zeta, const torch::Tensor& mean_violation,
                             const torch::Tensor& kappa) {
  const torch::Tensor lambda = safety_multipliers(alpha_r, zeta).narrow(0, 1, zeta.size(0));
  return (lambda * (mean_violation - kappa)).sum();
}

torch::Tensor dual_ascent_step(double alpha_r, const torch::Tensor& zeta, const torch::Tensor& mean_violation,
                               const torch::Tensor& kappa, double lr) {
  const torch::Tensor z = zeta.detach();
  const torch::Tensor lambda = safety_multipliers(alpha_r, z).narrow(0, 1, z.size(0));
  const torch::Tensor g = mean_violation - kappa;
  const torch::Tensor objective = (lambda * g).sum();
  return z + lr * lambda * (g - objective);
}

SafetyDualsImpl::SafetyDualsImpl(double alpha_r, const torch::Tensor& weights) : alpha_r_(alpha_r) {
  zeta_ = register_parameter("zeta", zeta_for_weights(alpha_r, weights.to(torch::kFloat)), /*requires_grad=*/false);
}

double SafetyDualsImpl::ascend(const torch::Tensor& mean_violation, const torch::Tensor& kappa, double lr) {
  torch::NoGradGuard no_grad;
  const double before = dual_objective(alpha_r_, zeta_, mean_violation, kappa).item<double>();
  zeta_.copy_(dual_ascent_step(alpha_r_, zeta_, mean_violation, kappa, lr));
  return before;
}

}  // namespace awm
