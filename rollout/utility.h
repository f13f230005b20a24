// Utilities and rewards on token rollouts (DESIGN.md 4.4):
//  - the step utility of paper Sec. 2.2, u_t = lambda_R r_t - sum_m lambda_m c_t^m,
//    with progress reward r_t and safety costs c_t^m (collision, off-road,
//    TTC, driving direction, speed, comfort), and the scene utility
//    U = sum_t gamma^(t-1) u_t;
//  - Plan-R1's GRPO reward per 0.5 s step,
//    on_road * no_collision * (2 comfort + 5 ttc + 4 speed_limit + 2 progress) / 13,
//    with the steps after the first collision or off-road masked (only
//    at-fault collisions zero the reward); its weights, the form of its
//    progress term and nuPlan's making-progress multiplier are options
//    (Planr1RewardOptions).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "rollout/token_rollout.h"

namespace awm {

enum SafetyCost : int {
  kCostCollision = 0,
  kCostOffroad,
  kCostTtc,
  kCostDirection,
  kCostSpeed,
  kCostComfort,
  kNumSafetyCosts
};
const char* safety_cost_name(int m);

struct UtilityConfig {
  double progress_weight = 1.0;  ///< lambda_R
  double collision_weight = 10.0;
  double offroad_weight = 5.0;
  double ttc_weight = 1.0;
  double direction_weight = 1.0;
  double speed_weight = 0.5;
  double comfort_weight = 0.5;
  double discount = 0.99;        ///< gamma per 0.5 s step

  std::array<double, kNumSafetyCosts> cost_weights() const {
    return {collision_weight, offroad_weight, ttc_weight, direction_weight, speed_weight, comfort_weight};
  }
  template <class V>
  void visit(V& v) {
    v("progress_weight", progress_weight, "lambda_R, weight of the progress reward");
    v("collision_weight", collision_weight, "lambda of the collision cost");
    v("offroad_weight", offroad_weight, "lambda of the off-road cost");
    v("ttc_weight", ttc_weight, "lambda of the time-to-collision cost");
    v("direction_weight", direction_weight, "lambda of the wrong-way cost");
    v("speed_weight", speed_weight, "lambda of the speeding cost");
    v("comfort_weight", comfort_weight, "lambda of the comfort cost");
    v("discount", discount, "gamma of the scene utility, per token step");
  }
};

/// Per-step terms of the ego of every rollout, [B, T] each (costs in [0, 1]).
struct StepTerms {
  int B = 0, T = 0;
  std::vector<float> progress;  ///< r_t: ego progress / logged expert progress over the step, clipped to [0, 1]
  std::vector<float> ego_metres;     ///< the ego's displacement along its heading over the step, m
  std::vector<float> expert_metres;  ///< the logged ego's displacement over the step, m (0 past the log)
  std::vector<float> at_fault;  ///< 1 where the step's collision (cost[kCostCollision]) is the ego's fault
  std::array<std::vector<float>, kNumSafetyCosts> cost;

  float at(const std::vector<float>& v, int b, int t) const { return v[size_t(b) * T + t]; }
};

/// Computes the terms from a record: collision and off-road from the record,
/// TTC (constant-velocity projection 0.1 .. 2.9 s from the step's end, bound
/// 0.95 s), wrong-way distance along the occupied lane (2 m = cost 1),
/// overspeed over the lane limit (2.23 m/s = cost 1), and nuPlan's comfort
/// bounds on the ego's rolled-out motion.
StepTerms step_terms(const RolloutBatch& batch, const RolloutRecord& record);

/// u_t [B, T] (Sec. 2.2).
std::vector<float> step_utility(const StepTerms& terms, const UtilityConfig& cfg);
/// U [B]: discounted sum of u_t.
std::vector<float> scene_utility(const StepTerms& terms, const UtilityConfig& cfg);

/// [B]: each rollout's progress over its whole horizon against the logged
/// expert's over the same steps, as nuPlan's ego_progress_along_expert_route
/// and Plan-R1's ProgressReward: min(1, max(ego, 2 m) / max(expert, 2 m)).
std::vector<float> rollout_progress_ratio(const StepTerms& terms);

/// The terms of Plan-R1's reward and how they combine.
struct Planr1RewardOptions {
  double comfort_weight = 2.0;
  double ttc_weight = 5.0;
  double speed_limit_weight = 4.0;
  double progress_weight = 2.0;
  /// "step": the progress term of step t is r_t (StepTerms::progress);
  /// "outcome": every step carries the rollout's rollout_progress_ratio, as
  /// Plan-R1's ProgressReward (an outcome reward broadcast over the steps).
  std::string progress = "step";
  /// nuPlan's making-progress multiplier: a rollout whose
  /// rollout_progress_ratio is under this earns 0 at every step (0: off;
  /// nuPlan's threshold is 0.2).
  double making_progress = 0.0;

  template <class V>
  void visit(V& v) {
    v("comfort_weight", comfort_weight, "weight of the comfort term (Plan-R1: 2)");
    v("ttc_weight", ttc_weight, "weight of the time-to-collision term (Plan-R1: 5)");
    v("speed_limit_weight", speed_limit_weight, "weight of the speed-limit term (Plan-R1: 4)");
    v("progress_weight", progress_weight, "weight of the progress term (Plan-R1: 2; nuPlan's score: 5)");
    v.choice("progress", progress, {"step", "outcome"},
             "progress term: step = the step's progress against the expert's; outcome = the whole rollout's "
             "(min(1, max(ego, 2 m) / max(expert, 2 m))) on every step, as Plan-R1");
    v("making_progress", making_progress,
      "nuPlan's making-progress multiplier: a rollout whose whole-horizon progress ratio is under this earns 0 "
      "at every step (0: off; nuPlan uses 0.2)");
  }
};

/// Throws std::invalid_argument naming `section`.key of the first bad value.
void validate(const Planr1RewardOptions& options, const std::string& section);

/// Plan-R1's GRPO reward [B, T] and its mask [B, T] (0 after the first
/// collision or off-road step):
/// on_road * no_collision * m * (w_c comfort + w_ttc ttc + w_s speed_limit +
/// w_p progress) / (w_c + w_ttc + w_s + w_p), m the making-progress
/// multiplier (1 when off). With `at_fault_only` no_collision counts
/// at-fault contacts only (as nuPlan's multiplier does): being rear-ended
/// ends the rollout but earns no penalty; else every contact zeroes it.
void planr1_reward(const StepTerms& terms, std::vector<float>* reward, std::vector<float>* mask,
                   bool at_fault_only = true, const Planr1RewardOptions& options = {});

}  // namespace awm
