// Token models behind the common rollout interface (DESIGN.md 4.3, 4.5):
// the learned world model and the learned planner are TokenPolicy actors
// like the rule-based ones. LearnedTokenPolicy steps a native TokenModel's
// KV cache once per token step; ScriptedTokenPolicy runs an exported
// TorchScript module over the whole history each step (no cache).
#pragma once

#include <memory>

#include <torch/script.h>

#include <array>
#include <optional>

#include "models/model_inputs.h"
#include "models/token_log_probs.h"
#include "models/token_model.h"
#include "rollout/token_feasibility.h"
#include "rollout/token_rollout.h"

namespace awm {

struct SamplingOptions {
  double temperature = 1.0;
  int top_k = 0;        ///< <= 0: the whole vocabulary
  bool greedy = false;  ///< argmax instead of sampling
  /// Rollouts whose sample index within their group (RolloutBatch::sample)
  /// is below this take the argmax whatever `greedy` says: GRPO's greedy
  /// members (finetune.greedy_samples), the decoding the closed loop uses.
  int greedy_samples = 0;
  /// Greedy only; 0: off. A standing token is taken only when the model
  /// gives at least even odds of standing through this many token steps
  /// (departing_greedy_token): per-step greedy decoding never takes a small
  /// per-step departure hazard (docs/models.md, stop 32).
  int departure_horizon = 0;
  /// Tokens that take a vehicle off the road or into another agent are
  /// drawn again (TokenFeasibility; off by default); a greedy pick that
  /// fails goes to the most likely token that passes.
  FeasibilityOptions feasibility;
};

/// `io` with the map selection a model was trained on: every policy reads
/// its map as its model's checkpoint (or export) says, whatever the caller's
/// config holds.
InputOptions with_map_selection(InputOptions io, double map_route_ahead);
/// The map_route_ahead an exported module was made with (0 for exports
/// that predate it).
double scripted_map_route_ahead(const torch::jit::Module& module);

/// The distribution sample_token draws from under `s` (greedy: the full
/// softmax at temperature 1, the one its log-probabilities are taken under).
TokenDistribution sampled_distribution(const TokenVocabulary& vocab, const SamplingOptions& s);

/// What both policies share: at the first token step of a batch the map is
/// encoded and each agent's logged history (its tokenized log up to the
/// history end) is fed; logits are computed once per token step (a second
/// call at the same step, ego and world policy being one model, reuses
/// them); tokens are sampled with crn_uniform, so branches share random
/// numbers.
class ModelTokenPolicy : public TokenPolicy {
 public:
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) final;
  /// Slots of `role` sample under `s` instead of the policy's options (the
  /// AWM: attackers sample while the background stays greedy).
  void set_role_sampling(Role role, const SamplingOptions& s) { by_role_[static_cast<int>(role)] = s; }
  /// The options slots of `role` sample under.
  const SamplingOptions& sampling(Role role) const {
    const auto& o = by_role_[static_cast<int>(role)];
    return o ? *o : sampling_;
  }

 protected:
  ModelTokenPolicy(const TokenVocabulary& vocab, InputOptions inputs, SamplingOptions sampling);
  /// A new batch: `map` holds the map inputs, `history` the logged steps
  /// [B, N, H] (H = history token steps, possibly 0).
  virtual void begin(const ModelInputs& map, const ModelInputs& history) = 0;
  /// Logits [B, N, V] of the current step given as T = 1 inputs.
  virtual torch::Tensor step(const ModelInputs& now) = 0;
  /// How many steps back a step's logits can depend on (history older than
  /// that is not fed): blocks x (window - 1) for the native model.
  virtual int temporal_reach() const { return 1 << 20; }

  const TokenVocabulary& vocab_;
  InputOptions inputs_;
  SamplingOptions sampling_;

 private:
  const RolloutBatch* batch_ = nullptr;
  std::unique_ptr<RolloutInputs> feed_;
  int token_step_ = -1;
  std::array<std::optional<SamplingOptions>, 3> by_role_;
  std::array<std::vector<uint8_t>, kNumTokenTypes> stands_;  ///< standing_tokens per type
  torch::Tensor logits_;  ///< [B * N, V] of the current step
  std::unique_ptr<TokenFeasibility> feasibility_;  ///< when a role's sampling filters
};

class LearnedTokenPolicy : public ModelTokenPolicy {
 public:
  LearnedTokenPolicy(TokenModel model, const TokenVocabulary& vocab, InputOptions inputs = {},
                     SamplingOptions sampling = {});
  TokenModel model() const { return model_; }

 private:
  void begin(const ModelInputs& map, const ModelInputs& history) override;
  torch::Tensor step(const ModelInputs& now) override;
  int temporal_reach() const override;
  TokenModel model_;
  StepCache cache_;
};

/// An exported module (awm export) as a policy; the rollout horizon is
/// bounded only by memory, each step costing the whole history.
class ScriptedTokenPolicy : public ModelTokenPolicy {
 public:
  ScriptedTokenPolicy(torch::jit::Module module, const TokenVocabulary& vocab, InputOptions inputs = {},
                      SamplingOptions sampling = {});

 private:
  void begin(const ModelInputs& map, const ModelInputs& history) override;
  torch::Tensor step(const ModelInputs& now) override;
  torch::jit::Module module_;
  ModelInputs seen_;  ///< every step so far, [B, N, t] agent fields
};

}  // namespace awm
