// The pretraining objective (paper Eq. 1): teacher-forced next-token
// cross-entropy, optionally weighted per step, and the weights that single
// out the steps where an agent's motion departs from its own past.
#pragma once

#include <torch/types.h>

namespace awm {

/// logits [B, N, T, V], target [B, N, T] int64, mask [B, N, T] bool -> the
/// label-smoothed cross-entropy over the steps of `mask`; with `weights`
/// ([B, N, T] float) the weighted mean sum_i w_i CE_i / sum_i w_i.
torch::Tensor next_token_loss(const torch::Tensor& logits, const torch::Tensor& target, const torch::Tensor& mask,
                              double smoothing, const torch::Tensor& weights = {});

/// Per step, the weight of its cross-entropy: `weight` where the target
/// token's mean speed differs from that of the token that reached the step
/// by more than `speed_change` m/s (a braking onset or a start that the
/// agent's own past does not announce), 1 elsewhere and where either token
/// is -1. prev_token, target [B, N, T] int64; agent_type [B, N] int64;
/// token_speed [types, V] float, m/s -> [B, N, T] float.
torch::Tensor departure_weights(const torch::Tensor& prev_token, const torch::Tensor& target,
                                const torch::Tensor& agent_type, const torch::Tensor& token_speed, double speed_change,
                                double weight);

}  // namespace awm
