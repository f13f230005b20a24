#include "awm/coalition_search.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/linear.h>

namespace awm {

torch::Tensor selector_features(const torch::Tensor& h_probe, const std::vector<Proposal>& candidates,
                                const std::vector<uint8_t>& in_pool, int budget) {
  const int64_t C = h_probe.size(0);
  TORCH_CHECK(static_cast<int64_t>(candidates.size()) == C && static_cast<int64_t>(in_pool.size()) == C,
              "selector_features: ", C, " feature rows for ", candidates.size(), " candidates");
  std::vector<float> stats;
  for (int64_t c = 0; c < C; ++c) {
    const Proposal& p = candidates[c];
    const bool pooled = in_pool[c] != 0;
    stats.insert(stats.end(), {pooled ? 1.f : 0.f, pooled ? float(p.rank) / float(std::max(1, budget)) : 0.f,
                               float(p.q), float(p.q_bar), pooled ? float(p.psi) : 0.f,
                               pooled && p.rank == 0 ? 1.f : 0.f});
  }
  return torch::cat({h_probe, torch::tensor(stats).view({C, kSelectorStats}).to(h_probe.dtype())}, 1);
}

torch::Tensor pair_features(const torch::Tensor& h_primary, double q_bar_primary, double a_primary,
                            const torch::Tensor& h_partners, const torch::Tensor& q_bar, const torch::Tensor& psi,
                            const torch::Tensor& a) {
  const torch::Tensor hi = h_primary.unsqueeze(0).expand_as(h_partners);
  const torch::Tensor stats = torch::stack({torch::full_like(q_bar, q_bar_primary), q_bar, psi, a_primary - a}, 1);
  return torch::cat({hi, h_partners, (hi - h_partners).abs(), hi * h_partners, stats.to(h_partners.dtype())}, 1);
}

torch::Tensor calibrator_features(const torch::Tensor& phi, double g_hat, double a_primary, int pool_size,
                                  int runner_up_size) {
  const double sig = 1.0 / (1.0 + std::exp(-a_primary));
  const torch::Tensor stats = torch::tensor({float(g_hat), float(a_primary), float(sig), float(pool_size), float(runner_up_size)});
  return torch::cat({phi, stats.to(phi.dtype())}, 0);
}

CoalitionScorerImpl::CoalitionScorerImpl(int features, int hidden) {
  mlp_ = register_module("mlp", torch::nn::Sequential(torch::nn::Linear(features, hidden), torch::nn::ReLU(),
                                                      torch::nn::Linear(hidden, 1)));
}

torch::Tensor CoalitionScorerImpl::forward(const torch::Tensor& x) { return mlp_->forward(x).squeeze(-1); }

CoalitionSearch::CoalitionSearch(int model_hidden, int mlp_hidden)
    : selector(model_hidden + kSelectorStats, mlp_hidden),
      ranker(4 * model_hidden + kPairStats, mlp_hidden),
      calibrator(4 * model_hidden + kPairStats + kCalibratorStats, mlp_hidden) {}

std::vector<int> runner_up_pool(const torch::Tensor& a, int primary, int budget) {
  const torch::Tensor scores = a.detach().to(torch::kDouble).contiguous();
  const double* s = scores.data_ptr<double>();
  std::vector<int> order;
  for (int i = 0; i < scores.size(0); ++i)
    if (i != primary) order.push_back(i);
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return s[x] > s[y]; });
  if (static_cast<int>(order.size()) > budget) order.resize(std::max(0, budget));
  return order;
}

}  // namespace awm
