// How fine-tuning validates its planner in closed loop (GRPO reference and
// Stage B): as `awm eval` runs a learned planner, so that best.pt is chosen
// on the figure that is reported. Torch-free, for the trainers' headers.
#pragma once

#include "planner/planning_options.h"
#include "sim/closed_loop.h"

namespace awm {

/// The closed loop (its mode set by the trainer) and the planner's planning,
/// from the eval section (cli: validation_options).
struct ValidationOptions {
  ClosedLoopOptions loop;
  /// 8 scenes per batched rollout unless the eval section says otherwise.
  PlanningOptions planning = [] {
    PlanningOptions p;
    p.batch_scenes = 8;
    return p;
  }();
};

}  // namespace awm
