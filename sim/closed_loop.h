// Closed-loop simulation with nuPlan's protocol (DESIGN.md 4.4, paper
// App. B.4): from the end of the history, 15 s at 10 Hz; the ego planner
// outputs a trajectory every replanning interval, the ego follows it through
// a kinematic bicycle model with a tracking controller (or perfectly), and
// the other agents replay their logs (NR) or drive reactively with IDM (R).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "scenario/map_index.h"
#include "scenario/scene.h"
#include "sim/nuplan_metrics.h"
#include "sim/planner.h"

namespace awm {

/// Kinematic bicycle model of the ego (rear-axle reference, wheelbase from
/// the box), with bounded acceleration and steering.
struct BicycleModel {
  double wheelbase = 2.9;
  double max_steer = 0.6;       ///< rad
  double max_steer_rate = 0.8;  ///< rad/s
  double max_accel = 3.0;
  double max_decel = 6.0;
  /// s: the applied acceleration follows the tracker's command through a
  /// first-order lag, a += dt / (dt + T) (command - a), as nuPlan's
  /// KinematicBicycleModel (T = 0.2 s); 0: the command itself.
  double accel_time_constant = 0.2;
};

/// Non-ego agents: log replay (NR), reactive IDM along logged paths (R), or
/// a token policy host (any world TokenPolicy, acting every 0.5 s on the
/// simulated world: learned sim agents and the AWM plug in here).
enum class AgentMode { kNonReactive, kReactive, kPolicyHost };
AgentMode agent_mode_from_name(const std::string& name);  ///< "nr" / "r" / "host"

class TokenPolicy;
struct TokenVocabulary;

struct ClosedLoopOptions {
  int horizon_steps = 150;    ///< 15 s
  int replan_interval = 1;    ///< steps between plans (nuPlan: every 0.1 s)
  bool perfect_tracking = false;
  AgentMode mode = AgentMode::kNonReactive;
  /// kPolicyHost: the policy for the non-ego agents and its vocabulary. The
  /// host sees only the simulated past (no future log), so a log-replay
  /// token policy has nothing to replay there. A policy shared between
  /// threads must be safe to call concurrently.
  TokenPolicy* world_policy = nullptr;
  const TokenVocabulary* world_vocab = nullptr;
  uint64_t world_seed = 0;
  BicycleModel bicycle;
  MetricOptions metrics;
};

/// One closed-loop run: the ego states [H+1] from the history end, the other
/// agents over the same window, and the scenario metrics.
struct ClosedLoopRun {
  std::vector<AgentState> ego;
  EgoDynamics ego_dynamics;  ///< [H+1] what the motion model applied (comfort)
  std::vector<Agent> others;
  ScenarioMetrics metrics;
};

class PolicyHost;
class ReactiveAgents;

/// One scene's closed loop, stepped from outside (waymax-style: the caller
/// owns the loop), so that several scenes can run in lock-step and share
/// batched planner calls. Not movable: the hosted policy refers to its world.
class ClosedLoopEpisode {
 public:
  /// Throws std::invalid_argument when the scene is too short for the
  /// horizon or the ego is not valid at the start.
  ClosedLoopEpisode(const Scene& scene, const ClosedLoopOptions& options);
  ~ClosedLoopEpisode();
  ClosedLoopEpisode(const ClosedLoopEpisode&) = delete;
  ClosedLoopEpisode& operator=(const ClosedLoopEpisode&) = delete;

  bool done() const;      ///< the horizon is simulated
  bool plan_due() const;  ///< the planner is called at the current step
  /// The world up to the current step, as the planner sees it.
  PlannerInput planner_input() const { return {world_, *map_, t_}; }
  /// The plan made at the current step; `planner` names it in errors.
  void set_plan(PlannedTrajectory trajectory, const std::string& planner);
  /// One 0.1 s step: the ego tracks the plan, the other agents move.
  void step();
  /// The run and its metrics, once done().
  ClosedLoopRun finish();

 private:
  const Scene& scene_;
  ClosedLoopOptions o_;
  int start_, t_;
  std::unique_ptr<MapIndex> map_;
  Scene world_;
  std::unique_ptr<ReactiveAgents> reactive_;
  std::unique_ptr<PolicyHost> host_;
  double x_ = 0, y_ = 0, h_ = 0, v_ = 0, steer_ = 0;
  PlannedTrajectory traj_;
  int planned_at_ = 0;
  EgoDynamics dynamics_;
};

/// Runs `planner` on `scene` (one ClosedLoopEpisode).
ClosedLoopRun run_closed_loop(const Scene& scene, Planner& planner, const ClosedLoopOptions& options);

/// Runs `planner` on all `scenes` in lock-step: every step the due plans of
/// all scenes go to one Planner::plan_batch call (scene i is slot i).
/// Results in scene order; equal to run_closed_loop per scene for planners
/// whose batched plans equal their single ones.
std::vector<ClosedLoopRun> run_closed_loop_batch(const std::vector<const Scene*>& scenes, Planner& planner,
                                                 const ClosedLoopOptions& options);

}  // namespace awm
