#include "losses/next_token_loss.h"

#include <torch/nn/functional/loss.h>

namespace awm {

torch::Tensor next_token_loss(const torch::Tensor& logits, const torch::Tensor& target, const torch::Tensor& mask,
                              double smoothing, const torch::Tensor& weights) {
  namespace F = torch::nn::functional;
  const torch::Tensor rows = mask.reshape({-1}).nonzero().squeeze(-1);
  const torch::Tensor l = logits.reshape({-1, logits.size(-1)}).index_select(0, rows);
  const torch::Tensor t = target.reshape({-1}).index_select(0, rows);
  const auto options = F::CrossEntropyFuncOptions().label_smoothing(smoothing);
  if (!weights.defined()) return F::cross_entropy(l, t, options);
  const torch::Tensor ce = F::cross_entropy(l, t, F::CrossEntropyFuncOptions(options).reduction(torch::kNone));
  const torch::Tensor w = weights.reshape({-1}).index_select(0, rows).to(ce.scalar_type());
  return (ce * w).sum() / w.sum();
}

torch::Tensor departure_weights(const torch::Tensor& prev_token, const torch::Tensor& target,
                                const torch::Tensor& agent_type, const torch::Tensor& token_speed, double speed_change,
                                double weight) {
  const int64_t types = token_speed.size(0), vocab = token_speed.size(1);
  const torch::Tensor table = token_speed.reshape({-1});
  const torch::Tensor base = (agent_type.clamp(0, types - 1) * vocab).unsqueeze(-1);
  auto speed = [&](const torch::Tensor& token) {
    return table.index_select(0, (base + token.clamp(0, vocab - 1)).reshape({-1})).view(token.sizes());
  };
  const torch::Tensor both = (prev_token >= 0) & (target >= 0);
  const torch::Tensor departs = both & ((speed(target) - speed(prev_token)).abs() > speed_change);
  return torch::where(departs, torch::full({}, weight, token_speed.options()), torch::ones({}, token_speed.options()));
}

}  // namespace awm
