#include "train/closed_loop_validation.h"

#include <memory>

#include "models/threads.h"
#include "planner/token_planner.h"
#include "sim/evaluation.h"

namespace awm {

SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ValidationOptions& options, int workers, const std::string& name) {
  const SamplingOptions plan = greedy_plan_sampling(options.planning), world_plan = world_plan_sampling(options.planning);
  const InputOptions ego_inputs = planner_view(inputs);
  configure_torch_threads(1);
  const auto results = evaluate_planner(
      scenes,
      [&] {
        const PlanningOptions& p = options.planning;
        std::shared_ptr<TokenPolicy> sampler;
        if (p.candidates > 1)
          sampler = std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, candidate_sampling(p));
        return std::make_unique<TokenPlanner>(std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, plan),
                                              std::make_shared<LearnedTokenPolicy>(world, vocab, inputs, world_plan), vocab,
                                              name, inputs.max_agents, p.batch_scenes, plan_candidates(p, sampler));
      },
      options.loop, workers);
  return summarize_split(results);
}

}  // namespace awm
