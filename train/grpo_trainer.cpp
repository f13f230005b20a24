#include "train/grpo_trainer.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include <torch/nn/utils/clip_grad.h>

#include "core/random.h"
#include "core/stopwatch.h"
#include "models/checkpoint.h"
#include "models/model_inputs.h"
#include "models/threads.h"
#include "models/token_log_probs.h"
#include "rollout/utility.h"
#include "sim/evaluation.h"
#include "train/closed_loop_validation.h"
#include "train/optimizer.h"

namespace awm {

GrpoTrainer::GrpoTrainer(TokenModel planner, TokenModel reference, TokenModel world, const TokenVocabulary& vocab,
                         const FinetuneConfig& config, const InputOptions& inputs, const ValidationOptions& loop)
    : planner_(std::move(planner)),
      reference_(std::move(reference)),
      world_(std::move(world)),
      vocab_(vocab),
      config_(config),
      inputs_(inputs),
      loop_(loop),
      guard_("finetune", config.nonfinite) {
  validate(config);
  if (config.rollouts == "closed_loop" && (loop.loop.replan_interval <= 0 || loop.loop.replan_interval % kStepsPerToken))
    throw std::invalid_argument("finetune.rollouts = closed_loop records plans at token boundaries: eval.replan_interval "
                                "must be a multiple of " + std::to_string(kStepsPerToken) + ", got " +
                                std::to_string(loop.loop.replan_interval));
  reference_->eval();
  world_->eval();
  for (auto& p : reference_->parameters()) p.requires_grad_(false);
  for (auto& p : world_->parameters()) p.requires_grad_(false);
  optimizer_ = make_adamw(*planner_, config.lr, config.weight_decay);
}

GrpoStats GrpoTrainer::iterate(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration) {
  if (scenes.empty()) throw std::invalid_argument("finetune: an iteration without scenes");
  const int ego_type = token_type_index(scenes.front()->ego().type);
  for (const Scene* s : scenes)
    if (token_type_index(s->ego().type) != ego_type) throw std::invalid_argument("finetune: the egos of one batch must share a type");
  return config_.rollouts == "closed_loop" ? iterate_closed_loop(scenes, seed, iteration)
                                           : iterate_token_world(scenes, seed, iteration);
}

GrpoStats GrpoTrainer::iterate_token_world(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration) {
  const FinetuneConfig& c = config_;
  const int S = static_cast<int>(scenes.size()), G = c.group_size, T = c.horizon_tokens;
  GrpoStats st;
  st.rollouts = S * G;
  const int ego_type = token_type_index(scenes.at(0)->ego().type);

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

namespace {

/// The scene steps of a closed loop from `start` where the planner is
/// called (every replan_interval steps through the horizon), `count` of
/// them drawn without replacement by `seed`, ascending.
std::vector<int> drawn_boundaries(int start, const ClosedLoopOptions& loop, int count, uint64_t seed) {
  std::vector<int> all;
  for (int k = 0; k < loop.horizon_steps; k += loop.replan_interval) all.push_back(start + k);
  Rng rng(seed);
  for (int i = 0; i < static_cast<int>(all.size()) - 1; ++i) std::swap(all[i], all[rng.uniform_int(i, int(all.size()) - 1)]);
  all.resize(std::min<size_t>(all.size(), static_cast<size_t>(count)));
  std::sort(all.begin(), all.end());
  return all;
}

/// One token boundary's recorded plans, rebuilt as model inputs.
struct PlanGroup {
  ModelInputs inputs;
  int history = 0;
  torch::Tensor tokens, mask, advantage, ref_logp, old_logp;  // [B, T]
};

}  // namespace

GrpoStats GrpoTrainer::iterate_closed_loop(const std::vector<const Scene*>& scenes, uint64_t seed, int iteration) {
  const FinetuneConfig& c = config_;
  const int S = static_cast<int>(scenes.size()), G = c.group_size;
  const int ego_type = token_type_index(scenes.front()->ego().type);
  const int start = scenes.front()->history_steps;
  for (const Scene* s : scenes)
    if (s->history_steps != start) throw std::invalid_argument("finetune: the scenes of one batch must share history_steps");
  GrpoStats st;
  st.rollouts = S * G;

  // Rollouts: G closed-loop runs per scene, `awm eval`'s simulator and
  // planning with the plans sampled; each run is a copy of its scene under
  // a seed of its own (the random numbers of its plans), and the plans made
  // at the drawn token boundaries are recorded.
  Stopwatch watch;
  std::vector<Scene> runs;
  runs.reserve(size_t(S) * G);
  std::map<uint64_t, int> run_of_world, sample_of_world;
  for (int s = 0; s < S; ++s)
    for (int g = 0; g < G; ++g) {
      runs.push_back(*scenes[s]);
      runs.back().seed = derive_seed(scenes[s]->seed, static_cast<uint64_t>(s * G + g + 1));
      if (!run_of_world.emplace(runs.back().seed, s * G + g).second)
        throw std::logic_error("finetune: two closed-loop runs of one iteration share a seed");
      sample_of_world[runs.back().seed] = g;
    }
  std::vector<const Scene*> run_ptrs;
  for (const Scene& r : runs) run_ptrs.push_back(&r);
  const std::vector<int> boundaries = drawn_boundaries(start, loop_.loop, c.decisions, derive_seed(seed, 0xB0DA12ULL));
  SamplingOptions ps;
  ps.temperature = c.temperature;
  ps.top_k = c.top_k;
  ps.greedy_samples = c.greedy_samples;
  ps.departure_horizon = loop_.planning.departure_horizon;  // greedy members decode as the closed loop does
  ps.feasibility = loop_.planning.plan_filter;
  TokenDistribution dist = sampled_distribution(vocab_, ps);
  dist.top_k = 0;  // as in the token world: the ratio and the KL over the full softmax
  std::vector<std::unique_ptr<PlanRecording>> recordings;
  std::vector<ScenarioResult> results;
  {
    TokenModel snapshot = clone_model(planner_);
    snapshot->eval();
    PlanningOptions p = loop_.planning;
    p.candidates = 1;
    const int workers = std::max(1, at::get_num_threads());
    configure_torch_threads(1);
    results = evaluate_planner(
        run_ptrs,
        [&] {
          auto recording = std::make_unique<PlanRecording>();
          recording->seed = seed;
          recording->token_boundaries = boundaries;
          recording->sample_of_world = sample_of_world;
          auto planner = learned_token_planner(snapshot, world_, vocab_, inputs_, p, ps, "grpo");
          planner->record_plans(recording.get());
          recordings.push_back(std::move(recording));
          return planner;
        },
        loop_.loop, workers);
    configure_torch_threads(c.threads, gemm_heavy(planner_->options().hidden));
  }
  st.rollout_s = watch.seconds();

  // Reward: each run's nuPlan score, centred on its scene's G runs.
  watch.restart();
  std::vector<float> score(size_t(S) * G);
  for (size_t r = 0; r < results.size(); ++r) {
    const ScenarioMetrics& m = results[r].metrics;
    score[r] = static_cast<float>(m.score);
    st.reward += m.score;
    st.comfort += m.comfort;
    st.ttc += m.ttc;
    st.speed_limit += m.speed_limit;
    st.progress += m.progress;
    st.collision_rate += m.no_at_fault_collisions < 1.0;
    st.offroad_rate += m.drivable_area_compliance < 1.0;
    st.no_progress_rate += m.making_progress < 1.0;
  }
  for (double* v : {&st.reward, &st.comfort, &st.ttc, &st.speed_limit, &st.progress, &st.collision_rate,
                    &st.offroad_rate, &st.no_progress_rate})
    *v /= double(S) * G;
  GroupAdvantageOptions ao;
  ao.scale = c.advantage_scale;
  ao.group_std = c.advantage == "group_std";
  const torch::Tensor advantage_t =
      group_advantages(torch::tensor(score).reshape({S, G, 1}), torch::ones({S, G, 1}), ao).reshape({S * G}).contiguous();
  const std::vector<float> run_advantage(advantage_t.data_ptr<float>(), advantage_t.data_ptr<float>() + S * G);
  st.reward_s = watch.seconds();

  // Update: the recorded plans of each token boundary rebuilt as one batch;
  // every plan the run followed carries the run's advantage on all its ego
  // tokens (the whole plan is the action: the smoothing reads all of it).
  watch.restart();
  std::map<int, std::vector<const RecordedPlan*>> by_boundary;
  int recorded = 0, followed = 0;
  for (const auto& rec : recordings)
    for (const RecordedPlan& p : rec->plans) {
      by_boundary[p.t0].push_back(&p);
      ++recorded;
      followed += p.followed;
    }
  st.counted_steps = recorded > 0 ? double(followed) / recorded : 0.0;
  std::vector<PlanGroup> groups;
  double counted = 0.0;
  const InputOptions ego_inputs = planner_view(inputs_);
  for (auto& [t0, plans] : by_boundary) {
    PlanGroup g;
    std::vector<const Scene*> views;
    std::vector<RolloutPick> picks;
    std::vector<float> adv;
    for (const RecordedPlan* p : plans) {
      views.push_back(&p->view);
      picks.push_back({&p->record, 0});
    }
    const RolloutBatch batch = RolloutBatch::make(views, 1);
    const RolloutRecord rec = gather_rollouts(picks, batch.N);
    g.inputs = RolloutInputs(batch, vocab_, ego_inputs).record(rec, temporal_reach(planner_->options()), &g.history);
    const std::vector<int64_t> tokens = rec.ego_tokens();
    std::vector<float> mask(tokens.size());
    for (int b = 0; b < rec.B; ++b) {
      const float a = run_advantage[run_of_world.at(plans[b]->scene_seed)];
      for (int t = 0; t < rec.T; ++t) {
        const size_t i = size_t(b) * rec.T + t;
        mask[i] = plans[b]->followed && tokens[i] >= 0 ? 1.f : 0.f;
        adv.push_back(a);
        counted += mask[i];
      }
    }
    g.tokens = torch::tensor(tokens).reshape({rec.B, rec.T});
    g.mask = torch::tensor(mask).reshape({rec.B, rec.T});
    g.advantage = torch::tensor(adv).reshape({rec.B, rec.T});
    torch::NoGradGuard no_grad;
    g.ref_logp = ego_token_log_probs(reference_->forward(g.inputs), g.history, g.tokens, dist, ego_type);
    groups.push_back(std::move(g));
  }
  if (counted == 0.0) {
    st.update_s = watch.seconds();
    return st;  // every recorded plan gave way to the brake: nothing was the planner's action
  }
  planner_->train();
  for (int epoch = 0; epoch < c.epochs; ++epoch) {
    clear_gradients(*optimizer_);
    double loss = 0.0, surrogate = 0.0, kl_sum = 0.0, clipped = 0.0, entropy_sum = 0.0;
    for (PlanGroup& g : groups) {
      torch::Tensor entropy;
      const torch::Tensor logp = ego_token_log_probs(planner_->forward(g.inputs), g.history, g.tokens, dist, ego_type, &entropy);
      if (epoch == 0) g.old_logp = logp.detach();
      const torch::Tensor weight = g.mask / counted;  // the token mean over all groups
      const SurrogateResult sur = weighted_clipped_surrogate(logp, g.old_logp, g.advantage, weight, c.clip);
      const torch::Tensor kl = (kl_estimate(logp, g.ref_logp) * weight).sum();
      const torch::Tensor l = sur.loss + c.kl_beta * kl;
      l.backward();
      const double share = g.mask.sum().item<double>() / counted;
      loss += l.item<double>();
      surrogate += sur.loss.item<double>();
      kl_sum += kl.item<double>();
      clipped += sur.clip_fraction.item<double>() * share;
      entropy_sum += (entropy.detach() * weight).sum().item<double>();
    }
    st.grad_norm = torch::nn::utils::clip_grad_norm_(planner_->parameters(), c.clip_norm);
    if (!guard_.admit(iteration, loss, st.grad_norm, *optimizer_)) {
      ++st.skipped_updates;
      continue;
    }
    optimizer_->step();
    st.loss = loss;
    st.surrogate = surrogate;
    st.kl = kl_sum;
    st.clip_fraction = clipped;
    st.entropy = entropy_sum;
  }
  st.update_s = watch.seconds();
  return st;
}

}  // namespace awm
