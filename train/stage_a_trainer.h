// One Stage A iteration phase by phase (coalitions, branch rollouts, credit,
// update), Stage II's calibrator step and the validation against the
// reference planner (paper Algorithm 1 Stage A, App. B.2).
#pragma once

#include <memory>
#include <vector>

#include <torch/optim/adam.h>
#include <torch/optim/adamw.h>

#include "awm/coalition_pipeline.h"
#include "losses/counterfactual_credit.h"
#include "models/checkpoint.h"
#include "train/stage_a.h"

namespace awm {

/// The utilities of a set of role-switched branches: per scene a list of
/// coalitions (attacker slots, index 0 the empty one where present), each
/// rolled out `samples` times with common random numbers.
struct BranchRollouts {
  std::vector<std::vector<std::vector<int>>> coalitions;  ///< [scene][c] attacker slots
  std::vector<int> first;  ///< [scene] index of its first coalition in the flat order
  int samples = 1;
  RolloutBatch batch;      ///< rollout ((first[s] + c) * samples + g)
  RolloutRecord record;
  std::vector<float> utility;  ///< U of each rollout
  int index(int s, int c, int g) const { return (first[s] + c) * samples + g; }
  /// The coalition of scene s with exactly `members` (any order), -1 if none.
  int find(int s, std::vector<int> members) const;
  /// Mean U over the samples of coalition c of scene s.
  double mean_utility(int s, int c) const;
};

/// The attackers of every attacked branch of `br` and their counterfactual
/// credit (paper Eq. hybrid_awm_reward): row m is coalition c >= 1 of scene
/// s, sample g, in that order, K_max = 2 columns. For member k of coalition
/// A: Delta_loo = U(A minus k) - U(A), Delta_team = U(empty) - U(A), each
/// from the same sample (common random numbers); both counterfactuals must
/// be among the scene's coalitions.
struct AttackerCredit {
  std::vector<int> rollout;               ///< [M] rollout index in br
  std::vector<std::vector<int>> members;  ///< [M] attacker slots
  torch::Tensor credit, active;           ///< [M, 2]
};
AttackerCredit attacker_credit(const BranchRollouts& br, const CreditWeights& weights);

/// Rewards [M, 2] centred over the `samples` consecutive rows of each
/// branch (its own baseline), 0 where `active` is 0; unchanged for one sample.
torch::Tensor centre_over_samples(const torch::Tensor& reward, const torch::Tensor& active, int samples);

/// Rolls `batch` (its branches' role tables) for `horizon` tokens: `ego`
/// (through the planner's role view) drives the ego with `ego_sampling`, the
/// AWM `awm` the other agents, attackers with `attack` and background agents
/// with `background` (Stage A's branches and Stage B's).
RolloutRecord roll_with_awm(const RolloutBatch& batch, TokenModel ego, const SamplingOptions& ego_sampling, TokenModel awm,
                            const SamplingOptions& attack, const SamplingOptions& background, const TokenVocabulary& vocab,
                            const InputOptions& inputs, int horizon, uint64_t seed);

/// The AWM, the frozen reference planner and the coalition search at work
/// on scenes: coalitions, branch rollouts and the validation figures (what
/// Stage A's validation and `awm probe` report).
struct AwmActors {
  TokenModel awm, planner;
  const TokenVocabulary& vocab;
  StageAConfig config;  ///< sampling, samples, utility and coalition options
  InputOptions inputs;
  CoalitionSearch* search = nullptr;

  /// find_coalitions with greedy probes (i* by qbar unless `learned_selector`).
  std::vector<Coalition> coalitions(const std::vector<const Scene*>& scenes, uint64_t seed, bool learned_selector,
                                    const std::string& coalition_mode) const;
  /// Rolls out `coalitions` of `scenes`: config.samples rollouts each,
  /// attackers sampling, the reference planner greedy.
  BranchRollouts roll(const std::vector<const Scene*>& scenes, std::vector<std::vector<std::vector<int>>> coalitions,
                      uint64_t seed) const;
  /// Normal, top-1 and pair branches of `scenes` under config.coalition,
  /// `batch_scenes` scenes per batched rollout (<= 0: all at once).
  StageAValidation evaluate(const std::vector<const Scene*>& scenes, uint64_t seed, bool learned_selector,
                            int batch_scenes = 0) const;
};

class StageATrainer {
 public:
  /// `awm` is pi_pred with atk = bg (only its atk rows train); `planner`
  /// the frozen reference planner.
  StageATrainer(TokenModel awm, TokenModel planner, const TokenVocabulary& vocab, const StageAConfig& config,
                const InputOptions& inputs);

  /// Stage I: coalitions of `scenes` (i* by qbar unless `learned_selector`),
  /// the empty, single and pair branches of each attacked scene, the hybrid
  /// credit of each attacker, and one update of pi_awm, f_pri and f_pair.
  StageAStats iterate(const std::vector<const Scene*>& scenes, uint64_t seed, bool learned_selector);
  /// Stage II: {i*} and {i*, j^} per scene with a partner, one BCE step of the calibrator.
  StageAStats calibrate(const std::vector<const Scene*>& scenes, uint64_t seed);
  /// Normal, top-1 and pair branches of `scenes` under the current AWM.
  StageAValidation validate(const std::vector<const Scene*>& scenes, uint64_t seed, bool learned_selector) const {
    return actors_.evaluate(scenes, seed, learned_selector);
  }
  /// Rolls out `coalitions` of `scenes` with the AWM against the reference planner.
  BranchRollouts roll(const std::vector<const Scene*>& scenes, std::vector<std::vector<std::vector<int>>> coalitions,
                      uint64_t seed) const {
    return actors_.roll(scenes, std::move(coalitions), seed);
  }

  TokenModel awm() const { return awm_; }
  CoalitionSearch& search() { return search_; }
  /// The coalition search's modules and every optimiser, for checkpoints.
  CheckpointExtras training_state();

 private:
  TokenModel awm_, planner_;
  const TokenVocabulary& vocab_;
  StageAConfig config_;
  InputOptions inputs_;
  CoalitionSearch search_;
  AwmActors actors_;
  std::unique_ptr<torch::optim::Adam> host_optimizer_;
  std::unique_ptr<torch::optim::AdamW> search_optimizer_, calibrator_optimizer_;
};

}  // namespace awm
