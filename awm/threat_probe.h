// The background probe's threat scores and the residual-coverage proposal
// pool (paper App. B.2): from the per-agent signals of an all-bg rollout,
// each agent's dense ego-centric threat r_dense, the probe signal r_probe
// with the hard TTC / collision indicators, the realism-penalised rbar, the
// scalar scores q = max_tau G(r_probe)_tau and qbar = max_tau G(rbar)_tau,
// and the sparse pool P_s. Plain C++.
#pragma once

#include <vector>

#include "rollout/agent_signals.h"

namespace awm {

/// Weights of the probe signals (App. B.2), each a config key.
struct ThreatConfig {
  double w_prox = 0.3, w_cpa = 0.4, w_block = 0.2, w_cutin = 0.1;  ///< r_dense = sum w r (each r in [0, 1])
  double prox_range = 20.0;  ///< m: r_prox = max(0, 1 - distance / prox_range)
  double cpa_range = 5.0;    ///< m: r_cpa = (1 - min(1, d_cpa / cpa_range)) (1 - t_cpa / cpa_horizon)
  double lambda_ttc = 1.0, lambda_col = 2.0;  ///< r_probe = max(r_dense, lambda_ttc I_ttc, lambda_col I_col)
  double w_kin = 1.0, w_road = 1.0, w_obs = 1.0;  ///< rbar = r_probe - w_kin c_kin - w_road c_road - w_obs c_obs
  double gamma = 0.95;       ///< discount of G per token step

  template <class V>
  void visit(V& v) {
    v("w_prox", w_prox, "weight of the proximity threat in r_dense");
    v("w_cpa", w_cpa, "weight of the closest-approach threat in r_dense");
    v("w_block", w_block, "weight of blocking the ego's route corridor in r_dense");
    v("w_cutin", w_cutin, "weight of cutting into the ego's lane in r_dense");
    v("prox_range", prox_range, "m: the proximity threat falls to 0 at this box distance");
    v("cpa_range", cpa_range, "m: the closest-approach threat falls to 0 at this miss distance");
    v("lambda_ttc", lambda_ttc, "r_probe floor when the TTC indicator is on");
    v("lambda_col", lambda_col, "r_probe floor when the agent touches the ego");
    v("w_kin", w_kin, "penalty weight of implausible kinematics in rbar");
    v("w_road", w_road, "penalty weight of driving off-road in rbar");
    v("w_obs", w_obs, "penalty weight of static-obstacle contact in rbar");
    v("gamma", gamma, "discount per token step of the threat returns G");
  }
};

/// G(v)_tau = sum_{t >= tau} gamma^(t - tau) v(t) for every tau, [H].
std::vector<double> discounted_returns(const std::vector<double>& v, double gamma);
/// max_tau G(v)_tau (0 for an empty v).
double max_discounted_return(const std::vector<double>& v, double gamma);

/// One non-ego agent of a probe rollout.
struct AgentThreat {
  int slot = 0;
  std::vector<double> r_probe, r_bar;  ///< [T]
  double q = 0.0, q_bar = 0.0;
};

/// w_kin c_kin + w_road c_road + w_obs c_obs of signal entry `i`: what
/// rbar subtracts from r_probe (and Stage A from an attacker's reward).
inline double realism_cost(const AgentSignals& s, size_t i, const ThreatConfig& c) {
  return c.w_kin * s.kinematic[i] + c.w_road * s.offroad[i] + c.w_obs * s.static_contact[i];
}

/// The threats of every agent valid at some step of rollout b (0 at steps
/// where it is not present).
std::vector<AgentThreat> agent_threats(const AgentSignals& signals, int b, const ThreatConfig& config);

struct ProposalConfig {
  int budget = 6;           ///< B_prop
  double threshold = 0.2;   ///< admit when psi / (q + eps) reaches it
  double eps = 1e-6;

  template <class V>
  void visit(V& v) {
    v("budget", budget, "B_prop: agents at most in the proposal pool");
    v("threshold", threshold, "residual ratio psi / (q + eps) an agent needs to join the pool");
    v("eps", eps, "epsilon of the residual ratio");
  }
};

/// An admitted proposal: its rank (admission order, 0 first) and scores.
struct Proposal {
  int slot = 0;
  int rank = 0;
  double q = 0.0, q_bar = 0.0;
  double psi = 0.0;  ///< residual coverage psi_i^S against the agents admitted before it (q for the first)
};

/// psi_i^S = max_tau G(max(r_i - max_{j in S} r_j, 0))_tau over r_probe.
double residual_coverage(const AgentThreat& agent, const std::vector<const AgentThreat*>& set, double gamma);

/// P_s: the agent with the highest qbar first, then, while the budget
/// lasts, the agent of largest residual coverage among those whose ratio
/// psi / (q + eps) passes the threshold. Only agents with qbar > 0 (whose
/// threat outweighs their realism penalties) are candidates, so a scene
/// without one has an empty pool: no attack.
std::vector<Proposal> proposal_pool(const std::vector<AgentThreat>& threats, const ProposalConfig& config,
                                    double gamma);

}  // namespace awm
