// One Stage B iteration phase by phase (coalitions of the frozen AWM,
// branch rollouts of pi_theta and pi_ref, regret-CVaR weights and retention
// margins, the update, the dual step) and the robust validation of a planner
// under the AWM (paper Algorithm 1 Stage B, App. B.3).
#pragma once

#include <map>
#include <memory>
#include <vector>

#include <torch/optim/adamw.h>

#include "losses/safety_duals.h"
#include "models/checkpoint.h"
#include "train/stage_a_trainer.h"
#include "train/stage_b.h"

namespace awm {

/// The frozen AWM's attack on one scene, found against the reference planner.
struct SceneAttack {
  int primary = -1;    ///< i*, -1: the proposal pool is empty, no attack
  int partner = -1;    ///< j^ when the pair is admitted (p_s >= coalition.admission), else -1
  double p_pair = 0.0; ///< p_s of the admitted pair, 0 without one
};

/// Which of a scene's three branches a group of rollouts is.
enum class StageBBranch { kNormal = 0, kTop1 = 1, kPair = 2 };

/// The utility of `multipliers` [lambda_R, lambda_1..M] (summing to 1):
/// `base` with its weights replaced by them, so that u_t = lambda_R r_t -
/// sum_m lambda_m c_t^m lies in [-1, 1] (rewards and costs are in [0, 1]).
UtilityConfig utility_with_multipliers(const UtilityConfig& base, const std::vector<double>& multipliers);

/// The Stage A config whose sampling, coalition search and utility are Stage
/// B's (what AwmActors reads), with `samples` rollouts per branch.
StageAConfig awm_actor_config(const StageBConfig& config, int samples);

class StageBTrainer {
 public:
  /// `planner` trains; `reference` (pi_ref) and the AWM (`awm` with `search`)
  /// stay frozen unless `set_awm_fixed(false)` (the alternating paradigms,
  /// whose Stage A trainer moves them between iterations).
  StageBTrainer(TokenModel planner, TokenModel reference, TokenModel awm, CoalitionSearch* search,
                const TokenVocabulary& vocab, const StageBConfig& config, const InputOptions& inputs);

  /// Coalitions, the branch rollouts of config.group_size planner samples
  /// and config.reference_samples reference samples each (the same random
  /// numbers by sample index; one greedy rollout under reference_sampling
  /// greedy), paired regrets, CVaR weights, margins, config.epochs updates
  /// of the planner and one dual ascent step. `seed` drives the sampling.
  StageBStats iterate(const std::vector<const Scene*>& scenes, uint64_t seed);

  /// The frozen AWM's attacks on `scenes` against the reference planner;
  /// cached per scene while the AWM is fixed.
  std::vector<SceneAttack> attacks(const std::vector<const Scene*>& scenes, uint64_t seed);
  /// false: the AWM may move (no cache). A change clears the cache.
  void set_awm_fixed(bool fixed);

  /// The current training utility: the duals' multipliers (the starting
  /// ones, config.utility's weights over their sum, without duals).
  UtilityConfig utility() const;
  torch::optim::AdamW& optimizer() { return *optimizer_; }
  SafetyDuals duals() const { return duals_; }
  /// The duals (a module) and the optimiser, for checkpoints.
  CheckpointExtras training_state();

 private:
  TokenModel planner_, reference_, awm_;
  CoalitionSearch* search_;
  const TokenVocabulary& vocab_;
  StageBConfig config_;
  InputOptions inputs_;
  SafetyDuals duals_{nullptr};
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  bool awm_fixed_ = true;
  std::map<uint64_t, SceneAttack> cache_;  ///< by scene seed
};

/// The planner `planner` under the AWM on `scenes` (coalitions found
/// against it): U_normal, U_adversarial and the Tail-CVaR (mean of the
/// worst 20 % of scene U_adversarial), with `samples` rollouts per branch.
StageBValidation robust_validation(TokenModel planner, TokenModel awm, CoalitionSearch& search,
                                   const TokenVocabulary& vocab, const StageBConfig& config,
                                   const InputOptions& inputs, const std::vector<const Scene*>& scenes, uint64_t seed);

}  // namespace awm
