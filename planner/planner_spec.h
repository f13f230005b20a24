// Planners built from a spec string: the rule planners by name and the
// learned TokenPlanner from a checkpoint ("ckpt:PATH") or its TorchScript
// export ("ts:PATH"), with the world model that drives the other agents
// inside its plans.
#pragma once

#include <memory>
#include <string>

#include "models/learned_policy.h"
#include "models/model_inputs.h"
#include "planner/planning_options.h"
#include "sim/evaluation.h"

namespace awm {

struct TokenVocabulary;

/// Where learned planners come from.
struct PlannerResources {
  const TokenVocabulary* vocab = nullptr;  ///< required for "ckpt:" planners
  std::string world_model;                 ///< world model inside plans (ckpt or ts file); empty: constant velocity
  int max_agents = 32, max_polygons = 256;
  PlanningOptions planning;                ///< learned planners: batch, plan length, candidates, stopping check
};

/// The token policy of "ckpt:PATH" (a native checkpoint, KV cache) or
/// "ts:PATH" (its TorchScript export), greedy unless `sampling` says
/// otherwise. Throws CheckpointError.
std::unique_ptr<TokenPolicy> load_token_policy(const std::string& spec, const TokenVocabulary& vocab,
                                               const InputOptions& inputs, const SamplingOptions* sampling = nullptr);

/// Whether `spec` names a token model: "ckpt:PATH" or "ts:PATH".
bool is_model_spec(const std::string& spec);
/// Whether `spec` plans through token rollouts (a token model, or a rule
/// token policy: "tokens:idm", "tokens:constant-velocity"), so it needs the
/// vocabulary.
bool is_token_planner_spec(const std::string& spec);

/// "log-replay", "idm", "pdm-closed", "ckpt:PATH" (a TokenModel checkpoint
/// of a planner) or "ts:PATH" (its TorchScript export). Throws
/// std::invalid_argument on a bad name and CheckpointError on a bad file.
std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerResources& resources = {});

/// A factory of make_planner(spec, resources) for the evaluation harness
/// (`resources` is copied; the vocabulary it points to must outlive it).
PlannerFactory planner_factory(const std::string& spec, const PlannerResources& resources = {});

}  // namespace awm
