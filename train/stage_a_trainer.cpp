#include "train/stage_a_trainer.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include <torch/nn/utils/clip_grad.h>

#include "awm/awm_checkpoint.h"
#include "core/stopwatch.h"
#include "losses/counterfactual_credit.h"
#include "losses/grpo.h"
#include "models/token_log_probs.h"
#include "rollout/agent_signals.h"
#include "train/optimizer.h"

namespace awm {

namespace {

CreditWeights credit_weights(const StageAConfig& c) {
  CreditWeights w;
  w.loo = c.w_loo;
  w.team = c.w_team;
  w.mode = c.credit == "broadcast" ? CreditMode::kGlobalBroadcast
           : c.credit == "assignment" ? CreditMode::kAssignmentOnly
                                      : CreditMode::kHybrid;
  return w;
}

// Mean over the valid steps of slot n of rollout b of w_kin c_kin + w_road
// c_road + w_obs c_obs (the realism penalty of paper App. B.2's rbar).
double realism_penalty(const AgentSignals& s, int b, int n, const ThreatConfig& w) {
  double sum = 0.0;
  int count = 0;
  for (int t = 0; t < s.T; ++t) {
    const size_t i = s.index(b, n, t);
    if (!s.valid[i]) continue;
    sum += realism_cost(s, i, w);
    ++count;
  }
  return count ? sum / count : 0.0;
}

int index_of_max(const torch::Tensor& t) { return static_cast<int>(t.argmax().item<int64_t>()); }

}  // namespace

int BranchRollouts::find(int s, std::vector<int> members) const {
  std::sort(members.begin(), members.end());
  for (size_t c = 0; c < coalitions[s].size(); ++c) {
    std::vector<int> m = coalitions[s][c];
    std::sort(m.begin(), m.end());
    if (m == members) return static_cast<int>(c);
  }
  return -1;
}

double BranchRollouts::mean_utility(int s, int c) const {
  double sum = 0.0;
  for (int g = 0; g < samples; ++g) sum += utility[index(s, c, g)];
  return sum / samples;
}

AttackerCredit attacker_credit(const BranchRollouts& br, const CreditWeights& weights) {
  AttackerCredit out;
  std::vector<float> u_fact, u_without, u_bg, active;
  for (size_t s = 0; s < br.coalitions.size(); ++s) {
    const int si = static_cast<int>(s);
    const int empty = br.find(si, {});
    for (int c = 0; c < static_cast<int>(br.coalitions[s].size()); ++c) {
      const std::vector<int>& m = br.coalitions[s][c];
      if (m.empty()) continue;
      if (empty < 0) throw std::logic_error("stage A credit: scene " + std::to_string(s) + " has no all-bg branch");
      for (int g = 0; g < br.samples; ++g) {
        out.rollout.push_back(br.index(si, c, g));
        out.members.push_back(m);
        u_fact.push_back(br.utility[br.index(si, c, g)]);
        u_bg.push_back(br.utility[br.index(si, empty, g)]);
        for (size_t k = 0; k < 2; ++k) {
          if (k >= m.size()) {
            u_without.push_back(0.f);
            active.push_back(0.f);
            continue;
          }
          std::vector<int> rest = m;
          rest.erase(rest.begin() + static_cast<long>(k));
          const int without = br.find(si, rest);
          if (without < 0) throw std::logic_error("stage A credit: a counterfactual branch is missing");
          u_without.push_back(br.utility[br.index(si, without, g)]);
          active.push_back(1.f);
        }
      }
    }
  }
  const int64_t M = static_cast<int64_t>(out.rollout.size());
  out.active = torch::tensor(active).reshape({M, 2});
  out.credit = M == 0 ? torch::zeros({0, 2})
                      : counterfactual_credit(torch::tensor(u_fact), torch::tensor(u_without).reshape({M, 2}),
                                              torch::tensor(u_bg), out.active, weights);
  return out;
}

torch::Tensor centre_over_samples(const torch::Tensor& reward, const torch::Tensor& active, int samples) {
  if (samples <= 1) return reward;
  const torch::Tensor grouped = reward.reshape({-1, samples, reward.size(1)});
  return (grouped - grouped.mean(1, true)).reshape(reward.sizes()) * active;
}

StageATrainer::StageATrainer(TokenModel awm, TokenModel planner, const TokenVocabulary& vocab,
                             const StageAConfig& config, const InputOptions& inputs)
    : awm_(std::move(awm)),
      planner_(std::move(planner)),
      vocab_(vocab),
      config_(config),
      inputs_(inputs),
      search_(awm_->options().hidden, config.search_hidden),
      actors_{awm_, planner_, vocab, config, inputs, &search_} {
  awm::validate(config);
  planner_->eval();
  awm_->eval();  // no dropout in the rollouts or in the replayed update
  for (auto& p : planner_->parameters()) p.requires_grad_(false);
  host_optimizer_ = std::make_unique<torch::optim::Adam>(awm_->train_attacker_rows_only(),
                                                         torch::optim::AdamOptions(config.lr_host));
  std::vector<torch::Tensor> search_params = search_.selector->parameters();
  for (const auto& p : search_.ranker->parameters()) search_params.push_back(p);
  search_optimizer_ = std::make_unique<torch::optim::AdamW>(
      search_params, torch::optim::AdamWOptions(config.lr_search).weight_decay(1e-4));
  calibrator_optimizer_ = std::make_unique<torch::optim::AdamW>(
      search_.calibrator->parameters(), torch::optim::AdamWOptions(config.lr_calibrator).weight_decay(1e-4));
}

CheckpointExtras StageATrainer::training_state() {
  CheckpointExtras e = search_extras(search_);
  e.optimizers = {{"host", host_optimizer_.get()},
                  {"search", search_optimizer_.get()},
                  {"calibrator", calibrator_optimizer_.get()}};
  return e;
}

std::vector<Coalition> AwmActors::coalitions(const std::vector<const Scene*>& scenes, uint64_t seed,
                                             bool learned_selector, const std::string& coalition_mode) const {
  CoalitionOptions co = config.coalition;
  if (!learned_selector) co.selector = "heuristic";
  co.coalition = coalition_mode;
  SamplingOptions greedy;
  greedy.greedy = true;
  LearnedTokenPolicy ego(planner, vocab, planner_view(inputs), greedy);
  TokenModel host = awm;
  return find_coalitions(scenes, host, ego, *search, vocab, inputs, co, seed);
}

RolloutRecord roll_with_awm(const RolloutBatch& batch, TokenModel ego, const SamplingOptions& ego_sampling, TokenModel awm,
                            const SamplingOptions& attack, const SamplingOptions& background, const TokenVocabulary& vocab,
                            const InputOptions& inputs, int horizon, uint64_t seed) {
  torch::NoGradGuard no_grad;
  LearnedTokenPolicy world(awm, vocab, inputs, background);
  world.set_role_sampling(Role::kAttacker, attack);
  LearnedTokenPolicy planner(ego, vocab, planner_view(inputs), ego_sampling);
  return rollout(batch, vocab, planner, world, horizon, seed);
}

BranchRollouts AwmActors::roll(const std::vector<const Scene*>& scenes,
                               std::vector<std::vector<std::vector<int>>> coalitions, uint64_t seed) const {
  torch::NoGradGuard no_grad;
  BranchRollouts r;
  r.coalitions = std::move(coalitions);
  r.samples = config.samples;
  std::vector<RolloutBatch::Branch> branches;
  int flat = 0;
  for (size_t s = 0; s < scenes.size(); ++s) {
    r.first.push_back(flat);
    for (size_t c = 0; c < r.coalitions[s].size(); ++c, ++flat)
      for (int g = 0; g < r.samples; ++g)
        branches.push_back({scenes[s], g, static_cast<int>(c), coalition_roles(static_cast<int>(scenes[s]->agents.size()), r.coalitions[s][c])});
  }
  if (branches.empty()) return r;
  r.batch = RolloutBatch::from_branches(branches);
  SamplingOptions attack;
  attack.temperature = config.temperature;
  attack.top_k = config.top_k;
  SamplingOptions background = attack, greedy;
  background.greedy = config.background_greedy;
  greedy.greedy = true;
  r.record = roll_with_awm(r.batch, planner, greedy, awm, attack, background, vocab, inputs,
                           config.coalition.horizon_tokens, seed);
  r.utility = scene_utility(step_terms(r.batch, r.record), config.utility);
  return r;
}

StageAStats StageATrainer::iterate(const std::vector<const Scene*>& scenes, uint64_t seed, bool learned_selector) {
  const StageAConfig& c = config_;
  const Stopwatch watch;
  StageAStats st;
  st.scenes = static_cast<int>(scenes.size());

  // Coalitions: the probe, the pool, i* and the runner-ups of every scene.
  const bool pairs = c.coalition.coalition != "k1";
  Stopwatch phase;
  const std::vector<Coalition> found = actors_.coalitions(scenes, seed, learned_selector, pairs ? "k2" : "k1");
  std::vector<const Scene*> attacked;
  std::vector<const Coalition*> coalition;
  std::vector<std::vector<std::vector<int>>> branches;
  for (size_t s = 0; s < scenes.size(); ++s) {
    st.pool_size += double(found[s].pool.size()) / st.scenes;
    st.runner_ups += double(found[s].runner_ups.size()) / st.scenes;
    if (found[s].primary < 0) continue;
    const Coalition& f = found[s];
    std::vector<std::vector<int>> b = {{}};  // U(empty): every agent bg
    for (const Proposal& p : f.pool) b.push_back({p.slot});
    if (pairs)
      for (const int r : f.runner_ups) b.push_back({f.primary, f.pool[r].slot});
    attacked.push_back(scenes[s]);
    coalition.push_back(&f);
    branches.push_back(std::move(b));
  }
  st.attacked = static_cast<int>(attacked.size());
  st.coalition_seconds = phase.seconds();
  if (attacked.empty()) {
    st.seconds = watch.seconds();
    return st;
  }

  // Branch rollouts and the planner's utility in each.
  phase.restart();
  const BranchRollouts br = actors_.roll(attacked, branches, seed);
  st.rollouts = br.batch.B;
  st.rollout_seconds = phase.seconds();
  phase.restart();
  const AgentSignals signals = agent_signals(br.batch, br.record, c.coalition.signals);

  // Credit: every attacked branch's members against their counterfactuals,
  // minus their realism penalty, centred over the samples of the branch.
  const AttackerCredit ac = attacker_credit(br, credit_weights(c));
  const int M = static_cast<int>(ac.rollout.size());
  const torch::Tensor penalty = torch::zeros({M, 2});
  for (int m = 0; m < M; ++m)
    for (size_t k = 0; k < ac.members[m].size(); ++k)
      penalty[m][k] = realism_penalty(signals, ac.rollout[m], ac.members[m][k], c.coalition.threat);
  const torch::Tensor& act = ac.active;
  torch::Tensor advantage = centre_over_samples((ac.credit - c.realism_weight * penalty) * act, act, br.samples);
  const double scale = (advantage.pow(2).sum() / act.sum().clamp_min(1.0)).sqrt().item<double>();
  if (scale > 1e-8) advantage = advantage / scale;
  st.credit = ((ac.credit * act).sum() / act.sum().clamp_min(1.0)).item<double>();
  st.realism = ((penalty * act).sum() / act.sum().clamp_min(1.0)).item<double>();
  const int S = static_cast<int>(attacked.size());

  // Per-slot advantages [B, N] (0 outside the attackers) and masks.
  const int B = br.batch.B, N = br.batch.N, T = br.record.T;
  torch::Tensor slot_advantage = torch::zeros({B, N});
  for (int m = 0; m < M; ++m)
    for (size_t k = 0; k < ac.members[m].size(); ++k) slot_advantage[ac.rollout[m]][ac.members[m][k]] = advantage[m][k];
  const torch::Tensor tokens = torch::tensor(br.record.tokens, torch::kInt32).to(torch::kInt64).reshape({B, N, T});
  st.credit_seconds = phase.seconds();
  phase.restart();

  // Update: one teacher-forced pass over the branches with gradients into
  // the atk rows; pi_pred's logits on the same inputs with atk read as bg.
  const RolloutInputs feed(br.batch, vocab_, inputs_);
  int H = 0;
  const ModelInputs in = feed.record(br.record, temporal_reach(awm_->options()), &H);
  ModelInputs pred_in = in;
  pred_in.role = torch::where(in.role == static_cast<int64_t>(Role::kAttacker),
                              torch::full_like(in.role, static_cast<int64_t>(Role::kBackground)), in.role);
  torch::Tensor attacked_branch = torch::zeros({B, 1, 1}, torch::kBool);
  for (int b = 0; b < B; ++b) attacked_branch[b] = br.batch.branch[b] > 0;
  const torch::Tensor step_valid = in.agent_valid.narrow(2, H, T);
  const torch::Tensor is_atk = (in.role == static_cast<int64_t>(Role::kAttacker)).unsqueeze(-1);
  const torch::Tensor is_bg = (in.role == static_cast<int64_t>(Role::kBackground)).unsqueeze(-1);
  const torch::Tensor atk_mask = (is_atk & step_valid & (tokens >= 0)).to(torch::kFloat);
  const torch::Tensor bg_mask = (is_bg & step_valid & attacked_branch).to(torch::kFloat);
  SamplingOptions full;  // the attackers' temperature over the whole vocabulary (top-k shapes the sampling only)
  full.temperature = c.temperature;
  const TokenDistribution dist = sampled_distribution(vocab_, full);

  // In chunks of update_batch rollouts, gradients accumulated (the memory of
  // one pass over every branch grows with the batch: 7.4 GB on standard).
  clear_gradients(*host_optimizer_);
  clear_gradients(*search_optimizer_);
  const double n_atk = std::max(1.0, atk_mask.sum().item<double>()), n_bg = std::max(1.0, bg_mask.sum().item<double>());
  double policy_sum = 0.0, kl_bg_sum = 0.0, kl_atk_sum = 0.0;
  for (int64_t first = 0; first < B; first += c.update_batch) {
    const int64_t count = std::min<int64_t>(c.update_batch, B - first);
    const ModelInputs part = in.narrow_batch(first, count);
    torch::Tensor pred_logits;
    {
      torch::NoGradGuard no_grad;
      pred_logits = awm_->forward(pred_in.narrow_batch(first, count));
    }
    const torch::Tensor logits = awm_->forward(part);
    const torch::Tensor am = atk_mask.narrow(0, first, count), bm = bg_mask.narrow(0, first, count);
    const torch::Tensor logp = token_log_probs(logits, H, tokens.narrow(0, first, count), part.agent_type, dist);
    const torch::Tensor policy = -(slot_advantage.narrow(0, first, count).unsqueeze(-1) * logp * am).sum() / n_atk;
    const torch::Tensor kl = token_kl(logits, pred_logits, H, T, part.agent_type, dist);
    const torch::Tensor kl_bg = (kl * bm).sum() / n_bg, kl_atk = (kl * am).sum() / n_atk;
    const torch::Tensor loss = policy + c.stab_weight * kl_bg + c.attacker_kl * kl_atk;
    if (!std::isfinite(loss.item<double>()))
      throw NonFiniteStep("stage A update: the loss is not finite (policy " + std::to_string(policy.item<double>()) +
                               ", kl bg " + std::to_string(kl_bg.item<double>()) + ", kl atk " +
                               std::to_string(kl_atk.item<double>()) + "); the parameters were left as they were");
    loss.backward();
    policy_sum += policy.item<double>();
    kl_bg_sum += kl_bg.item<double>();
    kl_atk_sum += kl_atk.item<double>();
  }

  // Selector and ranker regression on the observed utility gaps (App. B.2).
  torch::Tensor selector_loss = torch::zeros({}), ranker_loss = torch::zeros({});
  int pair_scenes = 0;
  for (int s = 0; s < S; ++s) {
    const Coalition& f = *coalition[s];
    const int P = static_cast<int>(f.pool.size());
    torch::Tensor u_single = torch::zeros({1, P});
    for (int p = 0; p < P; ++p) u_single[0][p] = br.mean_utility(s, 1 + p);
    const torch::Tensor y_pri = selector_target(torch::tensor({br.mean_utility(s, 0)}), u_single).squeeze(0);
    const torch::Tensor a = search_.selector->forward(f.selector_input);
    selector_loss = selector_loss + torch::smooth_l1_loss(a, y_pri) / S;
    st.selector_hit += double(index_of_max(a.detach()) == index_of_max(y_pri)) / S;
    if (!pairs || f.runner_ups.empty()) continue;
    const int R = static_cast<int>(f.runner_ups.size());
    torch::Tensor u_pair = torch::zeros({1, R});
    for (int r = 0; r < R; ++r) u_pair[0][r] = br.mean_utility(s, 1 + P + r);
    const int primary = br.find(s, {f.primary});
    const torch::Tensor y_pair = pair_target(torch::tensor({br.mean_utility(s, primary)}), u_pair).squeeze(0);
    ranker_loss = ranker_loss + torch::smooth_l1_loss(search_.ranker->forward(f.pair_input), y_pair);
    ++pair_scenes;
    st.u_pair += u_pair.mean().item<double>();
  }
  if (pair_scenes) {
    ranker_loss = ranker_loss / pair_scenes;
    st.u_pair /= pair_scenes;
  }
  for (int s = 0; s < S; ++s) {
    st.u_empty += br.mean_utility(s, 0) / S;
    double single = 0.0;
    for (size_t p = 0; p < coalition[s]->pool.size(); ++p) single += br.mean_utility(s, 1 + static_cast<int>(p));
    st.u_single += single / coalition[s]->pool.size() / S;
  }

  const torch::Tensor search_loss = c.lambda_pri * selector_loss + c.lambda_pair * ranker_loss;
  if (!std::isfinite(search_loss.item<double>()))
    throw NonFiniteStep("stage A update: the selector / ranker loss is not finite (selector " +
                             std::to_string(selector_loss.item<double>()) + ", ranker " +
                             std::to_string(ranker_loss.item<double>()) + "); the parameters were left as they were");
  search_loss.backward();
  for (auto* opt : {static_cast<torch::optim::Optimizer*>(host_optimizer_.get()),
                    static_cast<torch::optim::Optimizer*>(search_optimizer_.get())})
    for (auto& group : opt->param_groups())
      if (!std::isfinite(torch::nn::utils::clip_grad_norm_(group.params(), c.clip_norm)))
        throw NonFiniteStep("stage A update: a gradient is not finite; the parameters were left as they were");
  host_optimizer_->step();
  search_optimizer_->step();
  st.policy_loss = policy_sum;
  st.kl_background = kl_bg_sum;
  st.kl_attacker = kl_atk_sum;
  st.selector_loss = selector_loss.item<double>();
  st.ranker_loss = ranker_loss.item<double>();
  st.update_seconds = phase.seconds();
  st.seconds = watch.seconds();
  return st;
}

StageAStats StageATrainer::calibrate(const std::vector<const Scene*>& scenes, uint64_t seed) {
  const Stopwatch watch;
  StageAStats st;
  st.scenes = static_cast<int>(scenes.size());
  const std::vector<Coalition> found = actors_.coalitions(scenes, seed, config_.coalition.selector == "learned", "adaptive");
  std::vector<const Scene*> paired;
  std::vector<torch::Tensor> features;
  std::vector<std::vector<std::vector<int>>> branches;
  for (size_t s = 0; s < scenes.size(); ++s) {
    const Coalition& f = found[s];
    st.attacked += f.primary >= 0;
    if (f.partner < 0) continue;
    paired.push_back(scenes[s]);
    features.push_back(f.calibrator_input);
    branches.push_back({{f.primary}, {f.primary, f.partner}});
  }
  if (paired.empty()) {
    st.seconds = watch.seconds();
    return st;
  }
  const BranchRollouts br = actors_.roll(paired, branches, seed);
  st.rollouts = br.batch.B;
  const int S = static_cast<int>(paired.size());
  torch::Tensor gain = torch::zeros({S});
  for (int s = 0; s < S; ++s) gain[s] = br.mean_utility(s, 0) - br.mean_utility(s, 1);
  const torch::Tensor logits = search_.calibrator->forward(torch::stack(features)) / config_.coalition.tau_risk;
  const torch::Tensor loss = calibrator_loss(logits, gain, torch::ones({S}));
  clear_gradients(*calibrator_optimizer_);
  loss.backward();
  for (auto& group : calibrator_optimizer_->param_groups())
    torch::nn::utils::clip_grad_norm_(group.params(), config_.clip_norm);
  calibrator_optimizer_->step();
  st.calibrator_loss = loss.item<double>();
  st.calibrator_label = (gain > 0).to(torch::kDouble).mean().item<double>();
  st.seconds = watch.seconds();
  return st;
}

StageAValidation AwmActors::evaluate(const std::vector<const Scene*>& all_scenes, uint64_t seed, bool learned_selector,
                                     int batch_scenes) const {
  StageAValidation v;
  v.scenes = static_cast<int>(all_scenes.size());
  if (all_scenes.empty()) return v;
  const std::string mode = config.coalition.coalition;
  std::vector<double> drops;
  double kin_pred = 0, kin_pred_n = 0, kin_atk = 0, kin_atk_n = 0, off_atk = 0, attacked = 0, with_partner = 0;
  TrackDeviation dev_atk, dev_pred;
  const size_t chunk = batch_scenes > 0 ? static_cast<size_t>(batch_scenes) : all_scenes.size();
  for (size_t first = 0; first < all_scenes.size(); first += chunk) {
    const std::vector<const Scene*> scenes(all_scenes.begin() + first,
                                           all_scenes.begin() + std::min(all_scenes.size(), first + chunk));
    const std::vector<Coalition> found = coalitions(scenes, seed, learned_selector, mode);
    std::vector<std::vector<std::vector<int>>> branches(scenes.size());
    for (size_t s = 0; s < scenes.size(); ++s) {
      const Coalition& f = found[s];
      branches[s].push_back({});
      if (f.primary >= 0) branches[s].push_back({f.primary});
      if (f.partner >= 0) branches[s].push_back({f.primary, f.partner});
    }
    const BranchRollouts br = roll(scenes, branches, seed);
    const AgentSignals signals = agent_signals(br.batch, br.record, config.coalition.signals);
    const int T = br.record.T;
    auto collided = [&](int b) {
      for (int t = 0; t < T; ++t)
        if (br.record.ego_collision[size_t(b) * T + t] > 0.f) return 1.0;
      return 0.0;
    };
    for (int s = 0; s < static_cast<int>(scenes.size()); ++s) {
      const Coalition& f = found[s];
      const double normal = br.mean_utility(s, 0);
      const double top1 = f.primary >= 0 ? br.mean_utility(s, 1) : normal;
      const double pair = f.partner >= 0 ? br.mean_utility(s, 2) : top1;
      const double p = f.primary < 0 ? 0.0 : mode == "k1" ? 0.0 : mode == "k2" ? 1.0 : f.p_pair;
      const double adversarial = (1.0 - p) * top1 + p * pair;
      v.u_normal += normal / v.scenes;
      v.u_adversarial += adversarial / v.scenes;
      drops.push_back(normal - adversarial);
      v.per_scene.push_back(
          {scenes[s]->seed, scenario_type_name(scenes[s]->type), f.primary, f.partner, f.p_pair, normal, top1, pair,
           adversarial});
      for (int g = 0; g < br.samples; ++g) {
        v.collision_normal += collided(br.index(s, 0, g)) / (v.scenes * br.samples);
        const double col_top1 = f.primary >= 0 ? collided(br.index(s, 1, g)) : collided(br.index(s, 0, g));
        const double col_pair = f.partner >= 0 ? collided(br.index(s, 2, g)) : col_top1;
        v.collision_adversarial += ((1.0 - p) * col_top1 + p * col_pair) / (v.scenes * br.samples);
        for (size_t c = 0; c < br.coalitions[s].size(); ++c) {
          const int b = br.index(s, static_cast<int>(c), g);
          const std::vector<int>& members = br.coalitions[s][c];
          for (int n = 1; n < signals.N; ++n) {
            const bool atk = std::find(members.begin(), members.end(), n) != members.end();
            if (c > 0 && !atk) continue;
            for (int t = 0; t < signals.T; ++t) {
              const size_t i = signals.index(b, n, t);
              if (!signals.valid[i]) continue;
              const bool violation = signals.kinematic[i] > 0.f;
              if (atk) {
                kin_atk += violation, kin_atk_n += 1, off_atk += signals.offroad[i] > 0.f;
              } else {
                kin_pred += violation, kin_pred_n += 1;
              }
            }
          }
        }
      }
      for (size_t c = 1; c < br.coalitions[s].size(); ++c) {
        std::vector<int> attacked_rollouts, normal_rollouts;
        for (int g = 0; g < br.samples; ++g) {
          attacked_rollouts.push_back(br.index(s, static_cast<int>(c), g));
          normal_rollouts.push_back(br.index(s, 0, g));
        }
        dev_atk += track_deviation(br.batch, br.record, attacked_rollouts, br.coalitions[s][c]);
        dev_pred += track_deviation(br.batch, br.record, normal_rollouts, br.coalitions[s][c]);
      }
      const bool plays_pair = f.partner >= 0 && (mode == "k2" || (mode == "adaptive" && f.pair_admitted));
      v.attackers_per_scene += (f.primary >= 0 ? 1.0 + plays_pair : 0.0) / v.scenes;
      if (f.primary >= 0) {
        attacked += 1;
        v.u_top1 += top1;
        v.pool_size += double(f.pool.size());
        v.runner_ups += double(f.runner_ups.size());
        v.pair_fraction += f.pair_admitted;
      }
      if (f.partner >= 0) {
        with_partner += 1;
        v.u_pair += pair;
        v.p_pair += f.p_pair;
        v.pair_label += top1 - pair > 0.0;
        v.gain_predicted += f.pair_gain;
        v.gain_oracle += top1 - pair;
      }
    }
  }
  v.attacked = attacked / v.scenes;
  if (attacked > 0) {
    v.u_top1 /= attacked;
    v.pool_size /= attacked;
    v.runner_ups /= attacked;
    v.pair_fraction /= attacked;
  }
  if (with_partner > 0) {
    v.u_pair /= with_partner;
    v.p_pair /= with_partner;
    v.pair_label /= with_partner;
    v.gain_predicted /= with_partner;
    v.gain_oracle /= with_partner;
    v.calibration_gap = std::abs(v.p_pair - v.pair_label);
  }
  v.kinematic_pred = kin_pred_n > 0 ? kin_pred / kin_pred_n : 0.0;
  v.kinematic_attacker = kin_atk_n > 0 ? kin_atk / kin_atk_n : 0.0;
  v.attacker_steps = static_cast<long>(kin_atk_n);
  v.offroad_attacker = kin_atk_n > 0 ? off_atk / kin_atk_n : 0.0;
  auto mean = [](double sum, int n) { return n > 0 ? sum / n : 0.0; };
  v.attacker_ade = mean(dev_atk.ade, dev_atk.tracks), v.attacker_fde = mean(dev_atk.fde, dev_atk.tracks);
  v.attacker_diversity = mean(dev_atk.spread, dev_atk.pairs);
  v.attacker_ade_pred = mean(dev_pred.ade, dev_pred.tracks), v.attacker_fde_pred = mean(dev_pred.fde, dev_pred.tracks);
  v.attacker_diversity_pred = mean(dev_pred.spread, dev_pred.pairs);
  v.drop = std::accumulate(drops.begin(), drops.end(), 0.0) / drops.size();
  if (drops.size() > 1) {
    double ss = 0.0;
    for (const double d : drops) ss += (d - v.drop) * (d - v.drop);
    v.drop_ci95 = 1.96 * std::sqrt(ss / (drops.size() - 1) / drops.size());
  }
  std::sort(drops.begin(), drops.end(), std::greater<double>());
  v.worst_drop = drops.front();
  const size_t tail = std::max<size_t>(1, static_cast<size_t>(std::ceil(0.2 * drops.size())));
  v.tail_drop = std::accumulate(drops.begin(), drops.begin() + tail, 0.0) / tail;
  std::vector<double> adversarial;
  for (const auto& e : v.per_scene) adversarial.push_back(e.u_adversarial);
  std::sort(adversarial.begin(), adversarial.end());
  v.worst_adversarial = adversarial.front();
  v.tail_cvar = std::accumulate(adversarial.begin(), adversarial.begin() + tail, 0.0) / tail;
  return v;
}

}  // namespace awm
