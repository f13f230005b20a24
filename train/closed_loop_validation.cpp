#include "train/closed_loop_validation.h"

#include <memory>

#include "models/threads.h"
#include "planner/token_planner.h"
#include "sim/evaluation.h"

namespace awm {

SplitSummary closed_loop_validation(TokenModel planner, TokenModel world, const TokenVocabulary& vocab,
                                    const InputOptions& inputs, const std::vector<const Scene*>& scenes,
                                    const ClosedLoopOptions& options, int workers, const std::string& name) {
  SamplingOptions greedy;
  greedy.greedy = true;
  configure_torch_threads(1);
  const auto results = evaluate_planner(
      scenes,
      [&] {
        return std::make_unique<TokenPlanner>(std::make_shared<LearnedTokenPolicy>(planner, vocab, inputs, greedy),
                                              std::make_shared<LearnedTokenPolicy>(world, vocab, inputs, greedy), vocab,
                                              name, inputs.max_agents, 8);
      },
      options, workers);
  return summarize_split(results);
}

}  // namespace awm
