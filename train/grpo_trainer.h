// One GRPO iteration over a batch of scenes, phase by phase (rollout,
// reward, advantages, update): the machinery reference fine-tuning uses and
// Stage B extends with more branches.
#pragma once

#include <memory>
#include <vector>

#include <torch/optim/adamw.h>

#include "losses/grpo.h"
#include "models/learned_policy.h"
#include "train/finetune.h"
#include "train/optimizer.h"

namespace awm {

class GrpoTrainer {
 public:
  /// `planner` is trained; `reference` (KL anchor) and `world` (pi_pred for
  /// the other agents) stay frozen. `loop`: how closed-loop rollouts
  /// (config.rollouts = closed_loop) simulate and plan, as `awm eval`.
  GrpoTrainer(TokenModel planner, TokenModel reference, TokenModel world, const TokenVocabulary& vocab,
              const FinetuneConfig& config, const InputOptions& inputs, const ValidationOptions& loop = {});

  /// Rolls out config.group_size samples of every scene, scores them and
  /// updates the planner config.epochs times. `seed` drives the sampling.
  /// `iteration` (1-based) names the update in a non-finite error. Token
  /// rollouts: each scene already holds at most inputs.max_agents moving
  /// agents. Closed-loop rollouts: whole scenes.
  GrpoStats iterate(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration = 0);

  torch::optim::AdamW& optimizer() { return *optimizer_; }
  TokenModel planner() const { return planner_; }

 private:
  GrpoStats iterate_token_world(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration);
  /// finetune.rollouts = closed_loop: each rollout is a closed-loop run of
  /// `awm eval`'s simulator with the planner's plans sampled; its reward is
  /// the run's nuPlan score, the same for every plan of the run.
  GrpoStats iterate_closed_loop(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration);

  TokenModel planner_, reference_, world_;
  const TokenVocabulary& vocab_;
  FinetuneConfig config_;
  InputOptions inputs_;
  ValidationOptions loop_;
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  NonFiniteGuard guard_;
};

}  // namespace awm
