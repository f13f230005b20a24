#include "train/closed_loop_validation.h"

#include <memory>

#include "models/threads.h"
#include "planner/token_planner.h"
#include "sim/evaluation.h"

namespace awm {

SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ValidationOptions& options, int workers, const std::string& name) {
  SamplingOptions greedy;
  greedy.greedy = true;
  const InputOptions ego_inputs = planner_view(inputs);
  configure_torch_threads(1);
  const auto results = evaluate_planner(
      scenes,
      [&] {
        PlanCandidates planning;
        planning.plan_tokens = options.plan_tokens;
        planning.candidates = options.candidates;
        planning.stopping_check = options.stopping_check;
        if (options.candidates > 1) {
          SamplingOptions s;
          s.top_k = options.candidate_top_k;
          s.temperature = options.candidate_temperature;
          planning.sampler = std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, s);
        }
        return std::make_unique<TokenPlanner>(std::make_shared<LearnedTokenPolicy>(planner, vocab, ego_inputs, greedy),
                                              std::make_shared<LearnedTokenPolicy>(world, vocab, inputs, greedy), vocab,
                                              name, inputs.max_agents, options.batch_scenes, std::move(planning));
      },
      options.loop, workers);
  return summarize_split(results);
}

}  // namespace awm
