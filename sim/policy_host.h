// The policy-host mode of the closed loop (paper App. B.4): a world
// TokenPolicy (IDM tokens, pi_pred, the AWM) drives every non-ego agent
// with a motion token each 0.5 s, chosen from the simulated world, and the
// transition's sub-steps are revealed one 0.1 s step at a time so that the
// planner never sees ahead.
#pragma once

#include <cstdint>
#include <vector>

#include "rollout/token_rollout.h"
#include "scenario/scene.h"

namespace awm {

class PolicyHost {
 public:
  /// `world` is the simulated scene (one rollout slot per agent); `policy`
  /// and `vocab` must outlive the host. Throws std::invalid_argument when
  /// `start` is not on a token boundary.
  PolicyHost(const Scene& world, TokenPolicy& policy, const TokenVocabulary& vocab, uint64_t seed, int start);

  /// Writes the non-ego agents' states at t + 1 into `world`: at a token
  /// boundary the policy acts on the world at t first.
  void step(int t, Scene* world);

 private:
  TokenPolicy& policy_;
  const TokenVocabulary& vocab_;
  uint64_t seed_;
  int start_;
  RolloutBatch batch_;
  std::vector<AgentState> substeps_;  // [N * 5] of the current token
  std::vector<uint8_t> alive_;        // [N]
  std::vector<int32_t> last_token_;   // [N] each agent's token of the step before (-1: none)
};

}  // namespace awm
