// AWM inference per scene, batched over scenes (paper Sec. 3.2, App. B.2,
// Algorithm 1 Stage A lines "probe ... calibrate"): the background probe
// (every non-ego agent bg, the reference planner driving the ego), the
// proposal pool, the primary attacker, the conditional probe with it as
// atk, the pair ranker over the runner-up pool and the calibrator's
// admission probability of the pair.
#pragma once

#include <string>
#include <vector>

#include "awm/coalition_options.h"
#include "awm/coalition_search.h"
#include "models/learned_policy.h"

namespace awm {

/// The role table of a scene of `num_agents` agents with `attackers` (slots)
/// as atk: ego for slot 0, bg for the rest.
std::vector<Role> coalition_roles(int num_agents, const std::vector<int>& attackers);

/// The coalition the AWM proposes for one scene (slots of the scene's agents).
struct Coalition {
  std::vector<Proposal> pool;      ///< P_s, admission order
  std::vector<double> selector_score;  ///< a_i per pool entry
  int primary = -1;                ///< i*, -1: empty pool, no attack
  std::vector<int> runner_ups;     ///< R_s as indices into pool, best first
  int partner = -1;                ///< j^, -1: none considered
  double pair_gain = 0.0;          ///< g^(i*, j^)
  double p_pair = 0.0;             ///< p_s
  bool pair_admitted = false;
  /// What the scorers read, for training them: x_i of the pool [P, H + 6],
  /// phi(i*, j) of the runner-ups [R, 4H + 4] and psi_s of j^ [4H + 9]
  /// (undefined when there is nothing to score).
  torch::Tensor selector_input, pair_input, calibrator_input;
  /// The factual role table of the scene's agents: ego, atk for the coalition, bg else.
  std::vector<Role> roles(int num_agents) const;
};

/// Mean over the rolled-out steps of each slot's final-layer features of
/// `model` on a record: [B, N, H] (zeros where a slot was never valid).
torch::Tensor probe_features(TokenModel& model, const RolloutBatch& batch, const RolloutRecord& record,
                             const TokenVocabulary& vocab, const InputOptions& inputs);

/// The coalitions of `scenes` for the AWM `awm` (its bg / atk rows) against
/// the ego policy `planner` (the frozen reference planner), greedy probes.
std::vector<Coalition> find_coalitions(const std::vector<const Scene*>& scenes, TokenModel& awm, TokenPolicy& planner,
                                       CoalitionSearch& search, const TokenVocabulary& vocab, const InputOptions& inputs,
                                       const CoalitionOptions& options, uint64_t seed);

}  // namespace awm
