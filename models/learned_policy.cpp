#include "models/learned_policy.h"

#include <torch/types.h>

namespace awm {

LearnedTokenPolicy::LearnedTokenPolicy(TokenModel model, const TokenVocabulary& vocab, InputOptions inputs,
                                       SamplingOptions sampling)
    : model_(std::move(model)), vocab_(vocab), inputs_(inputs), sampling_(sampling) {
  model_->eval();
}

ModelInputs LearnedTokenPolicy::step_inputs(const RolloutState& s) const {
  const RolloutBatch& rb = *s.batch;
  ModelInputs in = allocate_inputs(rb.B, rb.N, 1, 0);
  auto pose = in.agent_pose.accessor<float, 4>();
  auto speed = in.agent_speed.accessor<float, 3>();
  auto size = in.agent_size.accessor<float, 3>();
  auto type = in.agent_type.accessor<int64_t, 2>();
  auto token = in.agent_token.accessor<int64_t, 3>();
  auto valid = in.agent_valid.accessor<bool, 3>();
  auto role = in.role.accessor<int64_t, 2>();
  for (int b = 0; b < rb.B; ++b)
    for (int n = 0; n < rb.N; ++n) {
      const size_t slot = size_t(b) * rb.N + n;
      role[b][n] = static_cast<int64_t>(rb.roles[slot]);
      const std::vector<Agent>& agents = rb.scenes[b]->agents;
      if (n < static_cast<int>(agents.size())) {
        size[b][n][0] = agents[n].length;
        size[b][n][1] = agents[n].width;
      }
      const int ty = token_type_index(s.type[slot]);
      if (!s.alive[slot] || ty < 0) continue;
      type[b][n] = ty;
      pose[b][n][0][0] = float(s.pose[slot].x);
      pose[b][n][0][1] = float(s.pose[slot].y);
      pose[b][n][0][2] = float(s.pose[slot].heading);
      speed[b][n][0] = float(s.velocity[slot].norm());
      token[b][n][0] = s.last_token[slot];
      valid[b][n][0] = true;
    }
  return in;
}

void LearnedTokenPolicy::begin(const RolloutState& s) {
  const RolloutBatch& rb = *s.batch;
  ModelInputs map = allocate_inputs(rb.B, rb.N, 1, inputs_.max_polygons);
  for (int b = 0; b < rb.B; ++b) fill_map_inputs(*rb.scenes[b], s.scene_step, inputs_, b, &map);
  cache_ = model_->begin_steps(map, rb.N);
  // The logged history: token steps before the rollout's first one.
  const int history = s.scene_step / kStepsPerToken;
  std::vector<std::vector<TokenizedAgent>> logs(rb.B);
  for (int b = 0; b < rb.B; ++b)
    for (const Agent& a : rb.scenes[b]->agents) logs[b].push_back(tokenize_agent(vocab_, a, 0));
  for (int t = 0; t < history; ++t) {
    ModelInputs in = allocate_inputs(rb.B, rb.N, 1, 0);
    auto pose = in.agent_pose.accessor<float, 4>();
    auto speed = in.agent_speed.accessor<float, 3>();
    auto size = in.agent_size.accessor<float, 3>();
    auto type = in.agent_type.accessor<int64_t, 2>();
    auto token = in.agent_token.accessor<int64_t, 3>();
    auto valid = in.agent_valid.accessor<bool, 3>();
    auto role = in.role.accessor<int64_t, 2>();
    for (int b = 0; b < rb.B; ++b) {
      const std::vector<Agent>& agents = rb.scenes[b]->agents;
      for (int n = 0; n < rb.N; ++n) {
        role[b][n] = static_cast<int64_t>(rb.roles[size_t(b) * rb.N + n]);
        if (n >= static_cast<int>(agents.size())) continue;
        const Agent& a = agents[n];
        size[b][n][0] = a.length;
        size[b][n][1] = a.width;
        const int ty = token_type_index(a.type);
        const int k = t * kStepsPerToken;
        if (ty < 0 || !a.valid[k]) continue;
        type[b][n] = ty;
        const Pose2& p = logs[b][n].reconstructed[k];
        pose[b][n][0][0] = float(p.x);
        pose[b][n][0][1] = float(p.y);
        pose[b][n][0][2] = float(p.heading);
        speed[b][n][0] = float(a.states[k].speed());
        token[b][n][0] = t > 0 ? logs[b][n].tokens[t - 1] : -1;
        valid[b][n][0] = true;
      }
    }
    model_->step(in, &cache_);
  }
}

void LearnedTokenPolicy::act(const RolloutState& s, const std::vector<uint8_t>& control, uint64_t seed,
                             std::vector<int32_t>* tokens, std::vector<float>* log_probs) {
  torch::NoGradGuard no_grad;
  const RolloutBatch& rb = *s.batch;
  if (s.token_step == 0 && !(batch_ == s.batch && token_step_ == 0)) {
    batch_ = s.batch;
    token_step_ = -1;
    begin(s);
  } else if (batch_ != s.batch) {
    throw std::logic_error("LearnedTokenPolicy: a rollout must start at token step 0");
  }
  if (s.token_step != token_step_) {
    logits_ = model_->step(step_inputs(s), &cache_).reshape({int64_t(rb.B) * rb.N, -1}).contiguous();
    token_step_ = s.token_step;
  }
  const int64_t V = logits_.size(1);
  const float* data = logits_.data_ptr<float>();
  for (int b = 0; b < rb.B; ++b)
    for (int n = 0; n < rb.N; ++n) {
      const size_t slot = size_t(b) * rb.N + n;
      if (!control[slot] || !s.alive[slot]) continue;
      const int ty = token_type_index(s.type[slot]);
      if (ty < 0) continue;
      const int K = static_cast<int>(std::min<int64_t>(V, static_cast<int64_t>(vocab_.tokens[ty].size())));
      const double u = crn_uniform(seed, rb.scenes[b]->seed, n, s.token_step, rb.sample[b]);
      double lp = 0.0;
      (*tokens)[slot] = sample_token(data + slot * V, K, sampling_.temperature, sampling_.top_k, sampling_.greedy, u, &lp);
      (*log_probs)[slot] = static_cast<float>(lp);
    }
}

}  // namespace awm
