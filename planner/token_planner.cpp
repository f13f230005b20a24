#include "planner/token_planner.h"

namespace awm {

namespace {

constexpr int kPlanTokens = 16;

}  // namespace

TokenPlanner::TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world,
                           const TokenVocabulary& vocab, std::string name, int max_agents)
    : policy_(std::move(planner)),
      world_(world ? std::move(world) : std::make_shared<ConstantVelocityTokenPolicy>(vocab)),
      vocab_(vocab),
      name_(std::move(name)),
      max_agents_(max_agents) {}

PlannedTrajectory TokenPlanner::plan(const PlannerInput& in) {
  // Roll out from the last token boundary; the steps up to `now` are
  // already behind the ego.
  const int t0 = in.now - in.now % kStepsPerToken;
  const int skip = in.now - t0;
  Scene view = in.world;
  view.history_steps = t0;
  view = with_nearest_agents(std::move(view), max_agents_);
  const int tokens = kPlanTokens + (skip > 0 ? 1 : 0);
  // Near the end of the log the plan reaches past it: extend the arrays
  // (nothing valid there, lights holding their last state).
  const int needed = t0 + tokens * kStepsPerToken + 1;
  if (view.num_steps < needed) {
    for (Agent& a : view.agents) {
      a.states.resize(needed, a.states.back());
      a.valid.resize(needed, 0);
    }
    for (TrafficLight& l : view.traffic_lights)
      if (!l.status.empty()) l.status.resize(needed, l.status.back());
    view.num_steps = needed;
  }
  const RolloutBatch batch = RolloutBatch::make({&view}, 1);
  const RolloutRecord r = rollout(batch, vocab_, *policy_, *world_, tokens, view.seed);
  PlannedTrajectory out;
  out.dt = in.world.dt;
  for (int k = skip + 1; k <= skip + kPlanTokens * kStepsPerToken; ++k) out.states.push_back(r.state(0, 0, k));
  return out;
}

}  // namespace awm
