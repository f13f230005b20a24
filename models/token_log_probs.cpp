#include "models/token_log_probs.h"

namespace awm {

torch::Tensor ego_token_log_probs(const torch::Tensor& logits, int64_t history, const torch::Tensor& tokens,
                                  int64_t vocab, double temperature, torch::Tensor* entropy) {
  const torch::Tensor l = logits.select(1, 0).narrow(1, history, tokens.size(1)).narrow(-1, 0, vocab) / temperature;
  const torch::Tensor lp = torch::log_softmax(l, -1);  // [B, T, K]
  if (entropy) *entropy = -(lp.exp() * lp).sum(-1);
  return lp.gather(-1, tokens.clamp_min(0).unsqueeze(-1)).squeeze(-1);
}

}  // namespace awm
