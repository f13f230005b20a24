#include "losses/regret_cvar.h"

#include <stdexcept>
#include <string>

namespace awm {

torch::Tensor branch_regret(const torch::Tensor& j_reference, const torch::Tensor& j_planner) {
  return j_reference - j_planner;
}

torch::Tensor cvar_branch_weights(const torch::Tensor& delta_top1, const torch::Tensor& delta_pair,
                                  const torch::Tensor& p_pair, double tau) {
  if (!(tau > 0.0 && tau <= 1.0)) throw std::invalid_argument("CVaR tail level tau must be in (0, 1], got " + std::to_string(tau));
  const torch::Tensor d1 = delta_top1.detach(), d2 = delta_pair.detach();
  const torch::Tensor p = p_pair.detach().clamp(0.0, 1.0);
  const torch::Tensor pair_worse = d2 > d1, tie = d2 == d1;
  const torch::Tensor mu = torch::where(pair_worse, p, 1.0 - p);  // mass of the worse branch
  const torch::Tensor w_worse = torch::where(mu >= tau, torch::ones_like(mu), mu / tau);
  torch::Tensor w_pair = torch::where(pair_worse, w_worse, 1.0 - w_worse);
  w_pair = torch::where(tie, p, w_pair);
  return torch::stack({1.0 - w_pair, w_pair}, -1);
}

torch::Tensor retention_penalty(const torch::Tensor& margin, double eps_norm) {
  return torch::relu(-eps_norm - margin).pow(2);
}

torch::Tensor retention_weight(const torch::Tensor& margin, double eps_norm) {
  return 2.0 * torch::relu(-eps_norm - margin.detach());
}

torch::Tensor margin_surrogate_weight(const torch::Tensor& margin, double eps_norm, double lambda_margin,
                                      const torch::Tensor& divisor, const torch::Tensor& tokens, double discount_sum) {
  if (!(discount_sum > 0.0))
    throw std::invalid_argument("margin_surrogate_weight: the discount sum Z must be positive, got " + std::to_string(discount_sum));
  return lambda_margin * retention_weight(margin, eps_norm) * divisor.detach() * tokens.detach() / discount_sum;
}

}  // namespace awm
