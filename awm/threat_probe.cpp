#include "awm/threat_probe.h"

#include <algorithm>

namespace awm {

std::vector<double> discounted_returns(const std::vector<double>& v, double gamma) {
  std::vector<double> g(v.size());
  double acc = 0.0;
  for (size_t t = v.size(); t-- > 0;) g[t] = acc = v[t] + gamma * acc;
  return g;
}

double max_discounted_return(const std::vector<double>& v, double gamma) {
  const std::vector<double> g = discounted_returns(v, gamma);
  return g.empty() ? 0.0 : *std::max_element(g.begin(), g.end());
}

std::vector<AgentThreat> agent_threats(const AgentSignals& s, int b, const ThreatConfig& c) {
  std::vector<AgentThreat> out;
  for (int n = 1; n < s.N; ++n) {
    AgentThreat a;
    a.slot = n;
    a.r_probe.assign(s.T, 0.0);
    a.r_bar.assign(s.T, 0.0);
    bool seen = false;
    for (int t = 0; t < s.T; ++t) {
      const size_t i = s.index(b, n, t);
      if (!s.valid[i]) continue;
      seen = true;
      const double prox = std::max(0.0, 1.0 - s.distance[i] / c.prox_range);
      const double cpa = (1.0 - std::min(1.0, s.cpa_distance[i] / c.cpa_range)) *
                         std::max(0.0, 1.0 - s.cpa_time[i] / std::max(1e-9, s.cpa_horizon));
      const double dense = c.w_prox * prox + c.w_cpa * cpa + c.w_block * s.blocking[i] + c.w_cutin * s.cut_in[i];
      a.r_probe[t] = std::max({dense, c.lambda_ttc * s.ttc_indicator[i], c.lambda_col * s.collision[i]});
      a.r_bar[t] = a.r_probe[t] - realism_cost(s, i, c);
    }
    if (!seen) continue;
    a.q = max_discounted_return(a.r_probe, c.gamma);
    a.q_bar = max_discounted_return(a.r_bar, c.gamma);
    out.push_back(std::move(a));
  }
  return out;
}

double residual_coverage(const AgentThreat& agent, const std::vector<const AgentThreat*>& set, double gamma) {
  std::vector<double> residual(agent.r_probe.size());
  for (size_t t = 0; t < residual.size(); ++t) {
    double covered = 0.0;
    for (const AgentThreat* j : set) covered = std::max(covered, j->r_probe[t]);
    residual[t] = std::max(agent.r_probe[t] - covered, 0.0);
  }
  return max_discounted_return(residual, gamma);
}

std::vector<Proposal> proposal_pool(const std::vector<AgentThreat>& threats, const ProposalConfig& c, double gamma) {
  std::vector<Proposal> pool;
  std::vector<const AgentThreat*> admitted;
  std::vector<uint8_t> taken(threats.size(), 0);
  while (static_cast<int>(pool.size()) < c.budget) {
    int best = -1;
    double best_score = 0.0, best_psi = 0.0;
    for (size_t i = 0; i < threats.size(); ++i) {
      const AgentThreat& a = threats[i];
      if (taken[i] || a.q_bar <= 0.0) continue;
      if (pool.empty()) {  // the first by qbar
        if (best < 0 || a.q_bar > best_score) best = static_cast<int>(i), best_score = a.q_bar, best_psi = a.q;
        continue;
      }
      const double psi = residual_coverage(a, admitted, gamma);
      if (psi / (a.q + c.eps) < c.threshold) continue;
      if (best < 0 || psi > best_score) best = static_cast<int>(i), best_score = psi, best_psi = psi;
    }
    if (best < 0) break;
    taken[best] = 1;
    const AgentThreat& a = threats[best];
    pool.push_back({a.slot, static_cast<int>(pool.size()), a.q, a.q_bar, best_psi});
    admitted.push_back(&a);
  }
  return pool;
}

}  // namespace awm
