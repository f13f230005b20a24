// How a learned planner plans in the closed loop: the eval section's planner
// keys, shared by `awm eval`'s planners (PlannerResources) and fine-tuning's
// closed-loop validations (ValidationOptions). Torch-free.
#pragma once

#include "rollout/token_feasibility.h"

namespace awm {

struct PlanningOptions {
  int batch_scenes = 1;  ///< scenes per batched rollout (TokenPlanner::batch_size)
  int plan_tokens = 8;   ///< PlanCandidates::plan_tokens
  /// Plans per replanning, the greedy one and candidates - 1 sampled at
  /// candidate_top_k / candidate_temperature, the best by PDM-Closed's
  /// proposal scoring followed (PlanCandidates).
  int candidates = 1;
  int candidate_top_k = 5;
  double candidate_temperature = 1.0;
  bool stopping_check = false;  ///< PlanCandidates::stopping_check
  int departure_horizon = 0;    ///< the greedy plan's SamplingOptions::departure_horizon
  bool braking_forecasts = false;  ///< PlanCandidates::braking_forecasts
  bool planned_history = false;    ///< PlanCandidates::planned_history
  double plan_smoothing = 0.0;     ///< PlanCandidates::plan_smoothing
  FeasibilityOptions plan_filter;   ///< on the ego's plan tokens (greedy and candidates)
  FeasibilityOptions world_filter;  ///< on the world model's tokens inside the plans
};

}  // namespace awm
