// A TokenModel behind the common rollout interface (DESIGN.md 4.3, 4.5): the
// learned world model and the learned planner are TokenPolicy actors like
// the rule-based ones, stepping their KV cache once per token step.
#pragma once

#include "models/model_inputs.h"
#include "models/token_model.h"
#include "rollout/token_rollout.h"

namespace awm {

struct SamplingOptions {
  double temperature = 1.0;
  int top_k = 0;        ///< <= 0: the whole vocabulary
  bool greedy = false;  ///< argmax instead of sampling
};

/// Samples tokens from a TokenModel for the slots it controls. At the first
/// token step of a batch it encodes the map and feeds each agent's logged
/// history (its tokenized log up to the history end), then steps the cache
/// once per token step; a second call at the same step (ego and world
/// policy being one model) reuses that step's logits. Random numbers come
/// from crn_uniform, so branches share them.
class LearnedTokenPolicy : public TokenPolicy {
 public:
  LearnedTokenPolicy(TokenModel model, const TokenVocabulary& vocab, InputOptions inputs = {},
                     SamplingOptions sampling = {});
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) override;
  TokenModel model() const { return model_; }

 private:
  void begin(const RolloutState& state);
  ModelInputs step_inputs(const RolloutState& state) const;

  TokenModel model_;
  const TokenVocabulary& vocab_;
  InputOptions inputs_;
  SamplingOptions sampling_;
  StepCache cache_;
  const RolloutBatch* batch_ = nullptr;
  int token_step_ = -1;
  torch::Tensor logits_;  ///< [B * N, V] of the current step
};

}  // namespace awm
