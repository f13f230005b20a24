// The pieces of group-relative policy optimisation (GRPO; Plan-R1's
// fine-tuning, paper Sec. 3.3 "GRPO surrogates for every branch"), as pure
// functions of tensors: group-relative step advantages summed as
// reward-to-go, the PPO clipped surrogate and the k3 KL estimator.
#pragma once

#include <torch/types.h>

namespace awm {

/// Masked mean of x over the entries where mask is 1 (0 when there are none).
torch::Tensor masked_mean(const torch::Tensor& x, const torch::Tensor& mask);

/// Which rewards the centring mean runs over.
enum class AdvantageCentre {
  kScene,  ///< Plan-R1: one mean per scene over all its rollouts and their counted steps
  kStep,   ///< one mean per (scene, step) over the rollouts counted at that step
};

struct GroupAdvantageOptions {
  AdvantageCentre centre = AdvantageCentre::kScene;
  double scale = 0.1;      ///< divide the centred rewards by this ...
  bool group_std = false;  ///< ... or by the standard deviation over the same rewards as the mean (+ 1e-6)
};

/// reward, mask [S, G, T] (S groups of G rollouts over T steps; mask 1 on
/// the steps that count) -> advantages [S, G, T], reward-to-go of the
/// centred rewards (Plan-R1's process supervision):
///   rt_{s,g,t} = (r_{s,g,t} - mean) / scale,
///   A_{s,g,t} = sum_{t' >= t} mask_{s,g,t'} rt_{s,g,t'}, 0 where masked,
/// the mean (and standard deviation) over the counted rewards of scene s
/// (kScene), or of scene s at step t (kStep). With kScene a rollout that
/// survives longer collects the above-average rewards of its extra steps;
/// with kStep the survivors are only compared among themselves.
/// `divisor`, when given, receives what the centred rewards were divided by,
/// broadcastable to [S, G, T] (options.scale, or the group std + 1e-6).
torch::Tensor group_advantages(const torch::Tensor& reward, const torch::Tensor& mask,
                               const GroupAdvantageOptions& options = {}, torch::Tensor* divisor = nullptr);

/// KL(pi || ref) estimator per sampled token (Schulman's k3, non-negative,
/// unbiased): exp(ref - logp) - (ref - logp) - 1, elementwise.
torch::Tensor kl_estimate(const torch::Tensor& logp, const torch::Tensor& ref_logp);

struct SurrogateResult {
  torch::Tensor loss;           ///< scalar: -masked mean of min(rho A, clip(rho) A)
  torch::Tensor clip_fraction;  ///< scalar: share of masked steps whose ratio left [1 - eps, 1 + eps]
};

/// PPO's clipped policy-ratio surrogate over sampled tokens: logp (with
/// gradient), old_logp, advantage and mask of one shape; rho = exp(logp -
/// old_logp).
SurrogateResult clipped_surrogate(const torch::Tensor& logp, const torch::Tensor& old_logp,
                                  const torch::Tensor& advantage, const torch::Tensor& mask, double clip);

/// The same surrogate with a weight per sampled token instead of a mean:
/// loss = -sum weight min(rho A, clip(rho) A) (Stage B's per-branch,
/// per-scene weights folded into one sum); clip_fraction over the tokens of
/// positive weight.
SurrogateResult weighted_clipped_surrogate(const torch::Tensor& logp, const torch::Tensor& old_logp,
                                           const torch::Tensor& advantage, const torch::Tensor& weight, double clip);

}  // namespace awm
