// Stage B's robust planner objective as pure functions of scene utilities
// (paper Sec. 3.3 Eqs. adv_regret, regret_dist, rob_loss; App. B.3): the
// reference-relative regret of each adversarial branch, the closed-form
// CVaR weights over the two-point regret distribution, and the asymmetric
// nominal-retention margin penalty with the per-scene weight through which
// it reaches the policy gradient (docs/stage_b.md derives it).
#pragma once

#include <torch/types.h>

namespace awm {

/// Delta^b = J^b(pi_ref) - J^b(pi_theta) (Eq. adv_regret), elementwise:
/// positive where the planner does worse than its reference.
torch::Tensor branch_regret(const torch::Tensor& j_reference, const torch::Tensor& j_planner);

/// The CVaR_tau allocation over D_s = {(Delta_top1, 1 - p_s), (Delta_pair,
/// p_s)} (App. B.3), per scene, detached. `delta_top1`, `delta_pair`,
/// `p_pair` [S]; tau in (0, 1]. With b(1) the branch of larger regret and
/// mu its mass: w_b(1) = 1 if mu >= tau, else mu / tau; w_b(2) = 1 - w_b(1).
/// On a tie the allocation is not unique (both orders give the same CVaR);
/// the tail then takes both branches in proportion to their mass, w = (1 -
/// p_s, p_s). tau = 1 gives the expected regret's weights, (1 - p_s, p_s),
/// for every scene. Returns [S, 2]: column 0 top-1, column 1 pair.
torch::Tensor cvar_branch_weights(const torch::Tensor& delta_top1, const torch::Tensor& delta_pair,
                                  const torch::Tensor& p_pair, double tau);

/// psi = [-eps_norm - m]_+^2 of the normal-branch margin m = J^norm(pi_theta)
/// - J^norm(pi_ref) (App. B.3 Eq. of psi_norm), elementwise.
torch::Tensor retention_penalty(const torch::Tensor& margin, double eps_norm);

/// d psi / d J^norm(pi_theta) with the sign flipped, 2 [-eps_norm - m]_+,
/// detached: the margin is a difference of rollout returns with no pathwise
/// gradient, so lambda_margin psi reaches theta as this weight times the
/// score-function gradient of J^norm, i.e. as an extra per-scene weight on
/// the normal branch's policy-gradient loss (scaled back to utility units by
/// the divisor of its advantages).
torch::Tensor retention_weight(const torch::Tensor& margin, double eps_norm);

/// The extra weight on the normal branch's surrogate l_norm through which
/// lambda_margin psi reaches theta, per scene, detached:
/// lambda_margin retention_weight(m) sigma n / Z. l_norm is the token mean
/// of the clipped surrogate over a group whose advantages are reward-to-go
/// sums of centred step utilities over `divisor` sigma [S], with `tokens`
/// n [S] the mean counted tokens per rollout of the group; J = sum_t gamma^t
/// u_t / Z with Z = `discount_sum`. At ratio 1, d l_norm = -(1 / (sigma n))
/// d E[sum_t u_t] and d J = (1 / Z) d E[sum_t u_t] (gamma = 1; below 1 the
/// surrogate's undiscounted sums approximate J's), hence the factor.
torch::Tensor margin_surrogate_weight(const torch::Tensor& margin, double eps_norm, double lambda_margin,
                                      const torch::Tensor& divisor, const torch::Tensor& tokens, double discount_sum);

}  // namespace awm
