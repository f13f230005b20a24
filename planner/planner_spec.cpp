#include "planner/planner_spec.h"

#include <filesystem>
#include <stdexcept>

#include "models/checkpoint.h"
#include "planner/rule_planners.h"
#include "planner/token_planner.h"

namespace awm {

namespace {

SamplingOptions greedy() {
  SamplingOptions s;
  s.greedy = true;
  return s;
}

}  // namespace

std::unique_ptr<TokenPolicy> load_token_policy(const std::string& spec, const TokenVocabulary& vocab,
                                               const InputOptions& io, const SamplingOptions* sampling) {
  const SamplingOptions s = sampling ? *sampling : greedy();
  const bool scripted = spec.rfind("ts:", 0) == 0;
  const std::string path = spec.substr(spec.find(':') + 1);
  if (!std::filesystem::exists(path)) throw CheckpointError("'" + path + "' does not exist");
  if (scripted) {
    try {
      return std::make_unique<ScriptedTokenPolicy>(torch::jit::load(path), vocab, io, s);
    } catch (const c10::Error& e) {
      throw CheckpointError("'" + path + "' is not a TorchScript module: " + std::string(e.what_without_backtrace()).substr(0, 200));
    }
  }
  return std::make_unique<LearnedTokenPolicy>(load_token_model(path), vocab, io, s);
}

bool is_model_spec(const std::string& spec) { return spec.rfind("ckpt:", 0) == 0 || spec.rfind("ts:", 0) == 0; }

bool is_token_planner_spec(const std::string& spec) { return is_model_spec(spec) || spec.rfind("tokens:", 0) == 0; }

namespace {

// "tokens:idm" / "tokens:constant-velocity": a rule token policy drives the
// ego through the learned planners' pipeline (token rollouts of 8 s, the
// world policy around it, the tracker), so its score is what the token
// quantisation and the tracker leave of the rule.
std::shared_ptr<TokenPolicy> rule_token_policy(const std::string& name, const TokenVocabulary& vocab) {
  if (name == "tokens:idm") return std::make_shared<IdmTokenPolicy>(vocab);
  if (name == "tokens:constant-velocity") return std::make_shared<ConstantVelocityTokenPolicy>(vocab);
  return nullptr;
}

}  // namespace

std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerResources& res) {
  const bool rule_tokens = is_token_planner_spec(name) && !is_model_spec(name);
  if (!is_token_planner_spec(name)) {
    if (name != "log-replay" && name != "idm" && name != "pdm-closed")
      throw std::invalid_argument("unknown planner '" + name +
                                  "' (valid: log-replay, idm, pdm-closed, ckpt:PATH, ts:PATH, tokens:idm, tokens:constant-velocity)");
    return make_rule_planner(name);
  }
  if (!res.vocab) throw std::invalid_argument("planner '" + name + "' needs the motion-token vocabulary");
  InputOptions io;
  io.max_agents = res.max_agents;
  io.max_polygons = res.max_polygons;
  const SamplingOptions plan = greedy_plan_sampling(res.planning), world_plan = world_plan_sampling(res.planning);
  std::shared_ptr<TokenPolicy> world;
  if (!res.world_model.empty()) {
    const std::string& w = res.world_model;
    world = load_token_policy(is_model_spec(w) ? w : "ckpt:" + w, *res.vocab, io, &world_plan);
  }
  std::shared_ptr<TokenPolicy> ego = rule_tokens ? rule_token_policy(name, *res.vocab) : nullptr;
  if (rule_tokens && !ego)
    throw std::invalid_argument("unknown planner '" + name + "' (valid token rules: tokens:idm, tokens:constant-velocity)");
  if (!ego) ego = load_token_policy(name, *res.vocab, planner_view(io), &plan);
  std::shared_ptr<TokenPolicy> sampler;
  if (res.planning.candidates > 1) {
    if (rule_tokens) throw std::invalid_argument("planner '" + name + "' is deterministic: candidates need a token model");
    const SamplingOptions s = candidate_sampling(res.planning);
    sampler = load_token_policy(name, *res.vocab, planner_view(io), &s);
  }
  return std::make_unique<TokenPlanner>(ego, world, *res.vocab, name, res.max_agents, res.planning.batch_scenes,
                                        plan_candidates(res.planning, std::move(sampler)));
}

PlannerFactory planner_factory(const std::string& spec, const PlannerResources& resources) {
  return [spec, resources] { return make_planner(spec, resources); };
}

}  // namespace awm
