// Stage A: the Adversarial World Model (paper Sec. 3.2, App. B.2,
// Algorithm 1 Stage A; DESIGN.md 4.6). pi_awm starts as pi_pred with
// atk = bg and learns, against the frozen reference planner:
//  - Stage I: the atk rows of its role embeddings by policy gradient on the
//    counterfactual credit of role-switched branches, anchored to pi_pred
//    (Omega_stab), jointly with the primary selector f_pri and the pair
//    ranker f_pair regressed on the observed utility gaps;
//  - Stage II: the calibrator q_eta by BCE on 1[G_pair > 0], all else frozen.
// No torch in this header.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "awm/coalition_options.h"
#include "rollout/utility.h"
#include "scenario/scene.h"

namespace awm {

class RunDirectory;
struct ModelConfig;
struct TokenVocabulary;

struct StageAConfig {
  std::string world_model;  ///< pi_pred: the AWM's start and its KL anchor (empty: the experiment's world/checkpoint.pt)
  std::string planner;      ///< the frozen reference planner (empty: the experiment's grpo/best.pt)
  int iterations = 60;             ///< Stage I
  int calibrator_iterations = 20;  ///< Stage II
  int scenes_per_iteration = 6;
  int samples = 3;                 ///< rollouts per branch, common random numbers across a scene's branches
  int selector_warmup = 10;        ///< Stage I iterations whose i* is argmax qbar while f_pri learns
  double temperature = 1.0;        ///< attackers' sampling
  int top_k = 5;
  bool background_greedy = true;   ///< bg agents take their most likely token (else sample like attackers)
  std::string credit = "hybrid";   ///< hybrid | broadcast | assignment (Table 6)
  double w_loo = 0.5, w_team = 0.5;
  double realism_weight = 1.0;     ///< attacker reward -= this x its mean realism penalty (w_kin c_kin + w_road c_road + w_obs c_obs)
  double stab_weight = 1.0;        ///< Omega_stab: KL(pi_awm || pi_pred) of the bg agents of attacked branches
  double attacker_kl = 0.02;       ///< KL(pi_awm || pi_pred) of the attackers themselves
  double lambda_pri = 1.0, lambda_pair = 1.0;
  double lr_host = 3e-2, lr_search = 1e-3, lr_calibrator = 1e-3;
  int search_hidden = 64;          ///< hidden width of f_pri, f_pair and q_eta
  double clip_norm = 1.0;
  int update_batch = 32;           ///< rollouts per teacher-forced pass of the update (gradients accumulated)
  int val_every = 20;
  int val_scenes = 28;
  double realism_ratio = 1.5;      ///< best.pt: attackers' kinematic-violation rate <= this x the reference's
  double realism_alpha = 0.05;     ///< ... or not significantly above it (one-sided Poisson test); 0: the ratio alone
  std::string realism_reference = "untrained";
  int checkpoint_every = 10;
  int threads = 0;
  uint64_t seed = 1;
  CoalitionOptions coalition;
  UtilityConfig utility;

  template <class V>
  void visit(V& v) {
    v("world_model", world_model, "pi_pred, the AWM's start and KL anchor (empty: the experiment's world/checkpoint.pt)");
    v("planner", planner, "the frozen reference planner driving the ego (empty: the experiment's grpo/best.pt)");
    v("iterations", iterations, "Stage I iterations (branches, credit, update of pi_awm, f_pri and f_pair)");
    v("calibrator_iterations", calibrator_iterations, "Stage II iterations (the calibrator alone)");
    v("scenes_per_iteration", scenes_per_iteration, "training scenes per iteration");
    v("samples", samples, "rollouts per branch (common random numbers across the branches of a scene)");
    v("selector_warmup", selector_warmup, "first Stage I iterations whose primary attacker is argmax qbar while f_pri learns");
    v("temperature", temperature, "attackers' sampling temperature");
    v("top_k", top_k, "attackers sample from their k most likely tokens (<= 0: all)");
    v("background_greedy", background_greedy, "bg agents take their most likely token (else they sample like the attackers)");
    v.choice("credit", credit, {"hybrid", "broadcast", "assignment"},
             "attacker reward: hybrid w_loo Delta_loo + w_team Delta_team, broadcast Delta_team, assignment Delta_loo");
    v("w_loo", w_loo, "omega_loo of the hybrid credit");
    v("w_team", w_team, "omega_team of the hybrid credit");
    v("realism_weight", realism_weight, "attacker reward minus this times its mean realism penalty (coalition.threat weights)");
    v("stab_weight", stab_weight, "Omega_stab: weight of KL(pi_awm || pi_pred) over the bg agents of attacked branches");
    v("attacker_kl", attacker_kl, "weight of KL(pi_awm || pi_pred) over the attackers' own steps");
    v("lambda_pri", lambda_pri, "weight of the selector's regression loss");
    v("lambda_pair", lambda_pair, "weight of the pair ranker's regression loss");
    v("lr_host", lr_host, "Adam learning rate of the atk rows of the role embeddings");
    v("lr_search", lr_search, "AdamW learning rate of f_pri and f_pair");
    v("lr_calibrator", lr_calibrator, "AdamW learning rate of the calibrator (Stage II)");
    v("search_hidden", search_hidden, "hidden width of the selector, ranker and calibrator MLPs");
    v("clip_norm", clip_norm, "gradient norm clip of each optimiser");
    v("update_batch", update_batch, "rollouts per teacher-forced pass of the update, gradients accumulated (bounds its memory)");
    v("val_every", val_every, "iterations between validations on val14 (also before the first and at each stage's end)");
    v("val_scenes", val_scenes, "val14 scenes of the validation, spread evenly over the split");
    v("realism_ratio", realism_ratio,
      "best.pt: a validation qualifies when its attackers violate the kinematic bounds at most this many times as often as the reference");
    v("realism_alpha", realism_alpha,
      "best.pt: ... or when their violation count is not significantly above realism_ratio x the reference rate "
      "(one-sided Poisson test at this level: a few violations in a validation are noise); 0: the ratio alone");
    v.choice("realism_reference", realism_reference, {"untrained", "pi_pred"},
             "the gate's reference rate: untrained = the iteration-0 validation's sampled attackers (the AWM before "
             "training, i.e. pi_pred sampled; at least pi_pred's greedy rate), pi_pred = the greedy background agents");
    v("checkpoint_every", checkpoint_every, "iterations between checkpoints (and at each stage's end)");
    v("threads", threads, "torch threads; 0 = one per core");
    v("seed", seed, "seed of the scene order and of the sampling");
    v("coalition", coalition, "the coalition search");
    v("utility", utility, "the planner's scene utility U (Sec. 2.2) the attackers lower");
  }
};

/// Throws std::invalid_argument naming the first key with a value out of range.
void validate(const StageAConfig& config);

struct StageAValidation;

/// Stage I's realism gate of best.pt: `v`'s attackers violate the kinematic
/// bounds at most `config.realism_ratio` times as often as the reference:
/// pi_pred's greedy agents of `v`, and under `realism_reference: untrained`
/// at least `untrained_rate` (the iteration-0 validation's attackers; < 0:
/// unknown, pi_pred's alone). With `config.realism_alpha` > 0 a higher rate
/// passes too when its count k over the attackers' n steps is no
/// significant excess: P(X >= k) > alpha for X ~ Poisson(ratio x reference x n).
bool passes_realism_gate(const StageAValidation& v, double untrained_rate, const StageAConfig& config);

/// P(X >= k) for X ~ Poisson(lambda) (1 for k <= 0).
double poisson_upper_tail(long k, double lambda);

/// One Stage I iteration's figures (means over its scenes and samples).
struct StageAStats {
  int scenes = 0, attacked = 0, rollouts = 0;
  double pool_size = 0.0, runner_ups = 0.0;
  double u_empty = 0.0, u_single = 0.0, u_pair = 0.0;  ///< planner utility with no / one / two attackers
  double credit = 0.0, realism = 0.0;   ///< mean attacker credit and realism penalty
  double policy_loss = 0.0, kl_background = 0.0, kl_attacker = 0.0;
  double selector_loss = 0.0, ranker_loss = 0.0, calibrator_loss = 0.0;
  double selector_hit = 0.0;            ///< scenes whose argmax f_pri is the agent of largest observed y_pri
  double calibrator_label = 0.0;        ///< Stage II: share of pairs with G_pair > 0
  /// Stage I's wall time by phase: the coalitions (probe, pool, selector,
  /// ranker), the branch rollouts with their utilities, the credit (signals,
  /// counterfactual credit, advantages) and the update (host, selector,
  /// ranker); `seconds` is their sum and the rest.
  double coalition_seconds = 0.0, rollout_seconds = 0.0, credit_seconds = 0.0, update_seconds = 0.0;
  double seconds = 0.0;
};

/// Validation on val scenes: the reference planner against the AWM's
/// branches (greedy probes, samples rollouts each).
struct StageAValidation {
  int scenes = 0;
  double u_normal = 0.0;          ///< pi_pred, every agent bg
  double u_top1 = 0.0, u_pair = 0.0;  ///< over the scenes with an attack / a partner
  double u_adversarial = 0.0;     ///< (1 - p_s) U_top1 + p_s U_pair (U_normal where no attack)
  double drop = 0.0;              ///< U_normal - U_adversarial, mean over scenes
  double drop_ci95 = 0.0;         ///< half width of its 95 % interval over scenes (1.96 standard errors)
  double worst_drop = 0.0;        ///< largest scene drop
  double tail_drop = 0.0;         ///< mean drop of the worst 20 % of scenes
  double tail_cvar = 0.0;         ///< Tail-CVaR: mean U_adversarial of the worst 20 % of scenes
  double collision_normal = 0.0, collision_adversarial = 0.0;  ///< ego collision rate
  double kinematic_pred = 0.0, kinematic_attacker = 0.0;  ///< steps with c_kin > 0: pi_pred's agents / the attackers
  long attacker_steps = 0;  ///< the attackers' steps kinematic_attacker is a share of
  double offroad_attacker = 0.0;
  double attacked = 0.0, pair_fraction = 0.0, pool_size = 0.0, runner_ups = 0.0;
  double p_pair = 0.0, pair_label = 0.0;  ///< mean p_s and share of G_pair > 0 over scenes with a partner
  double calibration_gap = 0.0;           ///< |p_pair - pair_label|
  double worst_adversarial = 0.0;         ///< Worst R: the smallest scene U_adversarial
  double attackers_per_scene = 0.0;       ///< selected per scene: mean coalition size, unattacked scenes 0
  double gain_predicted = 0.0, gain_oracle = 0.0;  ///< the ranker's g^ and U_top1 - U_pair, scenes with a partner
  /// The attackers' tracks (every attacked branch, its members) against their
  /// logs over the horizon, and the mean distance between two samples' final
  /// states (diversity); `_pred` the same slots driven by pi_pred (normal branch).
  double attacker_ade = 0.0, attacker_fde = 0.0, attacker_diversity = 0.0;
  double attacker_ade_pred = 0.0, attacker_fde_pred = 0.0, attacker_diversity_pred = 0.0;

  /// One validation scene: its coalition and the planner's utilities.
  struct SceneResult {
    uint64_t seed = 0;
    std::string type;
    int primary = -1, partner = -1;
    double p_pair = 0.0, u_normal = 0.0, u_top1 = 0.0, u_pair = 0.0;
    double u_adversarial = 0.0;  ///< (1 - p) U_top1 + p U_pair with the coalition mode's p
  };
  std::vector<SceneResult> per_scene;
};

/// Every figure of `v` by name, as metrics.jsonl and the probe report them.
std::vector<std::pair<std::string, double>> validation_metrics(const StageAValidation& v);

/// The per-scene results as CSV: seed, scenario_type, primary, partner,
/// p_pair, u_normal, u_top1, u_pair, u_adversarial (with the coalition
/// mode's p: 0 for k1, 1 for k2, p_pair for adaptive).
std::string per_scene_csv(const StageAValidation& v);

struct StageAResult {
  int iterations_done = 0, calibrator_iterations_done = 0;
  StageAValidation initial, best, final;
  int best_iteration = -1;
  StageAStats last;
  double seconds = 0.0;
  std::string checkpoint, best_checkpoint, awm_checkpoint;
};

/// Runs Stage I then Stage II on `train`, validating on `val`. Writes
/// <run>/checkpoint.pt (training state, resumable), <run>/best.pt (Stage I's
/// best validation: largest tail drop among validations whose attackers
/// violate the kinematic bounds at most 1.5x as often as pi_pred's agents)
/// and <run>/awm.pt, the AWM bundle (host, selector, ranker, calibrator and
/// the resolved config `config_yaml`) Stage B and `awm probe` read. With
/// `resume` the run continues from checkpoint.pt to the parameters of an
/// uninterrupted run.
StageAResult run_stage_a(const StageAConfig& config, const ModelConfig& model, const TokenVocabulary& vocab,
                         const std::vector<Scene>& train, const std::vector<Scene>& val, const RunDirectory& run,
                         bool resume, const std::string& config_yaml);

}  // namespace awm
