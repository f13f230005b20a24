#include "models/learned_policy.h"

#include <c10/core/InferenceMode.h>
#include <torch/types.h>

#include "models/export.h"

namespace awm {

namespace {

// The agent fields of `agents` over the map fields of `map`.
ModelInputs with_map(const ModelInputs& agents, const ModelInputs& map) {
  ModelInputs out = agents;
  out.map_points = map.map_points;
  out.map_pose = map.map_pose;
  out.map_type = map.map_type;
  out.map_speed = map.map_speed;
  out.map_route = map.map_route;
  out.map_valid = map.map_valid;
  return out;
}

}  // namespace

InputOptions with_map_selection(InputOptions io, double map_route_ahead) {
  io.map_route_ahead = map_route_ahead;
  return io;
}

double scripted_map_route_ahead(const torch::jit::Module& module) {
  // Exports before 2026-12-22 have no such method: the nearest to the ego.
  auto method = module.find_method("map_route_ahead");
  return method ? (*method)(std::vector<c10::IValue>{}).toDouble() : 0.0;
}

TokenDistribution sampled_distribution(const TokenVocabulary& vocab, const SamplingOptions& s) {
  TokenDistribution d;
  for (int t = 0; t < kNumTokenTypes; ++t) d.vocab[t] = static_cast<int64_t>(vocab.tokens[t].size());
  if (!s.greedy) {
    d.temperature = s.temperature;
    d.top_k = s.top_k;
  }
  return d;
}

ModelTokenPolicy::ModelTokenPolicy(const TokenVocabulary& vocab, InputOptions inputs, SamplingOptions sampling)
    : vocab_(vocab), inputs_(inputs), sampling_(sampling) {
  for (int t = 0; t < kNumTokenTypes; ++t) stands_[t] = standing_tokens(vocab.tokens[t]);
}

void ModelTokenPolicy::act(const RolloutState& s, const std::vector<uint8_t>& control, uint64_t seed,
                           std::vector<int32_t>* tokens, std::vector<float>* log_probs) {
  c10::InferenceMode inference;  // nothing made here leaves act: no autograd bookkeeping at all
  const RolloutBatch& rb = *s.batch;
  if (s.token_step == 0 && !(batch_ == s.batch && token_step_ == 0)) {
    batch_ = s.batch;
    token_step_ = -1;
    feed_ = std::make_unique<RolloutInputs>(rb, vocab_, inputs_);
    // Steps further back than the model's temporal reach cannot change
    // what it says from now on: feed only those within it.
    const int now = s.scene_step / kStepsPerToken;
    begin(feed_->map(s.scene_step), feed_->history(std::max(0, now - temporal_reach()), now));
  } else if (batch_ != s.batch) {
    throw std::logic_error("token-model policy: a rollout must start at token step 0");
  }
  if (s.token_step != token_step_) {
    logits_ = step(feed_->state(s)).reshape({int64_t(rb.B) * rb.N, -1}).contiguous();
    token_step_ = s.token_step;
    bool filters = sampling_.feasibility.any();
    for (const auto& o : by_role_) filters = filters || (o && o->feasibility.any());
    if (filters) {
      if (!feasibility_) feasibility_ = std::make_unique<TokenFeasibility>(vocab_);
      feasibility_->begin_step(s);
    }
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
      const SamplingOptions& so = sampling(rb.roles[slot]);
      const bool greedy = so.greedy || rb.sample[b] < so.greedy_samples;
      const bool departs = greedy && so.departure_horizon > 0;
      const float* row = data + slot * V;
      int32_t& token = (*tokens)[slot];
      if (departs)
        token = departing_greedy_token(row, K, stands_[ty].data(), so.departure_horizon, &lp);
      else
        token = sample_token(row, K, so.temperature, so.top_k, greedy, u, &lp);
      if (so.feasibility.any()) {
        auto feasible = [&](int k) { return feasibility_->feasible(slot, k, so.feasibility); };
        if (!feasible(token)) {
          const double u_redraw = crn_uniform(~seed, rb.scenes[b]->seed, n, s.token_step, rb.sample[b]);
          double passing_lp = 0.0;
          const int passing =
              sample_feasible_token(row, K, so.temperature, so.top_k, greedy, u, u_redraw, feasible, &passing_lp);
          if (feasible(passing)) {  // else no token passes: the pick stays (the departing one too)
            token = passing;
            lp = passing_lp;
          }
        }
        feasibility_->commit(slot, token);
      }
      (*log_probs)[slot] = static_cast<float>(lp);
    }
}

LearnedTokenPolicy::LearnedTokenPolicy(TokenModel model, const TokenVocabulary& vocab, InputOptions inputs,
                                       SamplingOptions sampling)
    : ModelTokenPolicy(vocab, with_map_selection(inputs, model->options().map_route_ahead), sampling),
      model_(std::move(model)) {
  model_->eval();
}

void LearnedTokenPolicy::begin(const ModelInputs& map, const ModelInputs& history) {
  cache_ = model_->prefill(with_map(history, map));
}

torch::Tensor LearnedTokenPolicy::step(const ModelInputs& now) { return model_->step(now, &cache_); }

int LearnedTokenPolicy::temporal_reach() const { return awm::temporal_reach(model_->options()); }

ScriptedTokenPolicy::ScriptedTokenPolicy(torch::jit::Module module, const TokenVocabulary& vocab, InputOptions inputs,
                                         SamplingOptions sampling)
    : ModelTokenPolicy(vocab, with_map_selection(inputs, scripted_map_route_ahead(module)), sampling),
      module_(std::move(module)) {
  module_.eval();
}

void ScriptedTokenPolicy::begin(const ModelInputs& map, const ModelInputs& history) {
  seen_ = with_map(history, map);
}

torch::Tensor ScriptedTokenPolicy::step(const ModelInputs& now) {
  seen_ = seen_.append_steps(now);
  seen_.agent_size = now.agent_size;
  seen_.agent_type = now.agent_type;
  seen_.role = now.role;
  const torch::Tensor logits = run_torchscript(module_, seen_);  // [B, N, t, V]
  return logits.select(2, logits.size(2) - 1);
}

}  // namespace awm
