// The learned coalition search of the AWM (paper Sec. 3.2, App. B.2
// "Feature representations"): the primary selector f_pri over the proposal
// pool, the conditional pair ranker f_pair and the scene-level calibrator
// q_eta, with the feature vectors they read.
#pragma once

#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/pimpl.h>

#include "awm/threat_probe.h"

namespace awm {

/// x_i = [h_probe_i, 1(i in P_s), rank(i) / B_prop, q_i, qbar_i, psi_i^S, m_i]
/// per candidate, [C, H + 6], from the probe's final-layer features of the
/// candidates `h_probe` [C, H] and their proposals (`in_pool` 0: an agent
/// outside the pool, rank and psi 0). m_i marks the first-stage candidate,
/// the one admitted by qbar rather than by residual coverage.
torch::Tensor selector_features(const torch::Tensor& h_probe, const std::vector<Proposal>& candidates,
                                const std::vector<uint8_t>& in_pool, int budget);
constexpr int kSelectorStats = 6;

/// phi(i*, j) = [h_i*, h_j, |h_i* - h_j|, h_i* (.) h_j, qbar_i*, qbar_j,
/// psi_j^{i*}, a_i* - a_j] for every partner j, [J, 4H + 4], from the
/// conditional probe's features `h_primary` [H] and `h_partners` [J, H],
/// and the partners' qbar, residual coverage against i* and selector
/// scores [J].
torch::Tensor pair_features(const torch::Tensor& h_primary, double q_bar_primary, double a_primary,
                            const torch::Tensor& h_partners, const torch::Tensor& q_bar, const torch::Tensor& psi,
                            const torch::Tensor& a);
constexpr int kPairStats = 4;

/// psi_s = [phi(i*, j^), g^, a_i*, sigmoid(a_i*), |P_s|, |R_s|], [4H + 9].
torch::Tensor calibrator_features(const torch::Tensor& phi, double g_hat, double a_primary, int pool_size,
                                  int runner_up_size);
constexpr int kCalibratorStats = 5;

/// Two-layer MLP scorer: features [..., F] -> scores [...].
class CoalitionScorerImpl : public torch::nn::Module {
 public:
  CoalitionScorerImpl(int features, int hidden);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Sequential mlp_{nullptr};
};
TORCH_MODULE(CoalitionScorer);

/// f_pri, f_pair and the calibrator's logit for an AWM of hidden size H.
struct CoalitionSearch {
  CoalitionSearch(int model_hidden, int mlp_hidden);
  CoalitionScorer selector, ranker, calibrator;
};

/// R_s: the indices of the `budget` largest scores `a` [C] other than `primary`, best first.
std::vector<int> runner_up_pool(const torch::Tensor& a, int primary, int budget);

}  // namespace awm
