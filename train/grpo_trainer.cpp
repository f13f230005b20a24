#include "train/grpo_trainer.h"

#include <cmath>
#include <stdexcept>

#include <torch/nn/utils/clip_grad.h>

#include "core/stopwatch.h"
#include "models/model_inputs.h"
#include "models/token_log_probs.h"
#include "rollout/utility.h"
#include "train/optimizer.h"

namespace awm {

GrpoTrainer::GrpoTrainer(TokenModel planner, TokenModel reference, TokenModel world, const TokenVocabulary& vocab,
                         const FinetuneConfig& config, const InputOptions& inputs)
    : planner_(std::move(planner)),
      reference_(std::move(reference)),
      world_(std::move(world)),
      vocab_(vocab),
      config_(config),
      inputs_(inputs),
      guard_("finetune", config.nonfinite) {
  validate(config);
  reference_->eval();
  world_->eval();
  for (auto& p : reference_->parameters()) p.requires_grad_(false);
  for (auto& p : world_->parameters()) p.requires_grad_(false);
  optimizer_ = make_adamw(*planner_, config.lr, config.weight_decay);
}

GrpoStats GrpoTrainer::iterate(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration) {
  const FinetuneConfig& c = config_;
  const int S = static_cast<int>(scenes.size()), G = c.group_size, T = c.horizon_tokens;
  GrpoStats st;
  st.rollouts = S * G;
  const int ego_type = token_type_index(scenes.at(0)->ego().type);
  for (const Scene* s : scenes)
    if (token_type_index(s->ego().type) != ego_type) throw std::invalid_argument("finetune: the egos of one batch must share a type");

  // Rollouts: G planner samples per scene against pi_pred, in token space.
  Stopwatch watch;
  const RolloutBatch batch = RolloutBatch::make(scenes, G);  // rollout b = scene b / G, sample b % G
  SamplingOptions ps;
  ps.temperature = c.temperature;
  ps.top_k = c.top_k;
  ps.greedy_samples = c.greedy_samples;
  SamplingOptions ws;
  ws.greedy = c.world_greedy;
  // Top-k shapes the sampling only. The ratio and the KL use the full
  // softmax at the sampling temperature, whose support does not move between
  // updates: under top-k a sampled token outside the reference's (or a later
  // update's) top-k set gets log-probability -inf, an infinite KL, and the
  // planner collapses (standard config, seed 1: val14 34.65 -> 0.00 in 20
  // iterations).
  TokenDistribution dist = sampled_distribution(vocab_, ps);
  dist.top_k = 0;
  RolloutRecord rec;
  {
    LearnedTokenPolicy planner(planner_, vocab_, planner_view(inputs_), ps), world(world_, vocab_, inputs_, ws);
    rec = rollout(batch, vocab_, planner, world, T, seed);
  }
  st.rollout_s = watch.seconds();

  // Rewards (Plan-R1, masked after the first collision / off-road) and
  // group-relative advantages.
  watch.restart();
  const StepTerms terms = step_terms(batch, rec);
  std::vector<float> reward, mask;
  planr1_reward(terms, &reward, &mask, c.collision == "at_fault", c.reward);
  const std::vector<int64_t> tokens = rec.ego_tokens();
  const std::vector<float> progress_ratio = rollout_progress_ratio(terms);
  for (int b = 0; b < batch.B; ++b) {
    st.no_progress_rate += progress_ratio[b] < 0.2f;
    bool collided = false, offroad = false;
    for (int t = 0; t < T; ++t) {
      const size_t i = size_t(b) * T + t;
      if (tokens[i] < 0) mask[i] = 0.f;
      collided |= terms.cost[kCostCollision][i] > 0.f;
      offroad |= terms.cost[kCostOffroad][i] > 0.f;
      if (mask[i] == 0.f) continue;
      st.counted_steps += 1.0;
      st.reward += reward[i];
      st.comfort += 1.0 - terms.cost[kCostComfort][i];
      st.ttc += 1.0 - terms.cost[kCostTtc][i];
      st.speed_limit += 1.0 - terms.cost[kCostSpeed][i];
      st.progress += terms.progress[i];
    }
    st.collision_rate += collided;
    st.offroad_rate += offroad;
  }
  const double counted = std::max(1.0, st.counted_steps);
  for (double* v : {&st.reward, &st.comfort, &st.ttc, &st.speed_limit, &st.progress}) *v /= counted;
  st.collision_rate /= batch.B;
  st.offroad_rate /= batch.B;
  st.no_progress_rate /= batch.B;
  st.counted_steps /= double(batch.B) * T;
  const torch::Tensor mask_t = torch::tensor(mask).reshape({batch.B, T});
  GroupAdvantageOptions ao;
  ao.scale = c.advantage_scale;
  ao.group_std = c.advantage == "group_std";
  ao.centre = c.advantage_centre == "step" ? AdvantageCentre::kStep : AdvantageCentre::kScene;
  const torch::Tensor advantage =
      group_advantages(torch::tensor(reward).reshape({S, G, T}), mask_t.reshape({S, G, T}), ao).reshape({batch.B, T});
  st.reward_s = watch.seconds();

  // Update: teacher-forced passes over the rolled-out sequences.
  watch.restart();
  const RolloutInputs feed(batch, vocab_, planner_view(inputs_));
  int H = 0;
  const ModelInputs in = feed.record(rec, temporal_reach(planner_->options()), &H);
  const torch::Tensor token_t = torch::tensor(tokens).reshape({batch.B, T});
  torch::Tensor ref_logp;
  {
    torch::NoGradGuard no_grad;
    ref_logp = ego_token_log_probs(reference_->forward(in), H, token_t, dist, ego_type);
  }
  planner_->train();
  torch::Tensor old_logp;
  for (int epoch = 0; epoch < c.epochs; ++epoch) {
    torch::Tensor entropy;
    const torch::Tensor logp = ego_token_log_probs(planner_->forward(in), H, token_t, dist, ego_type, &entropy);
    if (epoch == 0) old_logp = logp.detach();
    const SurrogateResult sur = clipped_surrogate(logp, old_logp, advantage, mask_t, c.clip);
    const torch::Tensor kl = masked_mean(kl_estimate(logp, ref_logp), mask_t);
    const torch::Tensor loss = sur.loss + c.kl_beta * kl;
    clear_gradients(*optimizer_);
    loss.backward();
    st.grad_norm = torch::nn::utils::clip_grad_norm_(planner_->parameters(), c.clip_norm);
    if (!guard_.admit(iteration, loss.item<double>(), st.grad_norm, *optimizer_)) {
      ++st.skipped_updates;
      continue;
    }
    optimizer_->step();
    st.loss = loss.item<double>();
    st.surrogate = sur.loss.item<double>();
    st.kl = kl.item<double>();
    st.clip_fraction = sur.clip_fraction.item<double>();
    st.entropy = masked_mean(entropy.detach(), mask_t).item<double>();
  }
  st.update_s = watch.seconds();
  return st;
}

}  // namespace awm
