// Stage B's softmax safety duals (paper Sec. 3.3 "Safety-constrained dual
// update", App. B.3 Eq. of L_dual): [lambda_R, lambda_1..M] = softmax([alpha_R,
// zeta]) over the progress reward and the M safety costs, zeta raised by
// gradient ascent on L_dual = sum_m lambda_m (E[vbar_m] - kappa_m).
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

namespace awm {

/// [lambda_R, lambda_1..M] = softmax([alpha_R, zeta]): [M + 1] from zeta [M].
torch::Tensor safety_multipliers(double alpha_r, const torch::Tensor& zeta);

/// The zeta that makes the multipliers proportional to `weights` [M + 1]
/// (progress first, all > 0): zeta_m = alpha_R + log(w_m / w_R).
torch::Tensor zeta_for_weights(double alpha_r, const torch::Tensor& weights);

/// vbar_s,m = (1 - p_s) v^top1_s,m + p_s v^pair_s,m: [S, M] from v [S, M] and p [S].
torch::Tensor mixed_violation(const torch::Tensor& v_top1, const torch::Tensor& v_pair, const torch::Tensor& p_pair);

/// L_dual(zeta) = sum_m lambda_m(zeta) (vbar_m - kappa_m), differentiable in
/// zeta; `mean_violation` (E_s vbar) and `kappa` [M].
torch::Tensor dual_objective(double alpha_r, const torch::Tensor& zeta, const torch::Tensor& mean_violation,
                             const torch::Tensor& kappa);

/// One ascent step zeta + lr dL_dual/dzeta, in closed form:
/// dL/dzeta_k = lambda_k (g_k - L) with g = vbar - kappa.
torch::Tensor dual_ascent_step(double alpha_r, const torch::Tensor& zeta, const torch::Tensor& mean_violation,
                               const torch::Tensor& kappa, double lr);

/// The duals as a module, so checkpoints carry them: `zeta` [M] (a parameter
/// moved only by ascend, never by an optimiser of the planner), alpha_R fixed.
class SafetyDualsImpl : public torch::nn::Module {
 public:
  /// Starts with multipliers proportional to `weights` [M + 1] (progress first).
  SafetyDualsImpl(double alpha_r, const torch::Tensor& weights);
  torch::Tensor multipliers() const { return safety_multipliers(alpha_r_, zeta_); }
  /// One ascent step on L_dual; returns L_dual before the step.
  double ascend(const torch::Tensor& mean_violation, const torch::Tensor& kappa, double lr);
  const torch::Tensor& zeta() const { return zeta_; }

 private:
  double alpha_r_;
  torch::Tensor zeta_;
};
TORCH_MODULE(SafetyDuals);

}  // namespace awm
