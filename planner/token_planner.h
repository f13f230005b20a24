// The learned planner in the closed loop (paper Sec. 2.1, App. B.4): every
// replanning it rolls out plan_tokens (4 s) from the last token boundary, the
// planner model driving the ego and a world policy the other agents, and
// hands the ego's rolled-out states to the tracker. Scenes in lock-step
// (run_closed_loop_batch) share one batched rollout per replanning. With
// candidates, it also samples plans and follows the one PDM-Closed's
// proposal scoring ranks first (planner/proposal_scorer.h).
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "models/learned_policy.h"
#include "planner/planning_options.h"
#include "planner/route_path.h"
#include "sim/closed_loop.h"

namespace awm {

/// Best-of-K planning: the greedy plan and K - 1 sampled ones, each rolled
/// out with the world policy, are scored by score_proposals over their first
/// `scored_steps` (against constant-speed forecasts, progress along the
/// route); the best is followed, and when every one ends in an infraction
/// nearer than `emergency_ttc` seconds, the ego brakes along its route.
struct PlanCandidates {
  /// Tokens each plan reaches ahead (8: 4 s, the scored horizon). The tracker
  /// reads at most 1 s of it and the models are causal, so a longer plan only
  /// costs model steps: its first 4 s are the same.
  int plan_tokens = 8;
  int candidates = 1;                    ///< 1: the greedy plan alone, unscored
  std::shared_ptr<TokenPolicy> sampler;  ///< draws candidates 2..K (required when candidates > 1)
  int scored_steps = 40;                 ///< 4 s, PDM-Closed's horizon
  double emergency_ttc = 2.0;
  /// Brakes at the last safe moment: when the chosen plan, followed for 1 s
  /// (two token steps) and braked from there (PDM-Closed's emergency
  /// brake, stop_steps long), meets a forecast agent at fault and the brake
  /// from now does not, the ego brakes now. Without it the ego brakes only
  /// once every plan infracts within emergency_ttc, too late from speed.
  /// Also with candidates = 1: the greedy plan is checked so.
  bool stopping_check = false;
  int stop_steps = 60;  ///< 6 s of braking: a stop from 22 m/s
  /// Plans are scored against braking forecasts of braking agents
  /// (score_proposals' braking_forecasts), not constant-speed ones.
  bool braking_forecasts = false;
  /// The ego's history as the models see it is the motion it planned, not
  /// the motion tracking made of it: from the start of the closed loop, each
  /// token interval's relative motion is the plan followed there (the chosen
  /// candidate, or the brake), chained and placed so that it ends at the
  /// ego's tracked pose now; its speed now is the planned one, or the
  /// tracked one when that is higher (a brake the tracker lags). The
  /// tracker, the scoring and the stopping check still read the tracked
  /// state. With perfect tracking nothing changes.
  bool planned_history = false;
  /// s^4: the followed plan (a candidate, or the stopping check's brake) is
  /// re-timed along its own path before the tracker reads it, its speeds
  /// fitted by jerk-penalised least squares from the ego's tracked speed and
  /// acceleration now (planner/speed_smoothing.h). 0: the plan's own timing.
  double plan_smoothing = 0.0;
  /// Whether plans are scored at all (candidates to choose from, or the
  /// stopping check on the greedy plan).
  bool scored() const { return candidates > 1 || stopping_check; }
};

/// The PlanCandidates of `planning` (plan length, candidates, stopping
/// check), candidates 2..K drawn by `sampler` (needed when candidates > 1).
PlanCandidates plan_candidates(const PlanningOptions& planning, std::shared_ptr<TokenPolicy> sampler);
/// How those candidates are sampled: planning's top-k and temperature.
SamplingOptions candidate_sampling(const PlanningOptions& planning);
/// How the ego's greedy plans are decoded: greedy, with planning's
/// departure horizon and plan filter.
SamplingOptions greedy_plan_sampling(const PlanningOptions& planning);
/// How the world model's agents inside the plans are decoded: the same,
/// with planning's world filter.
SamplingOptions world_plan_sampling(const PlanningOptions& planning);

/// A plan rollout a TokenPlanner made at a token boundary, kept for
/// training on the closed loop (finetune.rollouts = closed_loop,
/// train/grpo_trainer.h): the view the models saw and what they rolled out.
struct RecordedPlan {
  uint64_t scene_seed = 0;  ///< the simulated world's seed: which run planned it
  int t0 = 0;               ///< the token boundary (scene step) the plan starts at
  Scene view;               ///< the world as the models saw it (history_steps = t0)
  RolloutRecord record;     ///< B = 1: the plan rollout, the ego in slot 0
  bool followed = true;     ///< false: the stopping check's brake (or a candidate) was followed instead
};

/// Which plans a TokenPlanner records, and how it draws them.
struct PlanRecording {
  /// The plan rollouts draw their random numbers from derive_seed(seed, t0)
  /// (without a recording: seed 0), keyed by each world's seed.
  uint64_t seed = 0;
  std::vector<int> token_boundaries;  ///< scene steps whose plans are recorded
  /// The rollout's sample index (RolloutBatch::sample: greedy members) of
  /// the run whose world has this seed; absent: 0.
  std::map<uint64_t, int> sample_of_world;
  std::vector<RecordedPlan> plans;  ///< appended in planning order
};

class TokenPlanner : public Planner {
 public:
  /// `planner` drives the ego, `world` the other agents inside the plan (the
  /// benign world model, or constant velocity when null). Plans see the ego
  /// and its max_agents - 1 nearest moving agents (static objects all), as
  /// the models were trained. `batch_size`: scenes per batched rollout.
  TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world, const TokenVocabulary& vocab,
               std::string name, int max_agents = 32, int batch_size = 1, PlanCandidates candidates = {});
  std::string name() const override { return name_; }
  void reset(const Scene& log) override { reset_batch({&log}); }
  PlannedTrajectory plan(const PlannerInput& input) override;
  int batch_size() const override { return batch_size_; }
  void reset_batch(const std::vector<const Scene*>& logs) override;
  std::vector<PlannedTrajectory> plan_batch(const std::vector<PlannerInput>& inputs,
                                            const std::vector<int>& slots) override;
  /// From now on plans at recording->token_boundaries are appended to
  /// recording->plans (null: none recorded). The recording must outlive
  /// the plans.
  void record_plans(PlanRecording* recording) { recording_ = recording; }

 private:
  /// A slot's last rollout: the ego's states from token boundary t0 on. A
  /// rollout sees the world only up to t0, so every plan until the next
  /// boundary is a window of it.
  struct Rollout {
    const Scene* world = nullptr;
    uint64_t seed = 0;
    int t0 = -1;
    std::vector<AgentState> ego;  ///< [5 * (plan_tokens + 1) + 1]
  };
  /// What a slot's ego planned in each token interval of the closed loop:
  /// the followed plan's 5 states relative to its start pose (velocities in
  /// that frame), indexed by token step (PlanCandidates::planned_history).
  struct ExecutedPlans {
    const Scene* world = nullptr;
    uint64_t seed = 0;
    std::vector<std::array<AgentState, kStepsPerToken>> relative;  ///< [token steps]
    std::vector<uint8_t> recorded;                                ///< [token steps]
  };
  /// The world up to t0 as the models see it, extended past the log's end;
  /// with `executed`, the ego's history is the planned one.
  Scene view(const PlannerInput& input, int t0, int tokens, const ExecutedPlans* executed) const;
  /// Records r's first token interval into `executed`.
  static void record_executed(const Rollout& r, ExecutedPlans* executed);
  /// Replaces r.ego by the best of the greedy plan (r.ego) and `sampled`
  /// (each [5 * (plan_tokens + 1) + 1] from t0), as scored from `input`'s now.
  /// Returns 0 when r.ego stays the greedy plan, c > 0 for sampled[c - 1],
  /// -1 for the brake.
  int choose(const PlannerInput& input, const RoutePath& route, const std::vector<std::vector<AgentState>>& sampled,
             Rollout* r) const;
  /// PlanCandidates::stopping_check for `plan` (rollout states from the
  /// token boundary, `skip` of them behind the ego) against `brake`.
  bool must_brake_now(const PlannerInput& input, const RoutePath& route, const std::vector<AgentState>& plan, int skip,
                      const PlannedTrajectory& brake) const;

  std::shared_ptr<TokenPolicy> policy_;
  std::shared_ptr<TokenPolicy> world_;
  const TokenVocabulary& vocab_;
  std::string name_;
  int max_agents_;
  int batch_size_;
  PlanCandidates candidates_;
  /// One token more than a plan needs, so that plans made between two token
  /// boundaries (up to 4 steps after t0) still reach plan_tokens ahead.
  int rollout_tokens_, rollout_states_;
  std::vector<Rollout> rolled_;  ///< [scene slots]
  std::vector<RoutePath> routes_;  ///< [scene slots], with candidates
  std::vector<ExecutedPlans> executed_;  ///< [scene slots], with planned_history
  PlanRecording* recording_ = nullptr;
};

}  // namespace awm
