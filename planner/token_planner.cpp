#include "planner/token_planner.h"

#include <stdexcept>

#include "models/checkpoint.h"
#include "planner/rule_planners.h"

namespace awm {

namespace {

constexpr int kPlanTokens = 16;

SamplingOptions greedy() {
  SamplingOptions s;
  s.greedy = true;
  return s;
}

TokenModel load_model(const std::string& path) {
  TokenModel model(read_checkpoint_options(path));
  load_checkpoint(path, model);
  return model;
}

}  // namespace

TokenPlanner::TokenPlanner(TokenModel planner, std::shared_ptr<TokenPolicy> world, const TokenVocabulary& vocab,
                           InputOptions inputs, std::string name)
    : policy_(std::move(planner), vocab, inputs, greedy()),
      world_(world ? std::move(world) : std::make_shared<ConstantVelocityTokenPolicy>(vocab)),
      vocab_(vocab),
      name_(std::move(name)) {}

PlannedTrajectory TokenPlanner::plan(const PlannerInput& in) {
  // Roll out from the last token boundary; the steps up to `now` are
  // already behind the ego.
  const int t0 = in.now - in.now % kStepsPerToken;
  const int skip = in.now - t0;
  Scene view = in.world;
  view.history_steps = t0;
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
  const RolloutRecord r = rollout(batch, vocab_, policy_, *world_, tokens, view.seed);
  PlannedTrajectory out;
  out.dt = in.world.dt;
  for (int k = skip + 1; k <= skip + kPlanTokens * kStepsPerToken; ++k) out.states.push_back(r.state(0, 0, k));
  return out;
}

std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerResources& res) {
  if (name.rfind("ckpt:", 0) != 0) {
    if (name != "log-replay" && name != "idm" && name != "pdm-closed")
      throw std::invalid_argument("unknown planner '" + name + "' (valid: log-replay, idm, pdm-closed, ckpt:PATH)");
    return make_rule_planner(name);
  }
  if (!res.vocab) throw std::invalid_argument("planner '" + name + "' needs the motion-token vocabulary");
  const std::string path = name.substr(5);
  InputOptions io;
  io.max_agents = res.max_agents;
  io.max_polygons = res.max_polygons;
  std::shared_ptr<TokenPolicy> world;
  if (!res.world_model.empty())
    world = std::make_shared<LearnedTokenPolicy>(load_model(res.world_model), *res.vocab, io, greedy());
  return std::make_unique<TokenPlanner>(load_model(path), world, *res.vocab, io, name);
}

}  // namespace awm
