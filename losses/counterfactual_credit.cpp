#include "losses/counterfactual_credit.h"

#include <torch/nn/functional/loss.h>

namespace awm {

torch::Tensor counterfactual_credit(const torch::Tensor& u_factual, const torch::Tensor& u_without,
                                    const torch::Tensor& u_background, const torch::Tensor& active,
                                    const CreditWeights& w) {
  const torch::Tensor loo = u_without - u_factual.unsqueeze(1);                       // [S, K]
  const torch::Tensor team = (u_background - u_factual).unsqueeze(1).expand_as(loo);  // [S, K]
  torch::Tensor credit;
  switch (w.mode) {
    case CreditMode::kHybrid: credit = w.loo * loo + w.team * team; break;
    case CreditMode::kGlobalBroadcast: credit = team; break;
    case CreditMode::kAssignmentOnly: credit = loo; break;
  }
  return torch::where(active.to(torch::kBool), credit, torch::zeros_like(credit));
}

torch::Tensor selector_target(const torch::Tensor& u_empty, const torch::Tensor& u_single) {
  return u_empty.unsqueeze(1) - u_single;
}

torch::Tensor pair_target(const torch::Tensor& u_primary, const torch::Tensor& u_pair) {
  return u_primary.unsqueeze(1) - u_pair;
}

torch::Tensor calibrator_loss(const torch::Tensor& logits, const torch::Tensor& pair_gain, const torch::Tensor& mask) {
  const torch::Tensor label = (pair_gain > 0).to(logits.dtype());
  const torch::Tensor per_scene = torch::binary_cross_entropy_with_logits(logits, label, {}, {}, at::Reduction::None);
  const torch::Tensor m = mask.to(logits.dtype());
  return (per_scene * m).sum() / m.sum().clamp_min(1.0);
}

}  // namespace awm
