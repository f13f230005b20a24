// `awm bench --models`: the machine's GEMM rate and the token models' speed
// (incremental rollout, planning latency, a training step against the GEMM
// peak).
#pragma once

#include <vector>

#include "models/token_model.h"
#include "scenario/scene.h"

namespace awm {

/// fp32 GEMM rate (1024^3, torch::mm) at the current thread settings, FLOP/s.
double sgemm_rate();

/// One incremental step of a fresh TokenModel of `options` on B scenes of N
/// agents and P polygons: its time at token steps 2 and 16 (the KV cache
/// keeps them equal) and the agent-tokens per second over 16 steps.
struct StepCosts {
  double step2 = 0.0, step16 = 0.0, agent_tokens_per_second = 0.0;
};
StepCosts measure_step_costs(const TokenModelOptions& options, int B, int N, int P);

/// Seconds of one 16-token greedy ego plan with a world model of the same
/// options rolling out the other agents, for `count` copies of `scene` batched.
double plan_seconds(const TokenModelOptions& options, const Scene& scene, const TokenVocabulary& vocab, int count);

/// One training step (forward, cross-entropy, backward, AdamW) of a fresh
/// model on the first four `scenes` (24 agent slots, 128 polygons).
struct TrainingStepCost {
  double seconds = 0.0;  ///< per step, mean of 3 after a warm-up
  double flops = 0.0;    ///< 3 x forward_flops of the batch
  int64_t slots = 0, steps = 0, polygons = 0;
};
TrainingStepCost measure_training_step(const TokenModelOptions& options, const std::vector<Scene>& scenes,
                                       const TokenVocabulary& vocab);

}  // namespace awm
