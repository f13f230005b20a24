// The resolved configuration of an `awm` job: one section per library.
#pragma once

#include <string>

#include "awm/coalition_options.h"
#include "train/dagger.h"
#include "train/finetune.h"
#include "train/stage_a.h"
#include "train/stage_b.h"
#include "train/pretrain.h"
#include "rollout/motion_tokens.h"
#include "rollout/token_feasibility.h"
#include "scenario/scenario_generator.h"

namespace awm {

struct RunConfig {
  std::string name = "quickstart";
  std::string root = "runs";

  template <class V>
  void visit(V& v) {
    v("name", name, "experiment name: each stage writes <root>/<name>/<stage>/ (world, planner, grpo, eval, ...)");
    v("root", root, "directory holding run directories");
  }
};

/// `awm eval`: closed-loop evaluation of a planner on one split.
struct EvalConfig {
  std::string planner = "pdm-closed";
  std::string world_model;
  std::string host_model;       ///< mode host: empty = IDM token policy, else a world-model checkpoint
  std::string split = "val14";
  std::string mode = "nr";
  std::string file;             ///< empty: <generate.output_dir>/<split>.h5
  int max_scenes = 0;           ///< 0: all
  int per_type = 0;             ///< 0: all
  int replan_interval = 1;
  bool perfect_tracking = false;
  double accel_time_constant = 0.2;
  int threads = 0;
  int batch_scenes = 8;
  int plan_tokens = 8;
  int candidates = 1;
  int candidate_top_k = 5;
  double candidate_temperature = 1.0;
  bool stopping_check = false;
  int departure_horizon = 0;
  bool braking_forecasts = false;
  bool planned_history = false;
  double plan_smoothing = 0.0;
  bool save_runs = false;
  bool score_final_state = false;
  bool comfort_lateral_accel = false;
  FeasibilityOptions host_filter;
  FeasibilityOptions plan_filter;
  FeasibilityOptions world_filter;

  template <class V>
  void visit(V& v) {
    v("planner", planner,
      "planner to evaluate: log-replay, idm, pdm-closed, ckpt:PATH (a pretrained token planner), ts:PATH (its TorchScript export), or tokens:idm / tokens:constant-velocity (a rule token policy through the learned planners' token rollouts and tracker)");
    v("world_model", world_model,
      "learned planners: world model that drives the other agents inside each plan, a checkpoint (or ts:PATH); empty: constant velocity");
    v("split", split, "split to evaluate (its file is <generate.output_dir>/<split>.h5 unless eval.file is set)");
    v.choice("mode", mode, {"nr", "r", "host"},
             "non-ego agents: nr = log replay, r = reactive IDM, host = a token policy (eval.host_model) on the motion tokens");
    v("host_model", host_model,
      "mode host: the policy driving the non-ego agents; empty = IDM token policy, else a world-model checkpoint (pi_pred, greedy; or ts:PATH)");
    v("host_filter", host_filter, "mode host with a world model: a realism filter on its greedy tokens (off by default)");
    v("file", file, "scene file to evaluate; empty: <generate.output_dir>/<split>.h5");
    v("max_scenes", max_scenes, "evaluate only the first N scenes; 0 = all");
    v("per_type", per_type, "evaluate only the first N scenes of each scenario type (of those max_scenes allows); 0 = all");
    v("replan_interval", replan_interval, "steps (0.1 s) between planner calls");
    v("perfect_tracking", perfect_tracking, "ego follows the plan exactly instead of a bicycle model + tracker");
    v("accel_time_constant", accel_time_constant,
      "seconds: the ego's applied acceleration follows the tracker's command through a first-order lag, as nuPlan's "
      "kinematic bicycle model (0.2); 0 = the command itself (the motion model of figures before 2026-12-21)");
    v("threads", threads, "worker threads over scenarios; 0 = one per core");
    v("batch_scenes", batch_scenes,
      "learned planners: scenes a worker runs in lock-step, their plans in one batched rollout (1: one scene at a time)");
    v("plan_tokens", plan_tokens,
      "learned planners: tokens each plan rolls out ahead (8 = 4 s, the scored horizon; the tracker reads about 1 s, "
      "and a longer plan gives the same first 4 s at more model steps); >= 8 with candidates > 1 or the stopping check");
    v("candidates", candidates,
      "learned planners: plans per replanning, the greedy one and candidates - 1 sampled; PDM-Closed's proposal scoring picks the one followed (1: the greedy plan, unscored)");
    v("candidate_top_k", candidate_top_k, "learned planners with candidates > 1: the sampled plans draw from the top k tokens (0: all)");
    v("candidate_temperature", candidate_temperature, "learned planners with candidates > 1: softmax temperature of the sampled plans");
    v("stopping_check", stopping_check,
      "learned planners: brake at the last safe moment: when the chosen plan, followed for 1 s and braked from "
      "there, meets a forecast agent and braking now does not, the ego brakes now (without it, only once every plan "
      "infracts within 2 s); with candidates = 1 the greedy plan is checked so. The closed-loop validations of "
      "finetune and stage-b plan as eval does (plan_tokens, candidates, stopping_check)");
    v("departure_horizon", departure_horizon,
      "learned planners: the greedy plans (the ego's, and the world model's agents inside them) take a standing token "
      "only when the model gives at least even odds of standing through this many token steps (0.5 s each), its "
      "per-step standing mass taken as a constant hazard, instead of the most likely next token at every step "
      "(0: off; the validations plan so too)");
    v("braking_forecasts", braking_forecasts,
      "learned planners: plans (and the stopping check) are scored against agents that brake over the last 0.5 s "
      "forecast braking on at that rate to a stop, not keeping their speed (PDM-Closed keeps it)");
    v("planned_history", planned_history,
      "learned planners: the models see the ego's past as the motion it planned (each 0.5 s the plan it followed "
      "there, chained and placed onto its tracked pose now), not as the tracked motion re-tokenised; tracking, "
      "scoring and the stopping check still read the tracked state (the validations plan so too)");
    v("plan_smoothing", plan_smoothing,
      "learned planners, s^4: the followed plan (a candidate, or the stopping check's brake) is re-timed along its "
      "own path before the tracker reads it, its speeds fitted by least squares with this weight on the squared "
      "jerk, from the ego's tracked speed and acceleration now (the token speeds jump at every boundary and "
      "replanning); 0: off (the validations plan so too)");
    v("plan_filter", plan_filter,
      "learned planners: a realism filter on the ego's own plan tokens (greedy and sampled candidates; off by "
      "default; the validations plan so too)");
    v("world_filter", world_filter,
      "learned planners: a realism filter on the world model's tokens inside the plans (off by default; the "
      "validations plan so too)");
    v("save_runs", save_runs, "also write the closed-loop runs as a scene file in the run directory (for render.py)");
    v("score_final_state", score_final_state,
      "also score the last of the 151 states (nuPlan's history leaves the final iteration out, so false matches it)");
    v("comfort_lateral_accel", comfort_lateral_accel,
      "check the kinematic lateral acceleration (speed x yaw rate) against comfort's 4.89 m/s^2; nuPlan records 0 there, so false matches it");
  }
};

/// `awm eval-world`: open-loop quality and realism of a world model.
struct EvalWorldConfig {
  std::string world_model;  ///< empty: the experiment's world/checkpoint.pt
  std::string split = "val14";
  int scenes = 16;
  int samples = 6;
  int top_k = 5;
  double temperature = 1.0;
  uint64_t seed = 1;
  FeasibilityOptions filter;

  template <class V>
  void visit(V& v) {
    v("world_model", world_model, "world-model checkpoint (or ts:PATH); empty: the experiment's world/checkpoint.pt");
    v("split", split, "split whose scenes are rolled out (every agent by the world model, 8 s from the history end)");
    v("scenes", scenes, "the first N scenes of the split; 0 = all");
    v("samples", samples, "rollouts per scene (minADE / minFDE over them, rates averaged)");
    v("top_k", top_k, "the world model samples from its k most likely tokens (0: the whole vocabulary)");
    v("temperature", temperature, "softmax temperature of the sampling");
    v("seed", seed, "seed of the rollouts (common random numbers by scene, agent, step and sample)");
    v("filter", filter,
      "a realism filter on the sampled tokens; when a check is on, the filtered world model is a second row next to "
      "the unfiltered one");
  }
};

/// `awm select-hard`: the test14-hard split, selected from the candidate pool.
struct SelectHardConfig {
  int per_type = 20;
  std::string planner = "pdm-closed";
  std::string mode = "nr";

  template <class V>
  void visit(V& v) {
    v("per_type", per_type, "scenarios kept per type: the ones the planner scores worst on");
    v.choice("planner", planner, {"log-replay", "idm", "pdm-closed"}, "planner whose failures define the split");
    v.choice("mode", mode, {"nr", "r"}, "non-ego agents during the selection runs");
  }
};

/// `awm probe`: the AWM's coalition search on a split against the reference
/// planner, with the heuristic modes until Stage A trains the learned ones.
struct ProbeConfig {
  std::string world_model;  ///< empty: the experiment's stage-a/awm.pt if there is one, else world/checkpoint.pt
  std::string planner;      ///< empty: the experiment's grpo/best.pt (the frozen reference)
  std::string split = "val14";
  int max_scenes = 0;
  int batch_scenes = 8;
  uint64_t seed = 1;
  int samples = 0;
  int save_worst = 0;
  int threads = 0;
  CoalitionOptions coalition;

  ProbeConfig() {
    coalition.selector = "heuristic";
    coalition.pair_ranker = false;
    coalition.coalition = "k2";
  }
  template <class V>
  void visit(V& v) {
    v("world_model", world_model,
      "the AWM: an awm stage-a bundle (its learned selector, ranker and calibrator) or a bare world-model checkpoint "
      "(heuristic modes only); empty: the experiment's stage-a/awm.pt when it exists, else world/checkpoint.pt");
    v("planner", planner, "the frozen reference planner driving the ego; empty: the experiment's grpo/best.pt");
    v("split", split, "split whose scenes are probed");
    v("max_scenes", max_scenes, "probe only the first N scenes; 0 = all");
    v("batch_scenes", batch_scenes, "scenes per batched probe");
    v("seed", seed, "seed of the probe rollouts");
    v("samples", samples,
      "> 0: also roll out the normal, top-1 and pair branches this many times per scene against the reference planner "
      "and report the planner's utility under each (sampling and utility from stage_a); 0: coalitions only");
    v("save_worst", save_worst,
      "with samples > 0: write the normal, top-1 and pair rollouts (sample 0) of the N scenes the AWM hurts most to "
      "branches_<split>.h5 for scripts/render.py --attackers");
    v("threads", threads, "torch threads; 0 = one per core");
    v("coalition", coalition, "the coalition search");
  }
};

struct AwmConfig {
  RunConfig run;
  GeneratorConfig generate;
  TokenizerConfig tokens;
  EvalConfig eval;
  EvalWorldConfig eval_world;
  SelectHardConfig select_hard;
  ModelConfig model;
  PretrainConfig pretrain;
  DaggerConfig dagger;
  FinetuneConfig finetune;
  ProbeConfig probe;
  StageAConfig stage_a;
  StageBConfig stage_b;

  template <class V>
  void visit(V& v) {
    v("run", run, "run directory: resolved config, log, metrics");
    v("generate", generate, "synthetic scenario suite (awm generate)");
    v("tokens", tokens, "motion-token vocabulary (awm tokenize)");
    v("eval", eval, "closed-loop evaluation (awm eval)");
    v("eval_world", eval_world, "open-loop quality and realism of a world model (awm eval-world)");
    v("select_hard", select_hard, "test14-hard selection from test14-hard-pool (awm select-hard)");
    v("model", model, "token-model sizes shared by the world model and the planner");
    v("pretrain", pretrain, "next-token pretraining (awm pretrain)");
    v("dagger", dagger, "expert relabelling of the planner's closed-loop states, and training on them (awm dagger)");
    v("finetune", finetune, "GRPO fine-tuning of the planner against the world model (awm finetune)");
    v("probe", probe, "the AWM's coalition search on a split (awm probe)");
    v("stage_a", stage_a, "Stage A: the adversarial world model and its coalition search (awm stage-a)");
    v("stage_b", stage_b, "Stage B: the regret-aware robust planner against the frozen AWM (awm stage-b)");
  }
};

/// Embedded configs by name ("quickstart", "smoke", "paper"); nullptr if unknown.
const char* embedded_config(const std::string& name);

/// Where the suite's files live: `explicit_path` when set, else
/// <generate.output_dir>/<name>.h5 (a split, "tokens", ...).
std::string data_file(const AwmConfig& cfg, const std::string& name, const std::string& explicit_path = "");

/// A split file of the suite to read: data_file, and when it is the suite's
/// own file (no explicit path) checked against the suite's manifest (throws
/// DatasetError "incomplete: re-run awm generate" without one).
std::string suite_file(const AwmConfig& cfg, const std::string& split, const std::string& explicit_path = "");

/// Every section's ranges (each library's validate(), and the eval / probe /
/// select_hard / run keys here); throws config::ConfigError naming the key.
void validate(const AwmConfig& cfg);

/// Defaults, then the YAML file (or `@name` for an embedded config; the
/// CLI's default is @quickstart, an empty name is an error), then `--set`
/// overrides; validated.
AwmConfig load_config(const std::string& file, const std::vector<std::string>& overrides);

}  // namespace awm
