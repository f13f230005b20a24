// `awm bench --models`: the cost of GRPO iterations, split into phases.
#pragma once

#include <vector>

#include "models/model_inputs.h"
#include "models/token_model.h"
#include "train/finetune.h"

namespace awm {

/// Two GRPO iterations (after a warm-up) of fresh planner, reference and
/// world models of `options` on `scenes` (each already trimmed to
/// max_agents), config.group_size samples each; their summed timings.
GrpoStats measure_grpo_iterations(const TokenModelOptions& options, const TokenVocabulary& vocab,
                                  const std::vector<const Scene*>& scenes, const FinetuneConfig& config,
                                  const InputOptions& inputs);

}  // namespace awm
