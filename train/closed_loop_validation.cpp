#include "train/closed_loop_validation.h"

#include <memory>

#include "models/threads.h"
#include "sim/evaluation.h"

namespace awm {

std::unique_ptr<TokenPlanner> learned_token_planner(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                                    const InputOptions& inputs, const PlanningOptions& planning,
                                                    const SamplingOptions& ego, const std::string& name) {
  const InputOptions ego_inputs = planner_view(inputs);
  std::shared_ptr<TokenPolicy> sampler;
  if (planning.candidates > 1)
    sampler = std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, candidate_sampling(planning));
  return std::make_unique<TokenPlanner>(std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, ego),
                                        std::make_shared<LearnedTokenPolicy>(world, vocab, inputs, world_plan_sampling(planning)),
                                        vocab, name, inputs.max_agents, planning.batch_scenes,
                                        plan_candidates(planning, sampler));
}

SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ValidationOptions& options, int workers, const std::string& name) {
  const SamplingOptions plan = greedy_plan_sampling(options.planning);
  configure_torch_threads(1);
  const auto results = evaluate_planner(
      scenes, [&] { return learned_token_planner(planner, world, vocab, inputs, options.planning, plan, name); },
      options.loop, workers);
  return summarize_split(results);
}

}  // namespace awm
