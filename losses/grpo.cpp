#include "losses/grpo.h"

#include <ATen/ATen.h>

namespace awm {

torch::Tensor masked_mean(const torch::Tensor& x, const torch::Tensor& mask) {
  const torch::Tensor m = mask.to(x.scalar_type());
  return (x * m).sum() / m.sum().clamp_min(1.0);
}

torch::Tensor group_advantages(const torch::Tensor& reward, const torch::Tensor& mask,
                               const GroupAdvantageOptions& o, torch::Tensor* divisor) {
  TORCH_CHECK(reward.dim() == 3 && reward.sizes() == mask.sizes(), "group_advantages: reward and mask must be [S, G, T]");
  const torch::Tensor m = mask.to(torch::kFloat32);
  const torch::Tensor r = reward.to(torch::kFloat32) * m;
  const std::vector<int64_t> over = o.centre == AdvantageCentre::kScene ? std::vector<int64_t>{1, 2} : std::vector<int64_t>{1};
  const torch::Tensor count = m.sum(over, true);
  const torch::Tensor mean = r.sum(over, true) / count.clamp_min(1.0);
  torch::Tensor centred = (r - mean) * m;
  if (o.group_std) {
    const torch::Tensor var = (centred * centred).sum(over, true) / count.clamp_min(1.0);
    const torch::Tensor d = var.sqrt() + 1e-6;
    centred = centred / d;
    if (divisor) *divisor = d;
  } else {
    centred = centred / o.scale;
    if (divisor) *divisor = torch::full({1, 1, 1}, o.scale);
  }
  // Reward-to-go: reverse cumulative sum over time.
  const torch::Tensor to_go = centred.flip({2}).cumsum(2).flip({2});
  return to_go * m;
}

torch::Tensor kl_estimate(const torch::Tensor& logp, const torch::Tensor& ref_logp) {
  const torch::Tensor d = ref_logp - logp;
  return d.exp() - d - 1.0;
}

namespace {

// min(rho A, clip(rho) A) per token and whether rho left [1 - eps, 1 + eps].
torch::Tensor clipped_objective(const torch::Tensor& logp, const torch::Tensor& old_logp,
                                const torch::Tensor& advantage, double clip, torch::Tensor* outside) {
  const torch::Tensor ratio = (logp - old_logp).exp();
  *outside = ((ratio - 1.0).abs() > clip).to(torch::kFloat32).detach();
  return torch::min(ratio * advantage, ratio.clamp(1.0 - clip, 1.0 + clip) * advantage);
}

}  // namespace

SurrogateResult clipped_surrogate(const torch::Tensor& logp, const torch::Tensor& old_logp,
                                  const torch::Tensor& advantage, const torch::Tensor& mask, double clip) {
  torch::Tensor outside;
  const torch::Tensor objective = clipped_objective(logp, old_logp, advantage, clip, &outside);
  SurrogateResult out;
  out.loss = -masked_mean(objective, mask);
  out.clip_fraction = masked_mean(outside, mask.to(torch::kFloat32));
  return out;
}

SurrogateResult weighted_clipped_surrogate(const torch::Tensor& logp, const torch::Tensor& old_logp,
                                           const torch::Tensor& advantage, const torch::Tensor& weight, double clip) {
  torch::Tensor outside;
  const torch::Tensor objective = clipped_objective(logp, old_logp, advantage, clip, &outside);
  SurrogateResult out;
  out.loss = -(objective * weight).sum();
  out.clip_fraction = masked_mean(outside, (weight > 0).to(torch::kFloat32));
  return out;
}

}  // namespace awm
