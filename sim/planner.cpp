#include "sim/planner.h"

namespace awm {

PlannedTrajectory LogReplayPlanner::plan(const PlannerInput& input) {
  PlannedTrajectory out;
  const Agent& expert = log_->ego();
  int last = input.now;
  for (int t = input.now + 1; t <= input.now + 80; ++t) {
    if (t < log_->num_steps && expert.valid[t]) last = t;
    AgentState s = expert.states[last];
    if (last != t) s.vx = s.vy = 0.f;  // past the end of the log: hold still
    out.states.push_back(s);
  }
  return out;
}

}  // namespace awm
