#include "train/stage_b_trainer.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include <torch/nn/utils/clip_grad.h>

#include "core/stopwatch.h"
#include "losses/grpo.h"
#include "losses/regret_cvar.h"
#include "models/model_inputs.h"
#include "models/token_log_probs.h"
#include "train/optimizer.h"

namespace awm {

namespace {

// One group of rollouts: a branch of a scene under its role table.
struct Group {
  int scene = 0;
  StageBBranch kind = StageBBranch::kNormal;
  std::vector<int> attackers;
};

// The rollouts of every group, `samples` each (rollout k * samples + g), with
// the ego's per-step utility, its mask and J.
struct GroupRollouts {
  int samples = 0;
  RolloutBatch batch;
  RolloutRecord record;
  StepTerms terms;
  std::vector<float> step_utility, mask, utility;  ///< [B, T], [B, T] (1 where the ego has a token), [B]
  std::vector<int64_t> ego_tokens;                  ///< [B, T]

  double mean_utility(int k) const { return mean_utility(k, samples); }
  /// Mean J over the first `count` samples of group k.
  double mean_utility(int k, int count) const {
    double sum = 0.0;
    for (int g = 0; g < count; ++g) sum += utility[size_t(k) * samples + g];
    return sum / count;
  }
};

// sum_{t < T} gamma^t: J is U over it, the utility per step.
double discount_sum(double gamma, int T) {
  double z = 0.0;
  for (int t = 0; t < T; ++t) z += std::pow(gamma, t);
  return z;
}

GroupRollouts roll_groups(TokenModel ego_model, const SamplingOptions& ego_sampling, TokenModel awm,
                          const std::vector<const Scene*>& scenes, const std::vector<Group>& groups, int samples,
                          const StageBConfig& c, const UtilityConfig& utility, const TokenVocabulary& vocab,
                          const InputOptions& inputs, uint64_t seed, double* rollout_seconds, double* reward_seconds) {
  torch::NoGradGuard no_grad;
  const Stopwatch rolling;
  GroupRollouts r;
  r.samples = samples;
  std::vector<RolloutBatch::Branch> branches;
  for (const Group& k : groups)
    for (int g = 0; g < samples; ++g)
      branches.push_back({scenes[k.scene], g, static_cast<int>(k.kind),
                          coalition_roles(static_cast<int>(scenes[k.scene]->agents.size()), k.attackers)});
  r.batch = RolloutBatch::from_branches(branches);
  SamplingOptions attack, background;
  attack.temperature = c.attacker_temperature;
  attack.top_k = c.attacker_top_k;
  background.greedy = true;
  r.record = roll_with_awm(r.batch, ego_model, ego_sampling, awm, attack, background, vocab, inputs, c.horizon_tokens, seed);
  *rollout_seconds += rolling.seconds();
  const Stopwatch rewarding;
  r.terms = step_terms(r.batch, r.record);
  r.step_utility = step_utility(r.terms, utility);
  r.utility = scene_utility(r.terms, utility);
  const double norm = discount_sum(utility.discount, c.horizon_tokens);  // J per step: U / sum_t gamma^t
  for (float& j : r.utility) j = static_cast<float>(j / norm);
  r.ego_tokens = r.record.ego_tokens();
  r.mask.resize(r.ego_tokens.size());
  for (size_t i = 0; i < r.mask.size(); ++i) r.mask[i] = r.ego_tokens[i] >= 0 ? 1.f : 0.f;
  *reward_seconds += rewarding.seconds();
  return r;
}

}  // namespace

UtilityConfig utility_with_multipliers(const UtilityConfig& base, const std::vector<double>& lambda) {
  if (lambda.size() != size_t(kNumSafetyCosts) + 1)
    throw std::invalid_argument("utility_with_multipliers: expected " + std::to_string(kNumSafetyCosts + 1) + " multipliers");
  UtilityConfig u = base;
  u.progress_weight = lambda[0];
  double* costs[] = {&u.collision_weight, &u.offroad_weight, &u.ttc_weight,
                     &u.direction_weight, &u.speed_weight,   &u.comfort_weight};
  for (int m = 0; m < kNumSafetyCosts; ++m) *costs[m] = lambda[1 + m];
  return u;
}

StageAConfig awm_actor_config(const StageBConfig& c, int samples) {
  StageAConfig a;
  a.samples = samples;
  a.temperature = c.attacker_temperature;
  a.top_k = c.attacker_top_k;
  a.background_greedy = true;
  a.coalition = c.coalition;
  a.utility = c.utility;
  return a;
}

StageBTrainer::StageBTrainer(TokenModel planner, TokenModel reference, TokenModel awm, CoalitionSearch* search,
                             const TokenVocabulary& vocab, const StageBConfig& config, const InputOptions& inputs)
    : planner_(std::move(planner)),
      reference_(std::move(reference)),
      awm_(std::move(awm)),
      search_(search),
      vocab_(vocab),
      config_(config),
      inputs_(inputs) {
  validate(config);
  reference_->eval();
  awm_->eval();
  for (auto& p : reference_->parameters()) p.requires_grad_(false);
  const UtilityConfig& u = config.utility;
  std::vector<float> w = {static_cast<float>(u.progress_weight)};
  for (const double c : u.cost_weights()) w.push_back(static_cast<float>(c));
  duals_ = SafetyDuals(config.alpha_r, torch::tensor(w));
  optimizer_ = make_adamw(*planner_, config.lr, config.weight_decay);
}

UtilityConfig StageBTrainer::utility() const {
  const torch::Tensor lambda = duals_->multipliers().to(torch::kDouble);  // fixed at the start without duals
  return utility_with_multipliers(config_.utility, std::vector<double>(lambda.data_ptr<double>(),
                                                                       lambda.data_ptr<double>() + lambda.numel()));
}

CheckpointExtras StageBTrainer::training_state() {
  CheckpointExtras e;
  e.modules = {{"duals", duals_.get()}};
  e.optimizers = {{"planner", optimizer_.get()}};
  return e;
}

void StageBTrainer::set_awm_fixed(bool fixed) {
  if (fixed != awm_fixed_) cache_.clear();
  awm_fixed_ = fixed;
}

std::vector<SceneAttack> StageBTrainer::attacks(const std::vector<const Scene*>& scenes, uint64_t seed) {
  std::vector<const Scene*> missing;
  for (const Scene* s : scenes)
    if (!awm_fixed_ || !cache_.count(s->seed)) missing.push_back(s);
  std::map<uint64_t, SceneAttack> found;
  if (!missing.empty()) {
    const AwmActors actors{awm_, reference_, vocab_, awm_actor_config(config_, 1), inputs_, search_};
    const std::vector<Coalition> cs =
        actors.coalitions(missing, seed, config_.coalition.selector == "learned", config_.coalition.coalition);
    for (size_t i = 0; i < missing.size(); ++i) {
      SceneAttack a;
      a.primary = cs[i].primary;
      if (cs[i].primary >= 0 && cs[i].partner >= 0 && cs[i].pair_admitted) {
        a.partner = cs[i].partner;
        a.p_pair = cs[i].p_pair;
      }
      found[missing[i]->seed] = a;
      if (awm_fixed_) cache_[missing[i]->seed] = a;
    }
  }
  std::vector<SceneAttack> out;
  for (const Scene* s : scenes) out.push_back(found.count(s->seed) ? found.at(s->seed) : cache_.at(s->seed));
  return out;
}

StageBStats StageBTrainer::iterate(const std::vector<const Scene*>& scenes, uint64_t seed) {
  const StageBConfig& c = config_;
  const Stopwatch watch;
  StageBStats st;
  const int S = static_cast<int>(scenes.size()), G = c.group_size, T = c.horizon_tokens;
  st.scenes = S;
  const int ego_type = token_type_index(scenes.at(0)->ego().type);
  for (const Scene* s : scenes)
    if (token_type_index(s->ego().type) != ego_type) throw std::invalid_argument("stage B: the egos of one batch must share a type");

  // Coalitions of the frozen AWM against pi_ref, and the branch groups:
  // normal (every agent bg), top-1 {i*}, pair {i*, j^}. A scene without an
  // attack has only its normal branch, which then also stands for top-1.
  const bool robust = c.paradigm != "planner_only";
  Stopwatch phase;
  const std::vector<SceneAttack> attack = robust ? attacks(scenes, seed) : std::vector<SceneAttack>(S);
  st.coalition_seconds = phase.seconds();
  std::vector<Group> groups;
  std::vector<int> normal_of(S, -1), top1_of(S, -1), pair_of(S, -1);
  std::vector<double> p(S, 0.0);
  for (int s = 0; s < S; ++s) {
    const SceneAttack& a = attack[s];
    if (c.retention || !robust || a.primary < 0) {
      normal_of[s] = static_cast<int>(groups.size());
      groups.push_back({s, StageBBranch::kNormal, {}});
    }
    if (!robust) continue;
    if (a.primary < 0) {
      top1_of[s] = normal_of[s];
      continue;
    }
    ++st.attacked;
    top1_of[s] = static_cast<int>(groups.size());
    groups.push_back({s, StageBBranch::kTop1, {a.primary}});
    if (a.partner >= 0) {
      ++st.paired;
      p[s] = a.p_pair;
      pair_of[s] = static_cast<int>(groups.size());
      groups.push_back({s, StageBBranch::kPair, {a.primary, a.partner}});
    }
  }

  // Rollouts: G samples of pi_theta and R of pi_ref for every group. Both
  // draw their random numbers by (scene, agent, step, sample): pi_ref's
  // sample g shares the world's and the ego's draws with pi_theta's sample
  // g, so at pi_theta = pi_ref the two are the same rollout.
  const UtilityConfig u = utility();
  SamplingOptions ps, reference_sampling;
  ps.temperature = c.temperature;
  ps.top_k = c.top_k;
  reference_sampling = ps;
  reference_sampling.greedy = c.reference_sampling == "greedy";
  const int R = c.reference_sampling == "greedy" ? 1 : c.reference_samples;
  const GroupRollouts mine = roll_groups(planner_, ps, awm_, scenes, groups, G, c, u, vocab_, inputs_, seed,
                                         &st.rollout_seconds, &st.reward_seconds);
  const GroupRollouts ref = roll_groups(reference_, reference_sampling, awm_, scenes, groups, R, c, u, vocab_, inputs_,
                                        seed, &st.rollout_seconds, &st.reward_seconds);
  phase.restart();
  st.rollouts = mine.batch.B + ref.batch.B;
  const int K = static_cast<int>(groups.size()), B = mine.batch.B;

  // Regrets, CVaR weights (App. B.3) and the retention margins, each a
  // paired difference over the first R samples (a greedy reference: its one
  // rollout against pi_theta's mean).
  std::vector<float> d1(S, 0.f), d2(S, 0.f), pf(S, 0.f), margin(S, 0.f);
  const int paired = c.reference_sampling == "greedy" ? G : R;
  auto gap = [&](int k) { return static_cast<float>(ref.mean_utility(k) - mine.mean_utility(k, paired)); };
  for (int s = 0; s < S; ++s) {
    pf[s] = static_cast<float>(p[s]);
    if (top1_of[s] >= 0) d1[s] = gap(top1_of[s]);
    d2[s] = pair_of[s] >= 0 ? gap(pair_of[s]) : d1[s];
    if (normal_of[s] >= 0) margin[s] = -gap(normal_of[s]);
  }
  const torch::Tensor w = cvar_branch_weights(torch::tensor(d1), torch::tensor(d2), torch::tensor(pf),
                                              c.objective == "regret_cvar" ? c.tau : 1.0);
  const torch::Tensor margin_t = torch::tensor(margin);
  const torch::Tensor margin_w = retention_weight(margin_t, c.eps_norm), penalty = retention_penalty(margin_t, c.eps_norm);

  // Advantages per pool of rollouts (a group; under adversarial_utility a
  // scene's top-1 and pair groups together) and each group's weight.
  std::vector<std::vector<int>> pools;
  for (int k = 0; k < K; ++k) {
    const Group& g = groups[k];
    if (c.objective == "adversarial_utility" && g.kind == StageBBranch::kPair) continue;
    if (c.objective == "adversarial_utility" && g.kind == StageBBranch::kTop1 && pair_of[g.scene] >= 0)
      pools.push_back({k, pair_of[g.scene]});
    else
      pools.push_back({k});
  }
  const torch::Tensor reward = torch::tensor(mine.step_utility).reshape({B, T});
  const torch::Tensor mask = torch::tensor(mine.mask).reshape({B, T});
  torch::Tensor advantage = torch::zeros({B, T});
  std::vector<double> divisor(K, c.advantage_scale);
  GroupAdvantageOptions ao;
  ao.scale = c.advantage_scale;
  ao.group_std = c.advantage == "group_std";
  ao.centre = AdvantageCentre::kScene;
  for (const std::vector<int>& pool : pools) {
    std::vector<torch::Tensor> rows;
    for (const int k : pool) rows.push_back(torch::arange(int64_t(k) * G, int64_t(k + 1) * G));
    const torch::Tensor idx = torch::cat(rows);
    torch::Tensor d;
    const torch::Tensor a = group_advantages(reward.index_select(0, idx).unsqueeze(0), mask.index_select(0, idx).unsqueeze(0), ao, &d);
    advantage.index_copy_(0, idx, a.squeeze(0));
    for (const int k : pool) divisor[k] = d.flatten()[0].item<double>();
  }
  // The margin's gradient through l_norm (docs/stage_b.md): l_norm is a
  // token mean, its gradient -(1 / (sigma n)) that of sum_t u_t with n the
  // group's tokens per rollout; J's is 1 / Z of it.
  std::vector<float> sigma(S, 1.f), tokens(S, 0.f);
  for (int s = 0; s < S; ++s)
    if (normal_of[s] >= 0) {
      sigma[s] = static_cast<float>(divisor[normal_of[s]]);
      tokens[s] = mask.narrow(0, int64_t(normal_of[s]) * G, G).sum().item<float>() / G;
    }
  const torch::Tensor margin_weight = margin_surrogate_weight(margin_t, c.eps_norm, c.lambda_margin, torch::tensor(sigma),
                                                              torch::tensor(tokens), discount_sum(u.discount, T));
  std::vector<double> group_weight(K, 0.0);
  std::vector<bool> is_normal(K, false);
  for (int s = 0; s < S; ++s) {
    if (normal_of[s] >= 0 && c.retention) {
      const int k = normal_of[s];
      is_normal[k] = true;
      group_weight[k] += c.lambda_pg + margin_weight[s].item<double>();
    }
    if (!robust) continue;
    const bool pooled = c.objective == "adversarial_utility";
    const double w1 = pooled ? 1.0 - p[s] : w[s][0].item<double>(), w2 = pooled ? p[s] : w[s][1].item<double>();
    if (top1_of[s] >= 0) group_weight[top1_of[s]] += c.robust_weight * w1;
    if (pair_of[s] >= 0) group_weight[pair_of[s]] += c.robust_weight * w2;
  }
  // Per-token weights: a group's surrogate is its masked mean, the loss the
  // mean over scenes of sum_b weight_b l_b (+ lambda_kl KL on the normal branch).
  torch::Tensor weight_rob = torch::zeros({B, T}), weight_norm = torch::zeros({B, T}), weight_kl = torch::zeros({B, T});
  for (int k = 0; k < K; ++k) {
    const torch::Tensor m = mask.narrow(0, int64_t(k) * G, G);
    const double count = std::max(1.0, m.sum().item<double>());
    // An unattacked scene's normal group carries both weights; it counts as normal.
    torch::Tensor& into = is_normal[k] ? weight_norm : weight_rob;
    into.narrow(0, int64_t(k) * G, G).copy_(m * (group_weight[k] / (S * count)));
    if (is_normal[k] && c.lambda_kl > 0.0) weight_kl.narrow(0, int64_t(k) * G, G).copy_(m * (c.lambda_kl / (S * count)));
  }

  st.advantage_seconds = phase.seconds();
  phase.restart();

  // Update: teacher-forced passes over pi_theta's rollouts, in chunks.
  const RolloutInputs feed(mine.batch, vocab_, planner_view(inputs_));
  int H = 0;
  const ModelInputs in = feed.record(mine.record, temporal_reach(planner_->options()), &H);
  const torch::Tensor token_t = torch::tensor(mine.ego_tokens).reshape({B, T});
  SamplingOptions full = ps;  // top-k shapes the sampling only (see GrpoTrainer)
  TokenDistribution dist = sampled_distribution(vocab_, full);
  dist.top_k = 0;
  const int chunk = c.update_batch;
  torch::Tensor ref_logp = torch::zeros({B, T});
  if (c.lambda_kl > 0.0 && c.retention) {  // the KL runs along the normal branch only
    torch::NoGradGuard no_grad;
    for (int first = 0; first < B; first += chunk) {
      const int n = std::min(chunk, B - first);
      ref_logp.narrow(0, first, n).copy_(ego_token_log_probs(reference_->forward(in.narrow_batch(first, n)), H,
                                                             token_t.narrow(0, first, n), dist, ego_type));
    }
  }
  planner_->train();
  torch::Tensor old_logp = torch::zeros({B, T});
  for (int epoch = 0; epoch < c.epochs; ++epoch) {
    clear_gradients(*optimizer_);
    double loss_sum = 0.0, rob_sum = 0.0, norm_sum = 0.0, kl_sum = 0.0, clipped = 0.0;
    for (int first = 0; first < B; first += chunk) {
      const int n = std::min(chunk, B - first);
      const torch::Tensor logp =
          ego_token_log_probs(planner_->forward(in.narrow_batch(first, n)), H, token_t.narrow(0, first, n), dist, ego_type);
      if (epoch == 0) old_logp.narrow(0, first, n).copy_(logp.detach());
      const torch::Tensor old = old_logp.narrow(0, first, n), adv = advantage.narrow(0, first, n);
      const SurrogateResult rob = weighted_clipped_surrogate(logp, old, adv, weight_rob.narrow(0, first, n), c.clip);
      const SurrogateResult norm = weighted_clipped_surrogate(logp, old, adv, weight_norm.narrow(0, first, n), c.clip);
      const torch::Tensor kl = (kl_estimate(logp, ref_logp.narrow(0, first, n)) * weight_kl.narrow(0, first, n)).sum();
      const torch::Tensor loss = rob.loss + norm.loss + kl;
      if (!std::isfinite(loss.item<double>()))
        throw NonFiniteStep("stage B update: the loss is not finite (robust " + std::to_string(rob.loss.item<double>()) +
                                 ", normal " + std::to_string(norm.loss.item<double>()) + ", kl " +
                                 std::to_string(kl.item<double>()) + "); the parameters were left as they were");
      loss.backward();
      loss_sum += loss.item<double>();
      rob_sum += rob.loss.item<double>();
      norm_sum += norm.loss.item<double>();
      kl_sum += kl.item<double>();
      clipped += (((logp.detach() - old).exp() - 1.0).abs() > c.clip).to(torch::kFloat).mul(mask.narrow(0, first, n)).sum().item<double>();
    }
    st.grad_norm = torch::nn::utils::clip_grad_norm_(planner_->parameters(), c.clip_norm);
    if (!std::isfinite(st.grad_norm))
      throw NonFiniteStep("stage B update: the gradient is not finite; the parameters were left as they were");
    optimizer_->step();
    st.loss = loss_sum;
    st.robust_loss = rob_sum;
    st.normal_loss = norm_sum;
    st.kl = c.lambda_kl > 0.0 ? kl_sum / c.lambda_kl : 0.0;
    st.clip_fraction = clipped / std::max(1.0, mask.sum().item<double>());
  }
  planner_->eval();
  st.update_seconds = phase.seconds();
  phase.restart();

  // Dual ascent on the branch-mixed violation rates of this iteration's
  // rollouts; under kappa_mode reference the thresholds are pi_ref's own
  // rates on the same branches plus kappa.
  auto branch_mixed_violation = [&](const GroupRollouts& r) {
    const int n = r.samples;
    torch::Tensor violation = torch::zeros({K, kNumSafetyCosts});
    for (int k = 0; k < K; ++k)
      for (int g = 0; g < n; ++g) {
        const int b = k * n + g;
        for (int m = 0; m < kNumSafetyCosts; ++m) {
          float peak = 0.f;
          for (int t = 0; t < T; ++t) peak = std::max(peak, r.terms.at(r.terms.cost[m], b, t));
          violation[k][m] += peak / n;
        }
      }
    torch::Tensor v1 = torch::zeros({S, kNumSafetyCosts}), v2 = torch::zeros({S, kNumSafetyCosts});
    for (int s = 0; s < S; ++s) {
      const int k1 = top1_of[s] >= 0 ? top1_of[s] : normal_of[s];
      v1[s] = violation[k1];
      v2[s] = pair_of[s] >= 0 ? violation[pair_of[s]] : violation[k1];
    }
    return mixed_violation(v1, v2, torch::tensor(pf)).mean(0);
  };
  const torch::Tensor mean_violation = branch_mixed_violation(mine);
  torch::Tensor kappa = torch::tensor(std::vector<float>(c.kappa.begin(), c.kappa.end()));
  if (c.kappa_mode == "reference") {
    const torch::Tensor reference_violation = branch_mixed_violation(ref);
    for (int m = 0; m < kNumSafetyCosts; ++m) st.reference_violation.push_back(reference_violation[m].item<double>());
    kappa = (reference_violation + kappa).clamp_max(1.0);
  }
  st.dual_objective = dual_objective(c.alpha_r, duals_->zeta(), mean_violation, kappa).item<double>();
  if (c.duals) duals_->ascend(mean_violation, kappa, c.dual_lr);
  const torch::Tensor lambda = duals_->multipliers();
  for (int64_t i = 0; i < lambda.numel(); ++i) st.multipliers.push_back(lambda[i].item<double>());
  for (int m = 0; m < kNumSafetyCosts; ++m) st.violation.push_back(mean_violation[m].item<double>());
  st.dual_seconds = phase.seconds();

  // Figures.
  int normals = 0, top1s = 0;
  for (int s = 0; s < S; ++s) {
    if (normal_of[s] >= 0) {
      st.j_normal += mine.mean_utility(normal_of[s]);
      st.margin += margin[s];
      st.margin_active += margin_w[s].item<double>() > 0.0;
      st.penalty += penalty[s].item<double>();
      ++normals;
    }
    if (attack[s].primary >= 0) {
      st.j_top1 += mine.mean_utility(top1_of[s]);
      st.regret_top1 += d1[s];
      ++top1s;
    }
    if (pair_of[s] >= 0) {
      st.j_pair += mine.mean_utility(pair_of[s]);
      st.regret_pair += d2[s];
      st.w_pair += w[s][1].item<double>();
    }
  }
  for (double* v : {&st.j_normal, &st.margin, &st.margin_active, &st.penalty})
    *v /= std::max(1, normals);
  for (double* v : {&st.j_top1, &st.regret_top1}) *v /= std::max(1, top1s);
  for (double* v : {&st.j_pair, &st.regret_pair, &st.w_pair}) *v /= std::max(1, st.paired);
  st.seconds = watch.seconds();
  return st;
}

StageBValidation robust_validation(TokenModel planner, TokenModel awm, CoalitionSearch& search,
                                   const TokenVocabulary& vocab, const StageBConfig& config,
                                   const InputOptions& inputs, const std::vector<const Scene*>& scenes, uint64_t seed) {
  StageBValidation out;
  out.scenes = static_cast<int>(scenes.size());
  if (scenes.empty()) return out;
  const AwmActors actors{awm, planner, vocab, awm_actor_config(config, config.val_samples), inputs, &search};
  const StageAValidation v = actors.evaluate(scenes, seed, config.coalition.selector == "learned", 8);
  out.u_normal = v.u_normal;
  out.u_adversarial = v.u_adversarial;
  out.collision_adversarial = v.collision_adversarial;
  out.tail_cvar = v.tail_cvar;
  return out;
}

}  // namespace awm
