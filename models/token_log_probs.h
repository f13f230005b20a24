// Log-probabilities of chosen tokens under a token model's logits, with
// gradients: the policy term of every policy-gradient loss.
#pragma once

#include <array>

#include <torch/types.h>

namespace awm {

/// The distribution a rollout sampled a slot's token from (sample_token):
/// softmax at `temperature` over the first vocab[type] logits of the slot's
/// type, restricted to the `top_k` largest of them (<= 0: all; ties go to
/// the lower index, as in sample_token). Greedy rollouts are scored under
/// temperature 1 and top_k 0, the full distribution.
struct TokenDistribution {
  std::array<int64_t, 3> vocab{};  ///< tokens per type (vehicle, pedestrian, cyclist)
  double temperature = 1.0;
  int top_k = 0;
};

/// Log-probabilities [B, N, T] of `tokens` [B, N, T] (-1: none; those give 0)
/// under logits [B, N, H + T, V] at steps H.. for every slot, each under
/// `dist` for its `agent_type` [B, N]. The top-k set is chosen on detached
/// logits; the gradient flows through the renormalised ones. `entropy`
/// (optional) gets each distribution's entropy [B, N, T].
torch::Tensor token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                              const torch::Tensor& agent_type, const TokenDistribution& dist,
                              torch::Tensor* entropy = nullptr);

/// KL(p || q) [B, N, T] per slot and step between the distributions of
/// `logits` (p, with gradients) and `reference_logits` (q), both
/// [B, N, H + T, V], at steps H.. over each slot's type vocabulary under
/// dist's temperature (the whole vocabulary: top-k is ignored, so the KL
/// stays finite when the two top-k sets differ).
torch::Tensor token_kl(const torch::Tensor& logits, const torch::Tensor& reference_logits, int64_t history, int64_t T,
                       const torch::Tensor& agent_type, const TokenDistribution& dist);

/// The ego's (slot 0, of type index `ego_type`) row of token_log_probs,
/// [B, T], for ego tokens [B, T].
torch::Tensor ego_token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                                  const TokenDistribution& dist, int ego_type = 0, torch::Tensor* entropy = nullptr);

}  // namespace awm
