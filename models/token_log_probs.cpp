#include "models/token_log_probs.h"

#include <limits>
#include <utility>

namespace awm {

namespace {

// Log-probabilities [B, N, T, V] of every token at steps history.. of
// `logits` under `dist` (-inf outside a slot's distribution) and which
// tokens are inside it.
std::pair<torch::Tensor, torch::Tensor> distribution_log_probs(const torch::Tensor& logits, int64_t history, int64_t T,
                                                               const torch::Tensor& agent_type,
                                                               const TokenDistribution& dist) {
  const int64_t V = logits.size(-1);
  const torch::Tensor l = logits.narrow(2, history, T) / dist.temperature;  // [B, N, T, V]
  const torch::Tensor sizes = torch::tensor(std::vector<int64_t>(dist.vocab.begin(), dist.vocab.end()));
  const torch::Tensor per_slot = sizes.index_select(0, agent_type.reshape({-1})).view({agent_type.size(0), agent_type.size(1), 1, 1});
  torch::Tensor usable = torch::arange(V, torch::kInt64).view({1, 1, 1, V}) < per_slot;
  usable = usable.expand(l.sizes());
  if (dist.top_k > 0 && dist.top_k < V) {
    // A stable descending sort puts equal logits in index order; the first k
    // usable ones are the set sample_token draws from.
    const torch::Tensor ranked = l.detach().masked_fill(~usable, -std::numeric_limits<float>::infinity());
    const torch::Tensor order = std::get<1>(ranked.sort(/*stable=*/true, /*dim=*/-1, /*descending=*/true));
    const torch::Tensor kept = torch::zeros_like(usable).scatter(-1, order.narrow(-1, 0, dist.top_k), true);
    usable = usable & kept;
  }
  return {torch::log_softmax(l.masked_fill(~usable, -std::numeric_limits<float>::infinity()), -1), usable};
}

}  // namespace

torch::Tensor token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                              const torch::Tensor& agent_type, const TokenDistribution& dist, torch::Tensor* entropy) {
  const auto [lp, usable] = distribution_log_probs(logits, history, tokens.size(2), agent_type, dist);
  if (entropy) *entropy = -torch::where(usable, lp.exp() * lp, torch::zeros_like(lp)).sum(-1);
  const torch::Tensor chosen = lp.gather(-1, tokens.clamp_min(0).unsqueeze(-1)).squeeze(-1);
  return torch::where(tokens >= 0, chosen, torch::zeros_like(chosen));
}

torch::Tensor token_kl(const torch::Tensor& logits, const torch::Tensor& reference_logits, int64_t history, int64_t T,
                       const torch::Tensor& agent_type, const TokenDistribution& dist) {
  TokenDistribution full = dist;
  full.top_k = 0;
  const auto [lp, usable] = distribution_log_probs(logits, history, T, agent_type, full);
  const torch::Tensor lq = distribution_log_probs(reference_logits, history, T, agent_type, full).first;
  // Masked before the product: outside the support lp and lq are -inf, and
  // a where() over exp(lp) (lp - lq) would pass 0 x NaN into the gradient.
  const torch::Tensor zero = torch::zeros_like(lp);
  return (torch::where(usable, lp.exp(), zero) * torch::where(usable, lp - lq, zero)).sum(-1);
}

torch::Tensor ego_token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                                  const TokenDistribution& dist, int ego_type, torch::Tensor* entropy) {
  const torch::Tensor ego_logits = logits.narrow(1, 0, 1);
  const torch::Tensor type = torch::full({logits.size(0), 1}, ego_type, torch::kInt64);
  const torch::Tensor lp = token_log_probs(ego_logits, history, tokens.unsqueeze(1), type, dist, entropy);
  if (entropy) *entropy = entropy->squeeze(1);
  return lp.squeeze(1);
}

}  // namespace awm
