#include "sim/planner.h"

#include <stdexcept>

namespace awm {

void Planner::reset_batch(const std::vector<const Scene*>& logs) {
  if (logs.size() != 1) throw std::logic_error(name() + " plans one scene at a time (batch_size 1)");
  reset(*logs[0]);
}

std::vector<PlannedTrajectory> Planner::plan_batch(const std::vector<PlannerInput>& inputs,
                                                   const std::vector<int>& slots) {
  for (int s : slots)
    if (s != 0) throw std::logic_error(name() + " plans one scene at a time (batch_size 1)");
  std::vector<PlannedTrajectory> out;
  for (const PlannerInput& in : inputs) out.push_back(plan(in));
  return out;
}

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
