// Stage B: the regret-aware constrained robust planner (paper Sec. 3.3,
// App. B.3, Algorithm 1 Stage B; DESIGN.md 4.7). The planner pi_theta starts
// from, and is anchored to, the GRPO reference pi_ref and is fine-tuned
// against the frozen AWM of Stage A on three branches per scene (normal,
// top-1, pair):
//  - robust loss: GRPO surrogates of the top-1 and pair branches weighted by
//    the closed-form CVaR_tau weights of the two-point regret distribution
//    {(Delta_top1, 1 - p_s), (Delta_pair, p_s)}, Delta = J(pi_ref) - J(pi_theta);
//  - nominal retention on the normal branch: lambda_pg l_norm + lambda_kl
//    KL(pi_theta || pi_ref) + lambda_margin [-eps_norm - m]_+^2;
//  - softmax safety duals over the utility's channels, raised by gradient
//    ascent between planner updates.
// No torch in this header.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "awm/coalition_options.h"
#include "rollout/utility.h"
#include "scenario/scene.h"
#include "train/validation_options.h"

namespace awm {

class RunDirectory;
struct ModelConfig;
struct StageAConfig;
struct TokenVocabulary;

struct StageBConfig {
  std::string planner;      ///< the GRPO reference: start and frozen anchor (empty: the experiment's grpo/best.pt)
  std::string awm;          ///< the Stage A bundle (empty: the experiment's stage-a/awm.pt)
  std::string world_model;  ///< pi_pred inside the closed-loop validation's plans (empty: the experiment's world/checkpoint.pt)
  int iterations = 40;
  int scenes_per_iteration = 4;
  int group_size = 4;              ///< G samples of pi_theta per branch
  std::string reference_sampling = "sampled";  ///< sampled (like pi_theta, common random numbers) | greedy
  int reference_samples = 2;       ///< sampled pi_ref rollouts per branch (<= group_size), paired with pi_theta's first samples
  int horizon_tokens = 16;
  double temperature = 1.0;        ///< pi_theta's sampling (and its log-probs in the loss)
  int top_k = 50;
  double attacker_temperature = 1.0;  ///< the AWM's attackers sample; the background is greedy
  int attacker_top_k = 5;
  std::string objective = "regret_cvar";  ///< regret_cvar | expected_regret | adversarial_utility
  double tau = 0.25;               ///< CVaR tail level
  double robust_weight = 1.0;      ///< weight of L_rob (regret-CVaR weight)
  bool retention = true;           ///< the normal branch and its retention terms
  double lambda_pg = 1.0;
  double lambda_kl = 0.1;
  double lambda_margin = 10.0;     ///< progress-retention weight
  double eps_norm = 0.02;          ///< tolerated drop of the normal J (per-step utility, in [-1, 1])
  bool duals = true;
  double dual_lr = 1.0;
  double alpha_r = 0.0;            ///< fixed progress logit
  std::vector<double> kappa = {0.05, 0.05, 0.2, 0.05, 0.2, 0.5};  ///< admissible violation rates per safety channel
  std::string kappa_mode = "fixed";  ///< fixed: kappa are the rates; reference: pi_ref's rates on the same branches + kappa
  std::string paradigm = "decoupled";  ///< decoupled | planner_only | alternating | warmup_alternating
  int alternating_warmup = 10;     ///< warmup_alternating: iterations with AWM updates, then the AWM is fixed
  int epochs = 2;
  double clip = 0.2;
  std::string advantage = "constant";  ///< constant: / advantage_scale; group_std: / the group's std
  double advantage_scale = 0.1;
  double lr = 1e-4;
  double weight_decay = 1e-4;
  std::string lr_schedule = "cosine";
  double warmup_fraction = 0.125;
  double min_lr_ratio = 0.0;
  double clip_norm = 1.0;
  int update_batch = 24;           ///< rollouts per teacher-forced pass, gradients accumulated
  int val_every = 20;
  int val_scenes = 28;             ///< val14 scenes of the closed-loop (NR and R) and robust validation
  int val_samples = 2;             ///< rollouts per branch of the robust validation
  int checkpoint_every = 10;
  int threads = 0;
  uint64_t seed = 1;
  CoalitionOptions coalition;      ///< the frozen AWM's search (admission: the training-time pair threshold)
  UtilityConfig utility;           ///< U (Sec. 2.2): its weights over their sum start the duals; the validation's utility

  StageBConfig() { coalition.admission = 0.45; }

  template <class V>
  void visit(V& v) {
    v("planner", planner, "the GRPO reference planner: Stage B's start and frozen anchor pi_ref (empty: the experiment's grpo/best.pt)");
    v("awm", awm, "the frozen AWM, an awm stage-a bundle (empty: the experiment's stage-a/awm.pt)");
    v("world_model", world_model, "pi_pred inside the closed-loop validation's plans (empty: the experiment's world/checkpoint.pt)");
    v("iterations", iterations, "Stage B iterations (coalitions, branch rollouts, regret-CVaR, update, dual step)");
    v("scenes_per_iteration", scenes_per_iteration, "training scenes per iteration");
    v("group_size", group_size, "G: samples of the planner per branch (the GRPO group)");
    v.choice("reference_sampling", reference_sampling, {"sampled", "greedy"},
             "pi_ref's rollouts: sampled like pi_theta with the same random numbers (regret and margin are paired differences, "
             "0 at pi_theta = pi_ref), or greedy (one rollout; sampling alone then shows as regret)");
    v("reference_samples", reference_samples, "sampled pi_ref rollouts per branch, paired with pi_theta's first samples (<= group_size)");
    v("horizon_tokens", horizon_tokens, "tokens per rollout (16 = 8 s)");
    v("temperature", temperature, "planner sampling temperature");
    v("top_k", top_k, "planner sampling: the k most likely tokens (<= 0: all)");
    v("attacker_temperature", attacker_temperature, "the AWM attackers' sampling temperature (bg agents are greedy)");
    v("attacker_top_k", attacker_top_k, "the AWM attackers sample from their k most likely tokens");
    v.choice("objective", objective, {"regret_cvar", "expected_regret", "adversarial_utility"},
             "robust objective: regret_cvar = CVaR_tau weights on per-branch surrogates; expected_regret = weights (1 - p_s, p_s); "
             "adversarial_utility = top-1 and pair rollouts pooled into one group per scene, weights (1 - p_s, p_s) (w/o CVaR)");
    v("tau", tau, "CVaR tail level in (0, 1]; 1 = the expected regret");
    v("robust_weight", robust_weight, "weight of the robust loss L_rob");
    v("retention", retention, "false: no normal branch, no nominal retention (w/o normal retention)");
    v("lambda_pg", lambda_pg, "weight of the normal branch's GRPO surrogate");
    v("lambda_kl", lambda_kl, "weight of KL(pi_theta || pi_ref) along the normal branch");
    v("lambda_margin", lambda_margin, "weight of the margin penalty [-eps_norm - m]_+^2 (progress retention)");
    v("eps_norm", eps_norm, "drop of the normal J(pi_theta) - J(pi_ref) (per-step utility in [-1, 1]) tolerated before the margin penalty acts");
    v("duals", duals, "softmax safety duals: the utility's multipliers follow gradient ascent on L_dual (false: fixed weights)");
    v("dual_lr", dual_lr, "step size of the dual ascent");
    v("alpha_r", alpha_r, "fixed logit of the progress multiplier lambda_R");
    v("kappa", kappa, "admissible violation rates of the safety channels: collision, off-road, ttc, direction, speed, comfort "
      "(kappa_mode reference: the excess over the reference's rates tolerated)");
    v.choice("kappa_mode", kappa_mode, {"fixed", "reference"},
             "fixed: kappa are the thresholds (the paper's); reference: each iteration's thresholds are pi_ref's own violation "
             "rates on the same branches plus kappa, a constraint pi_ref meets by construction");
    v.choice("paradigm", paradigm, {"decoupled", "planner_only", "alternating", "warmup_alternating"},
             "decoupled: the frozen AWM (ours); planner_only: normal branch only; alternating: a Stage A update before "
             "each planner update; warmup_alternating: alternating for alternating_warmup iterations, then the AWM fixed");
    v("alternating_warmup", alternating_warmup, "warmup_alternating: iterations with AWM updates");
    v("epochs", epochs, "optimiser steps over the same rollouts");
    v("clip", clip, "PPO ratio clip epsilon");
    v.choice("advantage", advantage, {"constant", "group_std"}, "scale of the centred utilities: advantage_scale or the group's std");
    v("advantage_scale", advantage_scale, "constant scale: centred step utilities are divided by it");
    v("lr", lr, "peak learning rate (AdamW)");
    v("weight_decay", weight_decay, "AdamW weight decay on the linear layers' weights");
    v.choice("lr_schedule", lr_schedule, {"cosine", "constant"}, "cosine: linear warm-up then cosine decay; constant: lr throughout");
    v("warmup_fraction", warmup_fraction, "share of the iterations spent warming up (cosine schedule)");
    v("min_lr_ratio", min_lr_ratio, "final learning rate / peak (cosine schedule)");
    v("clip_norm", clip_norm, "gradient norm clip");
    v("update_batch", update_batch, "rollouts per teacher-forced pass of the update, gradients accumulated (bounds its memory)");
    v("val_every", val_every, "iterations between validations (also before the first and at the end)");
    v("val_scenes", val_scenes, "val14 scenes of the closed-loop NR and R validation and of the robust figures");
    v("val_samples", val_samples, "rollouts per branch of the robust validation (the AWM against the planner)");
    v("checkpoint_every", checkpoint_every, "iterations between checkpoints (and at the end)");
    v("threads", threads, "torch threads; 0 = one per core");
    v("seed", seed, "seed of the scene order and of the sampling");
    v("coalition", coalition, "the frozen AWM's coalition search (admission = the training-time pair threshold)");
    v("utility", utility, "the scene utility U (Sec. 2.2): its weights over their sum start the safety duals; the robust validation reports U itself");
  }
};

/// Throws std::invalid_argument naming the first key with a value out of range.
void validate(const StageBConfig& config);

/// One Stage B iteration's figures.
struct StageBStats {
  int scenes = 0, attacked = 0, paired = 0, rollouts = 0;
  double j_normal = 0.0, j_top1 = 0.0, j_pair = 0.0;        ///< pi_theta's mean J per branch (per-step utility under the multipliers)
  double regret_top1 = 0.0, regret_pair = 0.0;              ///< mean Delta over attacked / paired scenes
  double margin = 0.0, margin_active = 0.0;                 ///< mean m over scenes; share with the penalty on
  double w_pair = 0.0;                                      ///< mean CVaR weight of the pair branch over paired scenes
  double loss = 0.0, robust_loss = 0.0, normal_loss = 0.0, kl = 0.0, penalty = 0.0;
  double grad_norm = 0.0, clip_fraction = 0.0;
  double dual_objective = 0.0;
  std::vector<double> multipliers;  ///< [lambda_R, lambda_1..M] after the dual step
  std::vector<double> violation;    ///< E_s vbar_m
  std::vector<double> reference_violation;  ///< pi_ref's E_s vbar_m (kappa_mode reference)
  double awm_seconds = 0.0;         ///< alternating paradigms: the Stage A update
  /// The iteration's wall time by phase: the coalitions of the frozen AWM
  /// (0 when cached), the rollouts of pi_theta and pi_ref, their utilities
  /// (reward), regrets / CVaR weights / advantages, the teacher-forced
  /// update and the dual step; `seconds` is their sum and the rest.
  double coalition_seconds = 0.0, rollout_seconds = 0.0, reward_seconds = 0.0, advantage_seconds = 0.0,
         update_seconds = 0.0, dual_seconds = 0.0;
  double seconds = 0.0;
};

/// Validation of a planner: closed loop on val14 (NR, R) and the robust
/// figures under the AWM (coalitions found against that planner).
struct StageBValidation {
  int scenes = 0;
  double score_nr = -1.0, score_r = -1.0;
  double selection = -1.0;            ///< (NR + R) / 2, the selection score
  double progress_nr = 0.0;
  double u_normal = 0.0, u_adversarial = 0.0;
  double tail_cvar = 0.0;             ///< mean U_adversarial of the worst 20 % of scenes
  double collision_adversarial = 0.0;
};

struct StageBResult {
  int iterations_done = 0;
  StageBValidation reference, best, final;  ///< reference = pi_ref (iteration 0)
  int best_iteration = -1;
  StageBStats last;
  double seconds = 0.0;
  std::string checkpoint, best_checkpoint;
};

/// Runs Stage B on `train`, validating on `val`. Writes <run>/checkpoint.pt
/// (planner, optimiser, duals; resumable exactly), <run>/best.pt (the
/// largest selection score (NR + R) / 2 on val14, the reference's own
/// included, so best.pt never scores below the start) and
/// <run>/validation.csv. `awm_training` configures the AWM updates of the
/// alternating paradigms.
StageBResult run_stage_b(const StageBConfig& config, const StageAConfig& awm_training, const ModelConfig& model,
                         const TokenVocabulary& vocab, const std::vector<Scene>& train, const std::vector<Scene>& val,
                         const ValidationOptions& val_options, const RunDirectory& run, bool resume);

}  // namespace awm
