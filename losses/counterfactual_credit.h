// Stage A's counterfactual credit and the targets of its coalition search
// (paper Sec. 3.2 Eq. hybrid_awm_reward, App. B.2), as pure functions of the
// utilities of role-switched branches. U is the planner's scene utility:
// the attackers want it low, so a credit is a utility drop.
#pragma once

#include <torch/types.h>

namespace awm {

/// How an attacker's reward is formed (paper Table 6's credit ablation).
enum class CreditMode {
  kHybrid,           ///< w_loo Delta_loo + w_team Delta_team
  kGlobalBroadcast,  ///< every attacker gets the team's Delta_team
  kAssignmentOnly,   ///< every attacker gets its own Delta_loo
};

struct CreditWeights {
  double loo = 0.5;   ///< omega_loo
  double team = 0.5;  ///< omega_team
  CreditMode mode = CreditMode::kHybrid;
};

/// Per scene s and coalition member k (K = K_max slots, `active` [S, K]):
/// Delta_loo[s, k] = U(A \ {k}) - U(A), Delta_team[s] = U(bg(A)) - U(A) and
/// the reward of `weights.mode`, [S, K], 0 where a slot is inactive.
/// `u_factual` [S] = U(A); `u_without` [S, K] = U(A \ {k}); `u_background`
/// [S] = U(bg(A)), every attacker switched to bg.
torch::Tensor counterfactual_credit(const torch::Tensor& u_factual, const torch::Tensor& u_without,
                                    const torch::Tensor& u_background, const torch::Tensor& active,
                                    const CreditWeights& weights);

/// The primary selector's regression target y_pri = U(empty) - U({i}),
/// [S, P] from `u_empty` [S] and `u_single` [S, P].
torch::Tensor selector_target(const torch::Tensor& u_empty, const torch::Tensor& u_single);

/// The pair ranker's target y_pair = U({i*}) - U({i*, j}), [S, R] from
/// `u_primary` [S] and `u_pair` [S, R].
torch::Tensor pair_target(const torch::Tensor& u_primary, const torch::Tensor& u_pair);

/// The calibrator's loss: binary cross-entropy of `logits` [S] against the
/// label 1[G_pair > 0], G_pair = U({i*}) - U({i*, j^}) [S], mean over the
/// scenes where `mask` [S] is 1 (0 without any).
torch::Tensor calibrator_loss(const torch::Tensor& logits, const torch::Tensor& pair_gain, const torch::Tensor& mask);

}  // namespace awm
