// Open-loop quality of a world policy (paper App. B.1 validation): 8 s
// token rollouts of every agent from the history end, compared with the
// logs, and the realism of what it generates.
#pragma once

#include <vector>

#include "rollout/token_rollout.h"

namespace awm {

struct OpenLoopFigures {
  double min_ade = 0.0;         ///< m, mean over vehicles of the best sample's ADE over 8 s
  double min_fde = 0.0;         ///< m, the same at 8 s
  double collision_rate = 0.0;  ///< vehicles whose box meets another agent's at some step (mean over samples)
  double offroad_rate = 0.0;    ///< vehicles with a corner > 0.3 m outside the drivable area at some step
  int vehicles = 0;             ///< scored vehicles: moving (> 1 m/s) at the history end, valid for 8 s
  int samples = 0;
};

/// `policy` drives every agent for 16 tokens, `samples` rollouts per scene
/// (common random numbers by sample index, seed `seed`).
OpenLoopFigures evaluate_open_loop(TokenPolicy& policy, const TokenVocabulary& vocab,
                                   const std::vector<const Scene*>& scenes, int samples, uint64_t seed);

}  // namespace awm
