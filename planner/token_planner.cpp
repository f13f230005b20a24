#include "planner/token_planner.h"

#include <filesystem>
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

// A checkpoint, or a TorchScript file when the name says "ts:" or the
// file is not a checkpoint.
std::shared_ptr<TokenPolicy> load_policy(const std::string& spec, const TokenVocabulary& vocab, const InputOptions& io) {
  const bool scripted = spec.rfind("ts:", 0) == 0;
  const std::string path = spec.substr(spec.find(':') + 1);
  if (!std::filesystem::exists(path)) throw CheckpointError("'" + path + "' does not exist");
  if (scripted) {
    try {
      return std::make_shared<ScriptedTokenPolicy>(torch::jit::load(path), vocab, io, greedy());
    } catch (const c10::Error& e) {
      throw CheckpointError("'" + path + "' is not a TorchScript module: " + std::string(e.what_without_backtrace()).substr(0, 200));
    }
  }
  TokenModel model(read_checkpoint_options(path));
  load_checkpoint(path, model);
  return std::make_shared<LearnedTokenPolicy>(model, vocab, io, greedy());
}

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

bool is_model_spec(const std::string& spec) { return spec.rfind("ckpt:", 0) == 0 || spec.rfind("ts:", 0) == 0; }

std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerResources& res) {
  if (!is_model_spec(name)) {
    if (name != "log-replay" && name != "idm" && name != "pdm-closed")
      throw std::invalid_argument("unknown planner '" + name + "' (valid: log-replay, idm, pdm-closed, ckpt:PATH, ts:PATH)");
    return make_rule_planner(name);
  }
  if (!res.vocab) throw std::invalid_argument("planner '" + name + "' needs the motion-token vocabulary");
  InputOptions io;
  io.max_agents = res.max_agents;
  io.max_polygons = res.max_polygons;
  std::shared_ptr<TokenPolicy> world;
  if (!res.world_model.empty()) {
    const std::string& w = res.world_model;
    world = load_policy(is_model_spec(w) ? w : "ckpt:" + w, *res.vocab, io);
  }
  return std::make_unique<TokenPlanner>(load_policy(name, *res.vocab, io), world, *res.vocab, name, res.max_agents);
}

}  // namespace awm
