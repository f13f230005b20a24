// Closed-loop validation of a learned planner during fine-tuning (GRPO
// reference and Stage B): the planner drives the ego with pi_pred inside its
// plans, planned as `awm eval` plans it (the eval section: plan length,
// candidates, stopping check), scenes in parallel, one torch thread each.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "models/learned_policy.h"
#include "planner/token_planner.h"
#include "sim/nuplan_metrics.h"
#include "train/validation_options.h"

namespace awm {

/// A TokenPlanner over `planner` as `awm eval` builds one: `world` (pi_pred)
/// drives the other agents inside the plans, `planning` says how it plans,
/// `ego` decodes the ego's plans (greedy_plan_sampling(planning) in the
/// evaluation), candidates 2..K are sampled from `planner` itself.
std::unique_ptr<TokenPlanner> learned_token_planner(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                                    const InputOptions& inputs, const PlanningOptions& planning,
                                                    const SamplingOptions& ego, const std::string& name);

/// The split summary of `planner` on `scenes` under `options` (its loop mode
/// included; candidates 2..K sampled from `planner` itself), `workers`
/// scenes at a time. Leaves torch with one thread: the caller sets its own
/// afterwards.
SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ValidationOptions& options, int workers, const std::string& name);

}  // namespace awm
