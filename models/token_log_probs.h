// Log-probabilities of chosen tokens under a token model's logits, with
// gradients: the policy term of every policy-gradient loss.
#pragma once

#include <torch/types.h>

namespace awm {

/// Log-probabilities [B, T] of `tokens` [B, T] under the ego's (slot 0)
/// logits [B, N, H + T, V] at steps H.., softmax at `temperature` over the
/// first `vocab` entries; `entropy` (optional) gets the distribution's
/// entropy [B, T].
torch::Tensor ego_token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                                  int64_t vocab, double temperature, torch::Tensor* entropy = nullptr);

}  // namespace awm
