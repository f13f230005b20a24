// GRPO fine-tuning of the planner against the frozen benign world model
// (the Plan-R1-style nominal reference pi_plan^nom of paper Sec. 2-3,
// Table 1; DESIGN.md 4.7): per scene a group of G planner rollouts in the
// model's own token world (other agents from pi_pred), Plan-R1's per-step
// reward, group-relative advantages as reward-to-go, the clipped surrogate
// and a KL penalty to the frozen pretrained planner. Validation in closed
// loop on val14 keeps the best checkpoint. No torch in this header.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rollout/utility.h"
#include "scenario/scene.h"
#include "train/validation_options.h"

namespace awm {

class RunDirectory;
struct ModelConfig;
struct TokenVocabulary;

struct FinetuneConfig {
  std::string planner;      ///< pretrained planner checkpoint: the start and the frozen KL reference
  std::string world_model;  ///< pi_pred checkpoint driving the other agents (frozen)
  int iterations = 200;
  int scenes_per_iteration = 8;
  int group_size = 4;        ///< G rollouts of the planner per scene
  int horizon_tokens = 16;   ///< 8 s
  double temperature = 1.0;  ///< planner sampling temperature (also of the log-probs in the loss)
  int top_k = 50;
  int greedy_samples = 0;    ///< of each group's G rollouts, this many take the planner's argmax
  bool world_greedy = true;  ///< pi_pred greedy (else sampled at temperature 1)
  std::string collision = "any";  ///< contacts that zero the reward: "any" or "at_fault"
  Planr1RewardOptions reward;     ///< the reward's weights, progress form and making-progress multiplier
  int epochs = 2;            ///< updates over the same rollouts
  double clip = 0.2;         ///< PPO ratio clip epsilon
  double kl_beta = 0.1;
  std::string advantage_centre = "scene";  ///< "scene": Plan-R1's one mean per scene; "step": per (scene, step)
  std::string advantage = "constant";  ///< "constant": divide by advantage_scale; "group_std": by the group std
  double advantage_scale = 0.1;
  double lr = 4e-6;
  double weight_decay = 1e-4;     ///< Plan-R1's, on linear weights only (train/optimizer.h)
  std::string lr_schedule = "cosine";
  double warmup_fraction = 0.125;  ///< Plan-R1: 4 warm-up epochs of 32
  double min_lr_ratio = 0.0;
  double clip_norm = 1.0;
  int val_every = 50;
  int val_scenes = 28;       ///< val14 scenes of the closed-loop validation, spread over the split
  std::string val_mode = "nr";
  int checkpoint_every = 25;
  int threads = 0;
  uint64_t seed = 1;
  std::string nonfinite = "stop";  ///< an update with a non-finite loss or gradient: "stop" or "skip"
  std::vector<std::string> focus_types;  ///< scenario types oversampled in the rollouts (empty: none)
  double focus_share = 0.5;              ///< share of each iteration's scenes drawn from focus_types
  bool keep_validated = false;           ///< also keep every validated snapshot as <run>/iteration_NNNN.pt
  /// Where the rollouts happen: "token" (the token world of pi_pred,
  /// Plan-R1's) or "closed_loop" (awm eval's simulator: its agents, tracker,
  /// stopping check and metrics; the reward is each run's nuPlan score).
  std::string rollouts = "token";
  int decisions = 4;  ///< closed_loop: replannings per run whose plans enter the update (drawn per iteration)

  template <class V>
  void visit(V& v) {
    v("planner", planner,
      "pretrained planner checkpoint, start and KL reference (empty: the experiment's planner/checkpoint.pt)");
    v("world_model", world_model,
      "world-model checkpoint (pi_pred) driving the other agents in the rollouts (empty: the experiment's world/checkpoint.pt)");
    v("iterations", iterations, "GRPO iterations (rollout, advantages, update)");
    v("scenes_per_iteration", scenes_per_iteration, "training scenes rolled out per iteration");
    v("group_size", group_size, "G: planner samples per scene (the group of the advantages)");
    v("horizon_tokens", horizon_tokens, "tokens per rollout (16 = 8 s)");
    v("temperature", temperature, "planner sampling temperature");
    v("top_k", top_k, "planner sampling: the k most likely tokens (<= 0: all)");
    v("greedy_samples", greedy_samples,
      "of each scene's group_size rollouts, this many decode the planner greedily (the argmax the closed loop "
      "drives by) and the rest sample; 0: all sample (Plan-R1)");
    v("world_greedy", world_greedy, "the world model picks its most likely token (else samples)");
    v.choice("collision", collision, {"any", "at_fault"},
             "contacts that zero Plan-R1's reward: any, or at-fault ones only (nuPlan's classification); both end the rollout");
    v("reward", reward, "Plan-R1's reward: term weights, the progress term's form, nuPlan's making-progress multiplier");
    v("epochs", epochs, "optimiser steps over the same rollouts");
    v("clip", clip, "PPO ratio clip epsilon");
    v("kl_beta", kl_beta, "weight of the KL to the frozen reference planner");
    v.choice("advantage_centre", advantage_centre, {"scene", "step"},
             "mean the rewards are centred on: scene = Plan-R1's, over all samples and counted steps of the scene; step = per step over the rollouts still counted");
    v.choice("advantage", advantage, {"constant", "group_std"}, "scale of the centred rewards: advantage_scale or the group std");
    v("advantage_scale", advantage_scale, "constant scale: centred rewards are divided by it");
    v("lr", lr, "peak learning rate (AdamW); Plan-R1 uses 4e-6 at paper scale");
    v("weight_decay", weight_decay, "AdamW weight decay on the linear layers' weights (biases, norms and embeddings get none), Plan-R1's 1e-4");
    v.choice("lr_schedule", lr_schedule, {"cosine", "constant"}, "cosine: linear warm-up then cosine decay over the iterations (Plan-R1); constant: lr throughout");
    v("warmup_fraction", warmup_fraction, "share of the iterations spent warming up (cosine schedule)");
    v("min_lr_ratio", min_lr_ratio, "final learning rate / peak (cosine schedule)");
    v("clip_norm", clip_norm, "gradient norm clip");
    v("val_every", val_every, "iterations between closed-loop validations on val14 (also before the first and at the end)");
    v("val_scenes", val_scenes, "val14 scenes of the validation, spread evenly over the split");
    v.choice("val_mode", val_mode, {"nr", "r"}, "validation mode: non-reactive or reactive agents");
    v("checkpoint_every", checkpoint_every, "iterations between checkpoints (and at the end)");
    v("threads", threads, "torch threads; 0 = one per core");
    v("seed", seed, "seed of the scene order and of the sampling");
    v.choice("nonfinite", nonfinite, {"stop", "skip"},
             "an update whose loss or gradient is not finite: stop = end the run with an error naming the iteration "
             "(the last checkpoint stays the last good one), skip = drop that iteration's update and count it");
    v("focus_types", focus_types,
      "scenario types oversampled in the rollouts, e.g. [starting_straight_traffic_light_intersection_traversal] "
      "(empty: every scene equally likely)");
    v("focus_share", focus_share,
      "with focus_types: share of each iteration's scenes drawn from those types (rounded; the rest from the whole split)");
    v.choice("rollouts", rollouts, {"token", "closed_loop"},
             "where the G rollouts of a scene happen: token = the token world, pi_pred driving the other agents "
             "(Plan-R1); closed_loop = awm eval's simulator in val_mode (logged or reactive agents, the tracker, "
             "the eval section's planning), the planner's plans sampled and each run's nuPlan score its reward");
    v("decisions", decisions,
      "closed_loop: replannings per run (the same ones for every run of an iteration, drawn per iteration) whose "
      "sampled plans enter the update");
    v("keep_validated", keep_validated,
      "also keep every validated snapshot as <run>/iteration_NNNN.pt (to select best.pt again on a larger validation, "
      "e.g. with scripts/eval_checkpoints.py)");
  }
};

/// Throws std::invalid_argument naming the first key with a value out of range.
void validate(const FinetuneConfig& config);

/// The training scenes of iteration `it`: `count` scenes drawn from `train`
/// by a generator seeded from (seed, it), each cut to its `max_agents`
/// agents nearest the ego (a resumed run draws what an uninterrupted one did).
/// With `focus` (indices into `train`) non-empty, the first
/// round(focus_share * count) of them are drawn from `focus` instead.
std::vector<Scene> iteration_scenes(const std::vector<Scene>& train, uint64_t seed, int it, int count, int max_agents,
                                    const std::vector<int>& focus = {}, double focus_share = 0.0);

/// <run>/iteration_NNNN.pt: the snapshot validated at `iteration` (finetune.keep_validated).
std::string validated_checkpoint(const RunDirectory& run, int iteration);

/// Indices of the `train` scenes whose scenario type is one of `types`
/// (scenario_type_name spelling). Throws std::invalid_argument naming `key`
/// and the type when a name is unknown or no scene of `train` has it.
std::vector<int> scenes_of_types(const std::vector<Scene>& train, const std::vector<std::string>& types,
                                 const std::string& key);

/// Per-iteration figures of a GRPO run (means over the iteration's rollouts).
struct GrpoStats {
  double reward = 0.0;            ///< Plan-R1 reward per counted step
  double comfort = 0.0, ttc = 0.0, speed_limit = 0.0, progress = 0.0;  ///< its terms, per counted step
  double collision_rate = 0.0;    ///< rollouts whose ego collides
  double offroad_rate = 0.0;      ///< rollouts whose ego leaves the drivable area
  double no_progress_rate = 0.0;  ///< rollouts under nuPlan's making-progress threshold (whole-horizon ratio < 0.2)
  double counted_steps = 0.0;     ///< share of steps before the first collision / off-road
  double loss = 0.0, surrogate = 0.0, kl = 0.0, clip_fraction = 0.0, entropy = 0.0, grad_norm = 0.0;  ///< last epoch
  double rollout_s = 0.0, reward_s = 0.0, update_s = 0.0;  ///< where the time went
  int rollouts = 0;
  int skipped_updates = 0;  ///< epochs dropped under finetune.nonfinite = skip

  /// Adds `other`'s timings and rollouts (the other fields are per iteration).
  void add_work(const GrpoStats& other) {
    rollout_s += other.rollout_s;
    reward_s += other.reward_s;
    update_s += other.update_s;
    rollouts += other.rollouts;
    skipped_updates += other.skipped_updates;
  }
  double seconds() const { return rollout_s + reward_s + update_s; }
};

struct FinetuneResult {
  int iterations_done = 0;
  double initial_score = -1.0;  ///< validation score of the starting planner (-1: not measured)
  double best_score = -1.0;
  int best_iteration = -1;
  double final_score = -1.0;
  double seconds = 0.0;
  GrpoStats totals;  ///< the last iteration, with timings and rollouts summed over the run (add_work)
  std::string checkpoint, best_checkpoint;
};

/// Fine-tunes `config.planner` on `train`, validating on `val` in closed
/// loop with `val_options` (its mode set from config.val_mode). Checkpoints
/// go to <run>/checkpoint.pt (latest, with the optimiser state) and
/// <run>/best.pt (best validation score); with `resume` the run continues
/// from checkpoint.pt and reaches the parameters of an uninterrupted run.
FinetuneResult run_finetuning(const FinetuneConfig& config, const ModelConfig& model, const TokenVocabulary& vocab,
                              const std::vector<Scene>& train, const std::vector<Scene>& val,
                              const ValidationOptions& val_options, const RunDirectory& run, bool resume);

}  // namespace awm
