// Closed-loop validation of a learned planner during fine-tuning (GRPO
// reference and Stage B): the planner (greedy) drives the ego with pi_pred
// inside its plans, scenes in parallel, one torch thread each.
#pragma once

#include <string>
#include <vector>

#include "models/learned_policy.h"
#include "sim/closed_loop.h"
#include "sim/nuplan_metrics.h"

namespace awm {

/// The split summary of `planner` on `scenes` under `options` (its mode
/// included), `workers` scenes at a time. Leaves torch with one thread: the
/// caller sets its own afterwards.
SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ClosedLoopOptions& options, int workers, const std::string& name);

}  // namespace awm
