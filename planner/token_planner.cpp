#include "planner/token_planner.h"

#include <algorithm>

namespace awm {

namespace {

constexpr int kPlanTokens = 16;
// One token more than a plan needs, so that plans made between two token
// boundaries (up to 4 steps after t0) still reach 8 s ahead.
constexpr int kRolloutTokens = kPlanTokens + 1;

}  // namespace

TokenPlanner::TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world,
                           const TokenVocabulary& vocab, std::string name, int max_agents, int batch_size)
    : policy_(std::move(planner)),
      world_(world ? std::move(world) : std::make_shared<ConstantVelocityTokenPolicy>(vocab)),
      vocab_(vocab),
      name_(std::move(name)),
      max_agents_(max_agents),
      batch_size_(std::max(1, batch_size)) {}

void TokenPlanner::reset_batch(const std::vector<const Scene*>& logs) { rolled_.assign(logs.size(), Rollout{}); }

PlannedTrajectory TokenPlanner::plan(const PlannerInput& in) { return plan_batch({in}, {0}).front(); }

Scene TokenPlanner::view(const PlannerInput& in, int t0, int tokens) const {
  Scene view = in.world;
  view.history_steps = t0;
  view = with_nearest_agents(std::move(view), max_agents_);
  // The planner knows the signals now, not their schedule: they hold their
  // state at t0 through the plan.
  for (TrafficLight& l : view.traffic_lights)
    if (t0 < static_cast<int>(l.status.size())) std::fill(l.status.begin() + t0 + 1, l.status.end(), l.status[t0]);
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
  return view;
}

std::vector<PlannedTrajectory> TokenPlanner::plan_batch(const std::vector<PlannerInput>& inputs,
                                                        const std::vector<int>& slots) {
  // Roll out from each scene's last token boundary, all scenes whose last
  // rollout does not start there in one batch; the steps up to `now` are
  // already behind the ego.
  std::vector<Scene> views;
  std::vector<size_t> stale;
  for (size_t i = 0; i < inputs.size(); ++i) {
    const PlannerInput& in = inputs[i];
    const int slot = slots[i];
    if (slot >= static_cast<int>(rolled_.size())) rolled_.resize(slot + 1);
    const int t0 = in.now - in.now % kStepsPerToken;
    const Rollout& r = rolled_[slot];
    if (r.world == &in.world && r.seed == in.world.seed && r.t0 == t0) continue;
    views.push_back(view(in, t0, kRolloutTokens));
    stale.push_back(i);
  }
  if (!stale.empty()) {
    std::vector<const Scene*> scenes;
    for (const Scene& v : views) scenes.push_back(&v);
    const RolloutBatch batch = RolloutBatch::make(scenes, 1);
    const RolloutRecord rec = rollout(batch, vocab_, *policy_, *world_, kRolloutTokens, 0);
    for (size_t b = 0; b < stale.size(); ++b) {
      const PlannerInput& in = inputs[stale[b]];
      Rollout& r = rolled_[slots[stale[b]]];
      r.world = &in.world;
      r.seed = in.world.seed;
      r.t0 = in.now - in.now % kStepsPerToken;
      r.ego.clear();
      for (int k = 0; k <= kRolloutTokens * kStepsPerToken; ++k) r.ego.push_back(rec.state(int(b), 0, k));
    }
  }
  std::vector<PlannedTrajectory> out(inputs.size());
  for (size_t i = 0; i < inputs.size(); ++i) {
    const Rollout& r = rolled_[slots[i]];
    const int skip = inputs[i].now - r.t0;
    out[i].dt = inputs[i].world.dt;
    out[i].states.assign(r.ego.begin() + skip + 1, r.ego.begin() + skip + 1 + kPlanTokens * kStepsPerToken);
  }
  return out;
}

}  // namespace awm
