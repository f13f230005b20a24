// How fine-tuning validates its planner in closed loop (GRPO reference and
// Stage B): as `awm eval` runs a learned planner, so that best.pt is chosen
// on the figure that is reported. Torch-free, for the trainers' headers.
#pragma once

#include "sim/closed_loop.h"

namespace awm {

/// The closed loop (its mode set by the trainer) and the planner's planning,
/// from the eval section (cli: validation_options).
struct ValidationOptions {
  ClosedLoopOptions loop;
  int plan_tokens = 8;                ///< PlanCandidates::plan_tokens
  int candidates = 1;                 ///< PlanCandidates::candidates (the greedy plan and K - 1 sampled)
  int candidate_top_k = 5;            ///< the sampled plans' top-k
  double candidate_temperature = 1.0; ///< and temperature
  bool stopping_check = false;        ///< PlanCandidates::stopping_check
  int batch_scenes = 8;               ///< scenes per batched rollout
};

}  // namespace awm
